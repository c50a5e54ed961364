"""The DPC training pipeline on a dataset: NODE → classifier → policy, then the card numbers.

All selected archetypes train together as slices of stacked networks (see :mod:`.fit`); each
archetype's result depends only on (seed, archetype).
"""

from __future__ import annotations

from dataclasses import dataclass

from gridhvac_env.homes import load_archetypes

from gridhvac_env.agents.dpc.dataset import DPCDataset, split_tensors
from gridhvac_env.agents.dpc.evaluate import (NODE_MAE_PCT_TARGET, classifier_stats, node_errors,
                                              policy_terms)
from gridhvac_env.agents.dpc.fit import FitConfig, FitResult, fit_classifier, fit_node, fit_policy, stage_seed
from gridhvac_env.agents.dpc.store import ArchetypeWeights
from gridhvac_env.agents.dpc.train import USE_GHI_DEFAULT


@dataclass
class TrainSettings:
    """Everything that decides the trained numbers (recorded in every card)."""

    seed: int = 0
    use_ghi: bool = USE_GHI_DEFAULT
    straight_through: bool = False
    node: FitConfig = None  # type: ignore[assignment]
    classifier: FitConfig = None  # type: ignore[assignment]
    policy: FitConfig = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.node = self.node or FitConfig()
        self.classifier = self.classifier or FitConfig(batch_per_model=1024, iters_per_epoch=25, max_epochs=20,
                                                       patience=4, lr=3e-3, lr_decay_per_epoch=0.9)
        self.policy = self.policy or FitConfig(max_epochs=24, patience=4, lr=2e-3)


def _fit_summary(r: FitResult, i: int) -> dict:
    return {"best_epoch": int(r.best_epoch[i]), "epochs_run": int(r.epochs_run),
            "best_validation_loss": float(r.best_val[i]), "group_wall_s": round(r.wall_s, 1)}


def train_dpc(ds: DPCDataset, settings: TrainSettings, progress: bool = True) -> tuple[list[ArchetypeWeights], list[dict]]:
    """Train every archetype of `ds`; returns their weights and (partial) cards."""
    arch = [int(a) for a in ds.archetypes]
    scale = ds.temp_scale()
    train, val, test = (split_tensors(ds, scale, s) for s in (0, 1, 2))
    low, span = scale.to_torch()
    node = fit_node(train, val, [stage_seed(settings.seed, a, "node") for a in arch], settings.use_ghi,
                    settings.node, progress)
    clf = fit_classifier([stage_seed(settings.seed, a, "classifier") for a in arch], settings.classifier, progress)
    pol = fit_policy(train, val, node.model, clf.model, low, span, [stage_seed(settings.seed, a, "policy") for a in arch],
                     settings.use_ghi, settings.policy, progress, straight_through=settings.straight_through)
    node_val = node_errors(node.model, val, scale, settings.use_ghi, stride=5)
    node_test = node_errors(node.model, test, scale, settings.use_ghi, stride=1)
    clf_stats = classifier_stats(clf.model)
    pol_val = policy_terms(pol.model, clf.model, node.model, val, scale, settings.use_ghi)
    pol_test = policy_terms(pol.model, clf.model, node.model, test, scale, settings.use_ghi)
    names = load_archetypes()["name"].to_numpy()
    weights, cards = [], []
    for i, a in enumerate(arch):
        weights.append(ArchetypeWeights(
            archetype=a, node=node.model.arrays(i), classifier=clf.model.arrays(i), policy=pol.model.arrays(i),
            t_low_c=float(scale.low_c[i]), t_high_c=float(scale.high_c[i]), use_ghi=settings.use_ghi))
        cards.append({
            "archetype": a, "archetype_name": str(names[a]),
            "node_inputs": ["t_in", "t_out", "ac_mode"] + (["ghi"] if settings.use_ghi else []),
            "integrator": "classic RK4, 1-minute step, inputs held over the step",
            "policy_gradient_through_classifier": "straight-through (c'(a) + 1)" if settings.straight_through
            else "the frozen classifier's own gradient (paper)",
            "temperature_normalization_c": [float(scale.low_c[i]), float(scale.high_c[i])],
            "data": {"seed": ds.seed, "days": {n: int((ds.split[i] == s).sum()) for s, n in enumerate(("train", "val", "test"))},
                     "ac_off_days": {n: int(((ds.split[i] == s) & ~ds.ac_available[i]).sum())
                                     for s, n in enumerate(("train", "val", "test"))}},
            "epochs": {"node": _fit_summary(node, i), "classifier": _fit_summary(clf, i), "policy": _fit_summary(pol, i)},
            "validation": {"node_mae_c": float(node_val["mae_c"][i]), "node_mae_pct": float(node_val["mae_pct"][i]),
                           "policy_loss": float(pol_val["loss"][i])},
            "test": {"node_mae_c": float(node_test["mae_c"][i]), "node_mae_pct": float(node_test["mae_pct"][i]),
                     "node_mae_c_at_30min": float(node_test["mae_c_at_30min"][i]),
                     "node_windows": int(node_test["n_windows"][i]),
                     "classifier_mean_distance": float(clf_stats["mean_distance"][i]),
                     "classifier_rounding_accuracy": float(clf_stats["rounding_accuracy"][i]),
                     "policy_loss_on_node": float(pol_test["loss"][i]),
                     "policy_violation_c_min_per_window_on_node": float(pol_test["violation_c_min"][i]),
                     "policy_tracking_per_window_on_node": float(pol_test["tracking"][i]),
                     "policy_control_per_window_on_node": float(pol_test["control"][i])},
            "target": {"node_mae_pct": NODE_MAE_PCT_TARGET,
                       "meets_target": bool(node_test["mae_pct"][i] <= NODE_MAE_PCT_TARGET)},
        })
    return weights, cards


