"""`gridhvac leaderboard evaluate|verify|render|schema`: verified, versioned leaderboard entries."""

from __future__ import annotations

import argparse
import sys

from gridhvac_env.cli._common import agent_arg


def _evaluate(args: argparse.Namespace) -> int:
    from gridhvac_env.cli._common import print_json
    from gridhvac_env.cli.runner_args import runner_from_args
    from gridhvac_env.leaderboard.evaluate import evaluate_to_file

    from gridhvac_env.leaderboard.suite import SUITE

    layouts = tuple(dict.fromkeys(args.layout)) if args.layout else tuple(SUITE)
    out = args.out or f"results/{args.name or args.agent}.json"
    runner = runner_from_args(args, progress=not args.quiet)
    entry = evaluate_to_file(args.agent, out, name=args.name, layouts=layouts, overwrite=args.overwrite,
                             progress=not args.quiet, runner=runner)
    if args.json:
        print_json({"written": str(out), "name": entry["name"], "track": entry["track"], "score": entry["score"],
                    "headline": entry["headline"], "wall_time_s": entry["wall_time_s"],
                    "metrics_hash": entry["metrics_hash"]})
    else:
        print(evaluate_summary(entry, str(out)))
    return 0


def _pm(x: float | None, ci: float | None, spec: str = "+.1f", unit: str = "") -> str:
    if x is None:
        return "n/a"
    return f"{x:{spec}}" + ("" if ci is None else f" ± {ci:{spec.lstrip('+')}}") + unit


def rank_line(entry: dict) -> str:
    """Where `entry` would rank among the shipped entries of its track (one line)."""
    from gridhvac_env.agents.registry import is_oracle
    from gridhvac_env.leaderboard.render import entries_dir, is_complete, shipped_rank
    from gridhvac_env.leaderboard.schema import EntryError
    from gridhvac_env.leaderboard.suite import SUITE
    from gridhvac_env.leaderboard.tracks import ORACLE
    from gridhvac_env.leaderboard.verify import load_entry

    if entry["track"] == ORACLE or is_oracle(entry["agent"]):
        return "rank: none (an oracle reads the simulator; oracles are listed apart, never ranked)"
    try:
        shipped = [load_entry(p) for p in sorted(entries_dir().glob("*.json"))]
    except (OSError, EntryError) as exc:
        return f"rank: n/a (the shipped entries could not be read: {exc})"
    rank, n, ranked = shipped_rank(entry, shipped)
    above = f"after {ranked[rank - 2]['name']} {ranked[rank - 2]['score']['ranking']:+.2f}" if rank > 1 else "first"
    below = f", before {ranked[rank - 1]['name']} {ranked[rank - 1]['score']['ranking']:+.2f}" if rank <= len(ranked) else ""
    text = (f"rank: {rank} of {n} in track {entry['track']!r} among the shipped entries by ranking score "
            f"({above}{below})")
    if not is_complete(entry):
        text += (f"; but not ranked: it covers layout(s) {', '.join(entry['suite']['layouts'])}, a ranked "
                 f"entry covers {', '.join(SUITE)}")
    return text


