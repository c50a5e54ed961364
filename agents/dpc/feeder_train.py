"""Training of the ``feeder`` DPC variant: the policy in closed loop over whole feeders.

One training sample is B feeders of one scenario row (``GridHVAC-Batched-*`` parts,
:func:`gridhvac_env.envs.batched.core.compose_batched`), each on a training day with its own
home population, run from ``start − burn_in`` to ``start + window`` minutes:

1. *Burn-in* (no gradient): the policy acts on the env's observations, so the homes' states
   at the window's start come from the policy itself.
2. *Window*: every minute the policy acts on the env's observations (its indoor temperature
   and AC-state inputs replaced by a differentiable copy of the same values); the request is
   ``U < p`` (U uniform per home and minute, the agent's rule) with a straight-through
   gradient through the binary-concrete relaxation ``σ((logit p − logit U) / τ)``; the env
   (:class:`BatchedCoSimulation`: compressor lockout, ETP homes, the batched torch feeder with
   its regulators) steps on the hard requests, while a torch shadow of the ETP step
   (``x' = A x + c_off + u (c_on − c_off)``, the ThermalDay rows of the env itself) carries
   the gradient from the applied AC states to the indoor temperatures and to the loads' kW.
3. *Grid*: the window's residential kW of every feeder and minute, with the taps the
   regulators actually took, go through one differentiable batch of power flows
   (warm-started from the env's converged states; the chord step's derivative), giving node
   voltages and the regulators' control voltages.

Loss per represented home (weights: the population's ``weight``):

    L = (1 / Σw) Σ_h w_h Σ_t (J_h,t + W_HOT · hot_h,t)  +  W_VFI · Σ_t mean_i |V_t,i − V_t−1,i|
        +  W_BAND · Σ_t Σ_r e_t,r

J the paper's per-home DPC objective (:func:`gridhvac_env.rewards.dpc_objective`: binary PV
signal, squared comfort in °C), hot_h,t = max(0, T_air − high) (°C) a linear hot-side term (the
evaluation's comfort metric: without it the grid terms bought VFI with comfort, the squared
term alone being too weak for small excursions), i over the customer nodes, e_t,r = max(0, |Vc − Vreg| − half
band) / half band the band excursion of regulator r's control voltage (what its time delay
counts before a tap: the differentiable surrogate of tap moves). Grid terms are per feeder,
averaged over the batch.

Options (:class:`FeederTrainConfig`; the defaults are the shipped recipe): ``w_energy`` adds
w_E · (net energy per home, kWh: Σ_t Σ_loads max(0, P_res − P_pv) / 60 / Σw) to L; ``grid_loss``
takes the grid terms' gradient from the power flow (``"feeder"``), from fixed sensitivities
dV = S · dP estimated once per scenario by central differences of the torch feeder at a nominal
point (``"linear"``: same voltages, gradient S, :func:`linear_sensitivity`), or drops them
(``"off"``: no solve); ``actions="deterministic"`` requests AC on iff p > 0.5 (the relaxation
σ(logit p / τ)) with every home's phase offset 0; ``accumulate`` averages windows per step,
``lr_half_life`` decays the learning rate, ``ema`` validates a parameter average;
``selection="constrained"`` ranks snapshots within both the comfort and energy limits first,
and ``adapt`` > 1 multiplies w_hot (w_E) after a validation that breaks its limit.

Validation (selection of the snapshot): the numpy agent on fixed validation days *of the
training list* and fixed home seeds, hard actions, the torch feeder's real control loop;
VFI (mean over customer nodes of mean |ΔV|), tap changes, hot-side comfort (°C·h per
home-day, weighted) and net energy against the deadband thermostat on the same cells.
"""

from __future__ import annotations

import copy
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import torch
from torch import nn

from gridhvac_env import observation as ob
from gridhvac_env.constants import LAYOUTS
from gridhvac_env.days import TRAINING_DAYS, check_training_days
from gridhvac_env.grid.feeder import FeederError
from gridhvac_env.homes.thermostat import deadband_request
from gridhvac_env.rewards import comfort_penalty, pv_tracking_error, weighted_sum
from gridhvac_env.torchfeeder import powerflow as pf

from gridhvac_env.agents.dpc.feeder_policy import (CLOCK_PERIOD_MIN, DETERMINISTIC_KEY, HIDDEN, N_INPUTS,
                                                    clock_one_hot, mlp_numpy, policy_input)

VALIDATION_DAYS: tuple[str, ...] = ("07-13", "08-23")
"""Validation days: inside the training list, never trained on."""
TRAIN_HOME_SEED0, VAL_HOME_SEED0 = 1000, 2000
"""Home populations of training and validation (apart from the evaluation's seeds 0, 1)."""


@dataclass
class FeederTrainConfig:
    """What one training run does (the defaults are the shipped run)."""

    scenarios: tuple[str, ...] = ("nosync", "sync")
    layout: str = "paper"          # home layout(s) of the training/validation feeders, e.g. "paper+individual"
    feeders_per_batch: int = 8
    burn_in_min: int = 40
    window_min: int = 45
    window_start_min: tuple[int, int] = (600, 1080)      # uniform window start (minute of day)
    lr: float = 1e-3
    w_vfi: float = 300.0           # per p.u. of Σ_t mean_i |ΔV| per feeder (added to the per-home loss)
    w_band: float = 0.5            # per unit of Σ_t Σ_r band excursion per feeder
    w_hot: float = 5.0             # per °C·minute above the band per home (linear, as the hot-side metric)
    relax_temperature: float = 1.0
    init_steps: int = 300          # deadband-imitation steps that start the policy
    init_target: tuple[float, float] = (0.03, 0.97)   # P(on) targets of the imitation
    val_every: int = 20            # iterations between validations
    val_window_min: tuple[int, int] = (660, 1080)     # validation: 11:00-18:00
    val_days: tuple[str, ...] = VALIDATION_DAYS
    val_home_seeds: tuple[int, ...] = (VAL_HOME_SEED0, VAL_HOME_SEED0 + 1)
    comfort_slack_deg_h: float = 0.25                 # selection: allowed hot-side comfort over deadband
    w_energy: float = 0.0          # per kWh of net energy (Σ max(load − PV, 0)) per home
    grid_loss: str = "feeder"      # grid terms' gradient: "feeder" (power flow), "linear" (fixed S), "off"
    actions: str = "stochastic"    # "stochastic" (U < p, per-home phase) or "deterministic" (p > 0.5, no phase)
    accumulate: int = 1            # training windows averaged per optimizer step
    lr_half_life: float | None = None   # optimizer steps over which the learning rate halves (None: constant)
    ema: float = 0.0               # parameter averaging of the validated policy (0: the live policy)
    selection: str = "score"       # "score" (selection_score) or "constrained" (feasible snapshots first)
    energy_slack_pct: float = 1.0  # constrained selection / adaptation: allowed net energy over deadband (%)
    adapt: float = 1.0             # > 1: after each validation, w_hot (w_energy) ×adapt if its limit is broken
    init_expert: str = "deadband"  # the start: "deadband" (noisy thermostat) or a rule agent imitated ("slotted")
    init_rounds: int = 4           # imitation rounds of a rule-agent start (expert_init)
    train_days: tuple[str, ...] = field(default_factory=lambda: tuple(d for d in TRAINING_DAYS
                                                                        if d not in VALIDATION_DAYS))


