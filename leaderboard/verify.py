"""`gridhvac leaderboard verify`: check an entry's schema and hash, re-run it, compare.

An entry is accepted only if (1) it follows the schema, (2) its ``metrics_hash`` matches its
metrics, (3) its suite is this package's suite, and (4) re-running the agent on every cell
reproduces every stored metric (agent and base case) within :data:`REL_TOL` — the runs are
deterministic, so the tolerance only absorbs floating-point noise across machines.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gridhvac_env.leaderboard import score as sc
from gridhvac_env.leaderboard.schema import EntryError, metrics_hash, validate_entry
from gridhvac_env.leaderboard.suite import BASELINE_AGENT, SUITE_ID, cell_key, run_cell

REL_TOL: float = 1e-6
ABS_TOL: float = 1e-9


@dataclass
class VerifyReport:
    """Outcome of a verification; ``problems`` is empty when the entry is accepted."""

    path: str
    problems: list[str] = field(default_factory=list)
    cells_checked: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems


def load_entry(path: str | Path) -> dict[str, Any]:
    """Read an entry JSON; EntryError for unreadable JSON."""
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise EntryError("(file)", f"not valid JSON: {exc}") from exc


def static_check(entry: dict[str, Any]) -> list[str]:
    """Schema, hash, suite and score checks that need no simulation."""
    validate_entry(entry)
    problems = []
    expected = metrics_hash(entry["results"])
    if entry["metrics_hash"] != expected:
        problems.append(f"metrics_hash: stored {entry['metrics_hash'][:19]}... does not match the "
                        f"metrics ({expected[:19]}...): the metrics were edited after evaluation")
    if entry["suite"]["id"] != SUITE_ID:
        problems.append(f"suite.id: entry was evaluated on {entry['suite']['id']!r}, this package "
                        f"runs {SUITE_ID!r} (stale entry: re-evaluate)")
    from gridhvac_env.leaderboard import suite as _suite
    from gridhvac_env.leaderboard.suite import cells

    if entry["suite"].get("episode_minutes") != _suite.EPISODE_MINUTES:
        problems.append(f"suite.episode_minutes: entry ran {entry['suite'].get('episode_minutes')!r}, "
                        f"the suite runs {_suite.EPISODE_MINUTES!r} (None = whole day)")

    tracks = tuple(entry["suite"]["tracks"])
    try:
        want = cells(tracks)
    except ValueError as exc:
        return problems + [f"suite.tracks: {exc}"]
    have = [cell_key(r) for r in entry["results"]]
    for cell in want:
        if cell not in have:
            problems.append(f"results: missing suite cell {cell}")
    for cell in have:
        if cell not in want:
            problems.append(f"results: cell {cell} is not part of the suite")
    for name, value in sc.track_scores(entry["results"]).items():
        if not math.isclose(entry["score"][name], value, rel_tol=1e-9, abs_tol=1e-9):
            problems.append(f"score.{name}: stored {entry['score'][name]!r}, the metrics give {value!r}")
    return problems


def compare_metrics(stored: dict[str, float], fresh: dict[str, float], where: str) -> list[str]:
    """One message per metric that differs beyond the tolerance."""
    out = []
    for key, value in stored.items():
        new = fresh.get(key, "missing")
        if value is None or new is None or new == "missing":
            same = value is new
        else:
            same = math.isclose(value, new, rel_tol=REL_TOL, abs_tol=ABS_TOL)
        if not same:
            out.append(f"{where}.{key}: stored {value!r}, re-run gives {new!r}")
    return out


def verify_entry(path: str | Path, agent: str | None = None, progress: bool = True) -> VerifyReport:
    """Verify the entry at `path` by re-running `agent` (default: the entry's own spec)."""
    from tqdm import tqdm

    report = VerifyReport(str(path))
    try:
        entry = load_entry(path)
        report.problems += static_check(entry)
    except EntryError as exc:
        report.problems.append(f"schema: {exc}")
        return report
    spec = agent or entry["agent"]
    rows = entry["results"]
    with tqdm(rows, desc=f"verify {entry['name']}", unit="cell", disable=not progress) as bar:
        for i, row in enumerate(bar):
            where = f"results[{i}] ({row['env_id']} {row['day']} home_seed {row['home_seed']})"
            fresh, _ = run_cell(spec, row["env_id"], row["day"], row["seed"], home_seed=row["home_seed"])
            report.problems += compare_metrics(row["metrics"], fresh, f"{where}.metrics")
            base = fresh if spec == BASELINE_AGENT else run_cell(
                BASELINE_AGENT, row["env_id"], row["day"], row["seed"], home_seed=row["home_seed"])[0]
            report.problems += compare_metrics(row["baseline_metrics"], base, f"{where}.baseline_metrics")
            report.cells_checked += 1
    return report