def evaluate_summary(entry: dict, path: str) -> str:
    """A few lines: the entry written, its ranking score, per layout its scores and headline
    changes vs deadband (± 95 % CI half-width) and its rank among the shipped entries."""
    from gridhvac_env.evaluation import DITHERED_AGENT
    from gridhvac_env.leaderboard.suite import BASELINE_AGENT

    sc = entry["score"]
    lines = [f"wrote {path}: entry {entry['name']!r}, agent {entry['agent']!r}, track {entry['track']!r}, "
             f"{len(entry['results'])} cells, {entry['wall_time_s']:.0f} s",
             f"ranking score {sc['ranking']:+.2f} (the lower of all cells' scores vs {BASELINE_AGENT} "
             f"{sc[BASELINE_AGENT]['all']:+.2f} and vs {DITHERED_AGENT} {sc[DITHERED_AGENT]['all']:+.2f}; "
             "higher is better)"]
    for layout, refs in entry["headline"].items():
        d, t = refs.get(BASELINE_AGENT, {}), refs.get(DITHERED_AGENT, {})
        hot = (None if d.get("comfort_hot_deg_h") is None else d["comfort_hot_deg_h"] - d["ref_comfort_hot_deg_h"])
        lines.append(f"  {layout} ({d.get('n_cells', 0)} cells): score vs {BASELINE_AGENT} "
                     f"{_pm(d.get('score'), d.get('score_ci95'))}, vs {DITHERED_AGENT} "
                     f"{_pm(t.get('score'), t.get('score_ci95'))}; vs {BASELINE_AGENT}: VFI "
                     f"{_pm(d.get('vfi_pct'), d.get('vfi_pct_ci95'), unit=' %')}, taps "
                     f"{_pm(d.get('taps_pct'), d.get('taps_pct_ci95'), unit=' %')}, net energy "
                     f"{_pm(d.get('net_energy_pct'), d.get('net_energy_pct_ci95'), '+.2f', ' %')}, hot "
                     f"{_pm(hot, d.get('comfort_hot_diff_ci95'), '+.3f', ' °C·h/home')}")
    lines.append(rank_line(entry))
    from gridhvac_env.agents.registry import BUILTIN_AGENTS

    agent = "" if entry["agent"] in BUILTIN_AGENTS else f" --agent {entry['agent']}"
    lines.append(f"next: gridhvac leaderboard verify {path}{agent}")
    return "\n".join(lines)


def _verify(args: argparse.Namespace) -> int:
    from gridhvac_env.cli.runner_args import runner_from_args
    from gridhvac_env.leaderboard.verify import verify_entry

    paths = args.entries
    if not paths:
        from gridhvac_env.leaderboard.render import entries_dir

        paths = sorted(str(p) for p in entries_dir().glob("*.json"))
    runner = runner_from_args(args, progress=not args.quiet)
    rejected, missing, not_rerun = [], [], []
    for path in paths:
        report = verify_entry(path, agent=args.agent, progress=not args.quiet,
                              trust_entry_agent=args.trust_entry_agent, runner=runner)
        if report.ok:
            probed = (f" (autonomy probe seeds {report.probe_seeds[0]}, recorded, and {report.probe_seeds[1]}, "
                      "fresh)" if report.probe_seeds else "")
            print(f"OK {path}: {report.cells_checked} cells re-run with agent {report.agent!r}, "
                  f"every metric and field matches{probed}", flush=True)
            continue
        spec = _unrun_user_code(report, args)
        if spec is not None:
            not_rerun.append(path)
            print(f"NOT RE-RUN {path}: every static check passes; it names code ({spec!r}), which verify "
                  f"runs only when asked: --agent {spec} (in a sandbox, see leaderboard/README.md) or "
                  "--trust-entry-agent", flush=True)
            continue
        (missing if report.missing_file else rejected).append(path)
        print(f"REJECTED {path}: {report.problems[0]}", flush=True)
        for problem in report.problems[1:]:
            print(f"  - {problem}", flush=True)
    if missing:
        raise FileNotFoundError(2, "No such entry file", ", ".join(missing))
    if rejected or not_rerun:
        parts = [f"{len(rejected)} of {len(paths)} entries rejected: {', '.join(rejected)}"] if rejected else []
        if not_rerun:
            parts.append(f"{len(not_rerun)} of {len(paths)} checked statically only, not re-run: "
                         f"{', '.join(not_rerun)}")
        print(f"gridhvac: {'; '.join(parts)}", file=sys.stderr)
        return 1
    return 0


