"""The batched env's Gymnasium forms: a ``VectorEnv`` of B sub-envs, and one of them as an ``Env``.

``gym.make_vec("GridHVAC-Batched-NoSync-v1", num_envs=B, **kwargs)`` gives
:class:`BatchedGridHVACVectorEnv` (B feeders with their homes, all in arrays: docs/torch_feeder.md);
``gym.make("GridHVAC-Batched-NoSync-v1", **kwargs)`` gives :class:`BatchedGridHVACEnv`, one
sub-env with the OpenDSS env's API (what Gymnasium's ``check_env`` checks, and the B = 1
comparison with the OpenDSS env). The kwargs are those of the OpenDSS env
(:class:`gridhvac_env.scenarios.EnvConfig`) plus the batched ones below.

Seeding (Gymnasium's vector rule, as ``gridhvac_env.envs.vector``): ``reset(seed=s)`` seeds sub-env
``i`` with ``s + i`` (a list seeds each); the day of sub-env ``i`` (under ``day="training"`` or a
list) and its initial home state are drawn from that generator exactly as the OpenDSS env draws
them, and its later resets continue it. So sub-env ``i`` is ``gym.make(<OpenDSS id>, **kwargs_i)``
reset with ``s + i``, on the torch feeder.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from gridhvac_env.days import parse_day
from gridhvac_env.envs import episode
from gridhvac_env.envs._base import EpisodeOverError, check_binary_values
from gridhvac_env.envs.batched.core import BatchedCoSimulation, share_feeder, step_together
from gridhvac_env.observation import OBS_DIM
from gridhvac_env.scenarios import TORCH_FEEDERS, EnvConfig, check_reset_options, per_env_kwargs
from gridhvac_env.sim.compose import compose_batched
from gridhvac_env.types import HomeInfo

DTYPES: dict[str, torch.dtype] = {"float32": torch.float32, "float64": torch.float64}
"""The torch feeder's dtypes (float32: fast, validated to 2.4e-5 p.u. against OpenDSS)."""
BATCHED_KWARGS: tuple[str, ...] = ("num_envs", "days", "home_seeds", "dtype", "device", "autoreset_mode",
                                   "record", "copy", "compile", "info_metrics")
"""The batched env's own keyword arguments (the others are EnvConfig's)."""


class ObservationBuffers:
    """Observation arrays for ``copy=True`` without a 40 MB allocation per step: a buffer handed
    out before is written again only once nothing but this pool refers to it (the caller
    dropped it and every view of it; ``sys.getrefcount``), else a new one is made. Each buffer
    remembers the episode whose constant columns it holds. At most `keep` buffers are kept."""

    def __init__(self, shape: tuple[int, ...], keep: int = 4):
        self.shape, self.keep = shape, keep
        self._bufs: list[np.ndarray] = []
        self._episode: list[int] = []

    def acquire(self, episode: int) -> tuple[np.ndarray, bool]:
        """(a buffer nobody else holds, whether its constant columns must be written)."""
        for i in range(len(self._bufs)):
            if sys.getrefcount(self._bufs[i]) == 2:          # the list's reference and the argument
                stale = self._episode[i] != episode
                self._episode[i] = episode
                return self._bufs[i], stale
        buf = np.empty(self.shape, dtype=np.float32)
        if len(self._bufs) < self.keep:
            self._bufs.append(buf)
            self._episode.append(episode)
        return buf, True


def _autoreset_mode(value: AutoresetMode | str) -> AutoresetMode:
    try:
        return value if isinstance(value, AutoresetMode) else AutoresetMode(value)
    except ValueError:
        raise ValueError(f"unknown autoreset_mode {value!r}; valid: {', '.join(m.value for m in AutoresetMode)}") from None


