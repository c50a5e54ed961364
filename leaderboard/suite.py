"""The fixed leaderboard benchmark suite and the runner that evaluates an agent on it.

Owns: which env ids, days and seeds a leaderboard entry is scored on (:data:`SUITE`, one
:class:`Layout` per home layout, :data:`HOME_SEEDS`, :data:`SEEDS`), the references every cell
is also run under (:data:`REFERENCES`), the metrics an entry stores (:data:`METRIC_KEYS`), and
:func:`run_suite`, and an entry's ``suite`` block (:func:`suite_block`). Episodes run through the one harness, :mod:`gridhvac_env.evaluation`, as
jobs of :func:`run_pairs` (agent and references per cell, serially or on Ray).

The cells are those of a paired evaluation: the held-out days
:data:`gridhvac_env.days.PAIRED_EVALUATION_DAYS` (no training command may use them) × the home
(population) seeds :data:`gridhvac_env.evaluation.PAIRED_HOME_SEEDS`, reset seed fixed, on both
scenarios, in both layouts (``paper``, ``individual``). Each cell (layout, env id, day, home
seed, reset seed) is one full-day episode run under the agent *and* under each reference (the
deadband base case and ``dithered``), so every entry carries its own references and the score
never depends on a stored one.

Layouts are not the leaderboard's *tracks*: a track (``autonomous``, ``coordinated``; oracles
apart) is what the agent declares (:mod:`gridhvac_env.leaderboard.tracks`); every track is
scored on the same cells.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from gridhvac_env.days import PAIRED_EVALUATION_DAYS
from gridhvac_env.evaluation import (BASE_AGENT, PAIRED_HOME_SEEDS, PAIRED_RESET_SEED, REFERENCE_AGENTS, Cell,
                                     CellRunner, Job, env_id_for, metric_value, run_cells)
from gridhvac_env.evaluation import run_cell as _run_cell

SUITE_ID = "gridhvac-suite-v2"
"""Bump when the suite (ids, days, seeds, references, metric keys, score) changes."""


@dataclass(frozen=True)
class Layout:
    """The cells of one home layout: its env ids (both scenarios) and days."""

    name: str
    env_ids: tuple[str, ...]
    days: tuple[str, ...]


SCENARIOS: tuple[str, ...] = ("nosync", "sync")
SUITE_DAYS: tuple[str, ...] = PAIRED_EVALUATION_DAYS
"""Held-out days of every track."""

SUITE: dict[str, Layout] = {
    layout: Layout(layout, tuple(env_id_for(s, layout) for s in SCENARIOS), SUITE_DAYS)
    for layout in ("paper", "individual")
}
"""The layouts: ``paper`` (66 building-model instances) and ``individual`` (every represented
home simulated, about 470). A ranked entry covers both."""

HOME_SEEDS: tuple[int, ...] = PAIRED_HOME_SEEDS
"""Home (population) seeds of every track."""

SEEDS: tuple[int, ...] = (PAIRED_RESET_SEED,)
"""Reset seeds (initial home states) of every cell."""

EPISODE_MINUTES: int | None = None
"""Episode length of every cell (None = the whole day). Only tests shorten it; an entry
records it, and verify rejects an entry whose value differs from the package's."""

BASELINE_AGENT = BASE_AGENT
"""The base case (the paper's): the first reference."""

REFERENCES: tuple[str, ...] = REFERENCE_AGENTS
"""The references every cell is also run under and every entry is scored against: the plain
deadband thermostat and ``dithered`` (the desynchronized one)."""

METRIC_KEYS: tuple[str, ...] = (
    "net_energy_kwh", "pv_exported_kwh", "self_consumption", "vfi_mean", "vfi_tap_minutes_share",
    "tap_changes_total", "violations.count", "violations.minutes", "violations.max_pu",
    "violations.min_pu", "violations.over.count", "violations.under.count",
    "violations.bus_level.over_count", "violations.bus_level.under_count",
    "comfort_hot_deg_h", "comfort_cold_deg_h", "comfort_violation_deg_h", "hvac_energy_kwh",
    "synchrony.max_fraction_switching", "synchrony.residential_step_kw_total",
)
"""Metrics stored per cell (dots index nested keys of ``episode_metrics``)."""


