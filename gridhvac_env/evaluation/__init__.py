"""The one evaluation harness: build an env, run an episode under an agent, run a cell, and
the paired statistics that compare a controller with the base case.

``simulate``, ``compare`` and the leaderboard all run episodes through :func:`run_episode`
(and cells through :func:`run_cell`); none imports the CLI. A *cell* (:class:`Cell`) is one
episode: env id × day × home seed (the population) × reset seed (initial home states), plus
env kwargs; :func:`run_cell` is a pure function of (agent spec, cell) -> plain result dict, so
cells can be run anywhere (a process pool, Ray) and give the same metrics bit for bit.

Paired evaluation: every agent runs the same cells as the references (:data:`REFERENCE_AGENTS`:
the plain deadband thermostat, the paper's base case, and ``dithered``, the desynchronized one
a grid claim must also beat); for each cell the percent change ``100 (x − b) / b`` of a metric
against a reference's value on that cell is formed, and :func:`paired_stats` reports the mean
over cells and the half-width of its 95 % confidence interval (Student t with n − 1 degrees of
freedom: t_{0.975, n−1}·s/√n); cells with a zero reference value have no percent change and are
left out (``n`` says how many remain). :func:`paired_by_reference` does it for every agent
against every reference.

Errors raised by an agent, or by the env on the agent's action, are re-raised as
:class:`AgentError` (a ``ValueError``), other failures of a step as :class:`EpisodeError`
(a ``RuntimeError``); both name the agent, env id, day, home seed, reset seed and minute.

Many cells: :func:`run_cells` runs a list of :class:`Job` (agent spec × cell) through a
:class:`CellRunner`, serially in this process or on a Ray cluster
(:mod:`gridhvac_env.evaluation.distributed`), and returns the results in job order, the same bit for bit
either way. Serially the first failing cell stops the run with its own error; on Ray a failed
cell is retried, the other cells go on, and :class:`CellsFailedError` then names every cell
that failed on all its attempts. A runner's ``cell_timeout_s`` fails a cell that runs longer
by name (:class:`CellTimeoutError`), under the same rule: serially it stops the run, on Ray it
is one failed attempt (the worker is killed) and the cell is retried. Either runner can log
events (cell started / finished / failed) to a JSON-lines file. docs/scale.md.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gridhvac_env.days import PAIRED_EVALUATION_DAYS
from gridhvac_env.rewards import DEFAULT_REWARD
from gridhvac_env.scenarios import DEFAULT_ENV_ID, ENV_VARIANTS, get_variant

BASE_AGENT: str = "deadband"
"""The base case every comparison is paired against (the paper's)."""

DITHERED_AGENT: str = "dithered"
"""The second reference: the deadband thermostat with a random 0-3 min delay on every switch
(desynchronized, no information): what a controller that claims to help the grid must beat."""

REFERENCE_AGENTS: tuple[str, ...] = (BASE_AGENT, DITHERED_AGENT)
"""The references of every paired comparison (compare, the challenge, the leaderboard), in
this order; each agent is paired against every one of them but itself."""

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

    def __reduce__(self):   # picklable (process pools, Ray): rebuilt from (message, where)
        return type(self), (str(self), self.where)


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
                progress: bool = True, desc: str = "episode", agent_name: str | None = None,
                agent_seed: int | None = None) -> tuple[dict[str, Any], float]:
    """Run one whole episode of a GridHVAC Gymnasium env under `agent`; returns (its metrics,
    its return: Σ over minutes of the env's mean reward over homes). The one episode loop:
    the CLI, the leaderboard, the benches and the scripts call it.

    `agent` is a :class:`~gridhvac_env.agents.base.BatchAgent` (``act_array``) or any
    dict-form :class:`~gridhvac_env.agents.base.Agent`; it is reset with `agent_seed` (None:
    `seed`), the env with `seed`. Errors: module docstring.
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
            agent.reset(seed=seed if agent_seed is None else agent_seed)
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


# -- many cells: serially or on Ray -------------------------------------------------------------

@dataclass(frozen=True)
class Job:
    """One cell run under one agent: what a :class:`CellRunner` hands out. ``options`` are
    further keyword arguments of the cell function (e.g. ``keep_timeseries``), as pairs."""

    agent: str
    cell: Cell
    options: tuple[tuple[str, Any], ...] = field(default=())

    def identity(self) -> dict[str, Any]:
        """agent, env_id, day, home_seed, seed (and the episode window): the cell by name."""
        c = self.cell
        return {"agent": self.agent, "env_id": c.env_id, "day": c.day, "home_seed": c.home_seed,
                "seed": c.seed, "start_minute": c.start_minute, "episode_minutes": c.episode_minutes}

    @property
    def name(self) -> str:
        """``agent 'x' on <env id>, day 07-15, home_seed 0, seed 0``."""
        return job_name(self.identity())


def job_name(identity: Mapping[str, Any]) -> str:
    """A job named by its :meth:`Job.identity`: agent, env id, day, home seed, reset seed."""
    h = identity["home_seed"]
    return (f"agent {identity['agent']!r} on {identity['env_id']}, day {identity['day']}, "
            f"home_seed {'-' if h is None else h}, seed {identity['seed']}")


class CellsFailedError(EvaluationError, ValueError):
    """Cells of a Ray run that failed on every attempt. ``failures``: per failed cell its
    :meth:`Job.identity` plus ``attempts`` and ``error`` (type and message of the last one);
    ``where`` is the first failed cell's identity."""

    def __init__(self, message: str, failures: Sequence[Mapping[str, Any]]):
        super().__init__(message, failures[0] if failures else {})
        self.failures = [dict(f) for f in failures]

    def __reduce__(self):
        return type(self), (str(self), self.failures)