class Policy(nn.Module):
    """N_INPUTS -> HIDDEN (ReLU) -> 1 (sigmoid): P(AC on); exported as numpy arrays."""

    def __init__(self, seed: int):
        super().__init__()
        gen_state = torch.random.get_rng_state()
        torch.manual_seed(seed)
        sizes = (N_INPUTS, *HIDDEN, 1)
        self.layers = nn.ModuleList(nn.Linear(a, b, dtype=torch.float64) for a, b in zip(sizes[:-1], sizes[1:]))
        torch.random.set_rng_state(gen_state)

    def logit(self, x: torch.Tensor) -> torch.Tensor:
        return mlp_logit(self.layers, x)

    def arrays(self) -> dict[str, np.ndarray]:
        """``w0, b0, ...`` float32, w (fan_in, fan_out), as :func:`mlp_numpy` reads them."""
        return layer_arrays(self.layers)


def mlp_logit(layers: nn.ModuleList, h: torch.Tensor) -> torch.Tensor:
    """(rows,) the first output of `layers` on `h` (rows, fan_in), ReLU between the layers."""
    for i, layer in enumerate(layers):
        h = layer(h)
        if i < len(layers) - 1:
            h = torch.relu(h)
    return h[:, 0]


def layer_arrays(layers: nn.ModuleList) -> dict[str, np.ndarray]:
    """``w0, b0, ...`` float32 of `layers`, w (fan_in, fan_out), as :func:`mlp_numpy` reads them."""
    out = {}
    for i, layer in enumerate(layers):
        out[f"w{i}"] = layer.weight.detach().T.numpy().astype(np.float32).copy()
        out[f"b{i}"] = layer.bias.detach().numpy().astype(np.float32).copy()
    return out


def _cat(xs: list[torch.Tensor]) -> torch.Tensor:
    return torch.cat(xs, dim=1)


def make_core(scenario: str, layout: str, home_seeds: list[int], dtype: torch.dtype = torch.float32):
    """A BatchedCoSimulation of len(home_seeds) sub-envs (one population per seed), no record."""
    from gridhvac_env.envs.batched.core import compose_batched
    from gridhvac_env.scenarios import EnvConfig

    configs = [EnvConfig(scenario=scenario, layout=layout, day=TRAINING_DAYS[0], home_seed=s) for s in home_seeds]
    return compose_batched(configs, dtype=dtype, record=False)


def _start(core, rng: np.random.Generator, days: list[str], first_minute: int, minutes: int) -> None:
    """Reset every sub-env of `core` on `days` for `minutes` minutes from `first_minute`."""
    core.start_minute, core.episode_minutes = int(first_minute), int(minutes)
    core.reset([np.random.default_rng(int(s)) for s in rng.integers(2**31, size=core.batch_size)], days)


def _offsets(core, rng: np.random.Generator, cfg: "FeederTrainConfig") -> np.ndarray:
    """Per-home phase offsets (minutes); all 0 for deterministic actions (no per-home phase)."""
    offsets = rng.integers(0, CLOCK_PERIOD_MIN, size=core.batch_size * core.n_homes)
    return offsets if cfg.actions == "stochastic" else np.zeros_like(offsets)


def _uniform(cfg: "FeederTrainConfig", draws: np.ndarray) -> np.ndarray:
    """The action's uniforms: `draws` (stochastic) or 0.5 everywhere (deterministic: p > 0.5)."""
    return draws if cfg.actions == "stochastic" else np.full_like(draws, 0.5)


def _act_numpy(arrays: dict[str, np.ndarray], core, offsets: np.ndarray, uniform: np.ndarray) -> np.ndarray:
    """Hard requests (B, n) of the numpy policy on the core's present observation."""
    obs = core.write_observation().reshape(-1, ob.OBS_DIM)
    x = policy_input(obs.astype(np.float64), clock_one_hot(core.minute, offsets))
    return (uniform < mlp_numpy(arrays, x.astype(np.float32))).reshape(core.batch_size, core.n_homes)


@dataclass
class WindowLoss:
    """The loss of one training sample and its parts (scalars)."""

    total: torch.Tensor
    homes: torch.Tensor     # mean per-home objective over the window (with the energy term)
    vfi: torch.Tensor       # Σ_t mean_i |ΔV| per feeder (p.u.)
    band: torch.Tensor      # Σ_t Σ_r excursion per feeder
    home_minutes: int
    t_air_end_c: torch.Tensor   # (B n,) the shadow homes' indoor temperature after the window
    energy_kwh: torch.Tensor    # net energy per home over the window (kWh)


