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
    print_json({"written": str(out), "name": entry["name"], "track": entry["track"], "score": entry["score"],
                "headline": entry["headline"], "wall_time_s": entry["wall_time_s"],
                "metrics_hash": entry["metrics_hash"]})
    return 0


def _verify(args: argparse.Namespace) -> int:
    from gridhvac_env.cli.runner_args import runner_from_args
    from gridhvac_env.leaderboard.verify import verify_entry

    paths = args.entries
    if not paths:
        from gridhvac_env.leaderboard.render import entries_dir

        paths = sorted(str(p) for p in entries_dir().glob("*.json"))
    runner = runner_from_args(args, progress=not args.quiet)
    rejected, missing = [], []
    for path in paths:
        report = verify_entry(path, agent=args.agent, progress=not args.quiet,
                              trust_entry_agent=args.trust_entry_agent, runner=runner)
        if report.ok:
            probed = (f" (autonomy probe seeds {report.probe_seeds[0]}, recorded, and {report.probe_seeds[1]}, "
                      "fresh)" if report.probe_seeds else "")
            print(f"OK {path}: {report.cells_checked} cells re-run with agent {report.agent!r}, "
                  f"every metric and field matches{probed}", flush=True)
            continue
        (missing if report.missing_file else rejected).append(path)
        print(f"REJECTED {path}: {report.problems[0]}", flush=True)
        for problem in report.problems[1:]:
            print(f"  - {problem}", flush=True)
    if missing:
        raise FileNotFoundError(2, "No such entry file", ", ".join(missing))
    if rejected:
        print(f"gridhvac: {len(rejected)} of {len(paths)} entries rejected: {', '.join(rejected)}",
              file=sys.stderr)
        return 1
    return 0


def _render(args: argparse.Namespace) -> int:
    from gridhvac_env.leaderboard.render import render

    print(f"wrote {render(out=args.out, folder=args.entries)}")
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
    from gridhvac_env.cli.runner_args import add_runner_arguments

    add_runner_arguments(e)
    e.set_defaults(func=_evaluate)

    v = lsub.add_parser(
        "verify", formatter_class=fmt, help="check every field of entries and re-run them",
        description="Check each entry (file size, encoding and nesting, JSON Schema, suite block, "
                    "cells, metrics hash, score, headline, package version, wall times), run an "
                    "autonomous agent's autonomy probe (the entry's recorded seed and a fresh one) "
                    "and re-run every cell, agent and base case, comparing every metric. Prints one OK or "
                    "REJECTED line per entry and goes on with the next; exit 0 if all are OK, 1 "
                    "if any is rejected, 2 if a file does not exist. An entry naming "
                    "'module:Class' is re-run only with --agent or --trust-entry-agent: that "
                    "runs its code (see leaderboard/README.md on sandboxing).")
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

    r = lsub.add_parser("render", formatter_class=fmt, help="write leaderboard/README.md",
                        description="Rank the controllers of leaderboard/entries per track "
                                    "(autonomous, coordinated) by the lower of their scores vs "
                                    "deadband and vs dithered, list oracles and partial entries "
                                    "apart, and write the README with the submission guide "
                                    "(entries must pass verify's static checks).")
    r.add_argument("--entries", default=None, help="folder of entries (default: the shipped ones)")
    r.add_argument("--out", default=None, help="README path (default: leaderboard/README.md)")
    r.set_defaults(func=_render)

    s = lsub.add_parser("schema", help="print, check or rewrite the entry JSON Schema",
                        description="The JSON Schema of an entry, generated from the suite's "
                                    "constants. Prints it; --check compares it with the shipped "
                                    "leaderboard/schema.json; --write rewrites that file.")
    mode = s.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="rewrite the shipped schema.json")
    mode.add_argument("--check", action="store_true", help="exit 1 if the shipped schema.json is stale")
    s.set_defaults(func=_schema)
