"""The PettingZoo form: a native ``ParallelEnv``, one agent per simulated home."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from gridhvac_env.envs._base import GridHVACBase, check_binary_values, config_signature
from gridhvac_env.observation import OBS_DIM
from gridhvac_env.scenarios import ENV_VERSION, PETTINGZOO_PROBE_OPTIONS, check_reset_options


class GridHVACParallelEnv(GridHVACBase, ParallelEnv):
    """Residential air conditioners on a distribution feeder, one PettingZoo agent per home.

    Same dynamics, observation, reward, episode and arguments as
    :class:`gridhvac_env.envs.gym.GridHVACEnv` (see its docstring for the observation
    table), in dict form:

    * agents: ``possible_agents`` = the homes, named by load and index (``"s890_07"``),
      fixed by ``layout`` and ``home_seed``; all present until the episode is truncated.
    * ``action_space(agent)``: ``Discrete(2)`` (0 off, 1 on; its ``sample()`` draws in blocks,
      see :class:`BlockSampledDiscrete`); ``step`` needs exactly one
      action per live agent (missing, unknown, NaN or non-0/1 -> ``ValueError``).
    * ``observation_space(agent)``: ``Box(0, 1, (155,), float32)``.
    * rewards: the agent's own reward (default ``linear_comfort``: minus the objective of its minute).
    * infos per agent: ``comfort_violation_c`` (°C outside the band after the minute),
      ``overridden`` (the lockout overrode the request), ``ac_on``; on the last step also
      ``metrics`` (the same dict for every agent).
    * keyword arguments: the fields of :class:`gridhvac_env.scenarios.EnvConfig` (unknown
      names raise ``ValueError`` listing them); ``reset(options=...)`` accepts ``day`` (other
      keys raise ``ValueError``, except ``"options"``, which PettingZoo's own
      ``parallel_api_test`` sends as a probe and is ignored).
    """

    metadata = {"name": f"gridhvac_parallel_v{ENV_VERSION}", "render_modes": ["rgb_array"],
                "render_fps": 4, "is_parallelizable": True}

    def __init__(self, **kwargs: Any) -> None:
        self._init_base(kwargs)
        self.possible_agents: list[str] = list(self.core.population.names)
        self.agents: list[str] = []
        self._agent_set = frozenset(self.possible_agents)
        self._np_random: np.random.Generator | None = None
        # One space object per agent, returned as is on every call (PettingZoo asks that).
        self.observation_spaces = {
            a: spaces.Box(0.0, 1.0, (OBS_DIM,), dtype=np.float32) for a in self.possible_agents
        }
        self.action_spaces = {a: BlockSampledDiscrete(2) for a in self.possible_agents}

    __init__.__signature__ = config_signature()  # type: ignore[attr-defined]

    def observation_space(self, agent: str) -> spaces.Box:
        """``Box(0, 1, (155,), float32)`` (see the observation table)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        """``Discrete(2)``: 0 AC off, 1 AC on for the next minute."""
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        day = check_reset_options(options, PETTINGZOO_PROBE_OPTIONS)   # before anything changes
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        day = self._choose_day(self._np_random, day)
        self.core.reset(self._np_random, day)
        self.agents = list(self.possible_agents)
        obs = self._obs_dict()
        infos = {a: {} for a in self.agents}
        return obs, infos

    def step(self, actions: dict[str, Any]):
        self._check_can_step()
        requested = self._check_actions(actions)
        self.core.step(requested)
        c = self.core
        agents = self.agents
        obs = self._obs_dict()
        rewards = dict(zip(agents, c.rewards.tolist()))
        done = c.done
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, done)
        metrics = self.metrics() if done else None
        infos = {}
        for a, viol, over, on in zip(agents, c.comfort_violation_c.tolist(),
                                     c.overridden.tolist(), c.ac_on.tolist()):
            info = {"comfort_violation_c": viol, "overridden": over, "ac_on": on}
            if metrics is not None:
                info["metrics"] = metrics
            infos[a] = info
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def _obs_dict(self) -> dict[str, np.ndarray]:
        obs = self.core.obs.copy()
        return dict(zip(self.possible_agents, obs))

    def _check_actions(self, actions: Any) -> np.ndarray:
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> 0/1, got {type(actions).__name__}")
        if len(actions) != len(self.possible_agents) or actions.keys() != self._agent_set:
            unknown = sorted(set(actions) - self._agent_set)
            missing = sorted(self._agent_set - set(actions))
            parts = []
            if unknown:
                parts.append(f"unknown agents {unknown[:5]}")
            if missing:
                parts.append(f"missing actions for agents {missing[:5]}")
            raise ValueError("actions must hold one action per live agent: " + "; ".join(parts))
        try:
            values = np.array([actions[a] for a in self.possible_agents])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions must be scalars 0 or 1: {exc}") from exc
        if values.shape != (len(self.possible_agents),):
            raise ValueError(f"each action must be a scalar 0 or 1, got array shape {values.shape[1:]}")
        try:
            return check_binary_values(values, "actions")
        except ValueError as exc:
            # name the agents rather than positions
            bad = [a for a in self.possible_agents if not _is_binary(actions[a])][:5]
            raise ValueError(f"{exc}; offending agents: {bad}") from None

    def close(self) -> None:
        pass


class BlockSampledDiscrete(spaces.Discrete):
    """``Discrete(n)`` whose plain ``sample()`` is served from a block of draws.

    Gymnasium's ``Discrete.sample`` makes one ``Generator.integers`` call per sample (about
    3 µs): a random rollout of the individual layout (477 agents × 1440 minutes) spent 2-3 s
    per day sampling, more than the simulation. Here one call draws :data:`BLOCK` samples at
    once from the space's own ``np_random`` and ``sample()`` hands them out in order, so the
    samples stay a function of the space's seed alone (``seed(s)`` discards the block; so does
    assigning a new ``np_random``). ``sample(mask=...)`` / ``sample(probability=...)`` are
    Gymnasium's own. Equal to ``Discrete(n)`` in every other respect (type, ``==``, ``contains``).
    """

    BLOCK = 256

    def __init__(self, n: int, seed: Any = None, start: int = 0) -> None:
        self._block: np.ndarray | None = None     # (BLOCK,) samples, dtype of the space
        self._block_rng: np.random.Generator | None = None
        self._next = self.BLOCK                   # position in the block; BLOCK = draw a new one
        super().__init__(n, seed=seed, start=start)

    def seed(self, seed: Any = None) -> Any:
        self._next = self.BLOCK
        return super().seed(seed)

    def sample(self, mask: Any = None, probability: Any = None) -> np.int64:
        i = self._next
        if i < self.BLOCK and mask is None and probability is None and self._np_random is self._block_rng:
            self._next = i + 1
            return self._block[i]
        if mask is not None or probability is not None:
            return super().sample(mask=mask, probability=probability)
        rng = self.np_random
        self._block = self.start + rng.integers(self.n, size=self.BLOCK, dtype=self.dtype.type)
        self._block_rng, self._next = rng, 1
        return self._block[0]


def _is_binary(value: Any) -> bool:
    try:
        v = np.asarray(value)
        return v.dtype.kind in "biuf" and v.shape == () and bool(v == 0 or v == 1)
    except (TypeError, ValueError):
        return False
