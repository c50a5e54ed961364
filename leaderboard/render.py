"""`gridhvac leaderboard render`: the ranked tables of the entries, as Markdown (the shipped
leaderboard/README.md with ``--readme``, any file with ``--out``) or as a static site (``--html``,
:mod:`gridhvac_env.leaderboard.site`).

One ranking per track (``autonomous``, ``coordinated``: what each agent declares), by the
entry's ranking score (the lower of its scores vs ``deadband`` and vs ``dithered`` over all
its cells, :func:`gridhvac_env.leaderboard.score.ranking_score`). Oracles (privileged agents
that read the simulator, track ``oracle``) are listed apart, never ranked; so are entries that
do not cover every layout of the suite. Every entry must pass verify's static checks (schema,
suite, track, hash, score, headline); render never imports an entry's own code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gridhvac_env.agents.base import TRACKS
from gridhvac_env.evaluation import DITHERED_AGENT
from gridhvac_env.leaderboard.probe import PROBE_SINGLES
from gridhvac_env.leaderboard.schema import MAX_DEPTH, MAX_ENTRY_BYTES, SCHEMA_FILE, EntryError
from gridhvac_env.leaderboard.score import SCORE_DEFINITION
from gridhvac_env.leaderboard.suite import BASELINE_AGENT, SUITE, SUITE_ID
from gridhvac_env.leaderboard.suite import cells as suite_cells
from gridhvac_env.leaderboard.tracks import ORACLE
from gridhvac_env.leaderboard.verify import WALL_TIME_FACTOR, WALL_TIME_SLACK_S, load_entry, static_check


def entries_dir() -> Path:
    """Folder of the shipped entries (``leaderboard/entries``)."""
    from gridhvac_env.paths import leaderboard_dir

    return leaderboard_dir() / "entries"


def load_entries(folder: str | Path | None = None) -> list[dict[str, Any]]:
    """Every ``*.json`` entry of `folder` that passes the static checks (schema, hash, suite,
    score, headline); ValueError naming the file otherwise."""
    root = Path(folder or entries_dir())
    if not root.is_dir():
        raise FileNotFoundError(2, "No such entries folder", str(root))
    out = []
    paths = sorted(root.glob("*.json"))
    if not paths:
        raise ValueError(f"{root}: no *.json entries to render")
    for path in paths:
        try:
            entry = load_entry(path)
            problems = static_check(entry)
        except EntryError as exc:
            raise ValueError(f"{path.name}: {exc}") from exc
        if problems:
            raise ValueError(f"{path.name}: {problems[0]}")
        out.append(entry)
    return out


def _fmt(x: float | None, spec: str = "+.1f", suffix: str = "") -> str:
    return "n/a" if x is None else f"{x:{spec}}{suffix}"


_COLUMNS = ("ranking score", "score vs deadband (paper / indiv.)", "score vs dithered (paper / indiv.)",
            "VFI % vs deadband", "taps % vs deadband", "net energy % vs deadband",
            "hot °C·h/home vs deadband", "eval wall s", "package")


def _head(first: str) -> str:
    return (f"| {first} | entry | agent | " + " | ".join(_COLUMNS) + " |\n"
            "|---:|---|---|" + "---:|" * (len(_COLUMNS) - 1) + "---|\n")


def _pair(e: dict[str, Any], get) -> str:
    """``"a / b"``: a value of the paper and the individual layout (n/a where not run)."""
    return " / ".join(get(e["headline"][t]) if t in e["headline"] else "n/a" for t in SUITE)


def _row(first: str, e: dict[str, Any]) -> str:
    def score(ref):
        return lambda h: _fmt(h[ref].get("score"), "+.1f")

    def change(key):
        return lambda h: _fmt(h[BASELINE_AGENT].get(key), "+.1f")

    def hot(h):
        d = h[BASELINE_AGENT]
        return _fmt(d["comfort_hot_deg_h"] - d["ref_comfort_hot_deg_h"], "+.3f")

    cells = [_fmt(e["score"]["ranking"], "+.2f"), _pair(e, score(BASELINE_AGENT)), _pair(e, score(DITHERED_AGENT)),
             _pair(e, change("vfi_pct")), _pair(e, change("taps_pct")), _pair(e, change("net_energy_pct")),
             _pair(e, hot), f"{e['wall_time_s']:.0f}", e["package_version"]]
    return f"| {first} | {e['name']} | `{e['agent']}` | " + " | ".join(cells) + " |"


def is_complete(entry: dict[str, Any]) -> bool:
    """Whether `entry` covers every layout of the suite (needed to be ranked)."""
    return set(entry["suite"]["layouts"]) == set(SUITE)


def split_entries(entries: list[dict[str, Any]]) -> tuple[dict[str, list[dict[str, Any]]], list, list]:
    """({track: ranked entries, best first}, oracles, partial entries): oracles are the entries
    of track ``oracle`` or of a built-in privileged agent; partial ones miss a layout."""
    from gridhvac_env.agents.registry import is_oracle

    oracles = [e for e in entries if e["track"] == ORACLE or is_oracle(e["agent"])]
    rest = [e for e in entries if e not in oracles]
    partial = [e for e in rest if not is_complete(e)]
    ranked = {t: sorted((e for e in rest if e["track"] == t and is_complete(e)),
                        key=lambda e: (-e["score"]["ranking"], e["name"])) for t in TRACKS}
    return ranked, oracles, partial


def shipped_rank(entry: dict[str, Any], shipped: list[dict[str, Any]]) -> tuple[int, int, list[dict[str, Any]]]:
    """(rank, n, ranked) of `entry` among the ranked `shipped` entries of its track, by the
    ranking rule of :func:`split_entries` (a shipped entry of the same name is left out: the new
    one would replace it); ``ranked`` is that track's list without it, best first. Rank
    counts from 1; n is the length of the list with `entry` in it."""
    ranked = [e for e in split_entries(shipped)[0].get(entry["track"], []) if e["name"] != entry["name"]]
    key = (-entry["score"]["ranking"], entry["name"])
    rank = 1 + sum((-e["score"]["ranking"], e["name"]) < key for e in ranked)
    return rank, len(ranked) + 1, ranked


def split_oracles(entries: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(controllers, oracles)."""
    _, oracles, _ = split_entries(entries)
    return [e for e in entries if e not in oracles], oracles


