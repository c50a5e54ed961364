"""Grid-aware DPC (variant ``grid``): the policies of the homes of one load trained jointly.

A training sample is one *load*: ``homes_per_archetype`` homes of each of the 18 archetypes
(each its own archetype's NODE and policy), sharing one day's weather and PV, each with its
own weight w_h (U(0.5, 1.5): the homes it stands for). Home h takes its initial indoor
temperature, AC state and comfort band from another simulated day of its archetype at the
same minute (its archetype's own train/val/test days), so the homes of a load start from
different states; the weather day comes from a separate 28/8/4 split of the 40 days (seeded).
The load's PV nameplate is ρ · Σ_h w_h P_h,rated with ρ ~ U(0.1, 0.5) (on the IEEE 34
feeder the AC capacity is 2.5× the PV, up to 9× on small loads). All homes run their policy
for 30 minutes in closed loop through their NODE (:func:`.objective.closed_loop` with the
present AC state as an input); the load's loss per home is

    J_l = (1/n_l) [ Σ_h J_h + W_AGG · Σ_k e_k² + W_PEAK · max_k e_k² ],
    e_k = ((A_k − A_{k−1}) − (PV_k − PV_{k−1})) / P_ref,   A_k = Σ_h w_h P_h(T_out,k) u_h,k,

with J_h the paper's per-home objective on the PV fraction (counting the first minute's
switch from the present state), PV_k = PV fraction × nameplate (kW), P_h the home's AC
electric power at the outdoor temperature (archetype nameplate × HVAC curves) and
P_ref = Σ_h w_h P_h,rated / n_l, so that one typical home's switch is e = 1. K homes of a
load switching together in one minute cost W_AGG·K² instead of W_AGG·K spread over K minutes:
the loss rewards the desynchronization a common trigger destroys. At run time each home still
acts on its own observation only.

The feeder's voltage sensitivity is not in the loss: the policy is shared by the homes of
every load and does not know its load, so a per-load sensitivity would only reweight training
samples; the measured driver of VFI and taps here (docs/controllers.md) is the regulators'
current noise, the sum of the loads' kW steps, which is what e_k measures.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from gridhvac_env.constants import HORIZON_STEPS, STEPS_PER_DAY, W2_PV_TRACKING
from gridhvac_env.homes import HomeThermalModel, archetype_params

from gridhvac_env.agents.dpc.dataset import DPCDataset, _norm
from gridhvac_env.agents.dpc.fit import FitConfig, FitResult, stage_seed
from gridhvac_env.agents.dpc.models import StackedMLP, TempScale, make_policy
from gridhvac_env.agents.dpc.spec import POLICY_INPUTS
from gridhvac_env.agents.dpc.objective import HorizonBatch, closed_loop
from gridhvac_env.agents.dpc.schedule import split_days

H = HORIZON_STEPS
T = STEPS_PER_DAY


@dataclass
class GridConfig:
    """The load samples and the weights of the aggregate terms."""

    loads_per_batch: int = 32
    homes_per_archetype: int = 2
    w_aggregate: float = W2_PV_TRACKING
    w_peak: float = W2_PV_TRACKING
    pv_ratio: tuple[float, float] = (0.1, 0.5)
    home_weight: tuple[float, float] = (0.5, 1.5)
    val_start_stride_min: int = 60


@dataclass
class DayTensors:
    """Every simulated day of every archetype, normalized with the NODE's scale (A, D, T)."""

    t_in: torch.Tensor
    low: torch.Tensor
    high: torch.Tensor
    ac_on: torch.Tensor
    t_out: torch.Tensor        # (A, D, T) normalized outdoor temperature (same for every archetype)
    pv_fraction: torch.Tensor  # (D, T) PV per rated kW (the same weather for every archetype)
    ac_kw: torch.Tensor        # (A, D, T) AC electric kW while on
    ac_rated_kw: torch.Tensor  # (A,)
    split: np.ndarray          # (A, D) each archetype's own day split
    weather_split: np.ndarray  # (D,) the weather days' split of the grid trainer


