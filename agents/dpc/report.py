"""`gridhvac dpc report`: the shipped (or given) DPC models on their held-out test days.

The test days are regenerated from the seed and archetype set recorded in the cards (same
seed, same arrays bit for bit), so the report scores exactly the days training never saw.
Definitions of every number are in :mod:`.evaluate` (NODE, classifier) and
:mod:`.closedloop` (closed-loop DPC on the home simulator vs the deadband thermostat).
Figures (PNG, in ``out_dir``): Fig. 5 style NODE prediction vs actual over the test days,
NODE error per archetype, Fig. 6 style classifier output vs label, and one closed-loop day.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gridhvac_env.constants import HORIZON_STEPS

from gridhvac_env.agents.dpc.closedloop import evaluate_test_days
from gridhvac_env.agents.dpc.data import generate_dataset
from gridhvac_env.agents.dpc.dataset import DPCDataset, split_tensors
from gridhvac_env.agents.dpc.evaluate import NODE_MAE_PCT_TARGET, classifier_stats, node_errors, node_trajectory
from gridhvac_env.agents.dpc.models import StackedMLP, TempScale
from gridhvac_env.agents.dpc.store import load_archetype, load_card, shipped_weights_dir

MAE_PCT_DEFINITION = ("100 * mean |T_pred - T_true| / mean |T_true| (°C) over every 30-minute open-loop "
                      "rollout started at each minute of the test days, all 30 predicted minutes")


def available_archetypes(folder: str | Path | None = None) -> list[int]:
    """Archetypes that have a weights file in `folder` (shipped weights by default)."""
    folder = shipped_weights_dir() if folder is None else Path(folder)
    return sorted(int(p.stem.split("_")[1]) for p in folder.glob("archetype_*.npz"))


def _dataset_for(cards: list[dict], archetypes: list[int], data: str | Path | None, progress: bool) -> DPCDataset:
    seeds = {c["data"]["seed"] for c in cards}
    runs = {tuple(c["run"]["archetypes_in_run"]) for c in cards}
    if len(seeds) != 1:
        raise ValueError(f"the weights come from data of different seeds {sorted(seeds)}; report them separately")
    if data is not None:
        ds = DPCDataset.load(data)
    else:
        if len(runs) != 1:
            raise ValueError("the weights come from different training runs; pass --data or --archetypes per run")
        ds = generate_dataset(list(next(iter(runs))), seed=seeds.pop(), progress=progress)
    have = {int(a): i for i, a in enumerate(ds.archetypes)}
    missing = [a for a in archetypes if a not in have]
    if missing:
        raise ValueError(f"the dataset has no data for archetypes {missing}")
    return ds.select([have[a] for a in archetypes])


def build_report(archetypes: list[int] | None = None, weights_dir: str | Path | None = None,
                 data: str | Path | None = None, out_dir: str | Path = "out/dpc",
                 progress: bool = True) -> dict:
    """Evaluate the weights on their test days; returns the JSON-ready result and writes PNGs."""
    import torch

    torch.set_num_threads(1)
    have = available_archetypes(weights_dir)
    arch = have if archetypes is None else sorted(set(int(a) for a in archetypes))
    missing = [a for a in arch if a not in have]
    if not arch or missing:
        raise ValueError(f"no DPC weights for archetypes {missing or 'any'} in "
                         f"{weights_dir or shipped_weights_dir()}")
    weights = [load_archetype(a, weights_dir) for a in arch]
    cards = [load_card(a, weights_dir) for a in arch]
    use_ghi = {w.use_ghi for w in weights}
    if len(use_ghi) != 1:
        raise ValueError("weights mix NODEs with and without GHI; report them separately")
    use_ghi_flag = use_ghi.pop()
    ds = _dataset_for(cards, arch, data, progress)
    scale = TempScale(np.array([w.t_low_c for w in weights]), np.array([w.t_high_c for w in weights]))
    test = split_tensors(ds, scale, 2)
    node = StackedMLP.from_arrays([w.node for w in weights], "tanh", "identity")
    clf = StackedMLP.from_arrays([w.classifier for w in weights], "relu", "sigmoid")
    errs = node_errors(node, test, scale, use_ghi_flag, stride=1)
    cstats = classifier_stats(clf)
    loop = evaluate_test_days(ds, weights_dir, progress)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from gridhvac_env.agents.dpc import figures

    median = int(np.argsort(errs["mae_pct"])[len(arch) // 2])
    pred, actual = node_trajectory(node, test, use_ghi_flag, median)
    span = scale.high_c[median] - scale.low_c[median]
    figs = [
        figures.node_prediction(out / "fig5_node_test_days.png", scale.low_c[median] + span * pred,
                                scale.low_c[median] + span * actual, arch[median], HORIZON_STEPS),
        figures.node_error_bars(out / "node_mae_by_archetype.png", arch, errs["mae_pct"], NODE_MAE_PCT_TARGET),
        figures.classifier_vs_label(out / "fig6_classifier.png", clf, arch[0]),
        figures.closed_loop_day(out / "closed_loop_test_day.png", loop["traces"]),
    ]
    dpc, base = loop["dpc"], loop["deadband"]
    by_arch = {str(a): round(float(v), 4) for a, v in zip(arch, errs["mae_pct"])}
    return {
        "archetypes": arch,
        "node_mae_c_mean": float(errs["mae_c"].mean()),
        "node_mae_pct_mean": float(errs["mae_pct"].mean()),
        "node_mae_pct_by_archetype": by_arch,
        "node_mae_c_by_archetype": {str(a): round(float(v), 4) for a, v in zip(arch, errs["mae_c"])},
        "node_mae_c_at_30min_mean": float(errs["mae_c_at_30min"].mean()),
        "node_mae_pct_definition": MAE_PCT_DEFINITION,
        "node_mae_pct_target": NODE_MAE_PCT_TARGET,
        "node_meets_target": bool(errs["mae_pct"].mean() <= NODE_MAE_PCT_TARGET),
        "node_test_windows_per_archetype": int(errs["n_windows"][0]),
        "node_inputs": ["t_in", "t_out", "ac_mode"] + (["ghi"] if use_ghi_flag else []),
        "classifier_mean_distance": float(cstats["mean_distance"].mean()),
        "classifier_rounding_accuracy": float(cstats["rounding_accuracy"].mean()),
        "test_home_days": int(dpc["objective"].size),
        "dpc_comfort_violation_deg_h": float(dpc["comfort_violation_deg_h"].mean()),
        "dpc_comfort_violation_above_deg_h": float(dpc["comfort_violation_above_deg_h"].mean()),
        "dpc_pv_tracking_per_day": float(dpc["pv_tracking"].mean()),
        "dpc_ac_minutes_per_day": float(dpc["ac_minutes"].mean()),
        "dpc_hvac_kwh_per_day": float(dpc["hvac_kwh"].mean()),
        "dpc_objective_per_day": float(dpc["objective"].mean()),
        "deadband_comfort_violation_deg_h": float(base["comfort_violation_deg_h"].mean()),
        "deadband_comfort_violation_above_deg_h": float(base["comfort_violation_above_deg_h"].mean()),
        "deadband_pv_tracking_per_day": float(base["pv_tracking"].mean()),
        "deadband_ac_minutes_per_day": float(base["ac_minutes"].mean()),
        "deadband_hvac_kwh_per_day": float(base["hvac_kwh"].mean()),
        "deadband_objective_per_day": float(base["objective"].mean()),
        "closed_loop_definition": ("per home-day on the held-out test days, true home simulator with 5-min "
                                   "lockout, AC always available, comfort band = that day's random schedule; "
                                   "violation in °C·h per day (two-sided; '_above' = above the band only), "
                                   "tracking = sum((dpv - du)^2) per day with the binary PV signal"),
        "figures": [str(f) for f in figs],
    }