def flatten_metrics(metrics: Mapping[str, Any]) -> dict[str, float | None]:
    """The :data:`METRIC_KEYS` of an env metrics dict, as plain floats (None where the
    metric is undefined, e.g. self-consumption of an episode without PV)."""
    return {key: metric_value(metrics, key) for key in METRIC_KEYS}


def env_versions(env_ids: list[str]) -> dict[str, int]:
    """The ``-vN`` version of each registered env id."""
    out = {}
    for env_id in env_ids:
        tail = env_id.rsplit("-v", 1)
        if len(tail) != 2 or not tail[1].isdigit():
            raise ValueError(f"env id {env_id!r} has no -vN version suffix")
        out[env_id] = int(tail[1])
    return out


def suite_block(layouts: tuple[str, ...]) -> dict[str, Any]:
    """The ``suite`` block of an entry for the selected layouts (the suite's constants as they
    are now: read at call time)."""
    ids = [e for t in layouts for e in SUITE[t].env_ids]
    return {
        "id": SUITE_ID,
        "layouts": {t: {"env_ids": list(SUITE[t].env_ids), "days": list(SUITE[t].days)} for t in layouts},
        "home_seeds": list(HOME_SEEDS),
        "seeds": list(SEEDS),
        "episode_minutes": EPISODE_MINUTES,
        "references": list(REFERENCES),
        "metric_keys": list(METRIC_KEYS),
        "env_versions": env_versions(ids),
    }


CellKey = tuple[str, str, str, int, int]
"""(layout, env_id, day, home_seed, seed)."""


def cells(layouts: tuple[str, ...] = tuple(SUITE)) -> list[CellKey]:
    """Every (layout, env_id, day, home_seed, seed) of the selected layouts, in a fixed order."""
    unknown = [t for t in layouts if t not in SUITE]
    if unknown:
        raise ValueError(f"unknown layout(s) {unknown}; layouts: {', '.join(SUITE)}")
    return [(t, env_id, day, home_seed, seed) for t in layouts for env_id in SUITE[t].env_ids
            for day in SUITE[t].days for home_seed in HOME_SEEDS for seed in SEEDS]


def cell_key(row: Mapping[str, Any]) -> CellKey:
    """The :data:`CellKey` of a result row of an entry."""
    return (row["layout"], row["env_id"], row["day"], row["home_seed"], row["seed"])


def run_cell(agent_spec: str, env_id: str, day: str, seed: int, progress: bool = False,
             home_seed: int | None = None) -> tuple[dict[str, float | None], float]:
    """One episode of `env_id` on `day` (home seed: `home_seed`, None = the scenario's; reset
    seed `seed`; :data:`EPISODE_MINUTES`) under `agent_spec`: (flat metrics, wall s)."""
    cell = Cell(env_id, day, home_seed, seed, episode_minutes=EPISODE_MINUTES)
    result = _run_cell(agent_spec, cell, progress=progress)
    return flatten_metrics(result["metrics"]), result["wall_time_s"]


def suite_cell(key: CellKey) -> Cell:
    """The harness cell of a suite cell key (with :data:`EPISODE_MINUTES` as it is now, in
    this process: a Ray worker receives the cell, not the module constant)."""
    _layout, env_id, day, home_seed, seed = key
    return Cell(env_id, day, home_seed, seed, episode_minutes=EPISODE_MINUTES)


def run_suite_cell(agent_spec: str, cell: Cell) -> dict[str, Any]:
    """The job function of the suite's runs: ``{"metrics": flat metrics, "wall_time_s"}``."""
    result = _run_cell(agent_spec, cell)
    return {"metrics": flatten_metrics(result["metrics"]), "wall_time_s": result["wall_time_s"]}


ReferenceRuns = dict[tuple[str, CellKey], dict[str, Any]]
"""(reference spec, cell key) -> its run (``{"metrics", "wall_time_s"}``): what one process
shares between the entries it evaluates (the reference runs do not depend on the agent)."""