def solve_window(feeder, res_kw: torch.Tensor, pv_kw: torch.Tensor, minutes: torch.Tensor, taps: torch.Tensor,
                 x0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(|V| (N, n_nodes) p.u., control voltage (N, R) V) of N power flows, differentiable in
    `res_kw`; warm start x0 (N, state) from the feeder's converged states, taps (N, R) fixed."""
    ops = feeder.ops
    m = feeder._woodbury(taps)
    y_nom = feeder.y_nom(res_kw.to(feeder.dtype), pv_kw.to(feeder.dtype), minutes)
    chord = pf.chord_matrix(ops, y_nom.detach(), x0, m)
    x, c, _ = pf.solve(ops, y_nom, m, x0, tol_pu=feeder.tol_pu, max_iter=feeder.max_iterations, chord=chord)
    v = pf.magnitude_pu(pf.node_voltages_real(ops, c, m))
    return v, feeder._v_ctrl(x, taps)


def band_excursion(feeder, v_ctrl: torch.Tensor) -> torch.Tensor:
    """(N, R) max(0, |Vc − Vreg| − half band) / half band of every regulator."""
    p = feeder.params
    return torch.relu((v_ctrl - p.vreg_v).abs() - p.half_band_v) / p.half_band_v


def linear_sensitivity(core, h_kw: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """(S_v (n_nodes, n_loads) p.u./kW, S_c (R, n_loads) V/kW): central differences of the node
    voltages and the regulators' control voltages in each residential load's kW, at feeder 0's
    present operating point (its last minute's loads, PV and taps), one batch of 2 n_loads solves."""
    feeder, m = core.feeder, core.minute - 1
    res0 = torch.as_tensor(core._net_kw_prev[0] + core._pv_load_kw(m)[0], dtype=feeder.dtype)
    n_loads = res0.shape[0]
    step = h_kw * torch.eye(n_loads, dtype=feeder.dtype)
    res = torch.cat([res0 + step, res0 - step])
    rows = 2 * n_loads
    pv = torch.as_tensor(core._pv_kw(m)[0]).expand(rows, -1)
    taps = feeder.tap_positions()[0].expand(rows, -1)
    x0 = feeder._v[0].detach().expand(rows, -1)
    with torch.no_grad():
        v, vc = solve_window(feeder, res, pv, torch.full((rows,), m), taps, x0)
    s_v = (v[:n_loads] - v[n_loads:]).T / (2.0 * h_kw)
    s_c = (vc[:n_loads] - vc[n_loads:]).T / (2.0 * h_kw)
    return s_v.double(), s_c.double()


def nominal_sensitivity(core, cfg: "FeederTrainConfig", rng: np.random.Generator,
                        minute: int = 900) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`linear_sensitivity` of `core` after a deadband burn-in to `minute` on the first
    training day (the nominal point of ``grid_loss="linear"``)."""
    _start(core, rng, [cfg.train_days[0]] * core.batch_size, minute - cfg.burn_in_min, cfg.burn_in_min + 1)
    for _ in range(cfg.burn_in_min):
        core.step(deadband_act(core, None, None))
    return linear_sensitivity(core)


@dataclass
class WindowActor:
    """A policy as :func:`closed_loop_loss` drives it on one core.

    ``act(core, offsets, uniform) -> (B, n)`` bool: the hard requests of its numpy arithmetic
    (the burn-in; a validation actor); ``logit(x) -> (B n,)``: the differentiable logit of
    P(on) from the policy input x (B n, N_INPUTS) float64 of the core's homes; ``draw(p, obs,
    uniform) -> (B n,)``: the uniforms W of the requests W < p from P(on) `p`, the observations
    and the plain uniforms (None: the plain uniforms)."""

    act: Callable[..., np.ndarray]
    logit: Callable[[torch.Tensor], torch.Tensor]
    draw: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None


def window_loss(policy: Policy, core, cfg: FeederTrainConfig, rng: np.random.Generator, days: list[str],
                start: int, soft: bool = False, noise: torch.Generator | None = None,
                sensitivity: tuple[torch.Tensor, torch.Tensor] | None = None) -> WindowLoss:
    """:func:`closed_loop_loss` of the per-home policy."""
    return closed_loop_loss(WindowActor(act=policy_act(policy.arrays()), logit=policy.logit), core, cfg, rng, days,
                            start, soft, noise, sensitivity)


def closed_loop_loss(actor: WindowActor, core, cfg: FeederTrainConfig, rng: np.random.Generator, days: list[str],
                     start: int, soft: bool = False, noise: torch.Generator | None = None,
                     sensitivity: tuple[torch.Tensor, torch.Tensor] | None = None) -> WindowLoss:
    """Burn-in, then one differentiable window on `core` (module docstring) of `actor`. `soft`:
    the relaxed action drives the shadow homes and the feeder's kW (forward smooth in the
    policy's parameters, for the finite-difference check); the env still steps on the hard
    requests, whose taps the solve uses. ``cfg.grid_loss``: "feeder" differentiates the power
    flow; "linear" keeps its voltages but takes the gradient from `sensitivity` (the fixed
    matrices of :func:`linear_sensitivity`); "off" drops the grid terms (no solve)."""
    b, n = core.batch_size, core.n_homes
    _start(core, rng, days, start - cfg.burn_in_min, cfg.burn_in_min + cfg.window_min)
    offsets = _offsets(core, rng, cfg)
    for _ in range(cfg.burn_in_min):
        core.step(actor.act(core, offsets, _uniform(cfg, rng.random(b * n))))
    feeder = core.feeder
    dt = torch.float64
    homes_a = core.homes.thermal.a                                      # (B n, 2, 2)
    a = {k: torch.as_tensor(homes_a[:, i, j]) for k, (i, j) in {"00": (0, 0), "01": (0, 1), "10": (1, 0),
                                                                   "11": (1, 1)}.items()}
    t_air = torch.as_tensor(core.home_state[0], dtype=dt)
    t_mass = torch.as_tensor(core.home_state[1], dtype=dt)
    u_prev = torch.as_tensor(core.ac_on.reshape(-1), dtype=dt)
    pvs_prev = torch.as_tensor(core._per_day(core._pvs, core.minute - 1).reshape(-1), dtype=dt)
    low = torch.as_tensor(core.comfort_low_c.reshape(-1), dtype=dt)
    high = torch.as_tensor(core.comfort_high_c.reshape(-1), dtype=dt)
    w_home = torch.as_tensor(np.tile(core.weight, b), dtype=dt)
    flat_load = torch.as_tensor(core._flat_load)
    v_before = feeder.voltages_pu().to(dt).clone()                       # (B, n_nodes)
    res_all, pv_all, pvl_all, taps_all, x_all, minutes = [], [], [], [], [], []
    j_sum = torch.zeros((), dtype=dt)
    for _ in range(cfg.window_min):
        m = core.minute
        obs = torch.as_tensor(core.write_observation().reshape(-1, ob.OBS_DIM), dtype=dt)
        locked = obs[:, ob.LOCKED] > 0.5
        obs_in = torch.cat([obs[:, :ob.AC_ON], u_prev[:, None], obs[:, ob.AC_ON + 1:]], dim=1)
        x = policy_input(obs_in, torch.as_tensor(clock_one_hot(m, offsets), dtype=dt), _cat, t_in_c=t_air)
        logit_p = actor.logit(x)
        unif = torch.rand(b * n, dtype=dt, generator=noise)
        if cfg.actions != "stochastic":
            unif = torch.full_like(unif, 0.5)
        if actor.draw is not None:
            unif = torch.as_tensor(actor.draw(torch.sigmoid(logit_p).detach().numpy(), obs.numpy(), unif.numpy()))
        unif = unif.clamp(1e-6, 1 - 1e-6)
        relaxed = torch.sigmoid((logit_p - torch.logit(unif)) / cfg.relax_temperature)
        hard = (unif < torch.sigmoid(logit_p)).to(dt).detach()
        req = relaxed if soft else hard + relaxed - relaxed.detach()
        u = torch.where(locked, u_prev, req)
        core.step(hard.numpy().reshape(b, n) > 0.5)
        on_rows = torch.as_tensor(core._day_view.sel_on[m])                # (4, B n)
        off_rows = torch.as_tensor(core._day_view.sel_off[m])
        d = on_rows - off_rows
        t_air, t_mass = (a["00"] * t_air + a["01"] * t_mass + off_rows[0] + u * d[0],
                         a["10"] * t_air + a["11"] * t_mass + off_rows[1] + u * d[1])
        kw = off_rows[2] + u * d[2]
        res_all.append(torch.zeros(b * core.n_loads, dtype=dt).index_add(0, flat_load, kw).view(b, -1))
        pv_all.append(torch.as_tensor(core._pv_kw(m)))
        pvl_all.append(torch.as_tensor(core._pv_load_kw(m), dtype=dt))
        taps_all.append(feeder.tap_positions())
        x_all.append(feeder._v.detach().clone())
        minutes.append(m)
        pvs = torch.as_tensor(core._per_day(core._pvs, m).reshape(-1), dtype=dt)
        viol = torch.relu(t_air - high) + torch.relu(low - t_air)
        e = pv_tracking_error(u, u_prev, pvs, pvs_prev)
        j = weighted_sum(u, e * e, comfort_penalty(viol, "squared")) + cfg.w_hot * torch.relu(t_air - high)
        j_sum = j_sum + (w_home * j).sum()
        u_prev, pvs_prev = u, pvs
    homes = j_sum / (w_home.sum())
    tw = cfg.window_min
    energy = torch.relu(torch.stack(res_all) - torch.stack(pvl_all)).sum() / 60.0 / w_home.sum()
    homes = homes + cfg.w_energy * energy
    if cfg.grid_loss == "off":
        zero = torch.zeros((), dtype=dt)
        return WindowLoss(total=homes, homes=homes, vfi=zero, band=zero, home_minutes=tw * b * n,
                          t_air_end_c=t_air.detach(), energy_kwh=energy.detach())
    res = torch.stack(res_all).reshape(tw * b, -1)
    pv = torch.stack(pv_all).reshape(tw * b, -1)
    taps = torch.stack(taps_all).reshape(tw * b, -1)
    x0 = torch.stack(x_all).reshape(tw * b, -1)
    mins = torch.as_tensor(np.repeat(minutes, b))
    if cfg.grid_loss == "linear":
        s_v, s_c = sensitivity
        with torch.no_grad():
            v0, vc0 = solve_window(feeder, res.detach(), pv, mins, taps, x0)
        d_res = (res - res.detach()).to(s_v.dtype)
        v, v_ctrl = v0 + d_res @ s_v.T, vc0 + d_res @ s_c.T
    else:
        v, v_ctrl = solve_window(feeder, res, pv, mins, taps, x0)
    mask = torch.as_tensor(feeder.customer_node_mask)
    v = torch.cat([v_before[None], v.to(dt).view(tw, b, -1)])[:, :, mask]       # (T + 1, B, n_cust)
    vfi = (v[1:] - v[:-1]).abs().mean(dim=2).sum(dim=0).mean()
    band = band_excursion(feeder, v_ctrl).view(tw, b, -1).sum(dim=(0, 2)).mean().to(dt)
    total = homes + cfg.w_vfi * vfi + cfg.w_band * band
    return WindowLoss(total=total, homes=homes, vfi=vfi, band=band, home_minutes=tw * b * n,
                      t_air_end_c=t_air.detach(), energy_kwh=energy.detach())


def deadband_init(policy: Policy, cores: list, cfg: FeederTrainConfig, rng: np.random.Generator) -> dict:
    """Start the policy as a noisy deadband thermostat: fit P(on) to ``init_target`` of the
    deadband request on observations of deadband runs on training days (BCE, Adam)."""
    feats, targets = [], []
    lo, hi = cfg.init_target
    for core in cores:
        days = list(rng.choice(cfg.train_days, size=core.batch_size))
        start = int(rng.integers(*cfg.window_start_min))
        _start(core, rng, days, start - cfg.burn_in_min, cfg.burn_in_min + cfg.window_min)
        offsets = _offsets(core, rng, cfg)
        for _ in range(cfg.burn_in_min + cfg.window_min):
            obs = core.write_observation().reshape(-1, ob.OBS_DIM).astype(np.float64)
            t = obs[:, ob.T_IN] * (ob.T_MAX_C - ob.T_MIN_C)
            req = deadband_request(t, core.comfort_low_c.reshape(-1), core.comfort_high_c.reshape(-1),
                                   obs[:, ob.AC_ON] > 0.5)
            feats.append(policy_input(obs, clock_one_hot(core.minute, offsets)))
            targets.append(np.where(req, hi, lo))
            core.step(req.reshape(core.batch_size, core.n_homes))
    fit = fit_rows(policy, np.concatenate(feats), np.concatenate(targets), cfg.init_steps, rng)
    return {"steps": cfg.init_steps, "samples": fit["rows"], "final_bce": fit["final_bce"]}


def fit_rows(policy: Policy, x: np.ndarray, y: np.ndarray, steps: int, rng: np.random.Generator,
             batch: int = 2048) -> dict:
    """Binary cross-entropy of the policy's P(on) on targets `y` (rows,) in [0, 1] for inputs
    `x` (rows, N_INPUTS): `steps` Adam steps (lr 3e-3) on random minibatches of `batch` rows."""
    x_t = torch.as_tensor(x, dtype=torch.float64)
    y_t = torch.as_tensor(y, dtype=torch.float64)
    opt = torch.optim.Adam(policy.parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(int(rng.integers(2**31)))
    loss = torch.zeros(())
    for _ in range(steps):
        idx = torch.randint(0, len(x_t), (batch,), generator=gen)
        loss = nn.functional.binary_cross_entropy_with_logits(policy.logit(x_t[idx]), y_t[idx])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return {"rows": int(len(x_t)), "final_bce": float(loss.detach())}


def validate(act, cores: list, cfg: FeederTrainConfig, seed: int) -> dict[str, float]:
    """VFI (p.u./min, mean over customer nodes), tap changes per feeder-window and hot-side
    comfort (°C·h per home-day, weighted) and net energy (kWh per feeder-window, Σ max(load − PV, 0)
    over the residential loads) of `act(core, offsets, uniform) -> (B, n)` on the validation
    cells (every core: all validation days × home seeds)."""
    first, last = cfg.val_window_min
    vfi, taps, hot, energy = [], [], [], []
    for k, core in enumerate(cores):
        rng = np.random.default_rng([seed, k])
        days = [d for d in cfg.val_days for _ in cfg.val_home_seeds]
        _start(core, rng, days, first, last - first)
        offsets = _offsets(core, rng, cfg)
        uniform = _uniform(cfg, rng.random((last - first, core.batch_size * core.n_homes)))
        mask = core.feeder.customer_node_mask
        v_prev = core.feeder.voltages_pu().double().numpy()[:, mask]
        tap_prev = core.feeder.tap_positions().numpy()
        dv = np.zeros(core.batch_size)
        dtap = np.zeros(core.batch_size)
        hot_c_min = np.zeros((core.batch_size, core.n_homes))
        net_kwh = np.zeros(core.batch_size)
        for i in range(last - first):
            core.step(act(core, offsets, uniform[i]))
            v = core.feeder.voltages_pu().double().numpy()[:, mask]
            t = core.feeder.tap_positions().numpy()
            dv += np.abs(v - v_prev).mean(axis=1)
            dtap += np.abs(t - tap_prev).sum(axis=1)
            v_prev, tap_prev = v, t
            hot_c_min += np.maximum(core.home_state[0].reshape(core.batch_size, -1) - core.comfort_high_c, 0.0)
            net_kwh += np.maximum(core._net_kw_prev, 0.0).sum(axis=1) / 60.0
        w = core.weight
        vfi.append(dv / (last - first))
        taps.append(dtap)
        hot.append((hot_c_min * w).sum(axis=1) / w.sum() / 60.0)
        energy.append(net_kwh)
    return {"vfi_pu": float(np.mean(np.concatenate(vfi))), "taps": float(np.mean(np.concatenate(taps))),
            "hot_deg_h": float(np.mean(np.concatenate(hot))), "energy_kwh": float(np.mean(np.concatenate(energy)))}


def deadband_act(core, offsets: np.ndarray, uniform: np.ndarray) -> np.ndarray:
    """The deadband thermostat on the core's state (validation baseline)."""
    return deadband_request(core.home_state[0].reshape(core.batch_size, -1), core.comfort_low_c,
                            core.comfort_high_c, core.ac_on)


def policy_act(arrays: dict[str, np.ndarray]):
    """The numpy policy (the agent's arithmetic) as a validation actor."""
    def act(core, offsets: np.ndarray, uniform: np.ndarray) -> np.ndarray:
        return _act_numpy(arrays, core, offsets, uniform)
    return act


def agent_actor(name: str, seed: int = 0):
    """A registry agent (e.g. ``coordinator``) as a validation actor: one agent per sub-env of
    the core, built from its homes' public nameplates and reset with `seed` when a core starts."""
    from gridhvac_env.agents.registry import resolve_agent_class
    from gridhvac_env.types import HomeInfo

    cls, held = resolve_agent_class(name), {}

    def act(core, offsets: np.ndarray, uniform: np.ndarray) -> np.ndarray:
        if held.get("core") is not core or held.get("minute", -1) >= core.minute:
            t = core.tables
            held["agents"] = [cls([HomeInfo(agent=a, load=t.load_names[li], bus=t.load_bus[li], archetype=int(k),
                                            weight=float(w))
                                   for a, li, k, w in zip(pop.names, pop.load_index, pop.archetype, pop.weight)])
                              for pop in core.populations]
            for agent in held["agents"]:
                agent.reset(seed)
            held["core"] = core
        held["minute"] = core.minute
        obs = core.write_observation().reshape(core.batch_size, core.n_homes, ob.OBS_DIM)
        return np.stack([agent.act_array(o) for agent, o in zip(held["agents"], obs)]) > 0

    return act


def limit_excess(m: dict[str, float], ref: dict[str, float], cfg: FeederTrainConfig) -> tuple[float, float]:
    """(hot-side comfort beyond deadband + ``comfort_slack_deg_h`` (°C·h), net energy beyond
    deadband + ``energy_slack_pct`` (%)); each 0 when within its limit."""
    hot = max(0.0, m["hot_deg_h"] - ref["hot_deg_h"] - cfg.comfort_slack_deg_h)
    energy = max(0.0, 100.0 * (m["energy_kwh"] / ref["energy_kwh"] - 1.0) - cfg.energy_slack_pct)
    return hot, energy


def selection_score(m: dict[str, float], ref: dict[str, float], cfg: FeederTrainConfig) -> float:
    """Lower is better: VFI and taps relative to deadband, plus (``selection="score"``) 10 per
    °C·h of hot-side comfort beyond deadband + slack, or (``"constrained"``) 100 + 10 per °C·h
    + 1 per % of energy beyond the limits when either is broken (any snapshot within both
    limits ranks before every one that breaks one)."""
    base = m["vfi_pu"] / ref["vfi_pu"] + m["taps"] / max(ref["taps"], 1e-9)
    hot, energy = limit_excess(m, ref, cfg)
    if cfg.selection == "score":
        return base + 10.0 * hot
    return base if hot == 0.0 and energy == 0.0 else 100.0 + 10.0 * hot + energy


INIT_EXPERTS: tuple[str, ...] = ("deadband", "slotted", "dithered")
"""Starts of the policy: the noisy deadband thermostat, or a built-in autonomous rule agent
imitated (:mod:`~gridhvac_env.agents.dpc.expert_init`)."""
PEER_AGENT = "slotted"
"""The autonomous track's rule controller, validated beside deadband as a second reference."""


def layouts_of(cfg: FeederTrainConfig) -> list[str]:
    """The home layouts of ``cfg.layout`` ("paper", "individual" or both joined by ``+``)."""
    return cfg.layout.split("+")


def check_config(cfg: FeederTrainConfig) -> None:
    """ValueError on an option outside its range."""
    choices = {"grid_loss": ("feeder", "linear", "off"), "actions": ("stochastic", "deterministic"),
               "selection": ("score", "constrained"), "init_expert": INIT_EXPERTS}
    for key, allowed in choices.items():
        if getattr(cfg, key) not in allowed:
            raise ValueError(f"{key} must be one of {', '.join(allowed)}, got {getattr(cfg, key)!r}")
    layouts = layouts_of(cfg)
    if not layouts or len(set(layouts)) != len(layouts) or not set(layouts) <= set(LAYOUTS):
        raise ValueError(f"layout must be one or more of {', '.join(LAYOUTS)} joined by '+', got {cfg.layout!r}")
    if cfg.feeders_per_batch < 1 or cfg.accumulate < 1 or cfg.init_rounds < 1:
        raise ValueError("--feeders, --accumulate and --init-rounds must be >= 1")
    if min(cfg.w_vfi, cfg.w_band, cfg.w_hot, cfg.w_energy) < 0:
        raise ValueError("the loss weights must be >= 0")
    if not 0.0 <= cfg.ema < 1.0 or cfg.adapt < 1.0 or (cfg.lr_half_life is not None and not cfg.lr_half_life > 0):
        raise ValueError("--ema must be in [0, 1), --adapt >= 1 and --lr-half-life > 0")


def load_policy(policy: Policy, arrays: dict[str, np.ndarray]) -> None:
    """Copy exported arrays (``w0, b0, ...``) into `policy`'s parameters."""
    with torch.no_grad():
        for i, layer in enumerate(policy.layers):
            layer.weight.copy_(torch.as_tensor(arrays[f"w{i}"].T, dtype=torch.float64))
            layer.bias.copy_(torch.as_tensor(arrays[f"b{i}"], dtype=torch.float64))


@dataclass
class FitOutcome:
    """Best snapshot, its validation metrics, the learning curve and the run's counts."""

    arrays: dict[str, np.ndarray]
    best: dict
    deadband: dict[str, float]
    peer: dict[str, float]
    curve: list[dict] = field(default_factory=list)
    iterations: int = 0
    home_steps: int = 0
    init: dict = field(default_factory=dict)
    skipped: list[dict] = field(default_factory=list)
    cpu_s: float = 0.0
    wall_s: float = 0.0


def fit_feeder_policy(cfg: FeederTrainConfig, seed: int, cpu_budget_s: float, max_iterations: int | None = None,
                      progress: bool = True, wall_budget_s: float | None = None,
                      init_arrays: dict[str, np.ndarray] | None = None) -> FitOutcome:
    """Train until `cpu_budget_s` of this process's CPU time, `wall_budget_s` of wall time or
    `max_iterations` training windows (each None: no limit but the CPU budget) is spent.
    `init_arrays`: start from this policy instead of the deadband imitation."""
    check_config(cfg)
    check_training_days(cfg.train_days + cfg.val_days)
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    rng = np.random.default_rng(seed)
    b = cfg.feeders_per_batch
    pairs = [(s, lay) for lay in layouts_of(cfg) for s in cfg.scenarios]
    cores = [make_core(s, lay, [TRAIN_HOME_SEED0 + 100 * k + i for i in range(b)]) for k, (s, lay) in enumerate(pairs)]
    val_seeds = [s for _ in cfg.val_days for s in cfg.val_home_seeds]
    val_cores = [make_core(s, lay, val_seeds) for s, lay in pairs]
    policy = Policy(seed)
    if init_arrays is None and cfg.init_expert == "deadband":
        init = deadband_init(policy, cores, cfg, rng)
    elif init_arrays is None:
        from gridhvac_env.agents.dpc.expert_init import expert_init

        init = expert_init(policy, cores, cfg, rng)
    else:
        load_policy(policy, init_arrays)
        init = {"from_arrays": True}
    sens = ([nominal_sensitivity(c, cfg, rng) for c in cores] if cfg.grid_loss == "linear"
            else [None] * len(cores))
    ref = validate(deadband_act, val_cores, cfg, seed)
    peer = validate(agent_actor(PEER_AGENT, seed), val_cores, cfg, seed)
    opt = torch.optim.Adam(policy.parameters(), lr=cfg.lr)
    sched = (torch.optim.lr_scheduler.LambdaLR(opt, lambda k: 0.5 ** (k / cfg.lr_half_life))
             if cfg.lr_half_life is not None else None)
    averaged = copy.deepcopy(policy)
    weights = {"w_hot": cfg.w_hot, "w_energy": cfg.w_energy}
    noise = torch.Generator().manual_seed(seed + 1)
    home_steps, it, windows = 0, 0, 0
    skipped: list[dict] = []

    def evaluate_now() -> dict:
        m = validate(policy_act(averaged.arrays()), val_cores, cfg, seed)
        m.update(iteration=it, home_steps=home_steps, cpu_s=round(time.process_time() - t_cpu, 1),
                 score=selection_score(m, ref, cfg), **weights)
        return m

    def adapt(m: dict) -> None:
        """Raise the weight of a broken limit by ``adapt`` (lower it back towards its start when kept)."""
        hot, energy = limit_excess(m, ref, cfg)
        for key, broken, floor in (("w_hot", hot > 0, cfg.w_hot), ("w_energy", energy > 0, cfg.w_energy)):
            weights[key] = (max(weights[key], 1.0) * cfg.adapt if broken
                            else max(floor, weights[key] / np.sqrt(cfg.adapt)))

    first = evaluate_now()
    curve = [first]
    best, best_arrays = first, averaged.arrays()
    while (time.process_time() - t_cpu < cpu_budget_s and (max_iterations is None or it < max_iterations)
           and (wall_budget_s is None or time.perf_counter() - t_wall < wall_budget_s)):
        step_cfg = replace(cfg, **weights)
        opt.zero_grad(set_to_none=True)
        parts = []
        for _ in range(cfg.accumulate):
            k = windows % len(cores)
            core = cores[k]
            windows += 1
            days = list(rng.choice(cfg.train_days, size=core.batch_size))
            start = int(rng.integers(*cfg.window_start_min))
            try:
                wl = window_loss(policy, core, step_cfg, rng, days, start, noise=noise, sensitivity=sens[k])
            except (RuntimeError, FeederError) as exc:      # e.g. the torch RegControl's action queue full
                skipped.append({"iteration": it, "days": days, "start_minute": start, "error": str(exc)[:200]})
                continue
            (wl.total / cfg.accumulate).backward()
            parts.append(wl)
            home_steps += (cfg.burn_in_min + cfg.window_min) * core.batch_size * core.n_homes
        it += 1
        if not parts:
            continue
        nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
        opt.step()
        if sched is not None:
            sched.step()
        with torch.no_grad():
            for pa, pl in zip(averaged.parameters(), policy.parameters()):
                pa.mul_(cfg.ema).add_((1.0 - cfg.ema) * pl)
        wl = WindowLoss(*(sum(getattr(w, f).detach() for w in parts) / len(parts)
                          for f in ("total", "homes", "vfi", "band")),
                        home_minutes=sum(w.home_minutes for w in parts), t_air_end_c=parts[-1].t_air_end_c,
                        energy_kwh=sum(w.energy_kwh for w in parts) / len(parts))
        if progress:
            print(f"it {it} loss {float(wl.total):.2f} homes {float(wl.homes):.2f} vfi {float(wl.vfi):.4f} "
                  f"band {float(wl.band):.3f} energy {float(wl.energy_kwh):.3f} cpu {time.process_time() - t_cpu:.0f}s",
                  file=sys.stderr, flush=True)
        if it % cfg.val_every == 0:
            m = evaluate_now()
            m.update(train_loss=float(wl.total), train_homes=float(wl.homes), train_vfi=float(wl.vfi),
                     train_band=float(wl.band), train_energy_kwh=float(wl.energy_kwh))
            curve.append(m)
            if progress:
                print(f"  val {m}", file=sys.stderr, flush=True)
            if m["score"] < best["score"]:
                best, best_arrays = m, averaged.arrays()
            if cfg.adapt > 1.0:
                adapt(m)
    if curve[-1]["iteration"] != it:
        m = evaluate_now()
        curve.append(m)
        if m["score"] < best["score"]:
            best, best_arrays = m, averaged.arrays()
    arrays = copy.deepcopy(best_arrays)
    if cfg.actions == "deterministic":
        arrays[DETERMINISTIC_KEY] = np.ones(1, dtype=np.float32)
    return FitOutcome(arrays=arrays, best=best, deadband=ref, peer=peer, curve=curve, iterations=it,
                      home_steps=home_steps, init=init, skipped=skipped, cpu_s=time.process_time() - t_cpu,
                      wall_s=time.perf_counter() - t_wall)


def config_dict(cfg: FeederTrainConfig) -> dict:
    """The config as JSON-ready values."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()}


# --- `gridhvac train dpc --variant feeder` ---------------------------------------------------------

DEFAULT_CPU_BUDGET_S = 1200.0
"""The shipped run's CPU budget: 20 minutes of this process's CPU time (1 torch thread)."""
CURVE_FILE = "learning_curve.png"


PANELS: dict[str, str] = {"vfi_pu": "VFI (p.u./min, customer nodes)", "taps": "tap changes per feeder-window",
                          "hot_deg_h": "hot-side comfort (°C·h per home-day)",
                          "energy_kwh": "net energy (kWh per feeder-window)"}
"""Validation metrics of a learning-curve panel: their axis labels."""
DEADBAND_STYLE = {"color": "tab:red", "ls": "--"}


def plot_validation(path, curve: list[dict], label: str, color: str, keys: tuple[str, ...], xlabel: str,
                    title: str, levels: tuple[tuple[str, dict[str, float], dict], ...],
                    start: tuple[str, dict[str, float]] | None = None) -> None:
    """One panel per validation metric of `keys` (:data:`PANELS`) against training home-steps
    (PNG): the curve (`label`, `color`), the point ``start`` (label, metrics) at 0 home-steps if
    given, and a horizontal line per entry (label, metrics, line style) of `levels`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [c["home_steps"] for c in curve]
    fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3.4))
    for ax, key in zip(axes, keys):
        ax.plot(x, [c[key] for c in curve], marker=".", color=color, label=label)
        if start is not None:
            ax.plot([0], [start[1][key]], marker="o", color="tab:blue", ls="", label=start[0])
        for name, metrics, style in levels:
            ax.axhline(metrics[key], label=name, **style)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(PANELS[key])
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_curve(path, curve: list[dict], ref: dict[str, float], peer: dict[str, float] | None = None,
               agent: str = "dpc-feeder") -> None:
    """Validation VFI, taps, hot-side comfort and net energy against training home-steps (PNG),
    with the deadband thermostat (and `peer`, the slotted rule) on the same validation cells."""
    peers = () if peer is None else ((PEER_AGENT, peer, {"color": "tab:green", "ls": ":"}),)
    plot_validation(path, curve, agent, "tab:blue", tuple(PANELS), "training home-steps",
                    f"{agent}: validation (training-list days {', '.join(VALIDATION_DAYS)}; torch feeder) "
                    "while training",
                    (("deadband", ref, DEADBAND_STYLE), *peers))


