"""`gridhvac homes day|validate|node`: the homes without the feeder.

* ``day``: one July day of every home under the deadband thermostat, with PV (no feeder solve:
  homes, weather, PV and base load only). Prints a JSON summary and writes a PNG of one home.
* ``validate --backend ochre``: the ETP fitted to and checked against OCHRE's shipped homes
  (:mod:`gridhvac_env.homes.validate`); JSON table + a PNG of each home's first test day.
* ``node --backend ochre``: the DPC thermal NODE trained on OCHRE random-schedule data
  (:mod:`gridhvac_env.agents.dpc.ochre_node`); its 30-minute MAE beside the paper's 2.7 %.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gridhvac_env.cli._common import ensure_dir, print_json
from gridhvac_env.days import ALL_DAYS, DEFAULT_DAY
from gridhvac_env.constants import LAYOUTS
from gridhvac_env.scenarios import scenario_names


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
                   help="paper: the feeder table's scaled building models (IEEE 34: 66); individual: every "
                        "represented home (IEEE 34: 477; default)")
    q.add_argument("--day", default=DEFAULT_DAY, choices=ALL_DAYS, metavar="MM-DD",
                   help=f"TMY3 day, 07-01..08-31 (default {DEFAULT_DAY})")
    q.add_argument("--scenario", choices=scenario_names(pv_timing="paper"), default="nosync",
                   help="scenario row: its feeder and PV offsets (default nosync: IEEE 34, the PV models "
                        "of a load carrying several 0/3/6 min apart)")
    q.add_argument("--seed", type=int, default=0, help="seed of homes, clouds and base load (default 0)")
    q.add_argument("--home", default=None,
                   help="agent id to plot (default: the first home on the feeder's panel load)")
    q.add_argument("--out", default="out/homes", help="folder for the PNG (default out/homes)")
    q.add_argument("--json", action="store_true", help="print only the JSON summary")
    q.set_defaults(func=run_day)
    _register_validate(hsub)
    _register_node(hsub)


BACKENDS = ("ochre",)
"""Home backends the ETP can be checked against (optional extras)."""


def _register_validate(hsub: argparse._SubParsersAction) -> None:
    from gridhvac_env.days import HOME_FIT_DAYS as FIT_DAYS, HOME_TEST_DAYS as TEST_DAYS

    v = hsub.add_parser(
        "validate", help="fit the ETP to OCHRE's homes and compare them under the same thermostat schedule",
        description=("For each of OCHRE's shipped HPXML homes (extra 'ochre'): run OCHRE at 1 minute on the "
                     "fit days and test days under the paper's random thermostat schedules (setpoint 22-28 °C, "
                     "deadband 1-3 °C, held 2-4 h), deadband control and the 5-minute lockout, on the env's "
                     "Golden TMY3 weather; fit the nearest ETP parameters by least squares on OCHRE's indoor "
                     "temperature of the fit days; then run both in closed loop on the test days. Prints "
                     "{\"homes\": [{name, t_air_mae_c, hvac_energy_ratio, cycles_per_h_etp, cycles_per_h_ochre, "
                     "fit, prior, ...}]} and writes a PNG per run. Slow (OCHRE at 1 minute): roughly 10-20 s per home and day."),
    )
    v.add_argument("--backend", choices=BACKENDS, default="ochre", help="home model to check against (default ochre)")
    v.add_argument("--homes", nargs="+", default=None, metavar="NAME",
                   help="OCHRE homes (default: all shipped: bldg0112631_up00 bldg0112631_up11 beopt_example)")
    v.add_argument("--fit-days", nargs="+", default=list(FIT_DAYS), metavar="MM-DD",
                   help=f"days the ETP is fitted on (default {' '.join(FIT_DAYS)})")
    v.add_argument("--days", nargs="+", default=list(TEST_DAYS), metavar="MM-DD",
                   help=f"test days, not fitted on (default {' '.join(TEST_DAYS)})")
    v.add_argument("--seed", type=int, default=0, help="seed of schedules, clouds and OCHRE's appliance events (default 0)")
    v.add_argument("--out", default="out/homes", help="folder for the PNG (default out/homes)")
    v.add_argument("--json", action="store_true", help="print only the JSON result")
    v.set_defaults(func=run_validate)


def run_validate(args: argparse.Namespace) -> int:
    """Fit and compare, print the table, write the figure; returns 0."""
    from gridhvac_env.homes.validate import check_days, validate_ochre
    from gridhvac_env.ochre import require_ochre
    from gridhvac_env.ochre.homes import select_homes

    check_days(args.fit_days, args.days)
    select_homes(args.homes)
    require_ochre()
    result, curves = validate_ochre(args.homes, args.fit_days, args.days, seed=args.seed, progress=not args.json)
    result["plot"] = str(_plot_validation(Path(ensure_dir(args.out)) / "homes_validate_ochre.png", curves))
    if args.json:
        print_json(result)
    else:
        for h in result["homes"]:
            print(f"{h['name']}: T_air MAE {h['t_air_mae_c']:.2f} °C, AC energy ETP/OCHRE {h['hvac_energy_ratio']:.2f}, "
                  f"cycles/h ETP {h['cycles_per_h_etp']:.2f} vs OCHRE {h['cycles_per_h_ochre']:.2f}, "
                  f"fit RMSE {h['fit']['rmse_c']:.2f} °C")
        print(f"figure: {result['plot']}")
    return 0


def _plot_validation(path: Path, curves) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 2.6 * len(curves) + 0.5), constrained_layout=True)
    axes = fig.subplots(len(curves), 1, squeeze=False)[:, 0]
    for ax, c in zip(axes, curves):
        hours = np.arange(len(c.t_ochre_c)) / 60.0
        ax.fill_between(hours, c.low_c, c.high_c, step="post", color="C2", alpha=0.15, label="comfort band")
        ax.plot(hours, c.t_ochre_c, color="C0", label="OCHRE")
        ax.plot(hours, c.t_etp_c, color="C1", label="fitted ETP")
        ax.plot(hours, c.t_out_c, color="C3", lw=0.8, label="outdoor")
        ax.set_ylabel("temperature (°C)")
        ax.set_title(f"{c.name}, {c.day}: AC on {c.on_ochre.mean():.0%} (OCHRE) vs {c.on_etp.mean():.0%} (ETP) of the day")
        ax.set_xlim(0, 24)
    axes[0].legend(loc="upper left", ncol=4, fontsize=8)
    axes[-1].set_xlabel("hour of day (local standard time)")
    fig.savefig(path, dpi=110)
    return path


def _register_node(hsub: argparse._SubParsersAction) -> None:
    from gridhvac_env.agents.dpc.ochre_node import DEFAULT_N_DAYS

    q = hsub.add_parser(
        "node", help="train the DPC thermal NODE on OCHRE random-schedule data; 30-min MAE vs the paper",
        description=("Generate the DPC training data from OCHRE's shipped homes (extra 'ochre') under the "
                     "paper's random schedules (the AC off on 20 %% of the days), split by day 70/20/10, train "
                     "the NODE with the package's own code (gridhvac train dpc's NODE stage) and report its "
                     "30-minute MAE on the test days in °C and %% (100 x MAE / mean |T_in|, as gridhvac dpc "
                     "report) beside the paper's 2.7 %%."),
    )
    q.add_argument("--backend", choices=BACKENDS, default="ochre", help="home model of the data (default ochre)")
    q.add_argument("--homes", nargs="+", default=None, metavar="NAME", help="OCHRE homes (default: all shipped)")
    q.add_argument("--days", type=int, default=DEFAULT_N_DAYS,
                   help=f"number of training days, the first N of the 40 DPC training days (default {DEFAULT_N_DAYS})")
    q.add_argument("--seed", type=int, default=0, help="seed of data and training (default 0)")
    q.add_argument("--node-epochs", type=int, default=None, help="max NODE epochs (default: as gridhvac train dpc)")
    q.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    q.add_argument("--data", default=None, help="reuse a dataset NPZ written by an earlier run (skips OCHRE)")
    q.add_argument("--out", default="out/homes", help="folder for ochre_dpc_data.npz (default out/homes)")
    q.add_argument("--json", action="store_true", help="print only the JSON result")
    q.set_defaults(func=run_node)


def run_node(args: argparse.Namespace) -> int:
    """Make (or load) the OCHRE dataset, train the NODE, print the result; returns 0."""
    from gridhvac_env.agents.dpc.ochre_node import check_n_days, run_ochre_node
    from gridhvac_env.ochre import require_ochre
    from gridhvac_env.ochre.homes import select_homes

    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    check_n_days(args.days)
    select_homes(args.homes)
    if args.data is None:
        require_ochre()
    elif not Path(args.data).is_file():
        raise ValueError(f"no dataset at {args.data}")
    result = run_ochre_node(homes=args.homes, n_days=args.days, seed=args.seed, node_epochs=args.node_epochs,
                            threads=args.threads, data=args.data, out_dir=args.out, progress=not args.json)
    result["run"]["command"] = _node_command(args)
    if args.json:
        print_json(result)
    else:
        print(f"NODE 30-min MAE on OCHRE test days: {result['node_mae_c_mean']:.3f} °C = "
              f"{result['node_mae_pct_mean']:.2f} % (paper: {result['paper_node_mae_pct']} %)")
        print(f"data: {result['data']}")
    return 0


def run_day(args: argparse.Namespace) -> int:
    """Simulate the day, print the summary, write the plot; returns 0."""
    from gridhvac_env.exogenous.pv import pv_systems_kw
    from gridhvac_env.exogenous.weather import day_weather
    from gridhvac_env.feeders import feeder_spec
    from gridhvac_env.grid.feeder import load_feeder_tables
    from gridhvac_env.homes import make_population
    from gridhvac_env.homes.day import simulate_homes_day
    from gridhvac_env.metrics import pv_by_load
    from gridhvac_env.scenarios import get_scenario

    row = get_scenario(args.scenario)
    spec = feeder_spec(row.feeder)
    tables = load_feeder_tables(spec)
    pop = make_population(args.layout, tables.load_names, tables.n_models, tables.scaling, args.seed)
    wx = day_weather(args.day, seed=args.seed)
    trace = simulate_homes_day(pop, wx, seed=args.seed, progress=not args.json)
    names = tables.load_names
    offsets = row.pv_offsets([names[i] for i in tables.pv_load_index])
    pv_kw = pv_systems_kw(tables.pv_kw_rated, offsets, weather=wx)[: trace.hvac_kw.shape[0]]
    n_loads = len(names)
    onehot = np.zeros((pop.n, n_loads))
    onehot[np.arange(pop.n), pop.load_index] = pop.weight
    load_kw = (trace.hvac_kw + trace.baseload_kw) @ onehot                 # (T, n_loads)
    pv_load_kw = pv_by_load(pv_kw, tables.pv_load_index, n_loads)         # (T, n_loads)
    home = args.home or next(n for n, i in zip(pop.names, pop.load_index) if names[i] == spec.panel_load)
    if home not in pop.names:
        raise ValueError(f"unknown home {home!r}; e.g. {pop.names[0]!r}")
    plot = _plot_home(Path(ensure_dir(args.out)) / f"homes_day_{args.layout}_{args.day}.png",
                      trace, pop.names.index(home), home, pv_load_kw[:, pop.load_index[pop.names.index(home)]])
    summary = {
        "layout": args.layout, "day": args.day, "scenario": args.scenario, "feeder": row.feeder, "seed": args.seed,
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


def _node_command(args: argparse.Namespace) -> str:
    """The `gridhvac homes node ...` line that reproduces `args` (defaults omitted)."""
    import shlex

    from gridhvac_env.agents.dpc.ochre_node import DEFAULT_N_DAYS

    parts = ["gridhvac", "homes", "node", "--backend", args.backend]
    if args.homes:
        parts += ["--homes", *args.homes]
    for flag, value, default in (("--days", args.days, DEFAULT_N_DAYS), ("--seed", args.seed, 0),
                                 ("--node-epochs", args.node_epochs, None), ("--threads", args.threads, 1),
                                 ("--data", args.data, None)):
        if value != default:
            parts += [flag, str(value)]
    return shlex.join(parts)
