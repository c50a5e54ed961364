"""The DPC objective (paper eq. 1–3, Table III) and the closed-loop rollout it is taken over.

Over one 30-minute horizon starting at minute t the policy acts **every minute** on the state
the NODE predicts (closed loop) with forecasts shifted along with it; the classifier turns
its continuous output into the HVAC mode u_k that drives the NODE and that the loss sees:

    J = W1·Σ_k u_k + W2·Σ_{k≥1} ((pv_k − pv_{k−1}) − (u_k − u_{k−1}))² + W_COMFORT·Σ_k v_k²

(:func:`gridhvac_env.rewards.dpc_objective` with ``comfort="squared"``, the one definition:
the terms below are its tracking error and comfort penalty, weighted by its
:func:`~gridhvac_env.rewards.weighted_sum`), with v_k the distance (°C, not normalized) of the predicted T_in at t+k+1 outside the comfort
bounds at t+k+1. Measuring v in °C is our choice where the paper is silent: with normalized
temperatures a 1 °C violation would cost 10·(1/span)² ≈ 0.02, far below the 0.5 of one
minute of cooling, and the policy would learn never to cool.

Gradient through the classifier: by default the policy learns through the frozen
classifier's own gradient, as in the paper. The trained classifier is nearly a step (slope ~0
outside 0.5 ± 0.05); ``straight_through=True`` keeps the forward value and adds an identity
path to the backward pass (u = c(a) + (a − stop_grad(a)), gradient c'(a) + 1). It was added
while the policies collapsed to "never cool" in development; that collapse came from the
input encoding (see :data:`gridhvac_env.agents.dpc.spec.BOUND_OFFSET_SCALE_C`). On the real
data, 8 policy epochs for archetypes 0, 5, 14 gave validation losses 2049.3 / 2226.0 /
1252.8 without it and 2051.1 / 2227.0 / 1254.9 with it, so the default follows the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from gridhvac_env.constants import HORIZON_STEPS
from gridhvac_env.rewards import comfort_penalty, pv_tracking_error, weighted_sum

from gridhvac_env.agents.dpc.models import StackedMLP, policy_features, rk4_step


@dataclass
class HorizonBatch:
    """One batch of policy-training windows, normalized, for M models × B windows.

    Every horizon array covers 2·H minutes (t ... t+2H−1) so the shifted forecasts of the
    last closed-loop step exist.
    """

    x0: torch.Tensor         # (M, B) normalized T_in at t
    low: torch.Tensor        # (M, B, 2H) normalized comfort low
    high: torch.Tensor       # (M, B, 2H) normalized comfort high
    pv_signal: torch.Tensor  # (M, B, 2H) the policy's PV input: 0/1 signal (or PV fraction, variants)
    t_out: torch.Tensor      # (M, B, 2H) normalized outdoor temperature
    exo: torch.Tensor        # (M, B, 2H, F) NODE exogenous features (t_out first)
    u_prev: torch.Tensor | None = None   # (M, B, 1) AC mode during minute t−1 (ac_state variants)
    pv_prev: torch.Tensor | None = None  # (M, B, 1) PV input at t−1 (ac_state variants)


@dataclass
class Rollout:
    """Closed-loop result: HVAC modes, predicted states and the loss terms (per window)."""

    u: torch.Tensor             # (M, B, H) classifier output (HVAC mode) at t ... t+H−1
    action: torch.Tensor        # (M, B, H) policy output before the classifier
    x: torch.Tensor             # (M, B, H) predicted normalized T_in at t+1 ... t+H
    control: torch.Tensor       # (M, B) Σ u
    tracking: torch.Tensor      # (M, B) Σ (Δpv − Δu)²
    violation: torch.Tensor     # (M, B) Σ v²  (°C²)
    violation_c_min: torch.Tensor  # (M, B) Σ v  (°C·minute)

    def loss(self) -> torch.Tensor:
        """(M, B) weighted objective per window."""
        return weighted_sum(self.control, self.tracking, self.violation)


def closed_loop(policy: StackedMLP, classifier: StackedMLP, node: StackedMLP, batch: HorizonBatch,
                t_low_c: torch.Tensor, t_span_c: torch.Tensor,
                horizon: int = HORIZON_STEPS, straight_through: bool = False,
                ac_state: bool = False) -> Rollout:
    """Run the policy for `horizon` minutes through the classifier and the NODE.

    t_low_c, t_span_c (M, 1, 1): the models' temperature normalization, to score violations
    in °C. With `ac_state` (the ``grid`` variant) the policy also reads the AC mode of the
    previous minute (``batch.u_prev`` first, then its own output) and the tracking term also
    counts the first minute's step from ``batch.u_prev`` / ``batch.pv_prev``.
    """
    if batch.low.shape[-1] < 2 * horizon:
        raise ValueError(f"horizon arrays need {2 * horizon} minutes, got {batch.low.shape[-1]}")
    if ac_state and (batch.u_prev is None or batch.pv_prev is None):
        raise ValueError("closed_loop(ac_state=True) needs batch.u_prev and batch.pv_prev")
    x = batch.x0.unsqueeze(-1)
    u_last = batch.u_prev
    us, acts, xs = [], [], []
    for k in range(horizon):
        sl = slice(k, k + horizon)
        feats = policy_features(x, batch.low[:, :, sl], batch.high[:, :, sl],
                                batch.pv_signal[:, :, sl], batch.t_out[:, :, sl], t_span_c)
        if ac_state:
            feats = torch.cat([feats, u_last], dim=-1)
        a = policy(feats)
        u = classifier(a)
        if straight_through:
            u = u + (a - a.detach())
        x = rk4_step(node, x, batch.exo[:, :, k, :], u)
        u_last = u
        acts.append(a)
        us.append(u)
        xs.append(x)
    u = torch.cat(us, dim=-1)
    x_all = torch.cat(xs, dim=-1)
    y_c = t_low_c + t_span_c * x_all
    low_c = t_low_c + t_span_c * batch.low[:, :, 1:horizon + 1]
    high_c = t_low_c + t_span_c * batch.high[:, :, 1:horizon + 1]
    v = torch.relu(y_c - high_c) + torch.relu(low_c - y_c)
    pv = batch.pv_signal[:, :, :horizon]
    if ac_state:
        u_ext, pv_ext = torch.cat([batch.u_prev, u], dim=-1), torch.cat([batch.pv_prev, pv], dim=-1)
        d = pv_tracking_error(u_ext[:, :, 1:], u_ext[:, :, :-1], pv_ext[:, :, 1:], pv_ext[:, :, :-1])
    else:
        d = pv_tracking_error(u[:, :, 1:], u[:, :, :-1], pv[:, :, 1:], pv[:, :, :-1])
    return Rollout(u=u, action=torch.cat(acts, dim=-1), x=x_all, control=u.sum(-1),
                   tracking=(d * d).sum(-1), violation=comfort_penalty(v, "squared").sum(-1),
                   violation_c_min=v.sum(-1))