def run_pairs(agent_spec: str, keys: Sequence[CellKey], runner: CellRunner | None = None,
              desc: str | None = None, reference_runs: ReferenceRuns | None = None) -> list[dict[str, Any]]:
    """Run `agent_spec` and every reference on every suite cell of `keys` (a reference that is
    the agent runs once) through `runner` (default serial); per key, in order: ``{"metrics",
    "reference_metrics": {reference: metrics}, "wall_time_s", "reference_wall_time_s":
    {reference: s}}`` (each episode's own wall time, measured where it ran). Shared by
    evaluate and verify. With `reference_runs` (a dict the caller keeps), a reference's episode
    (as a reference or as the agent) found there is not run again and every one run here is
    added to it: the runs are deterministic, so a refresh of several entries runs each
    reference cell once (verify never passes one: it re-runs everything)."""
    specs = list(dict.fromkeys([agent_spec, *REFERENCES]))
    known = {} if reference_runs is None else reference_runs
    todo = [(spec, key) for key in keys for spec in specs
            if spec not in REFERENCES or (spec, key) not in known]
    jobs = [Job(spec, suite_cell(key)) for spec, key in todo]
    done = dict(zip(todo, run_cells(run_suite_cell, jobs, runner, desc=desc or f"leaderboard {agent_spec}",
                                    unit="episode")))
    if reference_runs is not None:
        reference_runs.update({k: v for k, v in done.items() if k[0] in REFERENCES})
    runs = {**known, **done}
    out = []
    for key in keys:
        by_spec = {spec: runs[(spec, key)] for spec in specs}
        agent = by_spec[agent_spec]
        out.append({"metrics": agent["metrics"], "wall_time_s": agent["wall_time_s"],
                    "reference_metrics": {r: dict(by_spec[r]["metrics"]) for r in REFERENCES},
                    "reference_wall_time_s": {r: by_spec[r]["wall_time_s"] for r in REFERENCES}})
    return out


def run_suite(agent_spec: str, layouts: tuple[str, ...] = tuple(SUITE), progress: bool = True,
              on_cell: Callable[[dict[str, Any]], None] | None = None,
              runner: CellRunner | None = None) -> list[dict[str, Any]]:
    """Evaluate `agent_spec` and the references on every cell, through `runner` (default:
    serially, with a progress bar if `progress`); returns the result rows (layout, env_id, day,
    home_seed, seed, metrics, reference_metrics, wall_time_s); `on_cell(row)` per row, in order."""
    return run_suite_timed(agent_spec, layouts, progress, on_cell, runner)[0]


def episode_seconds(runs: Sequence[Mapping[str, Any]], agent_spec: str) -> float:
    """Σ of the episodes' own wall times (agent and every reference that is not the agent) of
    :func:`run_pairs` results: an entry's ``wall_time_s``, the same whether the cells ran one
    after the other or in parallel."""
    refs = [r for r in REFERENCES if r != agent_spec]
    return sum(r["wall_time_s"] + sum(r["reference_wall_time_s"][x] for x in refs) for r in runs)


def run_suite_timed(agent_spec: str, layouts: tuple[str, ...] = tuple(SUITE), progress: bool = True,
                    on_cell: Callable[[dict[str, Any]], None] | None = None,
                    runner: CellRunner | None = None,
                    reference_runs: ReferenceRuns | None = None) -> tuple[list[dict[str, Any]], float]:
    """:func:`run_suite` and the episodes' total wall time (:func:`episode_seconds`, s);
    `reference_runs` as in :func:`run_pairs`."""
    todo = cells(layouts)
    runs = run_pairs(agent_spec, todo, runner or CellRunner(progress=progress), reference_runs=reference_runs)
    rows = []
    for (layout, env_id, day, home_seed, seed), run in zip(todo, runs):
        row = {"layout": layout, "env_id": env_id, "day": day, "home_seed": home_seed, "seed": seed,
               "metrics": run["metrics"], "reference_metrics": run["reference_metrics"],
               "wall_time_s": round(run["wall_time_s"], 3)}
        rows.append(row)
        if on_cell is not None:
            on_cell(row)
    return rows, episode_seconds(runs, agent_spec)