class CellTimeoutError(EvaluationError, ValueError):
    """A cell ran longer than the runner's ``cell_timeout_s``; ``where`` is its
    :meth:`Job.identity`."""


def cell_timeout_text(seconds: float) -> str:
    """The error text of a cell stopped at its time limit (serial and Ray alike)."""
    return f"the cell ran past its time limit of {seconds:g} s (cell_timeout_s, --cell-timeout)"


class _CellAlarm(BaseException):
    """Raised inside a serial cell by its timer: a BaseException, so that an agent's
    ``except Exception`` does not swallow it (the harness re-raises only Exceptions)."""


CELL_ALARM_REPEAT_S: float = 1.0
"""After the limit, the serial timer fires again every this many seconds until the cell has
unwound (code that catches the first alarm gets another)."""


@contextmanager
def _time_limit(seconds: float | None) -> Iterator[None]:
    """Raise :class:`_CellAlarm` in this (main) thread once `seconds` have passed (SIGALRM,
    ``setitimer``); None: no limit. Interrupts Python code, not a call blocked in C."""
    if seconds is None:
        yield
        return

    def on_alarm(signum: int, frame: Any) -> None:
        raise _CellAlarm()

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds, CELL_ALARM_REPEAT_S)
    try:
        yield
    finally:
        while True:              # an alarm due while disarming is dropped, never leaked
            try:
                signal.setitimer(signal.ITIMER_REAL, 0.0)
                signal.signal(signal.SIGALRM, previous)
                break
            except _CellAlarm:
                continue


RAY_EXTRA_HINT = "pip install 'gridhvac-env[ray]'"


