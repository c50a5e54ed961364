"""The versioned JSON of a leaderboard entry: how it is built, validated and hashed.

An entry (schema version :data:`SCHEMA_VERSION`)::

    {
      "schema_version": 1,
      "name": "dpc", "agent": "dpc",            # display name, agent spec (built-in or module:Class)
      "package_version": "0.1.0", "created_utc": "2026-...Z",
      "suite": {"id": "gridhvac-suite-v2", "tracks": {"paper": {"env_ids": [...], "days": [...]}, ...},
                "home_seeds": [0, 1], "seeds": [0], "baseline_agent": "deadband", "metric_keys": [...],
                "env_versions": {"GridHVAC-NoSync-v1": 0, ...}},
      "results": [{"track", "env_id", "day", "home_seed", "seed", "metrics": {...}, "baseline_metrics": {...},
                   "wall_time_s"}, ...],
      "score": {"paper": float, "individual": float, "definition": "..."},
      "headline": {"paper": {"score", "score_ci95", "net_energy_pct", "net_energy_pct_ci95", ...,
                             "comfort_hot_deg_h", "base_comfort_hot_deg_h", "n_cells"}, ...},
      "wall_time_s": float,                       # whole evaluation, this machine
      "metrics_hash": "sha256:..."                # of results' metrics (canonical JSON)
    }

:func:`validate_entry` raises :class:`EntryError` naming the first offending field.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Any

from gridhvac_env.leaderboard.score import SCORED_KEYS   # always finite (others may be null)

SCHEMA_VERSION = 1


class EntryError(ValueError):
    """An entry that does not follow the schema; ``field`` is the offending path."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


def _canonical_number(x: float | None) -> str:
    return "null" if x is None else repr(float(x))


def metrics_hash(results: list[dict[str, Any]]) -> str:
    """sha256 over every cell's identity, metrics and baseline metrics (canonical JSON;
    floats by ``repr``, so one changed bit changes the hash)."""
    payload = [
        {"track": r["track"], "env_id": r["env_id"], "day": r["day"], "home_seed": r.get("home_seed"),
         "seed": r["seed"],
         "metrics": {k: _canonical_number(v) for k, v in sorted(r["metrics"].items())},
         "baseline_metrics": {k: _canonical_number(v) for k, v in sorted(r["baseline_metrics"].items())}}
        for r in results
    ]
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
    return "sha256:" + hashlib.sha256(blob).hexdigest()


def _require(obj: Any, field: str, kind: type | tuple[type, ...], path: str) -> Any:
    if not isinstance(obj, dict):
        raise EntryError(path or "(entry)", f"must be an object, got {type(obj).__name__}")
    if field not in obj:
        raise EntryError(f"{path}.{field}".lstrip("."), "missing")
    value = obj[field]
    if isinstance(value, bool) and kind is not bool:
        raise EntryError(f"{path}.{field}".lstrip("."), "must not be a boolean")
    if not isinstance(value, kind):
        names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise EntryError(f"{path}.{field}".lstrip("."), f"must be {names}, got {type(value).__name__}")
    return value


def _finite(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise EntryError(path, f"must be a finite number, got {value!r}")
    return float(value)


def validate_entry(entry: Any) -> None:
    """Raise :class:`EntryError` (field named) unless `entry` follows schema version 1."""
    from gridhvac_env.leaderboard.suite import METRIC_KEYS

    if not isinstance(entry, dict):
        raise EntryError("(entry)", f"must be a JSON object, got {type(entry).__name__}")
    version = _require(entry, "schema_version", int, "")
    if version != SCHEMA_VERSION:
        raise EntryError("schema_version", f"unsupported version {version} (this package reads {SCHEMA_VERSION})")
    for f in ("name", "agent", "package_version", "created_utc", "metrics_hash"):
        if not _require(entry, f, str, ""):
            raise EntryError(f, "must be a non-empty string")
    suite = _require(entry, "suite", dict, "")
    _require(suite, "id", str, "suite")
    tracks = _require(suite, "tracks", dict, "suite")
    if not tracks:
        raise EntryError("suite.tracks", "must name at least one track")
    for name, spec in tracks.items():
        _require(spec, "env_ids", list, f"suite.tracks.{name}")
        _require(spec, "days", list, f"suite.tracks.{name}")
    _require(suite, "seeds", list, "suite")
    _require(suite, "baseline_agent", str, "suite")
    _require(suite, "env_versions", dict, "suite")
    results = _require(entry, "results", list, "")
    if not results:
        raise EntryError("results", "must hold at least one cell")
    for i, row in enumerate(results):
        p = f"results[{i}]"
        track = _require(row, "track", str, p)
        if track not in tracks:
            raise EntryError(f"{p}.track", f"{track!r} is not a track of suite.tracks")
        _require(row, "env_id", str, p)
        _require(row, "day", str, p)
        _require(row, "home_seed", int, p)
        _require(row, "seed", int, p)
        _finite(_require(row, "wall_time_s", (int, float), p), f"{p}.wall_time_s")
        for block in ("metrics", "baseline_metrics"):
            m = _require(row, block, dict, p)
            for key in METRIC_KEYS:
                if key not in m:
                    raise EntryError(f"{p}.{block}.{key}", "missing")
                if m[key] is not None or key in SCORED_KEYS:  # null: undefined (no PV)
                    _finite(m[key], f"{p}.{block}.{key}")
            extra = sorted(set(m) - set(METRIC_KEYS))
            if extra:
                raise EntryError(f"{p}.{block}.{extra[0]}", "not a metric of this schema")
    score = _require(entry, "score", dict, "")
    _require(score, "definition", str, "score")
    for name in {r["track"] for r in results}:
        _finite(_require(score, name, (int, float), "score"), f"score.{name}")
    _require(entry, "headline", dict, "")
    _finite(_require(entry, "wall_time_s", (int, float), ""), "wall_time_s")
    if not entry["metrics_hash"].startswith("sha256:"):
        raise EntryError("metrics_hash", "must start with 'sha256:'")
