"""`gridhvac simulate`: run one episode of a registered env under an agent, write its metrics,
time series and the paper's figures (atomically, into a folder no other run holds)."""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gridhvac_env.agents.registry import BUILTIN_AGENTS
from gridhvac_env.rewards import DEFAULT_REWARD, REWARDS
from gridhvac_env.scenarios import DEFAULT_ENV_ID, ENV_IDS, MAKEABLE_ENV_IDS, get_variant

TIMESERIES_FORMATS = ("csv", "parquet")
"""Time-series files simulate can write (``--timeseries-format``); by default CSV, and parquet
too when pyarrow is importable."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate one day under a controller; write metrics, time series, figures",
        description=(
            "Run one episode (a day, 1440 one-minute steps) of a GridHVAC environment under a "
            "controller and write OUT/metrics.json (the episode metrics), OUT/run.json (the "
            "configuration, wall time and the time series' attrs), OUT/timeseries.csv and, when "
            "pyarrow is importable, OUT/timeseries.parquet (per-minute voltages, loads, PV, "
            "taps, switching homes per load, sampled homes; every value at full precision, so "
            "metrics.json recomputes from them, every key bit for bit with --all-homes: "
            "gridhvac_env.envs.episode.read_timeseries and metrics_of_timeseries) and the "
            "paper's figures as PNG: the band of customer-node "
            "voltages with the ANSI limits and the worst buses, VFI per bus, tap changes per "
            "regulator, net energy per residential bus and the panel of the feeder's largest "
            "residential load. Prints a short summary (--json: the full JSON with the metrics). "
            "Every argument is checked before OUT is "
            "touched; the files are written into a temporary folder beside OUT and renamed into "
            "place, so OUT holds one whole run or nothing (also when the disk fills up); an "
            "existing OUT needs --overwrite and "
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
    p.add_argument("--timeseries-format", choices=TIMESERIES_FORMATS, default=None,
                   help="write only this time-series file (default: csv, and parquet too when "
                        "pyarrow is importable; parquet needs pyarrow)")
    p.add_argument("--all-homes", action="store_true",
                   help="time series with every home's temperature, AC state and HVAC power (default: "
                        "one home per load), so that the comfort and HVAC metrics recompute exactly")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true",
                   help="print the full JSON (output files, wall time, metrics) instead of the summary")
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
    from gridhvac_env.days import DEFAULT_DAY, parse_day
    from gridhvac_env.evaluation import Cell
    from gridhvac_env.rewards import resolve_reward
    from gridhvac_env.sim.core import check_episode_window

    get_variant(args.env)
    resolve_agent_class(args.agent)
    day = DEFAULT_DAY if args.day is None else args.day
    parse_day(day)
    resolve_reward(args.reward)
    check_episode_window(args.start_minute, args.episode_minutes)
    if args.timeseries_format == "parquet":
        from gridhvac_env.envs.episode import parquet_available

        if not parquet_available():
            raise ValueError("--timeseries-format parquet needs pyarrow (pip install pyarrow)")
    return Cell(args.env, day, args.home_seed, args.seed, reward=args.reward,
                start_minute=args.start_minute, episode_minutes=args.episode_minutes)


def timeseries_formats(choice: str | None) -> list[str]:
    """The time-series files to write: `choice`, or csv plus parquet when pyarrow is importable."""
    from gridhvac_env.envs.episode import parquet_available

    if choice is not None:
        return [choice]
    return ["csv", "parquet"] if parquet_available() else ["csv"]


def simulate_from_args(args: argparse.Namespace) -> int:
    """Run `gridhvac simulate` from parsed arguments; returns the exit code."""
    from gridhvac_env.envs.episode import write_timeseries
    from gridhvac_env.evaluation import run_cell
    from gridhvac_env.evaluation.outputs import OutputClaim, json_text
    from gridhvac_env.evaluation.plots import save_figures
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
        names = ["metrics.json", "run.json"]
        names += [f"timeseries.{kind}" for kind in timeseries_formats(args.timeseries_format)]
        with claim as tmp:
            (tmp / "metrics.json").write_text(json_text(metrics))
            for name in names[2:]:
                write_timeseries(ts, tmp / name)
            if not args.no_plots:
                names += [p.name for p in save_figures(ts, metrics, tmp, run=run)]
            (tmp / "run.json").write_text(json_text(run))
    except BaseException:
        claim.abort()
        raise
    if args.json:
        files = {}                  # by stem, as before; a second time series by stem_suffix
        for n in names:
            key = Path(n).stem if Path(n).stem not in files else n.replace(".", "_")
            files[key] = str(out / n)
        print(json_text({"out": str(out), "files": files, "wall_seconds": run["wall_seconds"],
                         "metrics": metrics}).rstrip("\n"))
    else:
        print("\n".join(summary_lines(run, metrics, out, names)))
    return 0


def summary_lines(run: Mapping[str, Any], metrics: Mapping[str, Any], out: Path,
                  files: list[str]) -> list[str]:
    """The short human summary simulate prints (12 lines): the run's identity, the
    headline metrics and where the files are."""
    v, syn = metrics["violations"], metrics["synchrony"]
    end = run["start_minute"] + run["episode_minutes"] - 1
    taps = metrics["tap_changes_by_regulator"]
    busiest = ", ".join(f"{r} {n}" for r, n in sorted(taps.items(), key=lambda kv: -kv[1])[:3] if n)
    share = metrics["vfi_tap_minutes_share"]
    figures = [f for f in files if f.endswith(".png")]
    data = [f for f in files if not f.endswith(".png")]
    lines = [
        f"{run['agent']} on {run['env']}, day {run['day']}, home seed {run['home_seed']}, "
        f"reset seed {run['seed']}, reward {run['reward']}",
        f"  minutes {run['start_minute']}-{end} ({metrics['steps']} steps), {run['n_agents']} "
        f"agents (home instances), {run['wall_seconds']:.1f} s",
        f"ANSI node events     {v['count']}: over {v['over']['count']}, under {v['under']['count']} "
        f"({v['minutes']:.0f} node-minutes; V {_num(v['min_pu'], '.4f')}-{_num(v['max_pu'], '.4f')} p.u.)",
        f"ANSI bus events      over {v['bus_level']['over_count']}, under {v['bus_level']['under_count']}",
        f"VFI mean             {_num(metrics['vfi_mean'], '.3e')} p.u./min "
        f"({_num(None if share is None else 100 * share, '.1f')} % in tap minutes)",
        f"tap changes          {metrics['tap_changes_total']}" + (f" ({busiest})" if busiest else ""),
        f"net energy           {_num(metrics['net_energy_kwh'], ',.1f')} kWh "
        f"(PV exported {_num(metrics['pv_exported_kwh'], ',.1f')} kWh)",
        f"comfort              hot {_num(metrics['comfort_hot_deg_h'], '.3f')} °C·h, "
        f"cold {_num(metrics['comfort_cold_deg_h'], '.3f')} °C·h per home",
        f"HVAC energy          {_num(metrics['hvac_energy_kwh'], ',.1f')} kWh",
        f"switching            max share {_num(syn['max_fraction_switching'], '.2f')}, "
        f"{syn['minutes_with_25pct_switching']} load-minutes with >= 25 % switching",
        f"wrote {out}/: {', '.join(data)}" + (f" and {len(figures)} figures" if figures else ""),
        "(--json prints every metric; metrics.json has them)",
    ]
    return lines


def _num(x: Any, spec: str) -> str:
    """`x` formatted with `spec`, or "n/a" for None / NaN (JSON null)."""
    if x is None or (isinstance(x, float) and x != x):
        return "n/a"
    return format(x, spec)