def write_feeder_readme(folder, card: dict) -> None:
    """README.md of the weights folder, from the card."""
    from pathlib import Path

    run, best, ref = card["run"], card["validation"]["best"], card["validation"]["deadband"]
    peer = card["validation"].get(PEER_AGENT)
    rel = lambda k: 100.0 * (best[k] / ref[k] - 1.0) if ref[k] else float("nan")  # noqa: E731
    init = card["init"]
    start = "deadband imitation"
    if "expert_imitation" in init:
        last = init["expert_imitation"]["rounds"][-1]
        start = (f"imitation of `{init['expert_imitation']['expert']}` ({len(init['expert_imitation']['rounds'])} "
                 f"rounds; last round's agreement {last['agreement']:.3f}, on the expert's switches "
                 f"{last['switch_agreement']:.3f})")
    if "policy" in init:
        prev = init["policy"]
        start = (f"the policy in {prev['from']} (policy.npz sha256 {prev['policy_sha256'][:12]}…, written by "
                 f"`{prev['run'].get('command', '?')}`, seed {prev['run'].get('seed', '?')})")
    lines = [f"# DPC variant `{card['variant']}` (agent `{card['agent']}`)", "", card["summary"], "",
             f"Generated from `card.json` by `gridhvac train dpc --variant {card['variant']}`.", "",
             f"* command: `{run['command']}`", f"* seed: {run['seed']}", f"* started (UTC): {run['started_utc']}",
             f"* CPU time: {run['cpu_s']:.0f} s, wall time {run['wall_s']:.0f} s, {run['threads']} torch thread(s)",
             f"* training: {card['training']['iterations']} iterations, {card['training']['home_steps']:,} home-steps",
             f"* selected snapshot: iteration {best['iteration']} ({best['home_steps']:,} home-steps)",
             f"* start: {start}",
             "",
             "Validation (torch feeder, training-list days, home seeds "
             f"{card['config']['val_home_seeds']}, {card['config']['val_window_min']} minutes of day):", "",
             "| | VFI (p.u./min) | taps per feeder-window | hot °C·h per home-day | net kWh per feeder-window |",
             "|---|---:|---:|---:|---:|",
             f"| deadband | {ref['vfi_pu']:.3e} | {ref['taps']:.1f} | {ref['hot_deg_h']:.3f} "
             f"| {ref['energy_kwh']:.0f} |",
             *([f"| {PEER_AGENT} | {peer['vfi_pu']:.3e} ({100 * (peer['vfi_pu'] / ref['vfi_pu'] - 1):+.1f} %) "
                f"| {peer['taps']:.1f} ({100 * (peer['taps'] / ref['taps'] - 1):+.1f} %) | {peer['hot_deg_h']:.3f} "
                f"| {peer['energy_kwh']:.0f} ({100 * (peer['energy_kwh'] / ref['energy_kwh'] - 1):+.1f} %) |"]
               if peer else []),
             f"| {card['agent']} | {best['vfi_pu']:.3e} ({rel('vfi_pu'):+.1f} %) | {best['taps']:.1f} "
             f"({rel('taps'):+.1f} %) "
             f"| {best['hot_deg_h']:.3f} | {best['energy_kwh']:.0f} ({rel('energy_kwh'):+.1f} %) |", "",
             f"Learning curve: `{CURVE_FILE}`."]
    (Path(folder) / "README.md").write_text("\n".join(lines) + "\n")