MEMORY_BYTES_PER_SUB_ENV_HOME: int = 3_500
"""Memory of one home of one sub-env while it runs, its record and day tables aside (bytes):
the homes' state, observations, reward inputs and feeder state. Measured as the growth of the
process's RSS over build + reset + 5 steps (one ``home_seed``, so one day table,
``record=False``, one thread, 2026-12-22), less that one day table
(:data:`MEMORY_BYTES_PER_DAY_HOME`): paper layout (66 homes) 232 kB per sub-env at B = 1024
and 192 kB at B = 256 (3.5 and 2.9 kB per home); Individual layout (477 homes) 1.2 MB per
sub-env at B = 256 (2.5 kB per home). The largest is used."""

MEMORY_BYTES_PER_DAY_HOME: int = 330_000
"""Memory of one home's day tables (bytes): each distinct (population, day) pair of a reset
holds the day's data and the thermal precomputation of its homes. Measured as above with a
home seed per sub-env (B = 1024 pairs, paper layout): 21.2 MB per pair, 320 kB per home."""


def available_memory_bytes() -> int | None:
    """Memory this process can still take (bytes): ``MemAvailable`` of /proc/meminfo, capped by
    a cgroup v2 limit (``memory.max`` minus ``memory.current``); None where neither is readable."""
    out: list[int] = []
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    out.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    try:
        limit = open("/sys/fs/cgroup/memory.max", encoding="ascii").read().strip()
        if limit != "max":
            used = int(open("/sys/fs/cgroup/memory.current", encoding="ascii").read().strip())
            out.append(max(0, int(limit) - used))
    except (OSError, ValueError):
        pass
    return min(out) if out else None


def memory_estimate_bytes(num_envs: int, n_homes: int, n_day_tables: int, record_minutes: int,
                          n_nodes: int, n_regulators: int, v_itemsize: int) -> int:
    """Bytes the batched env will hold at the end of an episode: per sub-env
    :data:`MEMORY_BYTES_PER_SUB_ENV_HOME` per home plus its record (``record_minutes`` minutes
    of node voltages, taps, AC and override flags and the reward: the record's own shapes), and
    :data:`MEMORY_BYTES_PER_DAY_HOME` per home of each of `n_day_tables` (population, day) pairs."""
    record = record_minutes * (n_nodes * v_itemsize + n_regulators + 2 * n_homes + 16)
    return num_envs * (MEMORY_BYTES_PER_SUB_ENV_HOME * n_homes + record) + \
        n_day_tables * MEMORY_BYTES_PER_DAY_HOME * n_homes


def check_memory(num_envs: int, kwargs: dict[str, Any], days: Sequence[Any] | None,
                 home_seeds: Sequence[int | None] | None, dtype: str, record: bool) -> int:
    """ValueError, before anything is allocated, if :func:`memory_estimate_bytes` of these
    sub-envs exceeds :func:`available_memory_bytes`; returns the estimate (bytes). Reads the
    feeder once (sub-env 0's config; nodes, regulators, homes of the layout); the day-table
    count is its upper bound, min(B, distinct home seeds x days a reset may draw)."""
    from gridhvac_env.sim.compose import make_feeder, make_population_of

    first = dict(kwargs)
    if days is not None and len(days):
        first["day"] = days[0]
    if home_seeds is not None and len(home_seeds):
        first["home_seed"] = home_seeds[0]
    try:
        c0 = EnvConfig.from_kwargs(first)
    except ValueError as exc:
        raise ValueError(f"sub-env 0 of {num_envs}: {exc}") from None
    if c0.scenario_row.feeder not in TORCH_FEEDERS:
        return 0                                   # refused by batched_configs, with its reason
    n_pops = 1 if home_seeds is None else len({repr(h) for h in home_seeds})
    if days is None:
        n_days = len(c0.days)
    else:
        first_of: dict[str, int] = {}
        for i, d in enumerate(days):
            first_of.setdefault(repr(d), i)
        drawn: set[str] = set()
        for i in first_of.values():
            try:
                drawn.update(EnvConfig.from_kwargs({**first, "day": days[i]}).days)
            except ValueError as exc:
                raise ValueError(f"sub-env {i} of {num_envs}: {exc}") from None
        n_days = len(drawn)
    feeder = make_feeder(c0, inverter_control="none")
    try:
        n_homes = make_population_of(c0, feeder).n
        n_nodes, n_regs = len(feeder.node_names), len(feeder.regulator_names)
    finally:
        feeder.close()
    need = memory_estimate_bytes(num_envs, n_homes, min(num_envs, n_pops * n_days),
                                 c0.episode_minutes if record else 0, n_nodes, n_regs,
                                 DTYPES[dtype].itemsize)
    have = available_memory_bytes()
    if have is not None and need > have:
        per_env = need / num_envs
        raise ValueError(f"num_envs={num_envs}: the batched env would need about {need / 1e9:.3g} GB "
                         f"({per_env / 1e3:.0f} kB per sub-env of {n_homes} homes, day tables and "
                         f"record included), more than the {have / 1e9:.3g} GB of memory available "
                         f"here; use at most about {int(have // per_env)} sub-envs")
    return need


