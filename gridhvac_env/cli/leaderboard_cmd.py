"""`gridhvac leaderboard evaluate|verify|render`: verified, versioned leaderboard entries."""

from __future__ import annotations

import argparse
import sys


def _evaluate(args: argparse.Namespace) -> int:
    from gridhvac_env.cli._common import print_json
    from gridhvac_env.cli.runner_args import runner_from_args
    from gridhvac_env.leaderboard.evaluate import evaluate_to_file

    tracks = tuple(args.track) if args.track else ("paper", "individual")
    out = args.out or f"results/{args.name or args.agent}.json"
    runner = runner_from_args(args, progress=not args.quiet)
    entry = evaluate_to_file(args.agent, out, name=args.name, tracks=tracks, overwrite=args.overwrite,
                             progress=not args.quiet, runner=runner)
    print_json({"written": str(out), "name": entry["name"], "score": entry["score"],
                "headline": entry["headline"], "wall_time_s": entry["wall_time_s"],
                "metrics_hash": entry["metrics_hash"]})
    return 0


def _verify(args: argparse.Namespace) -> int:
    from gridhvac_env.leaderboard.verify import verify_entry

    paths = args.entries
    if not paths:
        from gridhvac_env.leaderboard.render import entries_dir

        paths = sorted(str(p) for p in entries_dir().glob("*.json"))
    status = 0
    for path in paths:
        report = verify_entry(path, agent=args.agent, progress=not args.quiet)
        if report.ok:
            print(f"OK {path}: {report.cells_checked} cells re-run, every metric matches")
        else:
            status = 1
            print(f"REJECTED {path}:", file=sys.stderr)
            for problem in report.problems:
                print(f"  - {problem}", file=sys.stderr)
    return status


def _render(args: argparse.Namespace) -> int:
    from gridhvac_env.leaderboard.render import render

    try:
        path = render(out=args.out, folder=args.entries)
    except ValueError as exc:
        print(f"render failed: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {path}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("leaderboard", help="evaluate, verify and render leaderboard entries",
                       description="The GridHVAC leaderboard: a fixed suite (both scenarios, "
                                   "held-out days, fixed seeds, paper + individual tracks), "
                                   "entries verified by re-running them.")
    lsub = p.add_subparsers(dest="leaderboard_cmd", metavar="ACTION", required=True)
    fmt = argparse.ArgumentDefaultsHelpFormatter

    e = lsub.add_parser("evaluate", formatter_class=fmt, help="run the suite for an agent, write its entry",
                        description="Run the fixed suite for AGENT (and the deadband base case on "
                                    "every cell) and write a versioned entry JSON with metrics, "
                                    "score, wall time and a metrics hash.")
    e.add_argument("agent", nargs="?", default="deadband",
                   help="deadband, dpc, ppo, mpc, or 'package.module:Class'")
    e.add_argument("--name", default=None, help="entry name (default: the agent spec)")
    e.add_argument("--out", default=None, help="entry path (default: results/NAME.json)")
    e.add_argument("--overwrite", action="store_true", help="replace an existing entry file")
    e.add_argument("--track", action="append", choices=("paper", "individual"),
                   help="track(s) to run (repeatable; default: both)")
    e.add_argument("--quiet", action="store_true", help="no progress bars")
    from gridhvac_env.cli.runner_args import add_runner_arguments

    add_runner_arguments(e)
    e.set_defaults(func=_evaluate)

    v = lsub.add_parser("verify", formatter_class=fmt, help="re-run entries and reject mismatches",
                        description="Check each entry's schema (field named on error), hash and "
                                    "suite, re-run every cell and compare every metric; exit 1 "
                                    "naming what differs.")
    v.add_argument("entries", nargs="*", help="entry JSON file(s); none given = every shipped entry", default=None)
    v.add_argument("--agent", default=None, help="agent spec to re-run (default: the entry's 'agent')")
    v.add_argument("--quiet", action="store_true", help="no progress bars")
    v.set_defaults(func=_verify)

    r = lsub.add_parser("render", formatter_class=fmt, help="write leaderboard/README.md",
                        description="Rank the entries of leaderboard/entries by paper-track score "
                                    "and write the README with the submission guide.")
    r.add_argument("--entries", default=None, help="folder of entries (default: the shipped ones)")
    r.add_argument("--out", default=None, help="README path (default: leaderboard/README.md)")
    r.set_defaults(func=_render)