def day_tensors(ds: DPCDataset, scale: TempScale, seed: int) -> DayTensors:
    """All days of `ds` as tensors for load sampling; the weather split is seeded by `seed`."""
    pvf = ds.require_pv_fraction()
    if not np.all(ds.t_out_c == ds.t_out_c[:1]) or not np.all(pvf == pvf[:1]):
        raise ValueError("the grid trainer needs the same weather on a day for every archetype")
    model = HomeThermalModel(archetype_params(ds.archetypes))
    n_days = ds.t_out_c.shape[1]
    ac_kw = model.hvac_power_kw(np.ones(ds.archetypes.size), ds.t_out_c[0].reshape(-1, 1).astype(np.float64))
    ac_kw = ac_kw.reshape(n_days, T, -1).transpose(2, 0, 1)                # (A, D, T)
    rng = np.random.default_rng(stage_seed(seed, 0, "grid"))
    t = lambda a: torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
    return DayTensors(
        t_in=t(_norm(ds.t_in_c, scale)), low=t(_norm(ds.comfort_low_c, scale)),
        high=t(_norm(ds.comfort_high_c, scale)), ac_on=t(ds.ac_on), t_out=t(_norm(ds.t_out_c, scale)),
        pv_fraction=t(pvf[0]), ac_kw=t(ac_kw), ac_rated_kw=t(model.params.ac_rated_kw),
        split=np.asarray(ds.split), weather_split=split_days(rng, np.ones(ds.days.shape[1], dtype=bool)))


@dataclass
class LoadBatch:
    """L loads of A × r homes; home (a, b) belongs to load b // r."""

    horizon: HorizonBatch      # (A, L·r, ...) per-home windows (with u_prev, pv_prev)
    weight: torch.Tensor       # (A, L·r) home weights
    ac_kw: torch.Tensor        # (A, L·r, H + 1) AC kW while on, minutes t − 1 ... t + H − 1
    pv_kw: torch.Tensor        # (L, H + 1) load PV kW, minutes t − 1 ... t + H − 1
    p_ref_kw: torch.Tensor     # (L,) Σ w P_rated / n
    n_loads: int
    per_archetype: int         # r


def sample_loads(dt: DayTensors, role: int, n_loads: int, cfg: GridConfig, gen: torch.Generator,
                 weather_day: torch.Tensor | None = None, start: torch.Tensor | None = None) -> LoadBatch:
    """Draw `n_loads` loads on weather days of split `role` (0/1/2), or at the given
    (weather_day, start) pairs (each (n_loads,)); the homes' states come from their own
    archetype's days of the same role."""
    a_n, r = dt.t_in.shape[0], cfg.homes_per_archetype
    if weather_day is None:
        days = torch.as_tensor(np.flatnonzero(dt.weather_split == role))
        weather_day = days[torch.randint(0, days.numel(), (n_loads,), generator=gen)]
        start = torch.randint(1, T - 2 * H + 1, (n_loads,), generator=gen)
    b = n_loads * r
    own = [torch.as_tensor(np.flatnonzero(dt.split[a] == role)) for a in range(a_n)]
    state_day = torch.stack([d[torch.randint(0, d.numel(), (b,), generator=gen)] for d in own])   # (A, B)
    weight = cfg.home_weight[0] + (cfg.home_weight[1] - cfg.home_weight[0]) * torch.rand(a_n, b, generator=gen)
    ratio = cfg.pv_ratio[0] + (cfg.pv_ratio[1] - cfg.pv_ratio[0]) * torch.rand(n_loads, generator=gen)
    load_of = torch.arange(b) // r                                           # (B,)
    wday = weather_day[load_of].expand(a_n, -1)                              # (A, B)
    t0 = start[load_of].expand(a_n, -1)                                      # (A, B)
    arch = torch.arange(a_n)[:, None, None]
    minutes = t0[:, :, None] + torch.arange(-1, 2 * H)[None, None, :]        # (A, B, 2H + 1)
    own_at = lambda x: x[arch, state_day[:, :, None], minutes]               # noqa: E731
    wx_at = lambda x: x[arch, wday[:, :, None], minutes]                     # noqa: E731
    pvf = dt.pv_fraction[wday[:, :, None], minutes]                          # (A, B, 2H + 1)
    t_out = wx_at(dt.t_out)
    horizon = HorizonBatch(x0=own_at(dt.t_in)[:, :, 1], low=own_at(dt.low)[:, :, 1:], high=own_at(dt.high)[:, :, 1:],
                           pv_signal=pvf[:, :, 1:], t_out=t_out[:, :, 1:], exo=t_out[:, :, 1:, None],
                           u_prev=own_at(dt.ac_on)[:, :, :1], pv_prev=pvf[:, :, :1])
    rated = (weight * dt.ac_rated_kw[:, None]).view(a_n, n_loads, r).sum(dim=(0, 2))   # (L,)
    n_homes = a_n * r
    pv_kw = dt.pv_fraction[weather_day[:, None], start[:, None] + torch.arange(-1, H)[None, :]] * (ratio * rated)[:, None]
    return LoadBatch(horizon=horizon, weight=weight, ac_kw=wx_at(dt.ac_kw)[:, :, :H + 1], pv_kw=pv_kw,
                     p_ref_kw=rated / n_homes, n_loads=n_loads, per_archetype=r)