def _unrun_user_code(report, args: argparse.Namespace) -> str | None:
    """The 'module:Class' of an entry that passed every static check and was not re-run only
    because it names code that neither --agent nor --trust-entry-agent allowed; else None."""
    from gridhvac_env.agents.registry import BUILTIN_AGENTS
    from gridhvac_env.leaderboard.schema import EntryError
    from gridhvac_env.leaderboard.verify import load_entry, static_check

    if args.agent is not None or args.trust_entry_agent or report.stage != "static" or len(report.problems) != 1:
        return None
    try:
        entry = load_entry(report.path)
        if static_check(entry):
            return None
    except (OSError, EntryError):   # the file changed since: report what verify found
        return None
    return None if entry["agent"] in BUILTIN_AGENTS else entry["agent"]


def _render(args: argparse.Namespace) -> int:
    from gridhvac_env.leaderboard.render import load_entries, render, render_html, render_readme, shipped_readme

    if args.challenge is not None and args.html is None:
        raise ValueError("--challenge adds the verdicts to the --html site; name --html OUT/")
    if args.html is not None:
        path, written = render_html(args.html, folder=args.entries, overwrite=args.overwrite,
                                    challenge=args.challenge)
        print(f"wrote {path / 'index.html'} and {len(written) - 1} more file(s) in {path}")
    if args.readme or args.out is not None:
        print(f"wrote {render(out=shipped_readme() if args.readme else args.out, folder=args.entries)}")
    elif args.html is None:
        sys.stdout.write(render_readme(load_entries(args.entries)))
    return 0