def check_device(device: Any) -> torch.device:
    """`device` as a ``torch.device`` this torch build can use (ValueError naming the valid
    ones otherwise: ``cpu``, and ``cuda``/``cuda:N`` or ``mps`` where available)."""
    valid = ["cpu"]
    if torch.cuda.is_available():
        valid += ["cuda"] + [f"cuda:{i}" for i in range(torch.cuda.device_count())]
    mps = getattr(torch.backends, "mps", None)
    if mps is not None and mps.is_available():
        valid.append("mps")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        dev = None
    ok = dev is not None and (dev.type == "cpu" or (dev.type == "cuda" and torch.cuda.is_available()
                              and (dev.index is None or dev.index < torch.cuda.device_count()))
                              or (dev.type == "mps" and "mps" in valid))
    if not ok:
        cuda = "" if torch.cuda.is_available() else " (this torch build has no CUDA device)"
        raise ValueError(f"unknown or unavailable device {device!r}; valid here: {', '.join(valid)}{cuda}")
    return dev


def batched_configs(num_envs: int, kwargs: dict[str, Any], days: Sequence[Any] | None = None,
                    home_seeds: Sequence[int | None] | None = None) -> list[EnvConfig]:
    """One validated EnvConfig per sub-env: `kwargs` for all, ``day=days[i]`` /
    ``home_seed=home_seeds[i]`` where given. ValueError (naming the sub-env) for a bad value, an
    option the batched env does not support, or a feeder the torch feeder does not model."""
    per_env = per_env_kwargs(num_envs, kwargs, days, home_seeds, unit="sub-env")
    configs = []
    for i, kw in enumerate(per_env):
        try:
            configs.append(EnvConfig.from_kwargs(kw))
        except ValueError as exc:
            raise ValueError(f"sub-env {i} of {num_envs}: {exc}") from None
    c0 = configs[0]
    if c0.scenario_row.feeder not in TORCH_FEEDERS:
        raise ValueError(f"scenario {c0.scenario!r} is on feeder {c0.scenario_row.feeder!r}; the torch feeder "
                         f"models {', '.join(TORCH_FEEDERS)}")
    if c0.forecast != "perfect":
        raise ValueError("the batched env supports forecast='perfect' only (noisy forecasts: the OpenDSS env)")
    if c0.home_model_name != "etp":
        raise ValueError(f"the batched env supports home_model='etp' only, got {c0.home_model_name!r}")
    if c0.render_mode is not None:
        raise ValueError("the batched env does not render (render_mode must be None)")
    return configs