@dataclass(frozen=True)
class CellRunner:
    """How :func:`run_cells` runs its jobs.

    ``ray``: None = serially in this process; ``"local"`` = a Ray cluster started on this
    machine (``ray_cpus`` worker CPUs, None = every core), or reuse the one this process is
    already connected to; any other string = the address of a running cluster
    (``ray.init(address=...)``, e.g. ``"auto"`` or ``"ray://head:10001"``). ``retries``:
    further attempts of a failed cell on Ray (serial runs stop at the first failure).
    ``jsonl``: append the events of the run to this JSON-lines file. ``progress``: a tqdm bar
    over cells. ``cell_timeout_s``: wall-clock limit of one cell (s; None: none): a cell past
    it fails by name (:class:`CellTimeoutError`) under the rule above. Serially the limit is a
    SIGALRM timer in the main thread, which interrupts Python code (an agent's loop, a sleep)
    but not a call blocked inside C code; on Ray it is counted from the task's submission
    (worker start included) and the worker is killed."""

    ray: str | None = None
    ray_cpus: int | None = None
    retries: int = 1
    jsonl: str | None = None
    progress: bool = True
    cell_timeout_s: float | None = None

    def check(self) -> CellRunner:
        """Validate everything before any output exists: ValueError for a bad retry count or
        CPU count or time limit, a log path that is a folder, ``ray`` asked without the
        ``[ray]`` extra, or a ``ray://`` address without Ray Client."""
        if isinstance(self.retries, bool) or not isinstance(self.retries, int) or self.retries < 0:
            raise ValueError(f"retries must be an int >= 0, got {self.retries!r}")
        if self.ray_cpus is not None and (isinstance(self.ray_cpus, bool) or not isinstance(self.ray_cpus, int)
                                          or self.ray_cpus < 1):
            raise ValueError(f"ray_cpus must be an int >= 1 or None, got {self.ray_cpus!r}")
        t = self.cell_timeout_s
        if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t)
                              or t <= 0):
            raise ValueError(f"cell_timeout_s must be a number of seconds > 0 or None, got {t!r}")
        if t is not None and self.ray is None and not hasattr(signal, "setitimer"):
            raise ValueError("a cell time limit on a serial run needs SIGALRM (POSIX); run the cells on Ray")
        if self.ray_cpus is not None and self.ray != "local":
            raise ValueError("ray_cpus sizes a local Ray cluster only (ray='local')")
        if self.jsonl is not None:
            from pathlib import Path

            if Path(self.jsonl).is_dir():
                raise ValueError(f"event log {self.jsonl!r} is a folder; give a file path (e.g. run.jsonl)")
        if self.ray is not None:
            if not isinstance(self.ray, str) or not self.ray:
                raise ValueError(f"ray must be 'local' or a cluster address, got {self.ray!r}")
            try:
                import ray
            except ImportError:
                raise ValueError(f"running cells on Ray needs the optional extra [ray], which is not "
                                 f"installed: {RAY_EXTRA_HINT}") from None
            if self.ray.startswith("ray://"):
                import importlib.util

                if importlib.util.find_spec("grpc") is None:
                    raise ValueError(f"joining {self.ray!r} needs Ray Client, which the [ray] extra does "
                                     f"not install: pip install 'ray[client]=={ray.__version__}' (or join "
                                     "the cluster's own address, host:6379 or auto, from one of its nodes)")
        return self

    @property
    def mode(self) -> str:
        """``"serial"`` or ``"ray"``."""
        return "serial" if self.ray is None else "ray"


CellFunction = Callable[..., Any]
"""``fn(agent_spec, cell, **options) -> result``: a module-level (picklable) function."""


def run_cells(fn: CellFunction, jobs: Sequence[Job], runner: CellRunner | None = None, *,
              desc: str = "cells", unit: str = "cell",
              on_result: Callable[[int, Job, Any], None] | None = None) -> list[Any]:
    """``[fn(job.agent, job.cell, **job.options) for job in jobs]``, serially or on Ray
    (`runner`, default serial), in job order; `on_result(index, job, result)` is called as each
    job finishes (in finishing order on Ray). Serial: the first error propagates (after its
    ``cell_failed`` event). Ray: each failed job is retried ``runner.retries`` times, the others
    go on; then :class:`CellsFailedError` names every job that failed on all attempts. A job
    past ``runner.cell_timeout_s`` has failed (:class:`CellTimeoutError` serially)."""
    from tqdm.auto import tqdm

    from gridhvac_env.evaluation.distributed import EventLog, run_jobs_on_ray

    runner = (runner or CellRunner()).check()
    jobs = list(jobs)
    log = EventLog(runner.jsonl)
    t0 = time.perf_counter()
    log.write("run_started", runner=runner.mode, address=runner.ray, n_cells=len(jobs), desc=desc,
              retries=runner.retries if runner.ray is not None else 0)
    try:
        with tqdm(total=len(jobs), desc=desc, unit=unit, disable=not runner.progress) as bar:
            if runner.ray is None:
                results = _run_serial(fn, jobs, log, bar, on_result, runner.cell_timeout_s)
            else:
                results, failures = run_jobs_on_ray(fn, jobs, runner, log, bar, on_result)
                if failures:
                    raise CellsFailedError(_failures_text(failures, runner.retries + 1), failures)
    except BaseException as exc:
        first = (str(exc).splitlines() or [""])[0]
        log.write("run_finished", ok=False, n_cells=len(jobs), n_failed=log.final_failures,
                  wall_s=round(time.perf_counter() - t0, 3), error=f"{type(exc).__name__}: {first}"[:500])
        log.close()
        raise
    log.write("run_finished", ok=True, n_cells=len(jobs), n_failed=0, wall_s=round(time.perf_counter() - t0, 3))
    log.close()
    return results


