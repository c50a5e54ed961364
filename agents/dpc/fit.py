"""Training loops of the three DPC blocks, for all selected archetypes at once.

Every archetype is one slice of the stacked models: its initial weights, its mini-batches
and its validation windows depend only on (seed, archetype), its loss is summed with the
others (Adam is element-wise, so the slices never interact), and early stopping keeps each
archetype's own best-validation snapshot. The loop ends when every archetype has gone
``patience`` epochs without improving, or at ``max_epochs``.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm.auto import tqdm

from gridhvac_env.constants import HORIZON_STEPS, STEPS_PER_DAY

from gridhvac_env.agents.dpc.dataset import SplitTensors, node_windows, policy_batch, window_starts
from gridhvac_env.agents.dpc.models import (StackedMLP, make_classifier, make_node_mlp,
                                            make_policy, node_rollout)
from gridhvac_env.agents.dpc.objective import closed_loop

STAGES = {"node": 1, "classifier": 2, "policy": 3, "data": 4, "grid": 5}


def stage_seed(seed: int, archetype: int, stage: str) -> int:
    """A 31-bit seed for one (run seed, archetype, stage) triple."""
    return int(np.random.SeedSequence([int(seed), int(archetype), STAGES[stage]]).generate_state(1)[0] >> 1)


@dataclass
class FitConfig:
    """Hyper-parameters of one stage (defaults tuned to fit 18 archetypes in < 30 min)."""

    batch_per_model: int = 64
    iters_per_epoch: int = 25
    max_epochs: int = 30
    patience: int = 5
    lr: float = 3e-3
    lr_decay_per_epoch: float = 0.93
    val_stride_min: int = 30


@dataclass
class FitResult:
    """Best model per archetype and its history."""

    model: StackedMLP
    best_val: np.ndarray         # (M,) best validation loss per archetype
    best_epoch: np.ndarray       # (M,) epoch (1-based) of that loss
    epochs_run: int
    wall_s: float
    history: list[list[float]] = field(default_factory=list)  # per epoch: val loss per archetype


def _generators(seeds: list[int]) -> list[torch.Generator]:
    return [torch.Generator().manual_seed(int(s) + 7) for s in seeds]


def _sample(gens: list[torch.Generator], n_days: int, max_start: int, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Random (day, start) per model from its own generator: each (M, batch) long."""
    day = torch.stack([torch.randint(0, n_days, (batch,), generator=g) for g in gens])
    start = torch.stack([torch.randint(0, max_start + 1, (batch,), generator=g) for g in gens])
    return day, start


def _val_index(n_models: int, n_days: int, length: int, stride: int) -> tuple[torch.Tensor, torch.Tensor]:
    day, start = window_starts(n_days, STEPS_PER_DAY, length, stride)
    return day.expand(n_models, -1).contiguous(), start.expand(n_models, -1).contiguous()


def _chunks(n: int, size: int):
    for i in range(0, n, size):
        yield slice(i, min(i + size, n))


def _train_loop(model: StackedMLP, loss_fn: Callable[[StackedMLP, torch.Tensor, torch.Tensor], torch.Tensor],
                val_fn: Callable[[StackedMLP], np.ndarray], sampler: Callable[[], tuple[torch.Tensor, torch.Tensor]],
                cfg: FitConfig, desc: str, progress: bool) -> FitResult:
    t0 = time.perf_counter()
    best = copy.deepcopy(model)
    m = model.n_models
    best_val = np.full(m, np.inf)
    best_epoch = np.zeros(m, dtype=int)
    bad = np.zeros(m, dtype=int)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=cfg.lr_decay_per_epoch)
    history: list[list[float]] = []
    epoch = 0
    bar = tqdm(range(1, cfg.max_epochs + 1), desc=desc, disable=not progress, leave=False)
    for epoch in bar:
        for _ in range(cfg.iters_per_epoch):
            day, start = sampler()
            loss = loss_fn(model, day, start).sum()  # per-archetype mean losses, summed
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        sched.step()
        val = val_fn(model)
        history.append([float(v) for v in val])
        improved = val < best_val
        for i in np.flatnonzero(improved):
            best.copy_model_from(model, int(i))
        best_val = np.where(improved, val, best_val)
        best_epoch = np.where(improved, epoch, best_epoch)
        bad = np.where(improved, 0, bad + 1)
        bar.set_postfix(val=f"{float(np.mean(best_val)):.3g}", waiting=int((bad > 0).sum()))
        if np.all(bad >= cfg.patience):
            break
    bar.close()
    for p in best.parameters():
        p.requires_grad_(False)
    return FitResult(best, best_val, best_epoch, epoch, time.perf_counter() - t0, history)