class BatchedGridHVACVectorEnv(VectorEnv):
    """B GridHVAC sub-envs on B torch feeders, stepped together (a Gymnasium ``VectorEnv``).

    Same dynamics, observations, rewards and metrics per sub-env as the OpenDSS env
    (:class:`gridhvac_env.envs.gym.GridHVACEnv`, whose docstring has the observation table), the
    feeder solved by :class:`~gridhvac_env.torchfeeder.BatchedFeeder` (OpenDSS's load models and
    RegControl semantics, within ~2.4e-5 p.u. of OpenDSS: docs/torch_feeder.md).

    * observation ``(num_envs, n_homes, 155)`` float32, action ``(num_envs, n_homes)`` 0/1 (checked
      by value), reward ``(num_envs,)``: each sub-env's mean reward over its homes; never
      terminated; every sub-env truncated after ``episode_minutes`` steps (all at once: they share
      the start minute and length).
    * infos: ``day`` (object array), ``minute``, ``step``, ``n_overridden`` ``(num_envs,)`` and
      ``comfort_violation_c``, ``overridden``, ``home_reward`` (every home's own reward, whose
      mean is the sub-env's reward) ``(num_envs, n_homes)``, each with its ``_key`` mask;
      with ``info_metrics=True`` also ``metrics`` (per-sub-env dicts) on the last step (off by
      default: a thousand metric dicts take seconds); ``metrics()`` gives them on demand.
    * autoreset (``autoreset_mode``): ``"NextStep"`` (default, Gymnasium's: the step after the
      last one resets every sub-env and returns its observation with reward 0), ``"SameStep"``
      (reset within the last step; its observations in ``infos["final_obs"]``) or ``"Disabled"``.

    Keyword arguments: those of the OpenDSS env (EnvConfig: ``scenario``, ``layout``, ``day``,
    ``home_seed``, ``reward``, ``start_minute``, ``episode_minutes``, the data options; not
    ``forecast="noisy"``, ``home_model="ochre"`` or rendering) for every sub-env, plus:
    `num_envs` B (refused before anything is allocated if :func:`check_memory`'s estimate
    exceeds the memory available); `days` / `home_seeds` one per sub-env; `dtype` ``"float32"``
    (default) or ``"float64"`` of the feeder; `device` (``"cpu"``; ``"cuda"`` untested; one
    torch cannot use is refused by :func:`check_device`); `record` (default
    True: keep what ``metrics()`` needs, ~0.9 MB per sub-env-day); `copy` (default True: return
    fresh observation arrays; False returns the env's own buffer, overwritten by the next step);
    `compile` (``torch.compile`` the power-flow kernels); `info_metrics` (above).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, *, days: Sequence[Any] | None = None,
                 home_seeds: Sequence[int | None] | None = None, dtype: str = "float32", device: str = "cpu",
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, record: bool = True,
                 copy: bool = True, compile: bool = False, info_metrics: bool = False, **kwargs: Any) -> None:
        if dtype not in DTYPES:
            raise ValueError(f"unknown dtype {dtype!r}; valid: {', '.join(DTYPES)}")
        device = check_device(device)
        mode = _autoreset_mode(autoreset_mode)
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        self.memory_estimate_bytes = check_memory(int(num_envs), kwargs, days, home_seeds, dtype, bool(record))
        """What the env was expected to hold (bytes; :func:`memory_estimate_bytes`)."""
        self.configs = batched_configs(num_envs, kwargs, days, home_seeds)
        self.core: BatchedCoSimulation = compose_batched(self.configs, dtype=DTYPES[dtype], device=device,
                                                         record=bool(record), compile=bool(compile))
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.num_envs = b = len(self.configs)
        n = self.core.n_homes
        self.possible_agents: list[str] = list(self.core.populations[0].names)
        self.n_agents = n
        self.single_observation_space = spaces.Box(0.0, 1.0, (n, OBS_DIM), dtype=np.float32)
        self.single_action_space = spaces.MultiBinary(n)
        self.observation_space = batch_space(self.single_observation_space, b)
        self.action_space = batch_space(self.single_action_space, b)
        self.copy, self.info_metrics = bool(copy), bool(info_metrics)
        self.dtype, self.device = dtype, str(device)
        self._rngs: list[np.random.Generator] | None = None
        self._autoreset_pending = False
        self._true = np.ones(b, dtype=bool)
        self._buffers = ObservationBuffers(self.observation_space.shape)

    # -- reset / step -------------------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        """Reset every sub-env (seeds: module docstring). ``options={"day": "MM-DD"}`` (or a list
        of one day per sub-env) overrides the configured days once."""
        day_override = self._check_reset_options(options)
        seeds = self._sub_seeds(seed)
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) else None)
        rngs = self._rngs
        if seeds is not None or rngs is None:
            rngs = [seeding.np_random(s)[0] for s in (seeds or [None] * self.num_envs)]
        days = [self._choose_day(rng, cfg, day_override[i] if day_override else None)
                for i, (rng, cfg) in enumerate(zip(rngs, self.configs))]
        self._rngs = rngs
        self.core.reset(rngs, days)
        self._autoreset_pending = False
        return self._obs(), self._info()

    def step(self, actions):
        """One minute of every sub-env (see the class docstring for autoreset)."""
        core = self.core
        if not core.ready:
            raise gymnasium.error.ResetNeeded("call reset() (successfully) before step()")
        b = self.num_envs
        if self._autoreset_pending:                    # NextStep: this step resets everything
            obs, info = self.reset()
            return obs, np.zeros(b), np.zeros(b, bool), np.zeros(b, bool), info
        if core.done:
            raise EpisodeOverError(f"the episodes ended after {core.steps_done} steps; call reset() before step()")
        core.step(self._check_actions(actions))
        truncated = core.done
        truncations = np.full(b, truncated)
        info = self._info()
        if truncated and self.info_metrics:
            info["metrics"], info["_metrics"] = self._metrics_array(), self._true
        obs = self._obs()
        if truncated and self.autoreset_mode == AutoresetMode.SAME_STEP:
            final = np.empty(b, dtype=object)
            final[:] = list(obs if self.copy else obs.copy())
            del obs
            final_info = info
            obs, info = self.reset()
            info.update({"final_obs": final, "_final_obs": self._true, "final_info": final_info,
                         "_final_info": self._true})
        elif truncated and self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset_pending = True
        return obs, core.reward_mean.copy(), np.zeros(b, bool), truncations, info

    def step_tensors(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, bool]:
        """One minute of every sub-env for a torch trainer: `actions` a (num_envs, n_homes) bool
        CPU tensor -> (observations (num_envs, n_homes, 155) float32, every home's reward
        (num_envs, n_homes) float64, truncated). The tensors share memory with the env's own
        buffers (no copy, no conversion; the observations are overwritten by the next step); no
        infos, no autoreset (reset() once truncated). The sub-envs advance exactly as by step()."""
        return step_tensors_together([self], [actions])[0]

    def _check_step_tensors(self, actions: torch.Tensor) -> None:
        core = self.core
        if not core.ready:
            raise gymnasium.error.ResetNeeded("call reset() (successfully) before step_tensors()")
        if core.done or self._autoreset_pending:
            raise EpisodeOverError(f"the episodes ended after {core.steps_done} steps; call reset() first")
        if not isinstance(actions, torch.Tensor) or actions.dtype != torch.bool \
                or tuple(actions.shape) != (self.num_envs, self.n_agents) or actions.device.type != "cpu":
            raise ValueError(f"actions must be a ({self.num_envs}, {self.n_agents}) bool CPU tensor, got "
                             f"{type(actions).__name__} {getattr(actions, 'dtype', '')} "
                             f"{tuple(getattr(actions, 'shape', ()))}")

    def _obs(self) -> np.ndarray:
        if not self.copy:
            return self.core.write_observation()
        buf, stale = self._buffers.acquire(self.core.episode)
        return self.core.write_observation(buf, static=stale)

    def _sub_seeds(self, seed) -> list[int] | None:
        if seed is None:
            return None
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(self.num_envs)]
        if isinstance(seed, Sequence) and not isinstance(seed, str) and len(seed) == self.num_envs \
                and all(isinstance(s, (int, np.integer)) and not isinstance(s, bool) for s in seed):
            return [int(s) for s in seed]
        raise ValueError(f"seed must be None, an int or a list of {self.num_envs} ints, got {seed!r}")

    def _check_reset_options(self, options) -> list[str] | None:
        if options is not None and isinstance(options, dict) and not isinstance(options.get("day"), (str, type(None))):
            days = options["day"]
            if not isinstance(days, Sequence) or len(days) != self.num_envs:
                raise ValueError(f"reset option 'day' must be 'MM-DD' or a list of {self.num_envs} days, got {days!r}")
            check_reset_options({k: v for k, v in options.items() if k != "day"})
            for d in days:
                parse_day(d)
            return list(days)
        day = check_reset_options(options)
        return None if day is None else [day] * self.num_envs

    @staticmethod
    def _choose_day(rng: np.random.Generator, config: EnvConfig, day: str | None) -> str:
        """As ``GridHVACBase._choose_day``: the override, the one configured day, or a draw."""
        if day is not None:
            return day
        days = config.days
        return days[0] if len(days) == 1 else days[int(rng.integers(len(days)))]

    def _check_actions(self, actions: Any) -> np.ndarray:
        b, n = self.num_envs, self.n_agents
        if isinstance(actions, np.ndarray) and actions.dtype == np.bool_ and actions.shape == (b, n):
            return actions
        try:
            values = np.asarray(actions)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions must be a ({b}, {n}) array of 0/1: {exc}") from exc
        if values.shape != (b, n):
            raise ValueError(f"actions must have shape ({b}, {n}) (one 0/1 per sub-env and home), "
                             f"got shape {values.shape}")
        return check_binary_values(values.reshape(-1), "actions").reshape(b, n)

    def _info(self) -> dict[str, Any]:
        c, t = self.core, self._true
        day = np.empty(self.num_envs, dtype=object)
        day[:] = c.days_now
        return {"day": day, "_day": t, "minute": np.full(self.num_envs, c.minute), "_minute": t,
                "step": np.full(self.num_envs, c.steps_done), "_step": t,
                "comfort_violation_c": c.comfort_violation_c, "_comfort_violation_c": t,
                "overridden": c.overridden, "_overridden": t,
                "n_overridden": np.count_nonzero(c.overridden, axis=1), "_n_overridden": t,
                "home_reward": c.rewards, "_home_reward": t}

    # -- the OpenDSS env's API, per sub-env ---------------------------------------------------------
    def _metrics_array(self) -> np.ndarray:
        out = np.empty(self.num_envs, dtype=object)
        out[:] = self.metrics()
        return out

    def metrics(self, index: int | None = None) -> dict[str, Any] | list[dict[str, Any]]:
        """Episode metrics so far of sub-env `index` (``metrics.episode_metrics``, as the OpenDSS
        env's ``metrics()``), or a list of every sub-env's (index None)."""
        if index is None:
            return [episode.episode_metrics_of(self.core.sub_env(i)) for i in range(self.num_envs)]
        return episode.episode_metrics_of(self.core.sub_env(index))

    def timeseries(self, index: int = 0, homes: str = "sample"):
        """Sub-env `index`'s episode so far as the OpenDSS env's ``timeseries()`` DataFrame."""
        return episode.timeseries_of(self.core.sub_env(index), homes=homes)

    def agent_metadata(self, index: int = 0) -> list[HomeInfo]:
        """Public nameplate of every home of sub-env `index`, in ``possible_agents`` order."""
        pop, t = self.core.populations[index], self.core.tables
        return [HomeInfo(agent=name, load=t.load_names[li], bus=t.load_bus[li], archetype=int(a), weight=float(w))
                for name, li, a, w in zip(pop.names, pop.load_index, pop.archetype, pop.weight)]

    def data_options(self) -> dict[str, Any]:
        """The data options (as the OpenDSS env's ``data_options()``)."""
        return self.core.data_options

    def close_extras(self, **kwargs: Any) -> None:
        self.core.reference.close()


def share_feeders(envs: Sequence[BatchedGridHVACVectorEnv]) -> None:
    """The envs' torch feeders become row blocks of one BatchedFeeder (env i's sub-envs, in
    order; each keeps its state and minute of the day), stepped as one batch by
    :func:`step_tensors_together` (``core.share_feeder``: same scenario row and unity power
    factor). Each env then steps only with the others, by that function."""
    share_feeder([env.core for env in envs])


def step_tensors_together(envs: Sequence[BatchedGridHVACVectorEnv], actions: Sequence[torch.Tensor]
                          ) -> list[tuple[torch.Tensor, torch.Tensor, bool]]:
    """``step_tensors`` of each env (its (num_envs, n_homes) bool actions), the feeders stepped
    in one call: one env with its own feeders, or every env of one :func:`share_feeders`
    (``core.step_together``). Each env advances exactly as by ``step_tensors``."""
    for env, a in zip(envs, actions, strict=True):
        env._check_step_tensors(a)
    step_together([env.core for env in envs], [a.numpy() for a in actions])
    return [(torch.from_numpy(env.core.write_observation()), torch.from_numpy(env.core.rewards), env.core.done)
            for env in envs]


class BatchedGridHVACEnv(gymnasium.Env):
    """One GridHVAC env on the torch feeder: the OpenDSS env's API (``MultiBinary(n)`` actions,
    ``(n, 155)`` observations, the mean reward, ``metrics()`` and ``info["metrics"]`` on the last
    step, ``timeseries()``, ``agent_metadata()``), backed by a one-sub-env
    :class:`BatchedGridHVACVectorEnv`. Keyword arguments: EnvConfig's plus ``dtype``, ``device``,
    ``record`` and ``compile`` (as the vector env's)."""

    metadata = {"render_modes": []}

    def __init__(self, *, dtype: str = "float32", device: str = "cpu", record: bool = True, compile: bool = False,
                 **kwargs: Any) -> None:
        self.vec = BatchedGridHVACVectorEnv(1, dtype=dtype, device=device, record=record, compile=compile,
                                            autoreset_mode=AutoresetMode.DISABLED, **kwargs)
        self.core = self.vec.core
        self.possible_agents = self.vec.possible_agents
        self.n_agents = self.vec.n_agents
        self.observation_space = self.vec.single_observation_space
        self.action_space = self.vec.single_action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs, info = self.vec.reset(seed=seed, options=options)
        return obs[0], self._unbatch(info)

    def step(self, action):
        if np.shape(action) != (self.n_agents,):
            raise ValueError(f"action must have shape ({self.n_agents},) (one 0/1 per home), got shape "
                             f"{np.shape(action)}")
        obs, reward, _, truncated, info = self.vec.step(np.asarray(action)[None])
        info = self._unbatch(info)
        if truncated[0] and self.vec.core.record is not None:
            info["metrics"] = self.metrics()
        return obs[0], float(reward[0]), False, bool(truncated[0]), info

    @staticmethod
    def _unbatch(info: dict[str, Any]) -> dict[str, Any]:
        out = {k: v[0] for k, v in info.items() if not k.startswith("_") and k != "home_reward"}
        for key in ("minute", "step", "n_overridden"):
            out[key] = int(out[key])
        return out

    def metrics(self) -> dict[str, Any]:
        """Episode metrics so far (as the OpenDSS env's ``metrics()``)."""
        return self.vec.metrics(0)

    def timeseries(self, homes: str = "sample"):
        return self.vec.timeseries(0, homes=homes)

    def agent_metadata(self) -> list[HomeInfo]:
        return self.vec.agent_metadata(0)

    def data_options(self) -> dict[str, Any]:
        return self.vec.data_options()

    def close(self) -> None:
        self.vec.close()
