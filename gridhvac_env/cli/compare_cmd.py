"""`gridhvac compare`: the paper's comparison (agents vs the deadband base case), regenerated."""

from __future__ import annotations

import argparse
import json
import sys
import time

DEFAULT_AGENTS = ("deadband", "dpc", "ppo", "mpc")
FAST_AGENTS = ("deadband", "dpc", "ppo")


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from gridhvac_env.baselines.compare import BASE_AGENT, SCENARIO_IDS, aggregate, format_table, run_one
    from gridhvac_env.cli._common import ensure_dir, to_jsonable
    from gridhvac_env.days import EVALUATION_DAYS, parse_day

    if args.fast:
        agents = list(args.agents or FAST_AGENTS)
        days = [EVALUATION_DAYS[0]]
        layout = "paper"
    else:
        agents = list(args.agents or DEFAULT_AGENTS)
        layout = args.layout
        if args.day:
            days = list(args.day)
            for d in days:
                parse_day(d)
        else:
            if not 1 <= args.days <= len(EVALUATION_DAYS):
                raise ValueError(f"--days must be 1..{len(EVALUATION_DAYS)}, got {args.days}")
            days = list(EVALUATION_DAYS[: args.days])
    if BASE_AGENT not in agents:
        agents.insert(0, BASE_AGENT)
    env_ids = SCENARIO_IDS[layout]
    out = ensure_dir(args.out)
    per_day: dict = {e: {} for e in env_ids}
    first_day: dict = {e: {} for e in env_ids}
    skipped: dict[str, str] = {}
    t0 = time.perf_counter()
    jobs = [(e, a, d) for e in env_ids for a in agents for d in days]
    with tqdm(jobs, desc="compare", unit="day", disable=args.quiet) as bar:
        for env_id, agent, day in bar:
            if agent in skipped:
                continue
            bar.set_postfix_str(f"{agent} {env_id} {day}")
            try:
                run = run_one(agent, env_id, day, seed=args.seed, progress=not args.quiet,
                              keep_timeseries=(day == days[0]), episode_minutes=args.minutes)
            except ValueError as exc:  # e.g. weights of an agent not shipped
                if agent == BASE_AGENT:
                    raise
                skipped[agent] = str(exc)
                print(f"compare: skipping agent {agent!r}: {exc}", file=sys.stderr)
                continue
            if "timeseries" in run:
                first_day[env_id][agent] = {"metrics": run["metrics"], "timeseries": run.pop("timeseries")}
            per_day[env_id].setdefault(agent, {})[day] = run
    result = aggregate(per_day)
    result["config"] = {"agents": [a for a in agents if a not in skipped], "skipped": skipped,
                        "days": days, "layout": layout, "seed": args.seed, "fast": bool(args.fast),
                        "episode_minutes": args.minutes,
                        "wall_time_s": round(time.perf_counter() - t0, 1)}
    (out / "compare.json").write_text(json.dumps(to_jsonable(result), indent=1) + "\n")
    print(format_table(result, len(days)))
    if not args.no_figures:
        from gridhvac_env.baselines.figures import save_comparison_figures

        paths = save_comparison_figures(first_day, out / "figures", base_agent=BASE_AGENT)
        print(f"\nwrote {out / 'compare.json'} and {len(paths)} figures in {out / 'figures'}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        help="the paper's comparison table and figures: agents vs the deadband base case",
        description=(
            "Run agents x scenarios (GridHVAC-NoSync-v0, GridHVAC-Sync-v0) x evaluation days "
            "and print the paper's comparison against the deadband base case: net energy "
            "from the grid, self-consumption, VFI, tap changes (% change), ANSI violation "
            "events/minutes, worst over/under-voltage, comfort violation (°C·h per home), HVAC "
            "energy and wall time per simulated day, next to the paper's published changes. "
            "Writes OUT/compare.json ({scenario_id: {agent: {metric: mean}}} plus per_day, "
            "spread_over_days, change_vs_base, paper_reference) and OUT/figures/*.png. "
            "--fast: one day, paper layout, no MPC oracle (a few minutes)."),
    )
    p.add_argument("--agents", nargs="+", default=None,
                   help=f"agents (built-in or module:Class); default {' '.join(DEFAULT_AGENTS)} "
                        f"({' '.join(FAST_AGENTS)} with --fast); deadband is always added")
    p.add_argument("--days", type=int, default=1,
                   help="first N held-out evaluation days (gridhvac_env.days.EVALUATION_DAYS; "
                        "1 = the paper's July day)")
    p.add_argument("--day", nargs="+", default=None, help="explicit days 'MM-DD' (overrides --days)")
    p.add_argument("--layout", default="paper", choices=("paper", "individual"))
    p.add_argument("--seed", type=int, default=0, help="reset seed of every episode")
    p.add_argument("--fast", action="store_true", help="one day, paper layout, no MPC")
    p.add_argument("--minutes", type=int, default=None,
                   help="simulate only the first M minutes of each day (smoke tests; the "
                        "comparison needs whole days)")
    p.add_argument("--out", default="runs/compare", help="output folder")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)
