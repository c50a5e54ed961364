"""`gridhvac helics run`: one episode as a HELICS federation (a feeder federate and a homes
federate in their own processes), checked against the in-process env on the same day and seeds.

Needs the ``helics`` extra; ``helics`` is imported only when the command runs.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from gridhvac_env.rewards import DEFAULT_REWARD
from gridhvac_env.scenarios import DEFAULT_ENV_ID, MAKEABLE_ENV_IDS

DEFAULT_STALL_TIMEOUT_S = 60.0
"""--stall-timeout-s default (gridhvac_env.cosim.run.DEFAULT_STALL_TIMEOUT_S)."""
DEFAULT_STARTUP_TIMEOUT_S = 300.0
"""--startup-timeout-s default (gridhvac_env.cosim.run.DEFAULT_STARTUP_TIMEOUT_S)."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("helics", help="run an episode as a HELICS co-simulation (feeder and homes federates)",
                       description="HELICS co-simulation of the feeder and the homes (docs/helics.md).")
    hsub = p.add_subparsers(dest="helics_command", metavar="COMMAND")
    r = hsub.add_parser(
        "run", help="one episode as two federates; compare with the in-process env",
        description=(
            "Start helics_broker (from the helics wheel, 127.0.0.1 only), a feeder federate (the "
            "env's OpenDSS feeder) and a homes federate (the env's homes, weather and the agent) "
            "in their own processes, in one-minute lockstep; write OUT/metrics.json, OUT/run.json "
            "and OUT/timeseries.csv as `gridhvac simulate` does; then run the in-process env on "
            "the same day and seeds and report whether the metrics are equal (integers exactly, "
            "floats within 1e-9 relative). A federate that dies ends the run at once (within a "
            "second), one that sends nothing for --stall-timeout-s seconds (or has not started "
            "within --startup-timeout-s) ends it then: one line naming it, exit 1, OUT not written."))
    r.add_argument("--env", default=DEFAULT_ENV_ID, choices=MAKEABLE_ENV_IDS, metavar="ENV_ID",
                   help=f"registered env id (default: {DEFAULT_ENV_ID})")
    r.add_argument("--agent", default="deadband", help="controller (as simulate's --agent)")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    r.add_argument("--seed", type=int, default=0, help="reset seed (default: 0)")
    r.add_argument("--day", default=None, help="day 'MM-DD' (default: 07-15)")
    r.add_argument("--home-seed", type=int, default=None, help="home population seed (default: the scenario's)")
    r.add_argument("--reward", default=DEFAULT_REWARD, help=f"reward function (default: {DEFAULT_REWARD})")
    r.add_argument("--start-minute", type=int, default=0, help="first minute of day (default: 0)")
    r.add_argument("--episode-minutes", type=int, default=None, help="minutes to simulate (default: to midnight)")
    r.add_argument("--stall-timeout-s", type=float, default=DEFAULT_STALL_TIMEOUT_S,
                   help="a federate silent this long (s) between two exchanges ends the run")
    r.add_argument("--startup-timeout-s", type=float, default=DEFAULT_STARTUP_TIMEOUT_S,
                   help="a federate without its first exchange this long (s) after its start ends the run")
    r.add_argument("--no-compare", action="store_true", help="skip the in-process run")
    r.add_argument("--json", action="store_true", help="print the comparison as JSON")
    r.set_defaults(func=helics_run_from_args, timeseries_format=None)
    p.set_defaults(func=lambda args: p.parse_args(["--help"]))


def helics_run_from_args(args: argparse.Namespace) -> int:
    """Run `gridhvac helics run`; returns the exit code (1: a federate failed)."""
    import json
    import sys

    from gridhvac_env.cli.simulate_cmd import check_args
    from gridhvac_env.cosim.run import FederateFailed, broker_executable, compare_metrics, run_federation
    from gridhvac_env.evaluation import run_cell
    from gridhvac_env.evaluation.outputs import OutputClaim, json_text
    from gridhvac_env.provenance import library_versions

    for flag in ("stall_timeout_s", "startup_timeout_s"):
        if not getattr(args, flag) > 0:
            raise ValueError(f"--{flag.replace('_', '-')} must be > 0, got {getattr(args, flag)}")
    cell = check_args(args)
    broker_executable()                          # the extra, before OUT is touched
    import helics

    out = Path(args.out)
    claim = OutputClaim(out, overwrite=args.overwrite).claim()
    config = {"env_id": cell.env_id, "make_kwargs": cell.make_kwargs(), "agent": args.agent,
              "seed": cell.seed, "timeseries_homes": "sample"}
    try:
        with claim as tmp:
            fed = run_federation(config, tmp, stall_timeout_s=args.stall_timeout_s,
                                 startup_timeout_s=args.startup_timeout_s)
            result = json.loads((tmp / "result.json").read_text())
            (tmp / "result.json").unlink()
            metrics = json.loads((tmp / "metrics.json").read_text())
            report = {"wall_s": round(fed["wall_s"], 3),
                      "episode_wall_s": round(result["wall_time_s"], 3)}
            if not args.no_compare:
                t0 = time.perf_counter()
                ref = run_cell(args.agent, cell)
                ref_metrics = json.loads(json_text(ref["metrics"]))     # as written to JSON
                equal, max_diff, differing = compare_metrics(metrics, ref_metrics)
                report = {"metrics_equal_in_process": equal, "max_abs_diff": max_diff, **report,
                          "in_process_wall_s": round(ref["wall_time_s"], 3),
                          "in_process_total_s": round(time.perf_counter() - t0, 3)}
                minutes = result["episode_minutes"]
                report["overhead_ms_per_minute"] = round(
                    1000 * (result["wall_time_s"] - ref["wall_time_s"]) / minutes, 3)
                if differing:
                    report["differing"] = differing[:20]
            run = {"env": cell.env_id, "agent": args.agent, "day": result["day"],
                   "home_seed": result["home_seed"], "seed": cell.seed, "reward": cell.reward,
                   "start_minute": result["start_minute"], "episode_minutes": result["episode_minutes"],
                   "n_agents": result["n_agents"], "wall_seconds": round(result["wall_time_s"], 3),
                   "versions": {**library_versions(), "helics": helics.helicsGetVersion()},
                   "helics": {**report, "broker_port": fed["broker_port"], "exchanges": fed["exchanges"],
                              "federates": ["feeder", "homes"]},
                   "timeseries_attrs": result["timeseries_attrs"]}
            (tmp / "run.json").write_text(json_text(run))
    except FederateFailed as exc:           # the claim's exit removed the partial folder
        print(f"gridhvac: error: {exc}", file=sys.stderr)
        return 1
    except BaseException:
        claim.abort()
        raise
    if args.json:
        print(json_text(report).rstrip("\n"))
    else:
        print(f"helics run of {args.agent} on {cell.env_id}: {run['episode_minutes']} minutes, "
              f"{report['wall_s']:.1f} s; wrote {out}/: metrics.json, run.json, timeseries.csv")
        if "metrics_equal_in_process" in report:
            print(f"metrics equal to the in-process env: {report['metrics_equal_in_process']} "
                  f"(max |diff| {report['max_abs_diff']:.3g}; in-process {report['in_process_wall_s']:.1f} s)")
    return 0