def _schema(args: argparse.Namespace) -> int:
    from gridhvac_env.leaderboard.schema import schema_path, schema_text, write_schema

    if args.write:
        print(f"wrote {write_schema()}")
        return 0
    if args.check:
        current = schema_path().read_text(encoding="utf-8") if schema_path().is_file() else ""
        if current != schema_text():
            print(f"gridhvac: {schema_path()} is stale: run `gridhvac leaderboard schema --write`",
                  file=sys.stderr)
            return 1
        print(f"{schema_path()} is up to date")
        return 0
    sys.stdout.write(schema_text())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("leaderboard", help="evaluate, verify and render leaderboard entries",
                       description="The GridHVAC leaderboard: a fixed suite (both scenarios x "
                                   "both layouts, held-out days, fixed seeds; every cell also "
                                   "run under the deadband and dithered references), two tracks "
                                   "declared by the agents (autonomous, coordinated; oracles "
                                   "apart), entries verified by re-running them. Submission "
                                   "guide and entry format: leaderboard/README.md.")
    lsub = p.add_subparsers(dest="leaderboard_cmd", metavar="ACTION", required=True)
    fmt = argparse.ArgumentDefaultsHelpFormatter

    e = lsub.add_parser("evaluate", formatter_class=fmt, help="run the suite for an agent, write its entry",
                        description="Run the fixed suite for AGENT (and the references deadband and "
                                    "dithered on every cell) and write a versioned entry JSON with "
                                    "the agent's declared track, metrics, scores against both "
                                    "references, wall time and a metrics hash. An 'autonomous' "
                                    "agent must first pass the autonomy probe (whole suite days "
                                    "drawn from a fresh seed, each home compared with itself in "
                                    "random other populations; the entry records the draw).")
    e.add_argument("agent", nargs="?", default="deadband", type=agent_arg,
                   help="a built-in agent (deadband, dithered, dpc, ppo, slotted, coordinator, mpc, ...) "
                        "or 'module:Class' (a module.py in the current directory is found first, as "
                        "with python -m)")
    e.add_argument("--name", default=None, help="entry name (default: the agent spec)")
    e.add_argument("--out", default=None, help="entry path (default: results/NAME.json)")
    e.add_argument("--overwrite", action="store_true", help="replace an existing entry file")
    e.add_argument("--layout", action="append", choices=("paper", "individual"),
                   help="layout(s) to run (repeatable; default: both, which a ranked entry needs; "
                        "the MPC oracle runs --layout paper). The track is the agent's own "
                        "declaration (class attribute `track`), not an option")
    e.add_argument("--quiet", action="store_true", help="no progress bars")
    e.add_argument("--json", action="store_true",
                   help="print the entry's path, name, track, score, headline, wall time and metrics "
                        "hash as JSON instead of the summary")
    from gridhvac_env.cli.runner_args import add_runner_arguments

    add_runner_arguments(e)
    e.set_defaults(func=_evaluate)

    v = lsub.add_parser(
        "verify", formatter_class=fmt, help="check every field of entries and re-run them",
        description="Check each entry (file size, encoding and nesting, JSON Schema, suite block, "
                    "cells, metrics hash, score, headline, package version, wall times), run an "
                    "autonomous agent's autonomy probe (the entry's recorded seed and a fresh one) "
                    "and re-run every cell, agent and base case, comparing every metric. Prints one OK, "
                    "REJECTED or NOT RE-RUN line per entry and goes on with the next; exit 0 if all "
                    "are OK, 1 if any is rejected or not re-run, 2 if a file does not exist. An "
                    "entry naming 'module:Class' is re-run only with --agent or --trust-entry-agent "
                    "(that runs its code: see leaderboard/README.md on sandboxing); without either it "
                    "is checked statically and reported NOT RE-RUN.")
    v.add_argument("entries", nargs="*", default=None,
                   help="entry JSON file(s); none given: every shipped entry")
    v.add_argument("--agent", default=None, type=agent_arg,
                   help="agent spec to re-run for every entry given (default: the entry's own "
                        "if it is built in)")
    v.add_argument("--trust-entry-agent", action="store_true",
                   help="import and run the 'module:Class' an entry names (only for code you trust)")
    v.add_argument("--quiet", action="store_true", help="no progress bars")
    add_runner_arguments(v)
    v.set_defaults(func=_verify)

    r = lsub.add_parser("render", formatter_class=fmt, help="the ranked tables as Markdown or a static site",
                        description="Rank the controllers of leaderboard/entries per track "
                                    "(autonomous, coordinated) by the lower of their scores vs "
                                    "deadband and vs dithered, list oracles and partial entries "
                                    "apart (entries must pass verify's static checks). Prints the "
                                    "leaderboard README (tables and submission guide) as Markdown; "
                                    "--out writes it to a file, --readme rewrites the shipped "
                                    "leaderboard/README.md; --html OUT/ writes a static site "
                                    "(OUT/index.html: the ranked table per track with scores and "
                                    "95 % CIs; OUT/entries/NAME.html: each entry's fields, scores, "
                                    "cells and, with --challenge, its challenge verdict; inline "
                                    "CSS, no script, nothing outside OUT).")
    r.add_argument("--entries", default=None, help="folder of entries (default: the shipped ones)")
    target = r.add_mutually_exclusive_group()
    target.add_argument("--out", default=None, help="write the Markdown README to this file")
    target.add_argument("--readme", action="store_true",
                        help="rewrite the shipped leaderboard/README.md (maintainers, after an entry is merged)")
    r.add_argument("--html", default=None, metavar="DIR", help="write the static site into this folder")
    r.add_argument("--overwrite", action="store_true", help="replace an existing --html folder")
    r.add_argument("--challenge", default=None, metavar="COMPARE_JSON",
                   help="a `gridhvac compare --challenge` run (its folder or compare.json): adds each "
                        "agent's verdict and the challenge figure to the --html site")
    r.set_defaults(func=_render)

    s = lsub.add_parser("schema", help="print, check or rewrite the entry JSON Schema",
                        description="The JSON Schema of an entry, generated from the suite's "
                                    "constants. Prints it; --check compares it with the shipped "
                                    "leaderboard/schema.json; --write rewrites that file.")
    mode = s.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="rewrite the shipped schema.json")
    mode.add_argument("--check", action="store_true", help="exit 1 if the shipped schema.json is stale")
    s.set_defaults(func=_schema)