@dataclass
class LoadLoss:
    """Per-load loss and its parts (each (L,), per home of the load)."""

    total: torch.Tensor
    homes: torch.Tensor        # mean per-home paper objective
    aggregate: torch.Tensor    # W_AGG Σ e² / n
    peak: torch.Tensor         # W_PEAK max e² / n
    max_step: torch.Tensor     # max_k |e_k| (typical home switches), not weighted


def aggregate_steps(u: torch.Tensor, weight: torch.Tensor, ac_kw: torch.Tensor, pv_kw: torch.Tensor,
                    p_ref_kw: torch.Tensor, per_archetype: int) -> torch.Tensor:
    """e (L, K): the load's AC step minus its PV step per minute, in typical-home switches.

    u, ac_kw (A, L·r, K + 1): AC mode and kW while on, minutes t − 1 ... t + K − 1; weight
    (A, L·r); pv_kw (L, K + 1); p_ref_kw (L,); home (a, b) is in load b // per_archetype.
    """
    a_n, b, k1 = u.shape
    n_l = b // per_archetype
    power = (weight[:, :, None] * ac_kw * u).view(a_n, n_l, per_archetype, k1).sum(dim=(0, 2))   # (L, K + 1)
    return (torch.diff(power, dim=-1) - torch.diff(pv_kw, dim=-1)) / p_ref_kw[:, None]


def load_loss(policy: StackedMLP, classifier: StackedMLP, node: StackedMLP, lb: LoadBatch,
              t_low_c: torch.Tensor, t_span_c: torch.Tensor, cfg: GridConfig) -> LoadLoss:
    """The grid loss of every load of `lb` (see module docstring)."""
    ro = closed_loop(policy, classifier, node, lb.horizon, t_low_c, t_span_c, H, ac_state=True)
    a_n, r, n_l = lb.weight.shape[0], lb.per_archetype, lb.n_loads
    u = torch.cat([lb.horizon.u_prev, ro.u], dim=-1)                         # (A, B, H + 1)
    e = aggregate_steps(u, lb.weight, lb.ac_kw, lb.pv_kw, lb.p_ref_kw, r)    # (L, H)
    n_homes = a_n * r
    homes = ro.loss().view(a_n, n_l, r).sum(dim=(0, 2)) / n_homes
    agg = cfg.w_aggregate * (e * e).sum(-1) / n_homes
    peak = cfg.w_peak * (e * e).max(dim=-1).values / n_homes
    return LoadLoss(total=homes + agg + peak, homes=homes, aggregate=agg, peak=peak,
                    max_step=e.abs().max(dim=-1).values)