def fit_node(train: SplitTensors, val: SplitTensors, seeds: list[int], use_ghi: bool,
             cfg: FitConfig | None = None, progress: bool = True,
             horizon: int = HORIZON_STEPS) -> FitResult:
    """Thermal NODEs: MSE of normalized T_in over closed 30-minute open-loop rollouts."""
    cfg = cfg or FitConfig()
    m = train.t_in.shape[0]
    model = make_node_mlp(m, int(use_ghi), seeds)
    gens = _generators(seeds)
    vday, vstart = _val_index(m, val.n_days, horizon + 1, cfg.val_stride_min)

    def loss_fn(net: StackedMLP, day: torch.Tensor, start: torch.Tensor) -> torch.Tensor:
        x0, exo, u, target = node_windows(train, day, start, use_ghi, horizon)
        return ((node_rollout(net, x0, exo, u) - target) ** 2).mean(dim=(1, 2))

    def val_fn(net: StackedMLP) -> np.ndarray:
        total = torch.zeros(m)
        with torch.no_grad():
            for sl in _chunks(vday.shape[1], 512):
                x0, exo, u, target = node_windows(val, vday[:, sl], vstart[:, sl], use_ghi, horizon)
                total += ((node_rollout(net, x0, exo, u) - target) ** 2).sum(dim=(1, 2))
        return (total / (vday.shape[1] * horizon)).numpy().astype(np.float64)

    def sampler() -> tuple[torch.Tensor, torch.Tensor]:
        return _sample(gens, train.n_days, STEPS_PER_DAY - horizon - 1, cfg.batch_per_model)

    return _train_loop(model, loss_fn, val_fn, sampler, cfg, "NODE", progress)


def fit_classifier(seeds: list[int], cfg: FitConfig | None = None, progress: bool = True,
                   samples: int = 1024) -> FitResult:
    """Rounding classifiers: MSE to round(x) on inputs drawn uniformly in [0, 1]."""
    cfg = cfg or FitConfig(batch_per_model=samples, iters_per_epoch=100, max_epochs=40,
                           patience=5, lr=3e-3, lr_decay_per_epoch=0.95)
    m = len(seeds)
    model = make_classifier(m, seeds)
    gens = _generators(seeds)
    val_gen = torch.Generator().manual_seed(int(seeds[0]) + 11)
    x_val = torch.rand(1, 4096, 1, generator=val_gen).expand(m, -1, -1)

    def sampler() -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.stack([torch.rand(cfg.batch_per_model, 1, generator=g) for g in gens])
        return x, torch.round(x)

    def loss_fn(net: StackedMLP, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return ((net(x) - y) ** 2).mean(dim=(1, 2))

    def val_fn(net: StackedMLP) -> np.ndarray:
        with torch.no_grad():
            return ((net(x_val) - torch.round(x_val)) ** 2).mean(dim=(1, 2)).numpy().astype(np.float64)

    return _train_loop(model, loss_fn, val_fn, sampler, cfg, "classifier", progress)


def fit_policy(train: SplitTensors, val: SplitTensors, node: StackedMLP, classifier: StackedMLP,
               t_low_c: torch.Tensor, t_span_c: torch.Tensor, seeds: list[int], use_ghi: bool,
               cfg: FitConfig | None = None, progress: bool = True,
               horizon: int = HORIZON_STEPS, straight_through: bool = False,
               pv_input: str = "signal") -> FitResult:
    """Policies end to end through the frozen classifier and NODE (closed loop, paper loss);
    `pv_input` "fraction" trains on the PV fraction instead of the binary signal (``prop``)."""
    cfg = cfg or FitConfig()
    m = train.t_in.shape[0]
    model = make_policy(m, seeds)
    gens = _generators(seeds)
    vday, vstart = _val_index(m, val.n_days, 2 * horizon, cfg.val_stride_min)
    for p in list(node.parameters()) + list(classifier.parameters()):
        p.requires_grad_(False)

    def loss_fn(net: StackedMLP, day: torch.Tensor, start: torch.Tensor) -> torch.Tensor:
        batch = policy_batch(train, day, start, use_ghi, horizon, pv_input)
        return closed_loop(net, classifier, node, batch, t_low_c, t_span_c, horizon,
                           straight_through).loss().mean(dim=1)

    def val_fn(net: StackedMLP) -> np.ndarray:
        total = torch.zeros(m)
        with torch.no_grad():
            for sl in _chunks(vday.shape[1], 512):
                batch = policy_batch(val, vday[:, sl], vstart[:, sl], use_ghi, horizon, pv_input)
                total += closed_loop(net, classifier, node, batch, t_low_c, t_span_c, horizon).loss().sum(dim=1)
        return (total / vday.shape[1]).numpy().astype(np.float64)

    def sampler() -> tuple[torch.Tensor, torch.Tensor]:
        return _sample(gens, train.n_days, STEPS_PER_DAY - 2 * horizon, cfg.batch_per_model)

    return _train_loop(model, loss_fn, val_fn, sampler, cfg, "policy", progress)