FEEDER_CONFIG_OPTIONS: tuple[tuple[str, str, type], ...] = (
    ("vfi_weight", "w_vfi", float), ("band_weight", "w_band", float), ("feeders", "feeders_per_batch", int),
    ("hot_weight", "w_hot", float), ("energy_weight", "w_energy", float), ("grid_loss", "grid_loss", str),
    ("actions", "actions", str), ("accumulate", "accumulate", int), ("lr", "lr", float),
    ("lr_half_life", "lr_half_life", float), ("ema", "ema", float), ("selection", "selection", str),
    ("comfort_slack", "comfort_slack_deg_h", float), ("energy_slack_pct", "energy_slack_pct", float),
    ("adapt", "adapt", float), ("init_expert", "init_expert", str), ("init_rounds", "init_rounds", int),
    ("train_layout", "layout", str))
"""`train dpc --variant feeder` options (argparse attribute) -> FeederTrainConfig field, type."""


def config_from_args(args) -> FeederTrainConfig:
    """The shipped config with the options given on the command line; ValueError when out of range."""
    cfg = FeederTrainConfig()
    for attr, field_name, kind in FEEDER_CONFIG_OPTIONS:
        value = getattr(args, attr, None)
        if value is not None:
            setattr(cfg, field_name, kind(value))
    check_config(cfg)
    return cfg


