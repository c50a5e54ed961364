"""`gridhvac leaderboard evaluate`: run the fixed suite for an agent and write its entry JSON."""

from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path
from typing import Any

from gridhvac_env._version import __version__
from gridhvac_env.evaluation import CellRunner
from gridhvac_env.evaluation.outputs import OutputClaim
from gridhvac_env.leaderboard import score as sc
from gridhvac_env.leaderboard import suite as _suite
from gridhvac_env.leaderboard.schema import SCHEMA_VERSION, EntryError, metrics_hash, validate_entry
from gridhvac_env.leaderboard.suite import SUITE, ReferenceRuns, run_suite_timed, suite_block
from gridhvac_env.leaderboard.suite import env_versions  # noqa: F401 - also importable from here
from gridhvac_env.leaderboard.tracks import check_track, track_of
from gridhvac_env.provenance import library_versions


def build_entry(name: str, agent: str, rows: list[dict[str, Any]], layouts: tuple[str, ...],
                wall_time_s: float, track: str | None = None,
                autonomy_probe: dict[str, Any] | None = None) -> dict[str, Any]:
    """Assemble (and validate) an entry from the suite's result rows; `track` None = the one
    the agent declares (:func:`~gridhvac_env.leaderboard.tracks.track_of`); `autonomy_probe`:
    the record of the probe an ``autonomous`` agent passed (None for the other tracks)."""
    entry = {
        "schema_version": SCHEMA_VERSION,
        "name": name,
        "agent": agent,
        "track": track_of(agent) if track is None else track,
        "autonomy_probe": autonomy_probe,
        "package_version": __version__,
        "versions": library_versions(),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "suite": suite_block(layouts),
        "results": rows,
        "score": sc.score_block(rows, _suite.REFERENCES),
        "headline": sc.headline_block(rows, layouts, _suite.REFERENCES),
        "wall_time_s": round(wall_time_s, 1),
        "metrics_hash": metrics_hash(rows),
    }
    validate_entry(entry)
    return entry


def checked_track(agent: str, probe_seed: int | None = None) -> tuple[str, dict[str, Any] | None]:
    """The track `agent` declares, once it holds, and the record of the autonomy probe it
    passed (None for a track other than ``autonomous``): ValueError for an unknown track, an
    ``autonomous`` claim the probe (of `probe_seed`; None: a fresh one) refutes, or an agent
    error inside the probe (verify's rule, run before the suite)."""
    track = track_of(agent)
    try:
        record = check_track(agent, track, probe_seed=probe_seed)
    except EntryError as exc:
        raise ValueError(f"agent {agent!r}: {exc}") from None
    return track, record


def evaluate(agent: str, name: str | None = None, layouts: tuple[str, ...] = tuple(SUITE),
             progress: bool = True, runner: CellRunner | None = None,
             track: str | None = None, reference_runs: ReferenceRuns | None = None,
             probe_seed: int | None = None,
             autonomy_probe: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the suite for `agent` (through `runner`: default serially here) and return its entry;
    `track` None = :func:`checked_track` first (its probe of `probe_seed`, None: a fresh one),
    else `track` and the `autonomy_probe` record that check gave; `reference_runs`: reference
    episodes shared between entries (:func:`~gridhvac_env.leaderboard.suite.run_pairs`)."""
    if track is None:
        track, autonomy_probe = checked_track(agent, probe_seed)
    rows, seconds = run_suite_timed(agent, layouts, progress=progress, runner=runner,
                                    reference_runs=reference_runs)
    return build_entry(name or agent, agent, rows, layouts, seconds, track, autonomy_probe)


def write_entry(entry: dict[str, Any], path: str | Path, overwrite: bool = True) -> Path:
    """Write `entry` as indented JSON, atomically (parent folders created; a file another run
    is writing is refused, an existing one too unless `overwrite`)."""
    with OutputClaim(path, overwrite=overwrite, kind="file") as tmp:
        tmp.write_text(json.dumps(entry, indent=2) + "\n")
    return Path(path)


def evaluate_to_file(agent: str, out: str | Path, *, name: str | None = None,
                     layouts: tuple[str, ...] = tuple(SUITE), overwrite: bool = False,
                     progress: bool = True, runner: CellRunner | None = None,
                     reference_runs: ReferenceRuns | None = None,
                     probe_seed: int | None = None) -> dict[str, Any]:
    """Claim `out` first (refused at once if another run holds it, or it exists and not
    `overwrite`; `runner`, the layouts and the agent's track are checked before that), run the
    suite (through `runner`), write the entry atomically; returns the entry."""
    if runner is not None:
        runner.check()
    _suite.cells(layouts)                       # ValueError for an unknown layout
    track, record = checked_track(agent, probe_seed)
    claim = OutputClaim(out, overwrite=overwrite, kind="file").claim()
    try:
        entry = evaluate(agent, name=name, layouts=layouts, progress=progress, runner=runner, track=track,
                         reference_runs=reference_runs, autonomy_probe=record)
        with claim as tmp:
            tmp.write_text(json.dumps(entry, indent=2) + "\n")
    except BaseException:
        claim.abort()
        raise
    return entry
