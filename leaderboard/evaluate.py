"""`gridhvac leaderboard evaluate`: run the fixed suite for an agent and write its entry JSON."""

from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path
from typing import Any

from gridhvac_env._version import __version__
from gridhvac_env.evaluation import CellRunner
from gridhvac_env.leaderboard import score as sc
from gridhvac_env.leaderboard.schema import SCHEMA_VERSION, metrics_hash, validate_entry
from gridhvac_env.leaderboard import suite as _suite
from gridhvac_env.leaderboard.suite import (BASELINE_AGENT, HOME_SEEDS, METRIC_KEYS, SEEDS, SUITE,
                                            SUITE_ID, run_suite_timed)
from gridhvac_env.outputs import OutputClaim


def env_versions(env_ids: list[str]) -> dict[str, int]:
    """The ``-vN`` version of each registered env id."""
    out = {}
    for env_id in env_ids:
        tail = env_id.rsplit("-v", 1)
        if len(tail) != 2 or not tail[1].isdigit():
            raise ValueError(f"env id {env_id!r} has no -vN version suffix")
        out[env_id] = int(tail[1])
    return out


def suite_block(tracks: tuple[str, ...]) -> dict[str, Any]:
    """The ``suite`` block of an entry for the selected tracks."""
    ids = [e for t in tracks for e in SUITE[t].env_ids]
    return {
        "id": SUITE_ID,
        "tracks": {t: {"env_ids": list(SUITE[t].env_ids), "days": list(SUITE[t].days)} for t in tracks},
        "home_seeds": list(HOME_SEEDS),
        "seeds": list(SEEDS),
        "episode_minutes": _suite.EPISODE_MINUTES,
        "baseline_agent": BASELINE_AGENT,
        "metric_keys": list(METRIC_KEYS),
        "env_versions": env_versions(ids),
    }


def build_entry(name: str, agent: str, rows: list[dict[str, Any]], tracks: tuple[str, ...],
                wall_time_s: float) -> dict[str, Any]:
    """Assemble (and validate) an entry from the suite's result rows."""
    entry = {
        "schema_version": SCHEMA_VERSION,
        "name": name,
        "agent": agent,
        "package_version": __version__,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "suite": suite_block(tracks),
        "results": rows,
        "score": {**sc.track_scores(rows), "definition": sc.SCORE_DEFINITION},
        "headline": {t: sc.headline(rows, t) for t in tracks},
        "wall_time_s": round(wall_time_s, 1),
        "metrics_hash": metrics_hash(rows),
    }
    validate_entry(entry)
    return entry


def evaluate(agent: str, name: str | None = None, tracks: tuple[str, ...] = tuple(SUITE),
             progress: bool = True, runner: CellRunner | None = None) -> dict[str, Any]:
    """Run the suite for `agent` (through `runner`: default serially here) and return its entry."""
    rows, seconds = run_suite_timed(agent, tracks, progress=progress, runner=runner)
    return build_entry(name or agent, agent, rows, tracks, seconds)


def write_entry(entry: dict[str, Any], path: str | Path, overwrite: bool = True) -> Path:
    """Write `entry` as indented JSON, atomically (parent folders created; a file another run
    is writing is refused, an existing one too unless `overwrite`)."""
    with OutputClaim(path, overwrite=overwrite, kind="file") as tmp:
        tmp.write_text(json.dumps(entry, indent=2) + "\n")
    return Path(path)


def evaluate_to_file(agent: str, out: str | Path, *, name: str | None = None,
                     tracks: tuple[str, ...] = tuple(SUITE), overwrite: bool = False,
                     progress: bool = True, runner: CellRunner | None = None) -> dict[str, Any]:
    """Claim `out` first (refused at once if another run holds it, or it exists and not
    `overwrite`; `runner` is checked before that), run the suite (through `runner`), write the
    entry atomically; returns the entry."""
    if runner is not None:
        runner.check()
    claim = OutputClaim(out, overwrite=overwrite, kind="file").claim()
    try:
        entry = evaluate(agent, name=name, tracks=tracks, progress=progress, runner=runner)
        with claim as tmp:
            tmp.write_text(json.dumps(entry, indent=2) + "\n")
    except BaseException:
        claim.abort()
        raise
    return entry
