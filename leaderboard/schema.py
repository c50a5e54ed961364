"""The versioned JSON of a leaderboard entry: its JSON Schema, how it is read, validated, hashed.

The entry format is written once, as the JSON Schema ``leaderboard/schema.json`` shipped in
the package, so submitters can check a file with any JSON Schema tool. That file is
*generated* by :func:`entry_schema` from the suite's constants (tracks, env ids, days, seeds,
metric keys, the score's tracks and headline keys); regenerate it with
``gridhvac leaderboard schema --write`` whenever those change (a test fails while the shipped
file is stale). An entry (schema version :data:`SCHEMA_VERSION`)::

    {
      "schema_version": 3,
      "name": "slotted", "agent": "slotted",     # display name, agent spec (built-in or module:Class)
      "track": "autonomous",                     # the agent's declared track, or "oracle"
      "autonomy_probe": {"seed": 123..., "cells": [{"layout", "env_id", "day", "home_seed", "seed"}, ...]},
                                                 # the probe an autonomous agent passed; null otherwise
      "package_version": "0.1.0", "created_utc": "2026-...Z",
      "suite": {"id": "gridhvac-suite-v2", "layouts": {"paper": {"env_ids": [...], "days": [...]}, ...},
                "home_seeds": [0, 1], "seeds": [0], "episode_minutes": null,
                "references": ["deadband", "dithered"], "metric_keys": [...],
                "env_versions": {"GridHVAC-NoSync-v1": 1, ...}},
      "results": [{"layout", "env_id", "day", "home_seed", "seed", "metrics": {...},
                   "reference_metrics": {"deadband": {...}, "dithered": {...}}, "wall_time_s"}, ...],
      "score": {"deadband": {"paper": float, "individual": float, "all": float}, "dithered": {...},
                "ranking": float, "definition": "..."},
      "headline": {"paper": {"deadband": {"score", "score_ci95", "net_energy_pct", "net_energy_pct_ci95",
                                          ..., "comfort_hot_deg_h", "ref_comfort_hot_deg_h", "n_cells"},
                             "dithered": {...}}, ...},
      "wall_time_s": float,                       # every episode's own time, agent and references
      "metrics_hash": "sha256:..."                # of results' metrics (canonical JSON)
    }

The schema fixes the structure (every field required, no unknown field anywhere, bounded
strings and arrays) and the vocabulary (track names, env ids, days, seeds, metric keys).
What needs the package (the suite block equal to this package's, score and headline
re-derived, the hash, cells re-run) is :mod:`gridhvac_env.leaderboard.verify`'s job.
:func:`validate_entry` raises :class:`EntryError` naming the offending field.
"""

from __future__ import annotations

import hashlib
import json
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

from gridhvac_env.leaderboard.score import SCORED_KEYS   # always finite (others may be null)

SCHEMA_VERSION = 3
SCHEMA_FILE = "schema.json"
MAX_ENTRY_BYTES: int = 1_000_000
"""Entry files larger than this are rejected before they are parsed (a full entry is ~10 kB)."""
MAX_DEPTH: int = 32
"""Entries nested deeper than this (arrays and objects) are rejected before the schema (a
valid entry is 5 deep)."""
MAX_NAME_CHARS = 64
MAX_AGENT_CHARS = 200
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._+ -]*$"
"""Entry names: letters, digits and ``._+ -`` (they are printed in a Markdown table)."""
MODULE_CLASS_PATTERN = r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*"
"""``package.module:Class``."""