def ranked_table(entries: list[dict[str, Any]], track: str) -> str:
    """Markdown table of the complete entries of `track`, ranked by their ranking score
    (higher is better); oracles and partial entries are left out."""
    ranked = split_entries(entries)[0][track]
    if not ranked:
        return "(no entry yet)\n"
    return _head("rank") + "\n".join(_row(str(i), e) for i, e in enumerate(ranked, 1)) + "\n"


def oracle_table(entries: list[dict[str, Any]]) -> str:
    """Markdown table of the oracle entries (not ranked); empty string if there are none."""
    _, oracles, _ = split_entries(entries)
    if not oracles:
        return ""
    return _head("oracle") + "\n".join(_row("oracle", e) for e in oracles) + "\n"


def partial_table(entries: list[dict[str, Any]]) -> str:
    """Markdown table of the controllers' entries that miss a layout (not ranked)."""
    _, _, partial = split_entries(entries)
    if not partial:
        return ""
    return _head("track") + "\n".join(_row(e["track"], e) for e in partial) + "\n"


def render_readme(entries: list[dict[str, Any]]) -> str:
    """The whole leaderboard/README.md text."""
    layouts = "\n".join(
        f"* layout `{t.name}`: {', '.join(f'`{i}`' for i in t.env_ids)} on days {', '.join(t.days)}"
        for t in SUITE.values())
    oracles = oracle_table(entries)
    oracle_part = f"""
## Reference: oracles (not ranked)

{oracles}
An oracle reads the simulator (the true home models and perfect forecasts) instead of the
observations, so it is not a controller one could deploy and is not ranked. The MPC oracle
solves the DPC's objective exactly: it bounds what DPC can reach on *that* objective, not on
this grid score. It runs the `paper` layout only (a day of the `individual` layout would cost
about ten minutes of search).
""" if oracles else ""
    partial = partial_table(entries)
    cells_per_layout = len(suite_cells((next(iter(SUITE)),)))
    partial_part = f"""
## Partial entries (not ranked)

{partial}
These entries miss a layout of the suite; a ranked entry covers both.
""" if partial else ""
    return f"""# GridHVAC leaderboard

Generated by `gridhvac leaderboard render --readme` from `leaderboard/entries/*.json`; do not
edit by hand (`gridhvac leaderboard render --html site/` writes the same tables as a static site). Every entry here was re-run and matched by `gridhvac leaderboard verify` before it was
merged (render itself repeats verify's static checks: schema, suite, track, metrics hash,
score and headline).

## Track `autonomous`: each home decides from its own observation

{ranked_table(entries, TRACKS[0])}
## Track `coordinated`: one controller per feeder load sees all its homes

{ranked_table(entries, TRACKS[1])}
Ranking score: the lower of the entry's two scores over all its cells, against the plain
deadband thermostat (the paper's base case) and against `dithered` (the same thermostat with a
random 0-3 min delay on every switch: desynchronized, no information). Taking the lower means
a controller ranks above 0 only if it beats both, and neither reference's own weakness can
carry it: `dithered` is much better than `deadband` on VFI and taps but slightly warmer and
uses a little more energy, so a score against one of them alone would flatter some
controllers. The two references rank by the same rule (each scores 0 against itself).
Score columns: per layout, `paper` / `individual`. VFI, taps and net energy: mean paired %
change against the deadband base case over the layout's cells (negative is better); hot:
the mean extra °C·h per home-day above the comfort band against it (the side a cooling-only
AC can change). Eval wall s: every episode of the evaluation (agent and both references)
on the submitter's machine.
{oracle_part}{partial_part}
## The suite (`{SUITE_ID}`)

{layouts}
* home seeds 0 and 1, reset seed 0; the references `{BASELINE_AGENT}` and `{DITHERED_AGENT}` are
  re-run on every cell.
* score (against each reference): {SCORE_DEFINITION}.
* tracks: an agent declares its own (`track = "coordinated"` on the class; the default is
  `autonomous`); `verify` checks a built-in agent's entry against its declaration. An
  `autonomous` agent's action for a home depends only on that home's observation and
  `HomeInfo`; a `coordinated` one may use the observations of every home of the same feeder
  load (`HomeInfo.load`).

The evaluation days are held-out days of `gridhvac_env.days.EVALUATION_DAYS`, which no
training command may use.

## How to submit

1. Write an agent (the contract is in the main README, "Writing an agent"): a class built
   as `YourAgent(homes)` from `env.agent_metadata()` that implements
   `act(observations) -> {{agent id: 0 or 1}}`, or a subclass of
   `gridhvac_env.agents.base.BatchAgent` implementing
   `act_array(observations (n_homes, 155)) -> actions (n_homes,)`; set the class attribute
   `track = "coordinated"` if a home's action uses other homes of its load. Agents see
   observations and `HomeInfo` only; a class with `from_env(env)` reads the simulator and is
   refused (only the built-in oracle may).
2. Evaluate: `gridhvac leaderboard evaluate your_module:YourAgent --name NAME
   --out results/NAME.json` (both layouts, which a ranked entry needs; `--ray` spreads the
   cells over the cores). A `your_module.py` in the current directory is found the way
   `python -m` finds it.
3. Verify: `gridhvac leaderboard verify results/NAME.json --agent your_module:YourAgent`
   must exit 0.
4. Open a pull request adding `leaderboard/entries/NAME.json` (and a pointer to your code);
   the maintainers re-run `verify`, then `gridhvac leaderboard render --readme`.

The built-in agents' entries are regenerated with `python scripts/refresh_leaderboard.py --ray`
(every controller of the registry on both layouts, the MPC oracle on `paper`; then render).

## The entry format

An entry is one JSON file described by the JSON Schema
[`{SCHEMA_FILE}`]({SCHEMA_FILE}) (draft 2020-12, shipped in the package as
`gridhvac_env/leaderboard/{SCHEMA_FILE}`). Any JSON Schema tool can check a file against it,
e.g. `check-jsonschema --schemafile {SCHEMA_FILE} results/NAME.json`, or
`jsonschema.validate(entry, schema)` in Python. The
schema is generated from the suite's constants (`gridhvac leaderboard schema --write`), so it
changes exactly when the suite does. It requires every field, allows no unknown field and
bounds every string and array; files over {MAX_ENTRY_BYTES:,} bytes are refused before they
are parsed, and NaN or Infinity are not numbers.

## What verify checks

`gridhvac leaderboard verify ENTRY...` gives each entry its own `OK`, `REJECTED` or `NOT
RE-RUN` line (exit 0 only if all are OK) and stops an entry at its first failing stage:

1. the file: size, UTF-8, nesting depth (at most {MAX_DEPTH} levels), JSON;
2. the schema (the error names the field);
3. static checks: the `suite` block equals this package's suite for the entry's layouts,
   field by field (suite id, env ids and their versions, days, seeds, episode length,
   references, metric keys); a built-in agent's `track` is its declared one; the results are
   exactly the suite's cells; `metrics_hash` matches the
   metrics; `score` and `headline` equal what the stored metrics give; `package_version`
   is the verifying package's; the total `wall_time_s` is at least the sum of the cells'
   agent times; `autonomy_probe` is recorded exactly for an `autonomous` entry, and its cells
   are those its seed draws;
4. the track: the re-run agent must declare the entry's, and an `autonomous` agent must pass
   the autonomy probe (below) twice: with the seed recorded in the entry and with a fresh
   seed that this verification draws;
5. the re-run: every cell, agent and both references, must reproduce every stored metric
   (relative tolerance 1e-6; the runs are deterministic);
6. wall times, which cannot be re-derived exactly: each cell's and the total must lie within
   a factor {WALL_TIME_FACTOR:g} (plus {WALL_TIME_SLACK_S:g} s) of the re-run's on the verifying machine.

## The autonomy probe

An `autonomous` claim is tested, in `evaluate` (before the suite runs; the entry records the
probe it passed as `autonomy_probe`: its seed and cells) and in `verify`, by a probe drawn at
random from a 63-bit seed taken from the operating system's randomness:

* per layout, one whole suite cell (scenario, day, home seed, reset seed), run from minute 0
  to the end of the day exactly as the suite runs it, under the agent built for all the
  cell's homes (`paper`: 66, `individual`: 477);
* beside it, copies of the agent built for sub-populations of that cell's homes, each fed
  only its homes' rows of every observation: {PROBE_SINGLES} homes alone, a random subset of 2 to
  n/2 homes and one of n/2 + 1 to n - 1 homes, each in random order;
* every home of every sub-population must get the same action as among all the homes, at
  every minute of the day; the first difference is quoted (cell, minute, home, both actions).

The agent's own errors inside the probe (an exception in `__init__`, `reset` or `act`, an
action of the wrong shape, `None`, a dict missing homes, NaN) are one line naming the agent,
env id, day, home seed, reset seed and minute, as in the suite's episodes. A probe costs
about two suite cells of the agent, plus one more agent call per sub-population and minute.

What it guarantees: on the drawn cells, at every minute, each probed home's action is the
same whichever of these populations the agent was built for and sees. The submitter cannot
know the draw (evaluate and verify each draw a fresh seed, and verify also re-runs the
recorded one), and the full run is a suite cell itself, so an agent cannot tell from its
observations that it is being probed. A rule that couples homes only at some times of day
(say after minute 740), only in large populations (say above 100 homes), or only in one
scenario, layout or day of the suite is caught whenever the draw includes that condition:
every minute of both layouts is compared, and every probe has populations below any size
threshold (homes alone, subsets of random sizes from 2 to n - 1) and above it (the full run of
the `individual` layout has 477 homes).

What it cannot guarantee:

* it is a test, not a proof: a coupling that acts only on suite cells the draw left out (one
  of the {cells_per_layout} cells per layout is drawn per probe), or only on homes and minutes where it
  changes no action of a probed home, passes that probe;
* all copies of the agent run in one Python process: an agent that shares state between its
  instances (class attributes, module globals, files) or inspects its caller can make the
  copies agree or recognise them; only reading the code rules that out;
* it tests what a home's action depends on while acting (the other homes' observations and
  `HomeInfo`), not what the agent was trained on (training on every home is allowed);
* the sub-populations see the observations of the full run (a feeder driven by every home's
  action): the probe asks whether the same inputs give the same action, which is the
  definition of the track, not how the agent would do on a feeder with fewer homes.

## Verifying a submission runs its code

Steps 4 and 5 import and run the agent, arbitrary Python. `verify` never imports the code an
entry names by itself: an entry naming `module:Class` is re-run only with
`--agent module:Class` (you name the code you run) or `--trust-entry-agent`; without
either it is checked statically and reported `NOT RE-RUN` (exit 1: not verified). Before passing either for a
submission, read the code, and run it isolated: in a throwaway container without network
that holds only the package, the submission and its requirements (installed while building
the image), e.g. `docker run --rm --network none -v "$PWD":/work -w /work IMAGE gridhvac
leaderboard verify NAME.json --agent mod:Class`, or at least in a throwaway virtual
environment under a user account that holds no credentials.
"""