def validation_loads(dt: DayTensors, role: int, cfg: GridConfig, seed: int) -> list[LoadBatch]:
    """A fixed set of loads on the weather days of `role`: every day, starts every
    ``val_start_stride_min`` minutes, in chunks of 64 loads (seeded states and weights)."""
    days = np.flatnonzero(dt.weather_split == role)
    starts = np.arange(1, T - 2 * H + 1, cfg.val_start_stride_min)
    pairs = torch.as_tensor(np.array([(d, s) for d in days for s in starts]))
    gen = torch.Generator().manual_seed(stage_seed(seed, role, "grid"))
    return [sample_loads(dt, role, len(chunk), cfg, gen, chunk[:, 0], chunk[:, 1]) for chunk in pairs.split(64)]


def grid_terms(policy: StackedMLP, classifier: StackedMLP, node: StackedMLP, loads: list[LoadBatch],
               t_low_c: torch.Tensor, t_span_c: torch.Tensor, cfg: GridConfig) -> dict[str, float]:
    """Means over `loads` of the loss and its parts, and the mean of the largest step."""
    sums = dict.fromkeys(("total", "homes", "aggregate", "peak", "max_step"), 0.0)
    n = 0
    with torch.no_grad():
        for lb in loads:
            ll = load_loss(policy, classifier, node, lb, t_low_c, t_span_c, cfg)
            for k in sums:
                sums[k] += float(getattr(ll, k).double().sum())
            n += lb.n_loads
    return {k: v / n for k, v in sums.items()}


def fit_grid_policy(dt: DayTensors, node: StackedMLP, classifier: StackedMLP, t_low_c: torch.Tensor,
                    t_span_c: torch.Tensor, seeds: list[int], seed: int, cfg: GridConfig,
                    fit: FitConfig, progress: bool = True) -> tuple[FitResult, dict[str, float]]:
    """Train the policies of all archetypes together on the mean load loss; early stopping on
    the validation loads' mean loss (one snapshot of all archetypes). Returns the result and
    the best validation terms."""
    t0 = time.perf_counter()
    m = dt.t_in.shape[0]
    model = make_policy(m, seeds, n_inputs=POLICY_INPUTS + 1)              # + the present AC state
    for p in list(node.parameters()) + list(classifier.parameters()):
        p.requires_grad_(False)
    gen = torch.Generator().manual_seed(stage_seed(seed, 1, "grid") + 7)
    val = validation_loads(dt, 1, cfg, seed)
    opt = torch.optim.Adam(model.parameters(), lr=fit.lr)
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=fit.lr_decay_per_epoch)
    best, best_val, best_epoch, best_terms, bad = copy.deepcopy(model), np.inf, 0, {}, 0
    history: list[list[float]] = []
    epoch = 0
    bar = tqdm(range(1, fit.max_epochs + 1), desc="grid policy", disable=not progress, leave=False)
    for epoch in bar:
        for _ in range(fit.iters_per_epoch):
            lb = sample_loads(dt, 0, cfg.loads_per_batch, cfg, gen)
            loss = load_loss(model, classifier, node, lb, t_low_c, t_span_c, cfg).total.mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        sched.step()
        terms = grid_terms(model, classifier, node, val, t_low_c, t_span_c, cfg)
        history.append([terms["total"]] * m)
        if terms["total"] < best_val:
            best, best_val, best_epoch, best_terms, bad = copy.deepcopy(model), terms["total"], epoch, terms, 0
        else:
            bad += 1
        bar.set_postfix(val=f"{best_val:.4g}", agg=f"{best_terms.get('aggregate', 0):.3g}")
        if bad >= fit.patience:
            break
    bar.close()
    for p in best.parameters():
        p.requires_grad_(False)
    result = FitResult(best, np.full(m, best_val), np.full(m, best_epoch), epoch, time.perf_counter() - t0, history)
    return result, best_terms