class EntryError(ValueError):
    """An entry that does not follow the schema; ``field`` is the offending path."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


# --- hashing ------------------------------------------------------------------------------

def _canonical_number(x: float | None) -> str:
    return "null" if x is None else repr(float(x))


def _canonical_metrics(metrics: dict[str, Any]) -> dict[str, str]:
    return {k: _canonical_number(v) for k, v in sorted(metrics.items())}


def metrics_hash(results: list[dict[str, Any]]) -> str:
    """sha256 over every cell's identity, metrics and every reference's metrics (canonical
    JSON; floats by ``repr``, so one changed bit changes the hash)."""
    payload = [
        {"layout": r["layout"], "env_id": r["env_id"], "day": r["day"], "home_seed": r.get("home_seed"),
         "seed": r["seed"], "metrics": _canonical_metrics(r["metrics"]),
         "reference_metrics": {ref: _canonical_metrics(m) for ref, m in sorted(r["reference_metrics"].items())}}
        for r in results
    ]
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
    return "sha256:" + hashlib.sha256(blob).hexdigest()


# --- the schema, generated from the suite -------------------------------------------------

def _headline_keys() -> list[str]:
    """Keys of one (layout, reference) headline, as :func:`score.headline` writes them."""
    from gridhvac_env.leaderboard.score import headline
    from gridhvac_env.leaderboard.suite import METRIC_KEYS

    probe = {k: 1.0 for k in METRIC_KEYS}
    return list(headline([{"layout": "t", "metrics": probe, "reference_metrics": {"r": probe}}], "t", "r"))


def _agent_pattern() -> str:
    """A built-in agent name or ``package.module:Class``."""
    from gridhvac_env.agents.registry import BUILTIN_AGENTS

    return f"^({'|'.join(sorted(BUILTIN_AGENTS))}|{MODULE_CLASS_PATTERN})$"


def _object(properties: dict[str, Any], required: list[str] | None = None, **extra: Any) -> dict[str, Any]:
    return {"type": "object", "additionalProperties": False, "properties": properties,
            "required": list(properties) if required is None else required, **extra}


ENTRY_REQUIRED: tuple[str, ...] = (
    "schema_version", "name", "agent", "track", "autonomy_probe", "package_version", "created_utc",
    "suite", "results", "score", "headline", "wall_time_s", "metrics_hash",
)
"""Fields every entry has; ``versions`` is optional (entries made before it was recorded)."""


def entry_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of an entry, from the current suite constants."""
    from gridhvac_env.leaderboard import suite as su
    from gridhvac_env.leaderboard.probe import SEED_BITS
    from gridhvac_env.leaderboard.score import ALL
    from gridhvac_env.leaderboard.tracks import ENTRY_TRACKS

    layouts = list(su.SUITE)
    refs = list(su.REFERENCES)
    env_ids = sorted({e for t in su.SUITE.values() for e in t.env_ids})
    days = sorted({d for t in su.SUITE.values() for d in t.days})
    n_cells = len(su.cells(tuple(layouts)))
    number = {"type": "number"}
    nonneg = {"type": "number", "minimum": 0}
    metrics = _object({k: (number if k in SCORED_KEYS else {"type": ["number", "null"]})
                       for k in su.METRIC_KEYS})
    layout_spec = _object({
        "env_ids": {"type": "array", "minItems": 1, "uniqueItems": True, "items": {"enum": env_ids}},
        "days": {"type": "array", "minItems": 1, "uniqueItems": True, "items": {"enum": days}},
    })
    suite_block = _object({
        "id": {"type": "string", "maxLength": 64},
        "layouts": {"type": "object", "minProperties": 1, "propertyNames": {"enum": layouts},
                    "additionalProperties": {"$ref": "#/$defs/layout"}},
        "home_seeds": {"type": "array", "minItems": 1, "uniqueItems": True,
                       "items": {"type": "integer"}, "maxItems": 16},
        "seeds": {"type": "array", "minItems": 1, "uniqueItems": True, "items": {"type": "integer"},
                  "maxItems": 16},
        "episode_minutes": {"type": ["integer", "null"], "minimum": 1},
        "references": {"type": "array", "minItems": 1, "uniqueItems": True, "maxItems": 8,
                       "items": {"type": "string", "maxLength": MAX_AGENT_CHARS, "pattern": _agent_pattern()}},
        "metric_keys": {"type": "array", "uniqueItems": True, "items": {"enum": list(su.METRIC_KEYS)}},
        "env_versions": {"type": "object", "propertyNames": {"enum": env_ids},
                         "additionalProperties": {"type": "integer", "minimum": 0}},
    })
    cell = _object({
        "layout": {"enum": layouts},
        "env_id": {"enum": env_ids},
        "day": {"enum": days},
        "home_seed": {"type": "integer"},
        "seed": {"type": "integer"},
        "metrics": {"$ref": "#/$defs/metrics"},
        "reference_metrics": _object({r: {"$ref": "#/$defs/metrics"} for r in refs}),
        "wall_time_s": nonneg,
    })
    headline = _object({k: {"type": ["number", "null"]} for k in _headline_keys()})
    probe_cell = _object({
        "layout": {"enum": layouts},
        "env_id": {"enum": env_ids},
        "day": {"enum": days},
        "home_seed": {"type": "integer"},
        "seed": {"type": "integer"},
    })
    probe = _object({
        "seed": {"type": "integer", "minimum": 0, "maximum": 2 ** SEED_BITS - 1},
        "cells": {"type": "array", "minItems": 1, "maxItems": len(layouts), "items": {"$ref": "#/$defs/probe_cell"}},
    })
    ref_scores = _object({ALL: number, **{t: number for t in layouts}}, required=[ALL])
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"urn:gridhvac:leaderboard-entry:{SCHEMA_VERSION}",
        "title": f"GridHVAC leaderboard entry, schema version {SCHEMA_VERSION}",
        "description": (
            f"Generated by `gridhvac leaderboard schema --write` from suite {su.SUITE_ID} "
            "(gridhvac_env.leaderboard.suite); do not edit by hand. Files over "
            f"{MAX_ENTRY_BYTES} bytes are rejected before parsing; NaN and Infinity are not "
            "JSON numbers. `gridhvac leaderboard verify` also re-derives score and headline, "
            "checks the suite block, the track, the metrics hash and the wall times, and re-runs "
            "every cell."),
        **_object({
            "schema_version": {"const": SCHEMA_VERSION},
            "name": {"type": "string", "minLength": 1, "maxLength": MAX_NAME_CHARS,
                     "pattern": NAME_PATTERN},
            "agent": {"type": "string", "minLength": 1, "maxLength": MAX_AGENT_CHARS,
                      "pattern": _agent_pattern()},
            "track": {"enum": list(ENTRY_TRACKS)},
            "autonomy_probe": {"anyOf": [{"type": "null"}, {"$ref": "#/$defs/probe"}]},
            "package_version": {"type": "string", "maxLength": 40,
                                "pattern": r"^[0-9]+(\.[0-9]+)*[A-Za-z0-9.+-]*$"},
            "versions": {"type": "object", "maxProperties": 40,
                         "description": "library versions of the process that made the entry "
                                        "(gridhvac_env.provenance); verify names those that differ "
                                        "when a re-run does not match; absent in older entries",
                         "additionalProperties": {"type": "string", "maxLength": 80}},
            "created_utc": {"type": "string",
                            "pattern": r"^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}Z$"},
            "suite": {"$ref": "#/$defs/suite"},
            "results": {"type": "array", "minItems": 1, "maxItems": n_cells,
                        "items": {"$ref": "#/$defs/cell"}},
            "score": _object({**{r: {"$ref": "#/$defs/reference_scores"} for r in refs},
                              "ranking": number, "definition": {"type": "string", "maxLength": 1000}}),
            "headline": {"type": "object", "propertyNames": {"enum": layouts},
                         "additionalProperties": _object({r: {"$ref": "#/$defs/headline"} for r in refs})},
            "wall_time_s": nonneg,
            "metrics_hash": {"type": "string", "pattern": "^sha256:[0-9a-f]{64}$"},
        }, required=list(ENTRY_REQUIRED)),
        "$defs": {"suite": suite_block, "layout": layout_spec, "cell": cell, "metrics": metrics,
                  "reference_scores": ref_scores, "headline": headline, "probe": probe,
                  "probe_cell": probe_cell},
    }