def train_feeder_variant(args, command: str, progress: bool, variant=None) -> dict:
    """Run `gridhvac train dpc --variant feeder` (or ``feeder-slotted``, `variant`): fit, then write
    policy.npz, card.json, the learning-curve PNG and README.md into ``--out`` (default: the
    variant's shipped folder). The start is ``--init-expert`` if given, else the variant's."""
    import datetime as dt
    import hashlib
    import json
    import platform
    from pathlib import Path

    from gridhvac_env._version import __version__

    from gridhvac_env.agents.dpc.feeder_policy import CARD_FILE, POLICY_FILE, load_feeder_policy, shipped_feeder_dir
    from gridhvac_env.agents.dpc.variants import get_variant

    variant = get_variant("feeder") if variant is None else variant
    cfg = config_from_args(args)
    if getattr(args, "init_expert", None) is None:
        cfg.init_expert = variant.closed_loop_start
    budget = DEFAULT_CPU_BUDGET_S if args.cpu_budget_s is None else float(args.cpu_budget_s)
    if not budget > 0 or (args.iterations is not None and args.iterations < 0):
        raise ValueError("--cpu-budget-s must be > 0 and --iterations >= 0")
    started = dt.datetime.now(dt.timezone.utc)
    wall = args.wall_budget_s
    if wall is not None and not wall > 0:
        raise ValueError("--wall-budget-s must be > 0")
    init_from = getattr(args, "init_from", None)
    init_arrays, init_card = load_feeder_policy(init_from) if init_from is not None else (None, {})
    digest = hashlib.sha256((Path(init_from) / POLICY_FILE).read_bytes()).hexdigest() if init_from is not None else ""
    fit = fit_feeder_policy(cfg, args.seed, budget, args.iterations, progress, wall, init_arrays)
    if init_from is not None:
        fit.init = {"from": str(init_from), "policy_sha256": digest, "run": init_card.get("run", {}),
                    "config": init_card.get("config", {})}
    out = Path(args.out) if args.out is not None else shipped_feeder_dir(variant.weights_folder)
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / POLICY_FILE, **fit.arrays)
    card = {"variant": variant.name, "agent": variant.agent, "summary": variant.summary,
            "policy": {"inputs": N_INPUTS, "hidden": list(HIDDEN),
                       "output": "sigmoid: P(AC on); U < p" if cfg.actions == "stochastic"
                       else "sigmoid: P(AC on); on iff p > 0.5, phase offset 0"},
            "config": config_dict(cfg),
            "init": ({"policy": fit.init} if init_from is not None else {"deadband_imitation": fit.init}
                     if cfg.init_expert == "deadband" else {"expert_imitation": fit.init}),
            "training": {"iterations": fit.iterations, "home_steps": fit.home_steps,
                         "cpu_budget_s": budget, "wall_budget_s": wall, "max_iterations": args.iterations,
                         "skipped_windows": fit.skipped},
            "validation": {"best": fit.best, "deadband": fit.deadband, PEER_AGENT: fit.peer, "curve": fit.curve},
            "run": {"command": command, "seed": args.seed, "started_utc": started.isoformat(timespec="seconds"),
                    "cpu_s": round(fit.cpu_s, 1), "wall_s": round(fit.wall_s, 1), "threads": args.threads,
                    "package_version": __version__, "torch_version": torch.__version__,
                    "numpy_version": np.__version__, "python": platform.python_version(),
                    "machine": platform.machine()}}
    (out / CARD_FILE).write_text(json.dumps(card, indent=2, sort_keys=True) + "\n")
    plot_curve(out / CURVE_FILE, fit.curve, fit.deadband, fit.peer, variant.agent)
    write_feeder_readme(out, card)
    return {"out": str(out), "variant": variant.name, "iterations": fit.iterations, "home_steps": fit.home_steps,
            "cpu_s": round(fit.cpu_s, 1), "wall_s": round(fit.wall_s, 1), "validation_best": fit.best,
            "validation_deadband": fit.deadband, f"validation_{PEER_AGENT}": fit.peer}


