"""The one evaluation harness: build an env, run an episode under an agent, run a cell, and
the paired statistics that compare a controller with the base case.

``simulate``, ``compare`` and the leaderboard all run episodes through :func:`run_episode`
(and cells through :func:`run_cell`); none imports the CLI. A *cell* (:class:`Cell`) is one
episode: env id × day × home seed (the population) × reset seed (initial home states), plus
env kwargs; :func:`run_cell` is a pure function of (agent spec, cell) -> plain result dict, so
cells can be run anywhere (a process pool, Ray) and give the same metrics bit for bit.

Paired evaluation: every agent runs the same cells as the base case; for each cell the
percent change ``100 (x − b) / b`` of a metric against the base case's value on that cell is
formed, and :func:`paired_stats` reports the mean over cells and the half-width of its 95 %
confidence interval (Student t with n − 1 degrees of freedom: t_{0.975, n−1}·s/√n); cells
with a zero base value have no percent change and are left out (``n`` says how many remain).

Errors raised by an agent, or by the env on the agent's action, are re-raised as
:class:`AgentError` (a ``ValueError``), other failures of a step as :class:`EpisodeError`
(a ``RuntimeError``); both name the agent, env id, day, home seed, reset seed and minute.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gridhvac_env.days import PAIRED_EVALUATION_DAYS
from gridhvac_env.rewards import DEFAULT_REWARD
from gridhvac_env.scenarios import DEFAULT_ENV_ID, ENV_VARIANTS, get_variant

BASE_AGENT: str = "deadband"
"""The base case every comparison is paired against (the paper's)."""

PAIRED_HOME_SEEDS: tuple[int, ...] = (0, 1)
"""Home (population) seeds of a paired evaluation; with :data:`PAIRED_EVALUATION_DAYS`."""

PAIRED_RESET_SEED: int = 0
"""Reset seed (initial home states) of every cell of a paired evaluation."""

CI_LEVEL: float = 0.95


# -- envs ---------------------------------------------------------------------------------------

def make_env(env_id: str = DEFAULT_ENV_ID, **kwargs: Any):
    """``gym.make(env_id, **kwargs)`` for a GridHVAC id (ValueError listing the valid ids)."""
    get_variant(env_id)
    import gymnasium as gym

    import gridhvac_env  # noqa: F401 - registers the ids

    return gym.make(env_id, **kwargs)


def env_id_for(scenario: str, layout: str) -> str:
    """The registered env id of `scenario` in `layout` (from :data:`ENV_VARIANTS`)."""
    for v in ENV_VARIANTS:
        if v.scenario == scenario and v.layout == layout:
            return v.env_id
    pairs = ", ".join(f"{v.scenario}/{v.layout}" for v in ENV_VARIANTS)
    raise ValueError(f"no env id for scenario {scenario!r} in layout {layout!r}; registered: {pairs}")


# -- errors -------------------------------------------------------------------------------------

class EvaluationError(Exception):
    """Base of the harness's errors; ``where`` holds agent, env_id, day, home_seed, seed, minute."""

    def __init__(self, message: str, where: Mapping[str, Any]):
        super().__init__(message)
        self.where = dict(where)


class AgentError(EvaluationError, ValueError):
    """The agent raised, or its action was refused by the env."""


class EpisodeError(EvaluationError, RuntimeError):
    """A step failed for another reason (e.g. OpenDSS did not converge)."""


def _where_text(where: Mapping[str, Any]) -> str:
    return (f"agent {where['agent']!r} on {where['env_id']}, day {where['day']}, home_seed "
            f"{where['home_seed']}, reset seed {where['seed']}, minute {where['minute']}")


def _reraise(exc: BaseException, where: dict[str, Any], what: str, blame_agent: bool) -> None:
    cls = AgentError if blame_agent else EpisodeError
    raise cls(f"{what} ({_where_text(where)}): {type(exc).__name__}: {exc}", where) from exc


# -- one episode --------------------------------------------------------------------------------

def run_episode(env: Any, agent: Any, *, seed: int | None = 0, options: dict[str, Any] | None = None,
                progress: bool = True, desc: str = "episode",
                agent_name: str | None = None) -> tuple[dict[str, Any], float]:
    """Run one whole episode of a GridHVAC Gymnasium env under `agent`; returns (its metrics,
    its return: Σ over minutes of the env's mean reward over homes).

    `agent` is a :class:`~gridhvac_env.agents.base.BatchAgent` (``act_array``) or any
    dict-form :class:`~gridhvac_env.agents.base.Agent`. Errors: module docstring.
    """
    from tqdm.auto import tqdm

    from gridhvac_env.agents.base import as_array_policy

    base = env.unwrapped
    spec = getattr(env, "spec", None)
    where = {"agent": agent_name or type(agent).__name__,
             "env_id": spec.id if spec is not None else type(base).__name__,
             "day": None, "home_seed": base.core.home_seed, "seed": seed, "minute": None}
    policy = agent.act_array if hasattr(agent, "act_array") else as_array_policy(
        agent, tuple(base.possible_agents))
    if hasattr(agent, "reset"):
        try:
            agent.reset(seed=seed)
        except Exception as exc:  # noqa: BLE001 - re-raised with where it happened
            _reraise(exc, where, "agent reset failed", blame_agent=True)
    obs, _ = env.reset(seed=seed, options=options)
    core = base.core
    where["day"] = core.day
    total = 0.0
    info: dict[str, Any] = {}
    with tqdm(total=core.episode_minutes, desc=desc, unit="min", disable=not progress, leave=False) as bar:
        done = False
        while not done:
            where["minute"] = core.minute
            try:
                action = np.asarray(policy(obs))
            except Exception as exc:  # noqa: BLE001
                _reraise(exc, where, "the agent failed to act", blame_agent=True)
            try:
                obs, reward, terminated, truncated, info = env.step(action)
            except ValueError as exc:       # the env refused the action
                _reraise(exc, where, "the env refused the agent's action", blame_agent=True)
            except Exception as exc:  # noqa: BLE001
                _reraise(exc, where, "the step failed", blame_agent=False)
            total += float(reward)
            done = terminated or truncated
            bar.update(1)
    return dict(info.get("metrics") or base.metrics()), total


# -- one cell -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Cell:
    """One episode of an evaluation (module docstring). ``home_seed`` None = the scenario's;
    ``env_kwargs`` are further ``gym.make`` kwargs (e.g. data options) as sorted pairs."""

    env_id: str
    day: str
    home_seed: int | None = None
    seed: int = 0
    reward: str = DEFAULT_REWARD
    start_minute: int = 0
    episode_minutes: int | None = None
    env_kwargs: tuple[tuple[str, Any], ...] = field(default=())

    @property
    def label(self) -> str:
        """``"<day>/h<home_seed>/s<seed>"``: the cell within one env id."""
        return f"{self.day}/h{'-' if self.home_seed is None else self.home_seed}/s{self.seed}"

    def make_kwargs(self) -> dict[str, Any]:
        kw: dict[str, Any] = {"day": self.day, "home_seed": self.home_seed, "reward": self.reward,
                              "start_minute": self.start_minute, "episode_minutes": self.episode_minutes}
        kw.update(dict(self.env_kwargs))
        return kw


def run_cell(agent_spec: str, cell: Cell, *, progress: bool = False, keep_timeseries: bool = False,
             timeseries_homes: str = "sample") -> dict[str, Any]:
    """Build the env of `cell` and the agent `agent_spec`, run the episode; returns
    ``{"metrics", "return" (of the cell's reward), "wall_time_s" (agent build + episode),
    "run" (env_id, agent, day, home_seed, seed, reward, start_minute, episode_minutes,
    n_agents)}`` and ``"timeseries"`` (a DataFrame) if `keep_timeseries`."""
    from gridhvac_env.agents.registry import make_agent

    env = make_env(cell.env_id, **cell.make_kwargs())
    try:
        t0 = time.perf_counter()
        agent = make_agent(agent_spec, env)
        metrics, ret = run_episode(env, agent, seed=cell.seed, progress=progress, agent_name=agent_spec,
                                   desc=f"{agent_spec} {cell.env_id} {cell.label}")
        wall = time.perf_counter() - t0
        core = env.unwrapped.core
        out: dict[str, Any] = {
            "metrics": metrics, "return": ret, "wall_time_s": wall,
            "run": {"env_id": cell.env_id, "agent": agent_spec, "day": core.day,
                    "home_seed": core.home_seed, "seed": cell.seed, "reward": cell.reward,
                    "start_minute": core.start_minute, "episode_minutes": core.episode_minutes,
                    "n_agents": env.unwrapped.n_agents},
        }
        if keep_timeseries:
            out["timeseries"] = env.unwrapped.timeseries(homes=timeseries_homes)
    finally:
        env.close()
    return out


def paired_cells(env_ids: Sequence[str], days: Sequence[str] = PAIRED_EVALUATION_DAYS,
                 home_seeds: Sequence[int] = PAIRED_HOME_SEEDS, seed: int = PAIRED_RESET_SEED,
                 **cell_kwargs: Any) -> list[Cell]:
    """Every cell env id × day × home seed (fixed reset seed), in that order."""
    return [Cell(e, d, h, seed, **cell_kwargs) for e in env_ids for d in days for h in home_seeds]


# -- metric values and paired statistics --------------------------------------------------------

def metric_value(metrics: Mapping[str, Any], key: str) -> float | None:
    """The metric at dotted `key` (``"violations.over.count"``) as a float; None if undefined."""
    value: Any = metrics
    for part in key.split("."):
        if not isinstance(value, Mapping) or part not in value:
            raise KeyError(f"no metric {key!r} (missing {part!r})")
        value = value[part]
    if value is None:
        return None
    x = float(value)
    return None if math.isnan(x) else x


def has_metric(metrics: Mapping[str, Any], key: str) -> bool:
    """True if dotted `key` exists in `metrics`."""
    try:
        metric_value(metrics, key)
    except KeyError:
        return False
    return True


def percent_change(x: float | None, base: float | None) -> float | None:
    """100 (x − base) / base; None for a zero or undefined base (or undefined x)."""
    if x is None or base is None or base == 0.0:
        return None
    return 100.0 * (x - base) / base


def t_interval(values: Iterable[float], level: float = CI_LEVEL) -> tuple[float, float, int]:
    """(mean, half-width of the `level` Student-t confidence interval, n) of `values`.

    NaN mean for no value; NaN half-width for fewer than two values."""
    x = np.asarray(list(values), dtype=np.float64)
    n = int(x.size)
    if n == 0:
        return float("nan"), float("nan"), 0
    mean = float(x.mean())
    if n < 2:
        return mean, float("nan"), 1
    from scipy.stats import t as student_t

    half = float(student_t.ppf(0.5 + level / 2.0, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return mean, half, n


def paired_stats(agent_metrics: Sequence[Mapping[str, Any]], base_metrics: Sequence[Mapping[str, Any]],
                 keys: Iterable[str]) -> dict[str, dict[str, float | int]]:
    """Per dotted metric key: ``mean_pct``, ``ci95_pct`` (t interval of the per-cell percent
    change against the base case, cells aligned by position), ``n`` (cells with a defined
    percent change), and ``mean_diff``/``ci95_diff`` (the same for the plain difference x − b)."""
    if len(agent_metrics) != len(base_metrics):
        raise ValueError(f"paired cells differ in number: {len(agent_metrics)} vs {len(base_metrics)}")
    out = {}
    for key in keys:
        pairs = [(metric_value(a, key), metric_value(b, key)) for a, b in zip(agent_metrics, base_metrics)]
        pct = [p for p in (percent_change(x, b) for x, b in pairs) if p is not None]
        diff = [x - b for x, b in pairs if x is not None and b is not None]
        mean_pct, ci_pct, n = t_interval(pct)
        mean_diff, ci_diff, _ = t_interval(diff)
        out[key] = {"mean_pct": mean_pct, "ci95_pct": ci_pct, "n": n,
                    "mean_diff": mean_diff, "ci95_diff": ci_diff}
    return out


def mean_metrics(runs: Sequence[Any]) -> Any:
    """Element-wise mean of equally shaped nested metric dicts: numbers are averaged (None where
    a cell is undefined); other values (e.g. the data options' names) are kept where every cell
    agrees, None otherwise."""
    first = runs[0]
    if isinstance(first, Mapping) and all(isinstance(r, Mapping) and r.keys() == first.keys() for r in runs):
        return {k: mean_metrics([r[k] for r in runs]) for k in first}
    if all(v is None or (isinstance(v, (int, float, np.number)) and not isinstance(v, bool)) for v in runs):
        vals = [None if v is None else float(v) for v in runs]
        if any(v is None or math.isnan(v) for v in vals):
            return None
        return float(np.mean(vals))
    return first if all(v == first for v in runs) else None

