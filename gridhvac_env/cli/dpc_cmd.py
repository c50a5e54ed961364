"""`gridhvac dpc data|report`: the DPC training data and the report on the shipped models.

(Training itself is `gridhvac train dpc`, see :mod:`gridhvac_env.agents.dpc.train`.)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gridhvac_env.cli._common import print_json


def _data(args: argparse.Namespace) -> int:
    from gridhvac_env.agents.dpc.data import ALL_ARCHETYPES, generate_dataset

    ds = generate_dataset(ALL_ARCHETYPES if args.archetypes is None else args.archetypes, seed=args.seed, progress=not args.no_progress)
    path = ds.save(Path(args.out) / "dpc_data.npz")
    counts = {n: int((ds.split[0] == s).sum()) for s, n in enumerate(("train", "val", "test"))}
    print_json({"path": str(path), "archetypes": ds.archetypes, "days_per_archetype": int(ds.days.shape[1]),
                "days_per_split": counts, "ac_off_days_per_archetype": int((~ds.ac_available[0]).sum()),
                "minutes_per_day": int(ds.t_in_c.shape[2]), "seed": ds.seed,
                "ac_on_fraction": float(ds.ac_on.mean()),
                "t_in_c_range": [float(ds.t_in_c.min()), float(ds.t_in_c.max())]})
    return 0


def _report(args: argparse.Namespace) -> int:
    from gridhvac_env.agents.dpc.report import build_report

    result = build_report(archetypes=args.archetypes, weights_dir=args.weights, data=args.data,
                          out_dir=Path(args.out), progress=not args.no_progress)
    if args.json:
        print_json(result)
    else:
        print(f"NODE 30-min MAE: {result['node_mae_c_mean']:.3f} °C = {result['node_mae_pct_mean']:.2f} % "
              f"(target {result['node_mae_pct_target']} %)")
        print(f"classifier mean distance from {{0, 1}}: {result['classifier_mean_distance']:.4f}")
        print(f"closed loop, test days: DPC {result['dpc_comfort_violation_deg_h']:.3f} °C·h/day, "
              f"deadband {result['deadband_comfort_violation_deg_h']:.3f} °C·h/day")
        print("figures: " + ", ".join(result["figures"]))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dpc", help="DPC training data and report on the shipped models",
                       description="Differentiable predictive control: generate the paper's random-schedule "
                                   "training data, or report the shipped models' accuracy on held-out days.")
    dsub = p.add_subparsers(dest="dpc_command", metavar="WHAT", required=True)

    d = dsub.add_parser("data", help="simulate the 40 training days per archetype under random schedules (NPZ)",
                        description="Simulate the 40 summer training days of each archetype with random "
                                    "thermostat schedules (setpoint 22-28 °C, deadband 1-3 °C, held 2-4 h) and "
                                    "the AC off on 20 %% of the days; split 70/20/10 by day; write DIR/dpc_data.npz.")
    d.add_argument("--out", default="out/dpc", help="output folder (default out/dpc)")
    d.add_argument("--archetypes", type=int, nargs="+", default=None, metavar="K",
                   help="archetype indices 0..17 (default: all)")
    d.add_argument("--seed", type=int, default=0, help="seed (default 0, the shipped weights' data)")
    d.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    d.set_defaults(func=_data)

    r = dsub.add_parser("report", help="NODE/classifier accuracy and closed-loop DPC on the held-out test days",
                        description="Evaluate DPC weights on the held-out test days of their training data "
                                    "(regenerated from the seed in their cards): NODE 30-minute MAE in °C and %% "
                                    "(100 x MAE / mean |T_in|), classifier distance from {0, 1}, closed-loop "
                                    "comfort violation and PV tracking on the home simulator vs the deadband "
                                    "thermostat; writes Fig. 5/6-style PNGs.")
    r.add_argument("--json", action="store_true", help="print the full result as JSON")
    r.add_argument("--weights", default=None, help="weights folder (default: the shipped weights)")
    r.add_argument("--data", default=None, help="dataset NPZ from `gridhvac dpc data` (default: regenerate)")
    r.add_argument("--archetypes", type=int, nargs="+", default=None, metavar="K",
                   help="archetypes to report (default: every archetype with weights)")
    r.add_argument("--out", default="out/dpc", help="folder for the PNG figures (default out/dpc)")
    r.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    r.set_defaults(func=_report)
