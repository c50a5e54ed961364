"""`gridhvac homes day`: one July day of every home under the deadband thermostat, with PV.

No feeder solve: homes, weather, PV and base load only (the homes area's end-to-end check).
Prints a JSON summary and writes a PNG of one home's indoor temperature, AC power and its
bus's PV.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gridhvac_env.cli._common import ensure_dir, print_json
from gridhvac_env.days import ALL_DAYS, DEFAULT_DAY
from gridhvac_env.homes import LAYOUTS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("homes", help="homes, weather and PV without the feeder",
                       description="Simulate the homes of the feeder's residential loads (no grid).")
    hsub = p.add_subparsers(dest="homes_command", metavar="COMMAND", required=True)
    q = hsub.add_parser(
        "day", help="one day of all homes under the deadband thermostat, with PV",
        description=("Simulate one day (default: the paper's July day, 17-32 °C) of every home "
                     "under its deadband thermostat (randomized setpoints, 5-minute compressor "
                     "lockout), with TMY3 weather, 1-minute variable clouds and pvlib PV. "
                     "Prints per-load peak and energy, PV energy, duty cycle and temperature "
                     "ranges, and writes a PNG of one home."),
    )
    q.add_argument("--layout", choices=LAYOUTS, default="individual",
                   help="paper: 66 scaled building models (Table IV); individual: all 477 homes (default)")
    q.add_argument("--day", default=DEFAULT_DAY, choices=ALL_DAYS, metavar="MM-DD",
                   help=f"TMY3 day, 07-01..08-31 (default {DEFAULT_DAY})")
    q.add_argument("--scenario", choices=("nosync", "sync"), default="nosync",
                   help="PV offsets on S844/S890 (default nosync)")
    q.add_argument("--seed", type=int, default=0, help="seed of homes, clouds and base load (default 0)")
    q.add_argument("--home", default=None, help="agent id to plot (default: the first home on S890)")
    q.add_argument("--out", default="out/homes", help="folder for the PNG (default out/homes)")
    q.add_argument("--json", action="store_true", help="print only the JSON summary")
    q.set_defaults(func=run_day)


def run_day(args: argparse.Namespace) -> int:
    """Simulate the day, print the summary, write the plot; returns 0."""
    from gridhvac_env.feeder import load_feeder_tables
    from gridhvac_env.homes import make_population
    from gridhvac_env.homes_day import simulate_homes_day
    from gridhvac_env.pv import pv_systems_kw
    from gridhvac_env.scenarios import get_scenario
    from gridhvac_env.weather import day_weather

    tables = load_feeder_tables()
    pop = make_population(args.layout, tables.load_names, tables.n_models, tables.scaling, args.seed)
    wx = day_weather(args.day, seed=args.seed)
    trace = simulate_homes_day(pop, wx, seed=args.seed, progress=not args.json)
    pv_kw = pv_systems_kw(tables.pv_kw_rated, get_scenario(args.scenario).pv_offsets(tables.pv_names),
                          weather=wx)[: trace.hvac_kw.shape[0]]
    n_loads = len(tables.load_names)
    onehot = np.zeros((pop.n, n_loads))
    onehot[np.arange(pop.n), pop.load_index] = pop.weight
    load_kw = (trace.hvac_kw + trace.baseload_kw) @ onehot                 # (T, n_loads)
    pv_load_kw = pv_kw @ np.eye(n_loads)[tables.pv_load_index]             # (T, n_loads)
    names = tables.load_names
    home = args.home or next(n for n, i in zip(pop.names, pop.load_index) if names[i] == "S890")
    if home not in pop.names:
        raise ValueError(f"unknown home {home!r}; e.g. {pop.names[0]!r}")
    plot = _plot_home(Path(ensure_dir(args.out)) / f"homes_day_{args.layout}_{args.day}.png",
                      trace, pop.names.index(home), home, pv_load_kw[:, pop.load_index[pop.names.index(home)]])
    summary = {
        "layout": args.layout, "day": args.day, "scenario": args.scenario, "seed": args.seed,
        "n_homes": pop.n,
        "homes_represented": float(pop.weight.sum()),
        "bus_peak_kw": dict(zip(names, load_kw.max(axis=0).round(2))),
        "bus_energy_kwh": dict(zip(names, (load_kw.sum(axis=0) / 60.0).round(2))),
        "hvac_energy_kwh": float((trace.hvac_kw @ pop.weight).sum() / 60.0),
        "pv_energy_kwh": float(pv_kw.sum() / 60.0),
        "pv_energy_kwh_by_bus": dict(zip(names, (pv_load_kw.sum(axis=0) / 60.0).round(2))),
        "hvac_duty_cycle_mean": float(np.average(trace.ac_on.mean(axis=0), weights=pop.weight)),
        "indoor_temp_c_min": float(trace.t_air_c.min()),
        "indoor_temp_c_max": float(trace.t_air_c.max()),
        "outdoor_temp_c_min": float(trace.t_out_c.min()),
        "outdoor_temp_c_max": float(trace.t_out_c.max()),
        "plot": str(plot),
    }
    print_json(summary)
    return 0


def _plot_home(path: Path, trace, i: int, name: str, bus_pv_kw: np.ndarray) -> Path:
    from matplotlib.figure import Figure

    hours = np.arange(trace.t_air_c.shape[0]) / 60.0
    fig = Figure(figsize=(10, 7), constrained_layout=True)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    ax1.fill_between(hours, trace.comfort_low_c[:, i], trace.comfort_high_c[:, i], color="C2",
                     alpha=0.2, label="comfort band")
    ax1.plot(hours, trace.t_air_c[:, i], color="C0", label="indoor air")
    ax1.plot(hours, trace.t_out_c, color="C3", label="outdoor")
    ax1.set_ylabel("temperature (°C)")
    ax1.legend(loc="upper left")
    ax1.set_title(f"home {name}: deadband thermostat")
    ax2.plot(hours, trace.hvac_kw[:, i], color="C1", drawstyle="steps-post")
    ax2.set_ylabel("AC power (kW)")
    ax3.plot(hours, bus_pv_kw, color="C4")
    ax3.set_ylabel("bus PV (kW)")
    ax3.set_xlabel("hour of day (local standard time)")
    ax3.set_xlim(0, 24)
    fig.savefig(path, dpi=110)
    return path
