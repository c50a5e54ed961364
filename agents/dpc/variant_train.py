"""`gridhvac train dpc --variant NAME` for the variants other than ``default``.

* A run-time variant (``phase``, ``stochastic``) trains nothing: the command writes
  ``variant.json`` recording that the variant runs the default policy, with the sha256 of the
  default weights it runs, and the README.
* A variant with its own policy (``prop``, ``grid``) reuses the NODE and classifier of every
  archetype from the base folder (the shipped default weights unless ``--base``): they model
  the home and approximate rounding, which the variant does not change, and retraining them
  would cost about half of the 17-minute default run for the same arrays (the default run is
  bit-reproducible per seed). Only the policy is trained, from the same data (same seed) and
  with the NODE's own temperature normalization; each policy file records the sha256 of the
  NODE/classifier it was trained through, and loading checks it.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import platform
import time
from pathlib import Path

import numpy as np

from gridhvac_env.agents.dpc.variants import Variant

POLICY_INPUT_NAMES = ("t_in", "comfort_low - t_in (30)", "comfort_high - t_in (30)", "PV (30)", "t_out (30)")


def _run_record(args: argparse.Namespace, command: str, started: dt.datetime, wall: float, data_s: float,
                arch: list[int]) -> dict:
    import torch

    from gridhvac_env._version import __version__

    return {"command": command, "seed": args.seed, "archetypes_in_run": arch,
            "started_utc": started.isoformat(timespec="seconds"), "wall_s_total": round(wall, 1),
            "wall_s_data": round(data_s, 1), "threads": args.threads, "package_version": __version__,
            "torch_version": torch.__version__, "numpy_version": np.__version__,
            "python": platform.python_version(), "machine": platform.machine()}


def check_variant_args(args: argparse.Namespace, variant: Variant, default_ghi: bool) -> None:
    """ValueError for options that do not apply to `variant` (before anything runs)."""
    bad = []
    if args.use_ghi != default_ghi:
        bad.append("--ghi/--no-ghi")
    if args.node_epochs is not None:
        bad.append("--node-epochs")
    if args.straight_through:
        bad.append("--straight-through")
    if not variant.trains_policy and args.policy_epochs is not None:
        bad.append("--policy-epochs")
    if not variant.aggregate_loss and (args.aggregate_weight is not None or args.peak_weight is not None):
        bad.append("--aggregate-weight/--peak-weight")
    if bad:
        raise ValueError(f"{', '.join(bad)} do not apply to --variant {variant.name} (variants reuse the base "
                         "NODE and classifier; the aggregate weights belong to --variant grid)")


def _folder_label(folder: Path, shipped: Path) -> str:
    """How a card names the base weights: the shipped folder by its place in the repository,
    another one as given (never this machine's absolute path of the shipped one)."""
    return "agents/dpc/weights" if folder.resolve() == shipped.resolve() else str(folder)


def train_variant(args: argparse.Namespace, variant: Variant, command: str, arch: np.ndarray,
                  progress: bool) -> dict:
    """Run the variant's part of `gridhvac train dpc`; returns the JSON summary."""
    from gridhvac_env.homes import load_archetypes

    from gridhvac_env.agents.dpc.dataset import split_tensors
    from gridhvac_env.agents.dpc.store import (VARIANT_CARD, base_sha256, load_archetype, save_variant_policy,
                                               shipped_weights_dir, variant_weights_dir, write_variant_readme)

    started = dt.datetime.now(dt.timezone.utc)
    t0 = time.perf_counter()
    base_dir = Path(args.base) if args.base is not None else shipped_weights_dir()
    out = Path(args.out) if args.out is not None else variant_weights_dir(variant.name)
    base = [load_archetype(int(a), base_dir) for a in arch]
    hashes = {int(w.archetype): base_sha256(w) for w in base}
    meta = {"variant": variant.name, "agent": variant.agent, "summary": variant.summary,
            "base_weights": {"folder": _folder_label(base_dir, shipped_weights_dir()),
                             "sha256_node_classifier": hashes}}
    if not variant.trains_policy:
        meta["policy"] = ("the default policy, unchanged (agents/dpc/weights, `gridhvac train dpc`); "
                          "this variant changes only what the agent does at run time, so nothing is trained")
        meta["run"] = _run_record(args, command, started, time.perf_counter() - t0, 0.0, [int(a) for a in arch])
        out.mkdir(parents=True, exist_ok=True)
        (out / VARIANT_CARD).write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        write_variant_readme(out)
        return {"out": str(out), "variant": variant.name, "trained": False, "archetypes": [int(a) for a in arch]}

    from gridhvac_env.agents.dpc.data import load_or_generate_dataset
    from gridhvac_env.agents.dpc.evaluate import policy_terms
    from gridhvac_env.agents.dpc.fit import fit_policy, stage_seed
    from gridhvac_env.agents.dpc.models import StackedMLP, TempScale
    from gridhvac_env.agents.dpc.pipeline import TrainSettings, _fit_summary

    ds = load_or_generate_dataset(args.data, arch, args.seed, progress)
    ds.require_pv_fraction()
    data_s = time.perf_counter() - t0
    scale = TempScale(np.array([w.t_low_c for w in base]), np.array([w.t_high_c for w in base]))
    low, span = scale.to_torch()
    use_ghi = base[0].use_ghi
    if any(w.use_ghi != use_ghi for w in base) or use_ghi:
        raise ValueError(f"{base_dir}: the variants train on NODEs without GHI")
    node = StackedMLP.from_arrays([w.node for w in base], "tanh", "identity")
    clf = StackedMLP.from_arrays([w.classifier for w in base], "relu", "sigmoid")
    settings = TrainSettings(seed=args.seed)
    if args.policy_epochs is not None:
        settings.policy.max_epochs = args.policy_epochs
    seeds = [stage_seed(args.seed, int(a), "policy") for a in arch]
    val, test = split_tensors(ds, scale, 1), split_tensors(ds, scale, 2)
    pv_input = variant.pv_input
    if variant.aggregate_loss:
        from gridhvac_env.agents.dpc.grid import GridConfig, day_tensors, fit_grid_policy, grid_terms, validation_loads

        cfg = GridConfig()
        if args.aggregate_weight is not None:
            cfg.w_aggregate = float(args.aggregate_weight)
        if args.peak_weight is not None:
            cfg.w_peak = float(args.peak_weight)
        days = day_tensors(ds, scale, args.seed)
        pol, val_terms = fit_grid_policy(days, node, clf, low, span, seeds, args.seed, cfg, settings.policy, progress)
        test_terms = grid_terms(pol.model, clf, node, validation_loads(days, 2, cfg, args.seed), low, span, cfg)
        meta["grid_loss"] = {"config": {k: v for k, v in vars(cfg).items()},
                             "validation_loads": val_terms, "test_loads": test_terms,
                             "weather_days": {n: int((days.weather_split == s).sum())
                                              for s, n in enumerate(("train", "val", "test"))}}
    else:
        train = split_tensors(ds, scale, 0)
        pol = fit_policy(train, val, node, clf, low, span, seeds, use_ghi, settings.policy, progress,
                         pv_input=pv_input)
    ac = variant.ac_state_input
    pol_val = policy_terms(pol.model, clf, node, val, scale, use_ghi, pv_input=pv_input, ac_state=ac)
    pol_test = policy_terms(pol.model, clf, node, test, scale, use_ghi, pv_input=pv_input, ac_state=ac)
    wall = time.perf_counter() - t0
    run = _run_record(args, command, started, wall, data_s, [int(a) for a in arch])
    names = load_archetypes()["name"].to_numpy()
    inputs = list(POLICY_INPUT_NAMES) + (["ac_on (present AC state)"] if ac else [])
    inputs[3] = "pv_fraction (30)" if pv_input == "fraction" else "pv_signal (30)"
    for i, (a, w) in enumerate(zip(arch, base)):
        wv = type(w)(archetype=w.archetype, node=w.node, classifier=w.classifier, policy=pol.model.arrays(i),
                     t_low_c=w.t_low_c, t_high_c=w.t_high_c, use_ghi=w.use_ghi)
        card = {"archetype": int(a), "archetype_name": str(names[int(a)]), "variant": variant.name,
                "policy_inputs": inputs, "base_sha256": hashes[int(a)],
                "data": {"seed": ds.seed, "days": {n: int((ds.split[i] == s).sum())
                                                   for s, n in enumerate(("train", "val", "test"))}},
                "epochs": {"policy": _fit_summary(pol, i)},
                "validation": {"policy_loss": float(pol_val["loss"][i])},
                "test": {"policy_loss_on_node": float(pol_test["loss"][i]),
                         "policy_violation_c_min_per_window_on_node": float(pol_test["violation_c_min"][i]),
                         "policy_tracking_per_window_on_node": float(pol_test["tracking"][i]),
                         "policy_control_per_window_on_node": float(pol_test["control"][i])},
                "run": run}
        save_variant_policy(out, variant.name, wv, card)
    meta["policy"] = (f"trained by this command (policy only, {pol.epochs_run} epochs run; "
                      + (f"best epoch {int(pol.best_epoch[0])} for all archetypes jointly" if variant.aggregate_loss
                         else "best epoch per archetype in its card")
                      + "); NODE and classifier reused from the base weights (sha256 per archetype above)")
    meta["run"] = run
    (out / VARIANT_CARD).write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    write_variant_readme(out)
    return {"out": str(out), "variant": variant.name, "trained": True, "archetypes": [int(a) for a in arch],
            "wall_s": round(wall, 1), "policy_epochs_run": int(pol.epochs_run),
            "policy_test_loss_mean": float(np.mean(pol_test["loss"])),
            **({"grid_test_loads": meta["grid_loss"]["test_loads"]} if variant.aggregate_loss else {})}