def shipped_readme() -> Path:
    """The shipped leaderboard/README.md."""
    from gridhvac_env.paths import leaderboard_dir

    return leaderboard_dir() / "README.md"


def render(out: str | Path | None = None, folder: str | Path | None = None) -> Path:
    """Write the README text of the entries of `folder` (default: the shipped ones) to `out`
    (default: the shipped leaderboard/README.md); returns its path."""
    path = Path(out) if out else shipped_readme()
    path.write_text(render_readme(load_entries(folder)), encoding="utf-8")
    return path


def load_challenge(path: str | Path) -> dict[str, Any]:
    """A ``gridhvac compare --challenge`` compare.json (a file, or the run folder holding it);
    ValueError if it is not one."""
    import json

    p = Path(path)
    if p.is_dir():
        p = p / "compare.json"
    if not p.is_file():
        raise FileNotFoundError(2, "No such challenge result", str(p))
    try:
        result = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p}: not a compare.json: {exc}") from exc
    if not isinstance(result, dict) or not isinstance(result.get("challenge"), dict):
        raise ValueError(f"{p}: not the compare.json of a `gridhvac compare --challenge` run")
    return result


def render_html(out: str | Path, folder: str | Path | None = None, *, overwrite: bool = False,
                challenge: str | Path | None = None) -> tuple[Path, list[str]]:
    """Write the static leaderboard site of the entries of `folder` into the folder `out`
    (atomically; an existing non-empty `out` needs `overwrite`), with the challenge verdicts
    and figure of the `challenge` compare.json when given; returns (out, written files)."""
    from gridhvac_env.evaluation.outputs import OutputClaim
    from gridhvac_env.leaderboard.site import write_site

    entries = load_entries(folder)
    result = None if challenge is None else load_challenge(challenge)
    claim = OutputClaim(out, overwrite=overwrite).claim()
    with claim as tmp:
        written = write_site(entries, tmp, result)
    return claim.path, written