def gradient_signal(arrays: dict[str, np.ndarray], cfg: FeederTrainConfig, seed: int, batches: int = 6) -> dict:
    """How consistent the training gradient is at a policy (`arrays`, as shipped): the mean
    pairwise cosine similarity of the gradients of `batches` independent training windows, for
    the whole loss and for its grid part alone (VFI + band terms), and the norms of both parts."""
    rng = np.random.default_rng(seed)
    core = make_core(cfg.scenarios[0], layouts_of(cfg)[0], [TRAIN_HOME_SEED0 + i for i in range(cfg.feeders_per_batch)])
    policy = Policy(seed)
    load_policy(policy, arrays)
    noise = torch.Generator().manual_seed(seed)
    grads: dict[str, list[torch.Tensor]] = {"total": [], "grid": []}
    for _ in range(batches):
        days = list(rng.choice(cfg.train_days, size=core.batch_size))
        wl = window_loss(policy, core, cfg, rng, days, int(rng.integers(*cfg.window_start_min)), noise=noise)
        for part, value in (("total", wl.total), ("grid", cfg.w_vfi * wl.vfi + cfg.w_band * wl.band)):
            g = torch.autograd.grad(value, list(policy.parameters()), retain_graph=part == "total")
            grads[part].append(torch.cat([x.flatten() for x in g]))
    out = {}
    for part, gs in grads.items():
        g = torch.stack(gs)
        unit = g / g.norm(dim=1, keepdim=True)
        cos = unit @ unit.T
        k = len(gs)
        out[part] = {"mean_pairwise_cosine": float((cos.sum() - k) / (k * (k - 1))),
                     "mean_norm": float(g.norm(dim=1).mean()), "norm_of_mean": float(g.mean(0).norm())}
    return out
