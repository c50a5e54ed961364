"""The one Agent interface every GridHVAC controller implements.

An agent is batched over homes: it receives every home's observation at once and returns
every home's on/off action. It never owns, subclasses or reads the environment; what it
may know about a home besides its observation is the home's public nameplate
(:class:`HomeInfo`), which the environment hands out through ``env.agent_metadata()``.

Two forms are supported:

* PettingZoo (dict) form — ``act({"s890_07": obs, ...}) -> {"s890_07": 0 or 1, ...}``
* Gymnasium (array) form — ``act_array(obs (n_agents, obs_dim)) -> actions (n_agents,)``
  and an SB3-style ``predict(obs, state, episode_start, deterministic)``.

Subclasses implement only :meth:`BatchAgent.act_array`.

The contract every command relies on (README "Writing an agent"; enforced with one-line
errors by :mod:`gridhvac_env.agents.registry`): the class is built as ``cls(homes)`` with
``homes = env.agent_metadata()`` (a list of :class:`HomeInfo` in the order of the
observation's rows), or ``cls()`` if its constructor takes no argument; the object has
``act`` (dict form) or is a :class:`BatchAgent` with ``act_array``; ``reset(seed)`` is
optional. :class:`Agent` below is that dict form as a typing Protocol (an ``isinstance``
check against it only looks for the two method names; the registry checks what matters).

Every agent belongs to one leaderboard *track* (:data:`TRACKS`), declared as the class
attribute ``track`` (default ``"autonomous"``; :func:`agent_track` reads it):

* ``autonomous``: each home's action depends only on its own observation rows and its own
  ``HomeInfo`` (a home's thermostat: deadband, DPC, PPO, ``slotted``);
* ``coordinated``: one controller per feeder load sees the observations of all the load's
  homes (``HomeInfo.load`` groups them) and decides for them together (``coordinator``).

Privileged agents that read the simulator (the MPC oracle) are neither: the leaderboard lists
them apart as oracles and never ranks them.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from gridhvac_env.observation import AC_ON, COMFORT_HIGH, COMFORT_LOW, OBS_DIM, T_IN, denormalize_temperature
from gridhvac_env.types import HomeInfo  # re-exported: the env and the agents share the nameplate

__all__ = ["TRACKS", "Agent", "BatchAgent", "HomeInfo", "agent_track"]

AUTONOMOUS = "autonomous"
COORDINATED = "coordinated"
TRACKS: tuple[str, ...] = (AUTONOMOUS, COORDINATED)
"""The tracks an agent may declare (module docstring)."""


@runtime_checkable
class Agent(Protocol):
    """What `gridhvac simulate`, `compare` and the leaderboard call."""

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (clear internal state; seed any randomness)."""

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, int]:
        """PettingZoo form: one observation per agent id -> one action (0 off, 1 on)."""


class BatchAgent:
    """Base class: agents over a fixed, ordered set of homes.

    Parameters
    ----------
    homes:
        The homes in the order of the environment's ``possible_agents`` (and of the rows of
        the Gymnasium observation array).
    """

    track: str = AUTONOMOUS
    """The leaderboard track (:data:`TRACKS`): a subclass whose homes decide together sets
    ``"coordinated"``."""

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...]):
        self.homes: tuple[HomeInfo, ...] = tuple(homes)
        self.agent_ids: tuple[str, ...] = tuple(h.agent for h in self.homes)
        self._index = {a: i for i, a in enumerate(self.agent_ids)}

    # -- to implement ---------------------------------------------------------------
    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """Actions (n_agents,) int in {0, 1} from observations (n_agents, obs_dim) float32."""
        raise NotImplementedError(f"{type(self).__name__} subclasses BatchAgent and must implement "
                                  "act_array(observations) -> actions")

    # -- provided -------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Start a new episode. Stateless agents need not override it."""

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, int]:
        """PettingZoo dict form of :meth:`act_array` (agents may be a subset of the homes)."""
        unknown = [a for a in observations if a not in self._index]
        if unknown:
            raise ValueError(f"unknown agent ids for this controller: {unknown[:5]}")
        ids = list(observations)
        batch = np.stack([np.asarray(observations[a], dtype=np.float32) for a in ids])
        rows = np.array([self._index[a] for a in ids])
        full = np.zeros((len(self.agent_ids), batch.shape[1]), dtype=np.float32)
        full[rows] = batch
        actions = np.asarray(self.act_array(full))
        return {a: int(actions[r]) for a, r in zip(ids, rows)}

    def predict(
        self,
        observation: np.ndarray,
        state: object = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Stable-Baselines3 ``PolicyPredictor`` form over the Gymnasium array observation.

        Accepts (n_agents, obs_dim) or a vectorized batch (n_envs, n_agents, obs_dim).
        """
        obs = np.asarray(observation, dtype=np.float32)
        if obs.ndim == 3:
            return np.stack([self.act_array(o) for o in obs]).astype(np.int64), None
        return np.asarray(self.act_array(obs)).astype(np.int64), None


def agent_track(agent: object) -> str:
    """The track (:data:`TRACKS`) an agent class or object declares (``track`` attribute;
    ``"autonomous"`` when it has none); ValueError for any other value."""
    track = getattr(agent, "track", AUTONOMOUS)
    if track not in TRACKS:
        name = agent.__name__ if isinstance(agent, type) else type(agent).__name__
        raise ValueError(f"{name}.track is {track!r}; an agent declares one of {', '.join(TRACKS)}")
    return track


def as_array_policy(agent: Agent, agent_ids: tuple[str, ...]):
    """Adapt any dict-form :class:`Agent` to a function obs (n, d) -> actions (n,) for the
    Gymnasium form, with rows in the order `agent_ids`."""

    def policy(observations: np.ndarray) -> np.ndarray:
        acts = agent.act({a: observations[i] for i, a in enumerate(agent_ids)})
        return np.array([acts[a] for a in agent_ids], dtype=np.int64)

    return policy


def thermostat_view(observations: np.ndarray, n_homes: int | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What a thermostat reads from observations (n, 155): ``(obs float64 (n, 155), indoor °C,
    comfort low °C, comfort high °C, AC on (bool))``, each (n,). ValueError unless the shape is
    (n, 155), with n = `n_homes` when given."""
    obs = np.asarray(observations)
    rows = "n_agents" if n_homes is None else n_homes
    if obs.ndim != 2 or obs.shape[1] != OBS_DIM or (n_homes is not None and obs.shape[0] != n_homes):
        raise ValueError(f"observations must have shape ({rows}, {OBS_DIM}), got {obs.shape}")
    obs = obs.astype(np.float64)
    return (obs, denormalize_temperature(obs[:, T_IN]), denormalize_temperature(obs[:, COMFORT_LOW.start]),
            denormalize_temperature(obs[:, COMFORT_HIGH.start]), obs[:, AC_ON] >= 0.5)