def _run_serial(fn: CellFunction, jobs: Sequence[Job], log: Any, bar: Any,
                on_result: Callable[[int, Job, Any], None] | None,
                cell_timeout_s: float | None = None) -> list[Any]:
    if cell_timeout_s is not None and threading.current_thread() is not threading.main_thread():
        raise ValueError("a cell time limit on a serial run needs the main thread (SIGALRM); "
                         "run the cells from the main thread or on Ray")
    results = []
    for i, job in enumerate(jobs):
        bar.set_postfix_str(f"{job.agent} {job.cell.env_id} {job.cell.label}")
        log.write("cell_started", index=i, attempt=1, **job.identity())
        t0 = time.perf_counter()
        try:
            try:
                with _time_limit(cell_timeout_s):
                    out = fn(job.agent, job.cell, **dict(job.options))
            except _CellAlarm:
                raise CellTimeoutError(f"{job.name}: {cell_timeout_text(cell_timeout_s)}",
                                       job.identity()) from None
        except BaseException as exc:
            import traceback

            log.write("cell_failed", index=i, attempt=1, final=True, error=f"{type(exc).__name__}: {exc}",
                      wall_s=round(time.perf_counter() - t0, 3), **job.identity(),
                      traceback=traceback.format_exc())
            raise
        log.write("cell_finished", index=i, attempt=1, wall_s=round(time.perf_counter() - t0, 3), **job.identity())
        results.append(out)
        if on_result is not None:
            on_result(i, job, out)
        bar.update(1)
    return results


def _failures_text(failures: Sequence[Mapping[str, Any]], attempts: int) -> str:
    parts = [f"{job_name(f)} ({' '.join(str(f['error']).split())})" for f in failures]
    return (f"{len(failures)} cell(s) failed on all {attempts} attempt(s): " + "; ".join(parts))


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


def paired_by_reference(runs: Mapping[str, Mapping[str, Mapping[str, Any]]], keys: Iterable[str],
                        references: Sequence[str] = REFERENCE_AGENTS) -> dict[str, dict[str, Any]]:
    """``{reference: {agent: paired_stats(agent vs reference)}}`` for every reference present in
    `runs` (``{agent: {cell label: metrics}}``, one env id) and every other agent; the cells
    are aligned by label, and an agent must have run exactly the reference's cells
    (ValueError otherwise). `keys` missing from the first cell's metrics are left out."""
    keys = list(keys)
    out: dict[str, dict[str, Any]] = {}
    for ref in references:
        base = runs.get(ref)
        if base is None:
            continue
        out[ref] = {}
        labels = list(base)
        for agent, cells in runs.items():
            if agent == ref:
                continue
            if set(cells) != set(labels):
                raise ValueError(f"{agent} ran cells {sorted(cells)}, the reference {ref} {sorted(labels)}; "
                                 "a paired comparison needs the same cells")
            agent_runs = [cells[c] for c in labels]
            present = [k for k in keys if has_metric(agent_runs[0], k)]
            out[ref][agent] = paired_stats(agent_runs, [base[c] for c in labels], present)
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

