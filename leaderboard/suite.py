"""The fixed leaderboard benchmark suite and the runner that evaluates an agent on it.

Owns: which env ids, days and seeds a leaderboard entry is scored on (:data:`SUITE`), the
headline metrics an entry stores (:data:`METRIC_KEYS`), and :func:`run_suite`.

The days are the held-out evaluation days of :mod:`gridhvac_env.days` (no training command
may use them; the list lives there). Each cell (track, env id, day) is one full-day episode
reset with the fixed seed, run under the agent *and* under the deadband base case, so every
entry carries its own base case and the score never depends on a stored reference.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gridhvac_env.days import EVALUATION_DAYS

SUITE_ID = "gridhvac-suite-v1"
"""Bump when the suite (ids, days, seeds, metric keys, score) changes."""


@dataclass(frozen=True)
class Track:
    """One leaderboard track: a home layout and its env ids (both scenarios)."""

    name: str
    env_ids: tuple[str, ...]
    days: tuple[str, ...]


SUITE_DAYS: tuple[str, ...] = EVALUATION_DAYS[:2]
"""Held-out days of the ``paper`` track: the paper's July day and the next evaluation day."""

SUITE: dict[str, Track] = {
    "paper": Track("paper", ("GridHVAC-NoSync-v0", "GridHVAC-Sync-v0"), SUITE_DAYS),
    "individual": Track("individual", ("GridHVAC-NoSync-Individual-v0", "GridHVAC-Sync-Individual-v0"),
                        SUITE_DAYS[:1]),
}
"""The tracks. ``paper`` (66 building-model instances) is the ranked one; ``individual``
(every represented home simulated, about 470) is the second track, on the first day only."""

SEEDS: tuple[int, ...] = (0,)
"""Reset seeds (initial home states) of every cell."""

EPISODE_MINUTES: int | None = None
"""Episode length of every cell (None = the whole day). Only tests shorten it; an entry
records it, and verify rejects an entry whose value differs from the package's."""

BASELINE_AGENT = "deadband"
"""The base case every entry is scored against (the paper's)."""

METRIC_KEYS: tuple[str, ...] = (
    "net_energy_kwh", "self_consumption", "vfi_mean", "tap_changes_total",
    "violations.count", "violations.minutes", "violations.max_pu", "violations.min_pu",
    "comfort_violation_deg_h", "hvac_energy_kwh",
)
"""Headline metrics stored per cell (dots index nested keys of ``episode_metrics``)."""


def flatten_metrics(metrics: dict[str, Any]) -> dict[str, float | None]:
    """The :data:`METRIC_KEYS` of an env metrics dict, as plain floats (None where the
    metric is undefined, e.g. self-consumption of an episode without PV)."""
    out: dict[str, float | None] = {}
    for key in METRIC_KEYS:
        value: Any = metrics
        for part in key.split("."):
            value = value[part]
        value = None if value is None else float(value)
        out[key] = None if value is None or math.isnan(value) else value
    return out


def cells(tracks: tuple[str, ...] = tuple(SUITE)) -> list[tuple[str, str, str, int]]:
    """Every (track, env_id, day, seed) of the selected tracks, in a fixed order."""
    unknown = [t for t in tracks if t not in SUITE]
    if unknown:
        raise ValueError(f"unknown track(s) {unknown}; tracks: {', '.join(SUITE)}")
    return [(t, env_id, day, seed) for t in tracks for env_id in SUITE[t].env_ids
            for day in SUITE[t].days for seed in SEEDS]


def run_cell(agent_spec: str, env_id: str, day: str, seed: int,
             progress: bool = False) -> tuple[dict[str, float], float]:
    """One full-day episode of `env_id` on `day` under `agent_spec`: (metrics, wall s)."""
    from gridhvac_env.agents.registry import make_agent
    from gridhvac_env.cli.simulate_cmd import make_env, run_episode

    kwargs = {} if EPISODE_MINUTES is None else {"episode_minutes": EPISODE_MINUTES}
    env = make_env(env_id, day=day, **kwargs)
    try:
        t0 = time.perf_counter()
        agent = make_agent(agent_spec, env)
        metrics, _ = run_episode(env, agent, seed=seed, progress=progress,
                                 desc=f"{agent_spec} {env_id} {day}")
        wall = time.perf_counter() - t0
    finally:
        env.close()
    return flatten_metrics(metrics), wall


def run_suite(agent_spec: str, tracks: tuple[str, ...] = tuple(SUITE), progress: bool = True,
              on_cell: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Evaluate `agent_spec` and the base case on every cell; returns the result rows
    (track, env_id, day, seed, metrics, baseline_metrics, wall_time_s)."""
    from tqdm import tqdm

    rows = []
    todo = cells(tracks)
    with tqdm(todo, desc=f"leaderboard {agent_spec}", unit="cell", disable=not progress) as bar:
        for track, env_id, day, seed in bar:
            bar.set_postfix_str(f"{env_id} {day}")
            metrics, wall = run_cell(agent_spec, env_id, day, seed, progress=progress)
            if agent_spec == BASELINE_AGENT:
                base = dict(metrics)
            else:
                base, _ = run_cell(BASELINE_AGENT, env_id, day, seed)
            row = {"track": track, "env_id": env_id, "day": day, "seed": seed,
                   "metrics": metrics, "baseline_metrics": base, "wall_time_s": round(wall, 3)}
            rows.append(row)
            if on_cell is not None:
                on_cell(row)
    return rows