def schema_path() -> Path:
    """Path of the shipped ``leaderboard/schema.json``."""
    from gridhvac_env.paths import leaderboard_dir

    return leaderboard_dir() / SCHEMA_FILE


def schema_text(schema: dict[str, Any] | None = None) -> str:
    """The schema as the shipped file's text (indented, trailing newline)."""
    return json.dumps(entry_schema() if schema is None else schema, indent=2) + "\n"


def write_schema(path: str | Path | None = None) -> Path:
    """Write the generated schema (default: over the shipped file); returns the path."""
    out = Path(path) if path is not None else schema_path()
    out.write_text(schema_text(), encoding="utf-8")
    return out


@lru_cache(maxsize=1)
def shipped_schema() -> dict[str, Any]:
    """The shipped schema file, parsed."""
    return json.loads(schema_path().read_text(encoding="utf-8"))


# --- reading and validating -----------------------------------------------------------------

def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise EntryError(str(key), "appears twice in one object")
        out[key] = value
    return out


def parse_entry(raw: bytes) -> Any:
    """Entry bytes -> JSON value; EntryError for oversized, non-UTF-8 or invalid JSON.

    ``NaN``/``Infinity`` are read as the strings "NaN"/"Infinity", so the schema rejects them
    naming the field; a key repeated in one object is rejected.
    """
    if len(raw) > MAX_ENTRY_BYTES:
        raise EntryError("(file)", f"{len(raw)} bytes, over the limit of {MAX_ENTRY_BYTES}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise EntryError("(file)", f"not UTF-8 text (byte {raw[exc.start]:#04x} at offset "
                                   f"{exc.start})") from None
    depth = _nesting_depth(text)
    if depth > MAX_DEPTH:
        raise EntryError("(file)", f"nested {depth} levels deep, over the limit of {MAX_DEPTH} "
                                   "(a valid entry is 5 deep)")
    try:
        return json.loads(text, parse_constant=str, object_pairs_hook=_no_duplicate_keys)
    except json.JSONDecodeError as exc:
        raise EntryError("(file)", f"not valid JSON: {exc}") from None
    except RecursionError:   # not reached after the depth check; kept as the parser's own limit
        raise EntryError("(file)", "nested too deeply for the JSON parser") from None


def _nesting_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` in JSON `text` (brackets inside strings skipped),
    found without parsing (so without recursion)."""
    import re

    depth = deepest = 0
    for token in re.finditer(r'"(?:[^"\\]|\\.)*"|[\[\]{}]', text):
        ch = token.group()
        if ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def _field(path: Any) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _describe(error: Any) -> EntryError:
    """A jsonschema ValidationError -> EntryError naming the field."""
    path = list(error.absolute_path)
    if error.validator == "required":
        missing = [k for k in error.validator_value if k not in error.instance]
        return EntryError(_field([*path, missing[0]]), "missing")
    if error.validator == "additionalProperties" and isinstance(error.instance, dict):
        known = set(error.schema.get("properties", {}))
        extra = sorted(k for k in error.instance if k not in known)
        return EntryError(_field([*path, extra[0]]), "unknown field (not in the schema)")
    if error.validator == "propertyNames":
        bad = sorted(k for k in error.instance if k not in error.validator_value.get("enum", []))
        if bad:
            return EntryError(_field([*path, bad[0]]), f"not one of {error.validator_value['enum']}")
    message = error.message if len(error.message) <= 200 else error.message[:200] + "..."
    return EntryError(_field(path) or "(entry)", message)


def validate_entry(entry: Any, schema: dict[str, Any] | None = None) -> None:
    """Raise :class:`EntryError` (field named) unless `entry` follows the shipped schema
    (or `schema`)."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(shipped_schema() if schema is None else schema)
    errors = sorted(validator.iter_errors(entry), key=lambda e: (list(map(str, e.absolute_path)), e.validator))
    if errors:
        raise _describe(errors[0])


if __name__ == "__main__":  # pragma: no cover - `python -m gridhvac_env.leaderboard.schema`
    sys.stdout.write(schema_text())
