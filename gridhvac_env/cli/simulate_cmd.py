"""`gridhvac simulate`: run one episode of a registered env under an agent, write its metrics,
time series and the paper's figures (atomically, into a folder no other run holds)."""

from __future__ import annotations

import argparse
from pathlib import Path

from gridhvac_env.agents.registry import BUILTIN_AGENTS
from gridhvac_env.rewards import DEFAULT_REWARD, REWARDS
from gridhvac_env.scenarios import DEFAULT_ENV_ID, ENV_IDS, MAKEABLE_ENV_IDS, get_variant

TIMESERIES_FORMATS = ("csv", "parquet")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate one day under a controller; write metrics, time series, figures",
        description=(
            "Run one episode (a day, 1440 one-minute steps) of a GridHVAC environment under a "
            "controller and write OUT/metrics.json (the episode metrics), OUT/run.json (the "
            "configuration and wall time), OUT/timeseries.csv (per-minute voltages, loads, PV, "
            "taps, switching homes per load, sampled homes) and the paper's figures as PNG: bus "
            "voltages with the ANSI limits, VFI per bus, tap changes per regulator, net energy "
            "per residential bus and the panel of the feeder's largest residential load. Every argument is checked before OUT is "
            "touched; the files are written into a temporary folder beside OUT and renamed into "
            "place, so OUT holds one whole run or nothing; an existing OUT needs --overwrite and "
            "a folder another run is writing is refused. With no arguments: the no-sync "
            f"scenario ({DEFAULT_ENV_ID}) under deadband thermostats on 07-15."
        ),
    )
    p.add_argument("--env", default=DEFAULT_ENV_ID, choices=MAKEABLE_ENV_IDS, metavar="ENV_ID",
                   help=f"registered env id: {', '.join(ENV_IDS)}; the out-of-date v0 ids "
                        f"({', '.join(i for i in MAKEABLE_ENV_IDS if i not in ENV_IDS)}) give "
                        f"v0's metrics (default: {DEFAULT_ENV_ID})")
    p.add_argument("--agent", default="deadband",
                   help=f"controller: a built-in one ({', '.join(BUILTIN_AGENTS)}; deadband when "
                        "omitted) or 'package.module:Class'")
    p.add_argument("--out", default=None,
                   help="output folder (default: runs/<scenario>[-individual]-<agent>)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--seed", type=int, default=0, help="reset seed: initial home states (default: 0)")
    p.add_argument("--day", default=None, help="day 'MM-DD' (default: the paper's day, 07-15)")
    p.add_argument("--home-seed", type=int, default=None,
                   help="seed of the home population (default: the scenario's)")
    p.add_argument("--reward", default=DEFAULT_REWARD,
                   help=f"reward function: {', '.join(REWARDS)} (default: {DEFAULT_REWARD})")
    p.add_argument("--start-minute", type=int, default=0, help="first minute of day simulated (default: 0)")
    p.add_argument("--episode-minutes", type=int, default=None,
                   help="minutes to simulate (default: to midnight)")
    p.add_argument("--timeseries-format", choices=TIMESERIES_FORMATS, default="csv",
                   help="time-series file format (default: csv; parquet needs pyarrow)")
    p.add_argument("--all-homes", action="store_true",
                   help="time series with every home's temperature (default: one per load)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=simulate_from_args)


def default_out_dir(env_id: str, agent: str) -> Path:
    """runs/<scenario>[-individual]-<agent> (agent specs 'mod:Class' keep the class name)."""
    v = get_variant(env_id)
    layout = "" if v.layout == "paper" else f"-{v.layout}"
    name = agent.rsplit(":", 1)[-1].lower()
    return Path("runs") / f"{v.scenario}{layout}-{name}"


def check_args(args: argparse.Namespace):
    """Validate every input before anything is created; returns the evaluation cell."""
    from gridhvac_env.agents.registry import resolve_agent_class
    from gridhvac_env.core import check_episode_window
    from gridhvac_env.days import DEFAULT_DAY, parse_day
    from gridhvac_env.evaluation import Cell
    from gridhvac_env.rewards import resolve_reward

    get_variant(args.env)
    resolve_agent_class(args.agent)
    day = DEFAULT_DAY if args.day is None else args.day
    parse_day(day)
    resolve_reward(args.reward)
    check_episode_window(args.start_minute, args.episode_minutes)
    if args.timeseries_format == "parquet":
        import importlib.util

        if importlib.util.find_spec("pyarrow") is None:
            raise ValueError("--timeseries-format parquet needs pyarrow (pip install pyarrow)")
    return Cell(args.env, day, args.home_seed, args.seed, reward=args.reward,
                start_minute=args.start_minute, episode_minutes=args.episode_minutes)


def simulate_from_args(args: argparse.Namespace) -> int:
    """Run `gridhvac simulate` from parsed arguments; returns the exit code."""
    from gridhvac_env.evaluation import run_cell
    from gridhvac_env.outputs import OutputClaim, json_text
    from gridhvac_env.plots import save_figures
    from gridhvac_env.provenance import library_versions

    cell = check_args(args)
    out = Path(args.out) if args.out else default_out_dir(args.env, args.agent)
    claim = OutputClaim(out, overwrite=args.overwrite).claim()       # refused before the run
    try:
        result = run_cell(args.agent, cell, progress=not args.no_progress, keep_timeseries=True,
                          timeseries_homes="all" if args.all_homes else "sample")
        metrics, ts = result["metrics"], result["timeseries"]
        facts = dict(result["run"])
        run = {"env": facts.pop("env_id"), **facts, "wall_seconds": round(result["wall_time_s"], 3),
               "versions": library_versions(), "timeseries_attrs": ts.attrs}
        names = ["metrics.json", "run.json", f"timeseries.{args.timeseries_format}"]
        with claim as tmp:
            (tmp / "metrics.json").write_text(json_text(metrics))
            if args.timeseries_format == "csv":
                ts.to_csv(tmp / names[2], float_format="%.6g")
            else:
                ts.to_parquet(tmp / names[2])
            if not args.no_plots:
                names += [p.name for p in save_figures(ts, metrics, tmp)]
            (tmp / "run.json").write_text(json_text(run))
    except BaseException:
        claim.abort()
        raise
    files = {Path(n).stem: str(out / n) for n in names}
    print(json_text({"out": str(out), "files": files, "wall_seconds": run["wall_seconds"],
                     "metrics": metrics}).rstrip("\n"))
    return 0
