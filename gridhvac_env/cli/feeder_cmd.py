"""`gridhvac feeder validate|day`: check a feeder against its reference and simulate a day of it."""

from __future__ import annotations

import argparse

from gridhvac_env.cli._common import print_json
from gridhvac_env.grid.inverters import INVERTER_CONTROLS


def _validate(args: argparse.Namespace) -> int:
    if args.backend == "torch":
        return _validate_torch(args)
    if args.inverter_control != "none":
        raise ValueError("--inverter-control applies to --backend torch (the IEEE check is of the unmodified feeder)")
    from gridhvac_env.grid.validate import passed, validate

    result = validate(args.feeder)
    if args.summary:
        result = {k: v for k, v in result.items() if k != "nodes"}
    print_json(result)
    return 0 if passed(result) else 1


def _validate_torch(args: argparse.Namespace) -> int:
    from gridhvac_env.scenarios import TORCH_FEEDERS

    if args.feeder not in TORCH_FEEDERS:
        raise ValueError(f"--backend torch models {', '.join(TORCH_FEEDERS)}, not {args.feeder}")
    if args.snapshots < 1:
        raise ValueError(f"--snapshots must be >= 1, got {args.snapshots}")
    import torch

    from gridhvac_env.torchfeeder.validate import validate

    result = validate(args.feeder, n_snapshots=args.snapshots, seed=args.seed,
                      dtype={"float64": torch.float64, "float32": torch.float32}[args.dtype],
                      inverter_control=args.inverter_control)
    print_json(result)
    return 0 if result["meets_bounds"] else 1


def _day(args: argparse.Namespace) -> int:
    from gridhvac_env.grid.day import day_metrics, day_profiles, plot_day, run_day
    from gridhvac_env.grid.feeder import Feeder

    feeder = Feeder(args.feeder)
    profiles = day_profiles(feeder, day=args.day, steps=args.steps, pv_scale=args.pv_scale)
    record = run_day(feeder, profiles, progress=not args.no_progress)
    out = day_metrics(feeder, profiles, record)
    out.update({
        "day": args.day,
        "pv_scale": args.pv_scale,
        "peak_substation_kw": float(record.substation_kw.max()),
        "wall_s": round(record.wall_s, 3),
        "step_us": round(record.wall_s / profiles.residential_kw.shape[0] * 1e6, 1),
    })
    if args.plot:
        plot_day(feeder, record, args.plot)
        out["plot"] = args.plot
    print_json(out)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from gridhvac_env.paths import feeder_names

    names = feeder_names()
    p = sub.add_parser("feeder", help="validate a feeder (IEEE 34, IEEE 123) against its reference; "
                                      "simulate a day of the modified feeder",
                       description=f"The distribution feeders on OpenDSS (dss-python): {', '.join(names)}.")
    fsub = p.add_subparsers(dest="feeder_command", metavar="ACTION", required=True)

    v = fsub.add_parser(
        "validate", help="compare the unmodified feeder with its reference power flow",
        description="Solve the unmodified feeder as a snapshot with the regulator taps fixed at the published "
                    "positions and compare every node of its reference voltage profile: ieee34, the IEEE "
                    "published results at the published taps (one internal transformer node has no model "
                    "counterpart), bound 0.001 p.u.; ieee123, EPRI's OpenDSS model solved the "
                    "same way (Kersting's posted taps), bound 1e-6 p.u., plus the same free-running taps. "
                    "Prints JSON (max/mean magnitude error in p.u., max angle error in degrees, per-node "
                    "values, and the taps the regulators settle on when their controls run free). Exit code 1 "
                    "if the check fails.")
    v.add_argument("feeder", nargs="?", default="ieee34", choices=names, help="feeder name (default: ieee34)")
    v.add_argument("--json", action="store_true", help="print JSON (the only output format)")
    v.add_argument("--summary", action="store_true", help="leave out the per-node list")
    v.add_argument("--backend", choices=("opendss", "torch"), default="opendss",
                   help="opendss (default): the check above; torch: the batched torch feeder against the OpenDSS "
                        "feeder (random snapshots, and the deadband base-case day with OpenDSS's taps and with its "
                        "own regulators): max_abs_err_pu_vs_opendss (bound 1e-4), tap_agreement_fraction "
                        "(>= 0.99), tap_changes_total_err_pct per regulator (<= 2); a minute or two")
    v.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                   help="dtype of the torch feeder (--backend torch; default float64)")
    v.add_argument("--snapshots", type=int, default=20,
                   help="random snapshots compared (--backend torch; default 20)")
    v.add_argument("--seed", type=int, default=0,
                   help="seed of the snapshots and of the base-case day (--backend torch; default 0)")
    v.add_argument("--inverter-control", choices=INVERTER_CONTROLS, default="none",
                   help="the PV inverters' control in both feeders (--backend torch; default none: unity "
                        "power factor); the day is the OpenDSS env's with that inverter_control")
    v.set_defaults(func=_validate)

    d = fsub.add_parser(
        "day", help="simulate 1440 one-minute steps of the modified feeder and print grid metrics",
        description="Drive the modified feeder (its residential loads and PV: Table IV on ieee34) for a day with "
                    "a smooth residential load shape scaled to each load's peak and a pvlib clear-sky PV "
                    "profile, through the Feeder API, and print the episode metrics as JSON "
                    "(tap_changes_total, tap_changes_by_regulator, vfi_mean, violations, net energy, ...).")
    d.add_argument("feeder", nargs="?", default="ieee34", choices=names, help="feeder name (default: ieee34)")
    d.add_argument("--day", default="2023-07-15", help="date of the clear-sky PV day (default: 2023-07-15)")
    d.add_argument("--steps", type=int, default=1440, help="number of 1-minute steps (default: 1440)")
    d.add_argument("--pv-scale", type=float, default=1.0,
                   help="multiplier on every PV rating (default: 1.0 = the tables' sizes)")
    d.add_argument("--plot", metavar="PNG", default=None, help="also write voltages and taps to this PNG")
    d.add_argument("--no-progress", action="store_true", help="no progress bar")
    d.add_argument("--json", action="store_true", help="print JSON (the only output format)")
    d.set_defaults(func=_day)
