"""`gridhvac train dpc`: data → NODE → classifier → policy, weights + JSON card per archetype.

The default writes into the package's shipped weights folder, so the shipped weights are
exactly what this command produced. Heavy imports (torch, the simulator) happen only when
the command runs, so `gridhvac --help` stays fast.
"""

from __future__ import annotations

import argparse
import datetime as dt
import platform
import shlex
import time
from pathlib import Path

TRAIN_HELP = ("train DPC per building archetype (the paper's pipeline): random-schedule data from "
              "the home simulator, thermal NODE, rounding classifier, policy; writes weights + JSON cards")

DEFAULT_THREADS = 1
USE_GHI_DEFAULT = False
"""NODE inputs (T_in, T_out, AC mode) only: adding GHI changed the 30-min test MAE by -3 % on
average over 3 archetypes (0.143 vs 0.148 °C, one archetype worse), too little to justify it."""


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `gridhvac train dpc` (every default runs the full shipped training)."""
    p.add_argument("--archetypes", type=int, nargs="+", default=None, metavar="K",
                   help="archetype indices 0..17 to train (default: all 18)")
    p.add_argument("--seed", type=int, default=0, help="seed of data, initial weights and batches (default 0)")
    p.add_argument("--out", type=Path, default=None,
                   help="folder for archetype_XX.npz + .json (default: the package's shipped weights folder)")
    p.add_argument("--data", type=Path, default=None,
                   help="reuse a dataset written by `gridhvac dpc data` (default: generate it, ~10 s)")
    p.add_argument("--threads", type=int, default=DEFAULT_THREADS,
                   help=f"torch CPU threads (default {DEFAULT_THREADS}: on 2 shared cores, 2 OpenMP threads ran 12x slower than 1 when other jobs competed)")
    p.add_argument("--node-epochs", type=int, default=None, help="max NODE epochs (default 30)")
    p.add_argument("--policy-epochs", type=int, default=None, help="max policy epochs (default 24)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--ghi", dest="use_ghi", action="store_true",
                   help="give the NODE global horizontal irradiance as a 4th input")
    g.add_argument("--no-ghi", dest="use_ghi", action="store_false",
                   help="NODE inputs are only (T_in, T_out, AC mode), as in the paper (default)")
    p.add_argument("--straight-through", action="store_true",
                   help="add an identity path to the classifier's gradient in policy training "
                        "(default: the frozen classifier's own gradient, as in the paper)")
    p.add_argument("--variant", default="default", metavar="NAME",
                   help="DPC variant: the paper's DPC (the shipped `dpc`, when omitted), phase and "
                        "stochastic (run-time changes: records that they run the `dpc` policy), prop "
                        "(policy on the PV fraction) or grid (policies of a load trained jointly with a loss "
                        "on its aggregate step); prop and grid reuse the base NODE and classifier and train "
                        "only the policy, into agents/dpc/weights/NAME unless --out; feeder (one policy trained "
                        "in closed loop through the batched torch feeder, agent dpc-feeder) or feeder-slotted (the same, "
                        "started from an imitation of the slotted rule, agent dpc-slotted); the --variant "
                        "feeder options below apply to both")
    p.add_argument("--base", type=Path, default=None, metavar="DIR",
                   help="variants: folder of the `dpc` weights whose NODE and classifier are reused "
                        "(default: the shipped ones)")
    p.add_argument("--aggregate-weight", type=float, default=None, metavar="W",
                   help="--variant grid: weight of the load's aggregate step term (default 5, = W2)")
    p.add_argument("--peak-weight", type=float, default=None, metavar="W",
                   help="--variant grid: weight of the load's largest step in the window (default 5)")
    p.add_argument("--cpu-budget-s", type=float, default=None, metavar="S",
                   help="--variant feeder: CPU seconds of training (default 1200)")
    p.add_argument("--wall-budget-s", type=float, default=None, metavar="S",
                   help="--variant feeder: also stop after S seconds of wall time (default: no limit)")
    p.add_argument("--iterations", type=int, default=None, metavar="N",
                   help="--variant feeder: stop after N training windows (default: the CPU budget only)")
    p.add_argument("--feeders", type=int, default=None, metavar="B",
                   help="--variant feeder: feeders per training window (default 8)")
    p.add_argument("--vfi-weight", type=float, default=None, metavar="W",
                   help="--variant feeder: weight of the feeder's voltage variation (default 300; 0: none)")
    p.add_argument("--band-weight", type=float, default=None, metavar="W",
                   help="--variant feeder: weight of the regulators' band excursion (default 0.5; 0: none)")
    p.add_argument("--hot-weight", type=float, default=None, metavar="W",
                   help="--variant feeder: weight per °C·minute above the comfort band per home (default 5)")
    p.add_argument("--energy-weight", type=float, default=None, metavar="W",
                   help="--variant feeder: weight per kWh of net energy per home (default 0)")
    p.add_argument("--grid-loss", default=None, choices=("feeder", "linear", "off"),
                   help="--variant feeder: gradient of the grid terms: the power flow's (default), a fixed "
                        "linear voltage sensitivity's, or no grid terms")
    p.add_argument("--actions", default=None, choices=("stochastic", "deterministic"),
                   help="--variant feeder: U < p with per-home phase (default), or p > 0.5 without")
    p.add_argument("--accumulate", type=int, default=None, metavar="K",
                   help="--variant feeder: training windows averaged per optimizer step (default 1)")
    p.add_argument("--lr", type=float, default=None, help="--variant feeder: Adam learning rate (default 1e-3)")
    p.add_argument("--lr-half-life", type=float, default=None, metavar="K",
                   help="--variant feeder: optimizer steps over which the learning rate halves (default: constant)")
    p.add_argument("--ema", type=float, default=None, metavar="A",
                   help="--variant feeder: parameter averaging of the validated policy, in [0, 1) (default 0)")
    p.add_argument("--selection", default=None, choices=("score", "constrained"),
                   help="--variant feeder: snapshot selection: score (default) or constrained (within the "
                        "comfort and energy limits first)")
    p.add_argument("--comfort-slack", type=float, default=None, metavar="DEG_H",
                   help="--variant feeder: selection's hot-side comfort allowed over deadband (default 0.25)")
    p.add_argument("--energy-slack-pct", type=float, default=None, metavar="PCT",
                   help="--variant feeder: constrained selection's net energy allowed over deadband (default 1)")
    p.add_argument("--adapt", type=float, default=None, metavar="F",
                   help="--variant feeder: after each validation multiply the hot (energy) weight by F "
                        "while its limit is broken (default 1: fixed weights)")
    p.add_argument("--init-from", type=Path, default=None, metavar="DIR",
                   help="--variant feeder: start from the policy in DIR instead of the deadband imitation")
    p.add_argument("--init-expert", default=None, choices=("deadband", "slotted", "dithered"),
                   help="--variant feeder: start from an imitation of this rule agent (default: deadband, the "
                        "noisy thermostat, for feeder; slotted for feeder-slotted; slotted/dithered: DAgger "
                        "rounds over whole days)")
    p.add_argument("--init-rounds", type=int, default=None, metavar="K",
                   help="--variant feeder: imitation rounds of --init-expert slotted/dithered (default 4)")
    p.add_argument("--train-layout", default=None, metavar="LAYOUTS",
                   help="--variant feeder: home layout(s) of the training and validation feeders: paper "
                        "(default), individual, or paper+individual (both, alternating)")
    p.add_argument("--no-progress", action="store_true", help="hide the tqdm progress bars")
    p.set_defaults(use_ghi=USE_GHI_DEFAULT)


FEEDER_OPTIONS = (("--cpu-budget-s", "cpu_budget_s"), ("--wall-budget-s", "wall_budget_s"), ("--iterations", "iterations"), ("--feeders", "feeders"),
                  ("--vfi-weight", "vfi_weight"), ("--band-weight", "band_weight"), ("--hot-weight", "hot_weight"),
                  ("--energy-weight", "energy_weight"), ("--grid-loss", "grid_loss"), ("--actions", "actions"),
                  ("--accumulate", "accumulate"), ("--lr", "lr"), ("--lr-half-life", "lr_half_life"),
                  ("--ema", "ema"), ("--selection", "selection"), ("--comfort-slack", "comfort_slack"),
                  ("--energy-slack-pct", "energy_slack_pct"), ("--adapt", "adapt"), ("--init-from", "init_from"),
                  ("--init-expert", "init_expert"), ("--init-rounds", "init_rounds"),
                  ("--train-layout", "train_layout"))
"""Options of `train dpc` that only ``--variant feeder`` takes (flag, attribute)."""


def command_line(args: argparse.Namespace) -> str:
    """The `gridhvac train dpc ...` line that reproduces `args` (options left at default omitted)."""
    parts = ["gridhvac", "train", "dpc"]
    variant = getattr(args, "variant", "default")
    if variant != "default":
        parts += ["--variant", variant]
    if args.archetypes is not None:
        parts += ["--archetypes", *map(str, args.archetypes)]
    if args.seed != 0:
        parts += ["--seed", str(args.seed)]
    for flag, value in (("--out", args.out), ("--data", args.data), ("--node-epochs", args.node_epochs),
                        ("--policy-epochs", args.policy_epochs)):
        if value is not None:
            parts += [flag, str(value)]
    if args.threads != DEFAULT_THREADS:
        parts += ["--threads", str(args.threads)]
    if args.use_ghi != USE_GHI_DEFAULT:
        parts.append("--ghi" if args.use_ghi else "--no-ghi")
    if args.straight_through:
        parts.append("--straight-through")
    for flag, value in (("--base", getattr(args, "base", None)),
                        ("--aggregate-weight", getattr(args, "aggregate_weight", None)),
                        ("--peak-weight", getattr(args, "peak_weight", None)),
                        *((f, getattr(args, a, None)) for f, a in FEEDER_OPTIONS)):
        if value is not None:
            parts += [flag, str(value)]
    return shlex.join(parts)


def train_from_args(args: argparse.Namespace) -> int:
    """Entry point of `gridhvac train dpc`; prints a JSON summary, returns the exit code."""
    import numpy as np
    import torch

    from gridhvac_env._version import __version__
    from gridhvac_env.evaluation.outputs import json_text

    from gridhvac_env.agents.dpc.data import ALL_ARCHETYPES, check_archetypes, load_or_generate_dataset
    from gridhvac_env.agents.dpc.evaluate import NODE_MAE_PCT_TARGET
    from gridhvac_env.agents.dpc.pipeline import TrainSettings, train_dpc
    from gridhvac_env.agents.dpc.store import shipped_weights_dir, write_weights_readme

    from gridhvac_env.agents.dpc.variants import get_variant

    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    variant = get_variant(getattr(args, "variant", "default"))
    arch = check_archetypes(ALL_ARCHETYPES if args.archetypes is None else args.archetypes)
    progress = not args.no_progress
    feeder_only = [f for f, a in FEEDER_OPTIONS if getattr(args, a, None) is not None]
    if variant.closed_loop_start:
        from gridhvac_env.agents.dpc.feeder_train import train_feeder_variant

        bad = [f for f, v in (("--archetypes", args.archetypes), ("--data", args.data), ("--node-epochs", args.node_epochs),
                              ("--policy-epochs", args.policy_epochs), ("--base", getattr(args, "base", None)),
                              ("--aggregate-weight", getattr(args, "aggregate_weight", None)),
                              ("--peak-weight", getattr(args, "peak_weight", None))) if v is not None]
        bad += ["--ghi/--no-ghi"] * (args.use_ghi != USE_GHI_DEFAULT) + ["--straight-through"] * args.straight_through
        if bad:
            raise ValueError(f"{', '.join(bad)} do not apply to --variant {variant.name} (it trains one policy on "
                             "the env's ETP homes through the torch feeder)")
        torch.set_num_threads(args.threads)
        print(json_text(train_feeder_variant(args, command_line(args), progress, variant)), end="")
        return 0
    if feeder_only:
        raise ValueError(f"{', '.join(feeder_only)} apply only to --variant feeder / feeder-slotted")
    if variant.name != "default":
        from gridhvac_env.agents.dpc.variant_train import check_variant_args, train_variant

        check_variant_args(args, variant, USE_GHI_DEFAULT)
        torch.set_num_threads(args.threads)
        print(json_text(train_variant(args, variant, command_line(args), arch, progress)), end="")
        return 0
    extra = [f for f, v in (("--base", getattr(args, "base", None)), ("--aggregate-weight", getattr(args, "aggregate_weight", None)),
                            ("--peak-weight", getattr(args, "peak_weight", None))) if v is not None]
    if extra:
        raise ValueError(f"{', '.join(extra)} apply only to a --variant other than default")
    torch.set_num_threads(args.threads)
    started = dt.datetime.now(dt.timezone.utc)
    t0 = time.perf_counter()
    ds = load_or_generate_dataset(args.data, arch, args.seed, progress)
    data_s = time.perf_counter() - t0
    settings = TrainSettings(seed=args.seed, use_ghi=args.use_ghi, straight_through=args.straight_through)
    if args.node_epochs is not None:
        settings.node.max_epochs = args.node_epochs
    if args.policy_epochs is not None:
        settings.policy.max_epochs = args.policy_epochs
    weights, cards = train_dpc(ds, settings, progress)
    wall = time.perf_counter() - t0
    out = Path(args.out) if args.out is not None else shipped_weights_dir()
    command = command_line(args)
    run = {"command": command, "seed": args.seed, "archetypes_in_run": [int(a) for a in arch],
           "started_utc": started.isoformat(timespec="seconds"), "wall_s_total": round(wall, 1),
           "wall_s_data": round(data_s, 1), "threads": args.threads, "package_version": __version__,
           "torch_version": torch.__version__, "numpy_version": np.__version__,
           "python": platform.python_version(), "machine": platform.machine()}
    for w, card in zip(weights, cards):
        card["run"] = run
        w.save(out, card)
    write_weights_readme(out)
    mae = np.array([c["test"]["node_mae_pct"] for c in cards])
    print(json_text({"out": str(out), "archetypes": [int(a) for a in arch], "wall_s": round(wall, 1),
                "node_mae_pct_mean": float(mae.mean()),
                "node_mae_c_mean": float(np.mean([c["test"]["node_mae_c"] for c in cards])),
                "classifier_mean_distance": float(np.mean([c["test"]["classifier_mean_distance"] for c in cards])),
                "meets_target": bool(mae.mean() <= NODE_MAE_PCT_TARGET)}), end="")
    return 0
