"""`gridhvac leaderboard verify`: check every published field of an entry, then re-run it.

An entry is accepted only if every field that ``render`` publishes is either re-derived or
checked, in this order; the first stage that fails ends the entry's check (no cell of an
entry that failed a static check is ever re-run):

1. **File**: at most :data:`~gridhvac_env.leaderboard.schema.MAX_ENTRY_BYTES`, UTF-8, JSON.
2. **Schema** (``leaderboard/schema.json``, with ``jsonschema``): structure, vocabulary, no
   unknown field; the error names the field.
3. **Static** (no simulation): the ``suite`` block equals this package's suite block for the
   entry's layouts, field by field (stale ids, days, env versions, episode length, references);
   the results are exactly the suite's cells; ``metrics_hash`` matches the metrics; ``score``
   and ``headline`` equal what the stored metrics give; ``package_version`` is this package's;
   ``created_utc`` is not in the future; the total ``wall_time_s`` (the sum of every episode's
   own wall time, agent and references, so the same whether the cells ran one after the other
   or on Ray) is at least the sum of the cells' agent times; for a built-in agent, ``track`` is
   the one it declares (``oracle`` for the MPC oracle); the ``autonomy_probe`` record is
   present exactly for an ``autonomous`` entry and its cells are those its seed draws.
4. **Track, then re-run**: the re-run agent's declared track must be the entry's; an
   ``autonomous`` agent must pass the autonomy probe (:mod:`gridhvac_env.leaderboard.probe`:
   every home of randomly drawn whole suite cells acts the same in random other populations)
   twice: with the entry's recorded seed and with a fresh one drawn by this verification;
   then every cell is run again, agent and references; every stored metric must match
   within :data:`REL_TOL` (the runs are deterministic; the tolerance only absorbs
   floating-point noise across machines).
5. **Wall time** (it cannot be re-derived exactly): each cell's stored agent time, and the
   entry's total, must lie within a factor :data:`WALL_TIME_FACTOR` (plus
   :data:`WALL_TIME_SLACK_S`) of the re-run's episode times on the verifying machine.

Verifying runs the entry's agent code. Built-in agents are package code; an entry naming
``module:Class`` is re-run only when the caller passes the agent explicitly (``agent=``) or
``trust_entry_agent=True``: the entry file alone never makes verify import code. Privileged
agents (``from_env``, which read the simulator) are accepted only when built in (the MPC
oracle), and ``render`` lists those apart from the ranking.
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gridhvac_env.leaderboard import score as sc
from gridhvac_env.leaderboard.schema import EntryError, metrics_hash, parse_entry, validate_entry
from gridhvac_env.leaderboard.tracks import check_track  # noqa: F401 - also importable from here

REL_TOL: float = 1e-6
ABS_TOL: float = 1e-9
SCORE_TOL: float = 1e-9
"""Relative and absolute tolerance of the re-derived score and headline."""
WALL_TIME_FACTOR: float = 5.0
"""Stored and re-run wall times may differ by at most this factor (machines differ)."""
WALL_TIME_SLACK_S: float = 2.0
"""... plus this many seconds (short cells are dominated by start-up noise)."""
ROUNDING_SLACK_S: float = 0.1
"""Rounding of the stored wall times (total to 0.1 s, cells to 1 ms)."""


@dataclass
class VerifyReport:
    """Outcome of a verification; ``problems`` is empty when the entry is accepted."""

    path: str
    problems: list[str] = field(default_factory=list)
    cells_checked: int = 0
    stage: str = "file"          # the last stage reached: file, schema, static, rerun, done
    agent: str | None = None     # the agent spec that was re-run
    missing_file: bool = False   # the path does not exist (a usage error, not a bad entry)
    probe_seeds: list[int] = field(default_factory=list)   # autonomy probes run: recorded, fresh

    @property
    def ok(self) -> bool:
        return not self.problems and self.stage == "done"


def load_entry(path: str | Path) -> dict[str, Any]:
    """Read an entry file; FileNotFoundError if absent, EntryError if too large, not UTF-8
    or not JSON (the size is checked before anything is parsed)."""
    from gridhvac_env.leaderboard.schema import MAX_ENTRY_BYTES

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(2, "No such file or directory", str(p))
    if p.is_dir():
        raise EntryError("(file)", "is a folder, not an entry file")
    size = p.stat().st_size
    if size > MAX_ENTRY_BYTES:
        raise EntryError("(file)", f"{size} bytes, over the limit of {MAX_ENTRY_BYTES}")
    with p.open("rb") as fh:
        return parse_entry(fh.read(MAX_ENTRY_BYTES + 1))


def _first_difference(have: Any, want: Any, where: str) -> str | None:
    """Path and values of the first difference between two JSON values, or None."""
    if isinstance(have, dict) and isinstance(want, dict):
        for key in [*want, *(k for k in have if k not in want)]:
            if key not in have:
                return f"{where}.{key}: missing (this package's suite has {want[key]!r})"
            if key not in want:
                return f"{where}.{key}: not in this package's suite (entry has {have[key]!r})"
            diff = _first_difference(have[key], want[key], f"{where}.{key}")
            if diff:
                return diff
        return None
    if isinstance(have, list) and isinstance(want, list) and len(have) == len(want):
        for i, (h, w) in enumerate(zip(have, want)):
            diff = _first_difference(h, w, f"{where}[{i}]")
            if diff:
                return diff
        return None
    if have != want or type(have) is not type(want):
        return f"{where}: entry has {have!r}, this package's suite has {want!r} (stale entry: re-evaluate)"
    return None


def _close(a: float | None, b: float | None, rel: float, abs_: float) -> bool:
    if a is None or b is None:
        return a is b
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


def static_check(entry: Any) -> list[str]:
    """Schema (EntryError on the first violation), then every static check; the problems."""
    from gridhvac_env._version import __version__
    from gridhvac_env.leaderboard.suite import suite_block
    from gridhvac_env.agents.registry import BUILTIN_AGENTS
    from gridhvac_env.leaderboard.suite import REFERENCES, cell_key, cells
    from gridhvac_env.leaderboard.tracks import track_of

    validate_entry(entry)
    layouts = tuple(entry["suite"]["layouts"])
    rows = entry["results"]
    diff = _first_difference(entry["suite"], suite_block(layouts), "suite")
    if diff:
        return [diff]
    problems = []
    if entry["agent"] in BUILTIN_AGENTS and entry["track"] != track_of(entry["agent"]):
        problems.append(f"track: {entry['track']!r}, but {entry['agent']!r} declares "
                        f"{track_of(entry['agent'])!r}")
    want = cells(layouts)
    have = [cell_key(r) for r in rows]
    for i, cell in enumerate(have):
        if cell not in want:
            problems.append(f"results[{i}]: cell {cell} is not part of the suite")
        elif cell in have[:i]:
            problems.append(f"results[{i}]: cell {cell} appears twice")
    problems += [f"results: missing suite cell {cell}" for cell in want if cell not in have]
    if problems:
        return problems
    expected = metrics_hash(rows)
    if entry["metrics_hash"] != expected:
        problems.append(f"metrics_hash: stored {entry['metrics_hash'][:19]}... does not match the "
                        f"metrics ({expected[:19]}...): the metrics were edited after evaluation")
    score = entry["score"]
    want_score = sc.score_block(rows, REFERENCES)
    problems += _block_differences(score, want_score, "score")
    want_headline = sc.headline_block(rows, layouts, REFERENCES)
    problems += _block_differences(entry["headline"], want_headline, "headline")
    if entry["package_version"] != __version__:
        problems.append(f"package_version: entry made with {entry['package_version']!r}, this "
                        f"package is {__version__!r} (re-evaluate with this version)")
    created = _dt.datetime.strptime(entry["created_utc"], "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=_dt.timezone.utc)
    if created > _dt.datetime.now(_dt.timezone.utc) + _dt.timedelta(hours=1):
        problems.append(f"created_utc: {entry['created_utc']} is in the future")
    problems += _probe_record_problems(entry)
    cells_s = sum(r["wall_time_s"] for r in rows)
    if entry["wall_time_s"] + ROUNDING_SLACK_S < cells_s:
        problems.append(f"wall_time_s: {entry['wall_time_s']} s is less than the sum of its cells' "
                        f"agent times ({cells_s:.1f} s), which it includes")
    return problems


def _probe_record_problems(entry: dict[str, Any]) -> list[str]:
    """The ``autonomy_probe`` record: an object for an ``autonomous`` entry, null otherwise, and
    its cells those its seed draws (:func:`gridhvac_env.leaderboard.probe.draw_probe`)."""
    from gridhvac_env.agents.base import AUTONOMOUS
    from gridhvac_env.leaderboard.probe import draw_probe

    record = entry["autonomy_probe"]
    if entry["track"] != AUTONOMOUS:
        return [] if record is None else [f"autonomy_probe: must be null for track {entry['track']!r}"]
    if record is None:
        return ["autonomy_probe: null, but an 'autonomous' entry records the probe it passed"]
    want = draw_probe(record["seed"]).record()["cells"]
    for i, (have, drawn) in enumerate(zip(record["cells"], want)):
        if have != drawn:
            return [f"autonomy_probe.cells[{i}]: {have}, but seed {record['seed']} draws {drawn}"]
    if len(record["cells"]) != len(want):
        return [f"autonomy_probe.cells: {len(record['cells'])} cells, seed {record['seed']} draws {len(want)}"]
    return []


def _block_differences(have: Any, want: Any, where: str) -> list[str]:
    """Every field of a stored score/headline block that differs from the re-derived one
    (numbers within :data:`SCORE_TOL`, strings equal; missing and extra keys named)."""
    if isinstance(want, dict):
        if not isinstance(have, dict):
            return [f"{where}: stored {have!r}, the metrics give an object"]
        out = [f"{where}.{k}: missing (the metrics give {want[k]!r})" for k in want if k not in have]
        out += [f"{where}.{k}: not derived from this entry's cells" for k in have if k not in want]
        for k in want:
            if k in have:
                out += _block_differences(have[k], want[k], f"{where}.{k}")
        return out
    if isinstance(want, str) or isinstance(have, str):
        if have != want:
            return [f"{where}: stored {have!r} is not this package's ({want!r})"]
        return []
    if not _close(have, want, SCORE_TOL, SCORE_TOL):
        return [f"{where}: stored {have!r}, the metrics give {want!r}"]
    return []


def compare_metrics(stored: dict[str, float], fresh: dict[str, float], where: str) -> list[str]:
    """One message per metric that differs beyond the tolerance."""
    out = []
    for key, value in stored.items():
        new = fresh.get(key, "missing")
        same = new != "missing" and _close(value, new, REL_TOL, ABS_TOL)
        if not same:
            out.append(f"{where}.{key}: stored {value!r}, re-run gives {new!r}")
    return out


def wall_time_problem(stored_s: float, rerun_s: float, where: str) -> str | None:
    """The wall-time rule (module docstring, 5.): None if `stored_s` is plausible."""
    low = rerun_s / WALL_TIME_FACTOR - WALL_TIME_SLACK_S
    high = rerun_s * WALL_TIME_FACTOR + WALL_TIME_SLACK_S
    if low <= stored_s <= high:
        return None
    return (f"{where}: stored {stored_s:.3g} s, the re-run took {rerun_s:.3g} s (accepted: within "
            f"a factor {WALL_TIME_FACTOR:g} plus {WALL_TIME_SLACK_S:g} s)")


def versions_note(recorded: dict[str, str] | None) -> str:
    """Which library versions of this process differ from those the entry was made with
    (said where a re-run's metrics do not match the stored ones)."""
    from gridhvac_env.provenance import version_differences

    if not recorded:
        return "versions: the entry records no library versions to compare with"
    diff = version_differences(recorded)
    if not diff:
        return "versions: the same library versions as the entry's"
    return "versions differ from the entry's: " + ", ".join(
        f"{name} {was} -> {now}" for name, (was, now) in diff.items())


def _agent_to_run(entry: dict[str, Any], agent: str | None, trust_entry_agent: bool) -> str:
    """The spec to re-run; EntryError where the entry alone would make verify import code or
    where a non-built-in agent is privileged."""
    from gridhvac_env.agents.registry import BUILTIN_AGENTS, is_privileged, resolve_agent_class

    spec = agent or entry["agent"]
    if agent is None and spec not in BUILTIN_AGENTS and not trust_entry_agent:
        raise EntryError("agent", f"names code ({spec!r}) and was not re-run: pass "
                                  f"--agent {spec} to run it (in a sandbox, see leaderboard/README.md) "
                                  "or --trust-entry-agent")
    if spec not in BUILTIN_AGENTS and is_privileged(resolve_agent_class(spec)):
        raise EntryError("agent", f"{spec!r} has from_env(): it reads the simulator, which only "
                                  "the built-in oracle may (agents see observations and HomeInfo)")
    from gridhvac_env.leaderboard.tracks import track_of

    declared = track_of(spec)
    if declared != entry["track"]:
        raise EntryError("track", f"the entry says {entry['track']!r}, the agent {spec!r} declares "
                                  f"{declared!r} (its class attribute `track`)")
    return spec


def verify_entry(path: str | Path, agent: str | None = None, progress: bool = True,
                 trust_entry_agent: bool = False, runner: Any = None,
                 probe_seed: int | None = None) -> VerifyReport:
    """Verify the entry at `path` (module docstring). `agent`: the spec to re-run (default:
    the entry's own, for built-in agents or with `trust_entry_agent`); `runner`: where the cells
    run (:class:`gridhvac_env.evaluation.CellRunner`, e.g. on Ray; default serial);
    `probe_seed`: the seed of verify's own autonomy probe (None: a fresh one)."""
    from gridhvac_env.leaderboard.probe import fresh_probe_seed

    report = VerifyReport(str(path))
    try:
        entry = load_entry(path)
        report.stage = "schema"
        report.problems += static_check(entry)
        report.stage = "static"
        if report.problems:
            return report
        spec = report.agent = _agent_to_run(entry, agent, trust_entry_agent)
        recorded = entry["autonomy_probe"]["seed"] if entry["autonomy_probe"] is not None else None
        fresh = fresh_probe_seed() if probe_seed is None else probe_seed
        if check_track(spec, entry["track"], recorded_seed=recorded, probe_seed=fresh) is not None:
            report.probe_seeds = [recorded, fresh]
    except FileNotFoundError:
        report.missing_file = True
        report.problems.append("no such file")
        return report
    except EntryError as exc:
        report.problems.append(str(exc) if report.stage != "schema" else f"schema: {exc}")
        return report
    except ValueError as exc:  # the agent cannot be resolved (unknown class, missing module)
        report.problems.append(f"agent: {exc}")
        return report
    except RecursionError:  # a structure the checks cannot walk (parse_entry bounds the depth)
        report.problems.append("(file): nested too deeply to check")
        return report
    report.stage = "rerun"
    try:
        _rerun(entry, spec, report, progress, runner)
    except ValueError as exc:  # a cell could not be run (the agent's or the env's error)
        report.problems.append(f"re-run failed at cell {report.cells_checked}: {exc}")
        return report
    if any("re-run gives" in p for p in report.problems):
        report.problems.append(versions_note(entry.get("versions")))
    report.stage = "done"
    return report


def _rerun(entry: dict[str, Any], spec: str, report: VerifyReport, progress: bool,
           runner: Any = None) -> None:
    """Stages 4 and 5 of the module docstring; problems go into `report`. The cells run through
    `runner` (an :class:`gridhvac_env.evaluation.CellRunner`; default serial, with a progress bar
    if `progress`): the same episodes on Ray or serially."""
    from gridhvac_env.evaluation import CellRunner
    from gridhvac_env.leaderboard.suite import cell_key, episode_seconds, run_pairs

    rows = entry["results"]
    runs = run_pairs(spec, [cell_key(r) for r in rows], runner or CellRunner(progress=progress),
                     desc=f"verify {entry['name']}")
    timing: list[tuple[float, float, str]] = []
    for i, (row, run) in enumerate(zip(rows, runs)):
        where = f"results[{i}] ({row['env_id']} {row['day']} home_seed {row['home_seed']})"
        report.problems += compare_metrics(row["metrics"], run["metrics"], f"{where}.metrics")
        for ref, stored in row["reference_metrics"].items():
            report.problems += compare_metrics(stored, run["reference_metrics"][ref],
                                               f"{where}.reference_metrics.{ref}")
        timing.append((row["wall_time_s"], run["wall_time_s"], f"results[{i}].wall_time_s"))
        report.cells_checked += 1
    total = (entry["wall_time_s"], episode_seconds(runs, spec), "wall_time_s")
    for stored, rerun, where in [*timing, total]:
        problem = wall_time_problem(stored, rerun, where)
        if problem:
            report.problems.append(problem)
