"""Gradients of voltage metrics with respect to the homes' loads, through the torch feeder.

Given the regulator taps of a window (from a rollout: they are discrete, so they enter as
constants), every minute's power flow is independent, so a window of T minutes is one batch of
T power flows (`BatchedFeeder.solve_voltages`) and autograd differentiates through the unrolled
fixed-point iterations (and the Anderson steps). With a tight tolerance the unrolled derivative
is the implicit-function derivative of the converged solution to within the tolerance's
relative size. `finite_difference_check` compares it with central differences of the same
solver.

The metric used here is the window's voltage variation over the customer nodes,
``sum_t sum_i |V_t,i - V_t-1,i|`` (p.u.; the numerator of the VFI).
"""

from __future__ import annotations

import numpy as np
import torch

from gridhvac_env.torchfeeder.batched import BatchedFeeder


def voltage_variation_pu(feeder: BatchedFeeder, residential_kw: torch.Tensor, pv_kw: torch.Tensor,
                         minutes, taps) -> torch.Tensor:
    """Scalar ``sum_t sum_i |V_t,i - V_t-1,i|`` (p.u.) over the customer nodes for residential kW
    (T, n_res), PV kW (T, n_pv), minutes (T,) and taps (T, R) (differentiable in the kW)."""
    v = feeder.solve_voltages(residential_kw, pv_kw, minutes, taps).abs()          # (T, n)
    mask = torch.as_tensor(feeder.customer_node_mask, device=v.device)
    return (v[1:, mask] - v[:-1, mask]).abs().sum()


def finite_difference_check(feeder: BatchedFeeder, residential_kw: np.ndarray, pv_kw: np.ndarray,
                            minutes: np.ndarray, taps: np.ndarray, entries: list[tuple[int, int]],
                            h_kw: float = 0.5) -> dict:
    """Autograd d(voltage variation)/d(residential kW) at `entries` [(minute index, load)] vs
    central differences with step `h_kw`: {"autograd", "finite_difference", "max_rel_err"}."""
    dt = feeder.dtype
    res = torch.as_tensor(residential_kw, dtype=dt).clone().requires_grad_(True)
    pv = torch.as_tensor(pv_kw, dtype=dt)
    value = voltage_variation_pu(feeder, res, pv, minutes, taps)
    (grad,) = torch.autograd.grad(value, res)
    auto, fd = [], []
    with torch.no_grad():
        for t, j in entries:
            plus, minus = res.detach().clone(), res.detach().clone()
            plus[t, j] += h_kw
            minus[t, j] -= h_kw
            f_p = voltage_variation_pu(feeder, plus, pv, minutes, taps)
            f_m = voltage_variation_pu(feeder, minus, pv, minutes, taps)
            fd.append(float((f_p - f_m) / (2.0 * h_kw)))
            auto.append(float(grad[t, j]))
    auto_a, fd_a = np.array(auto), np.array(fd)
    rel = np.abs(auto_a - fd_a) / np.maximum(np.abs(fd_a), 1e-12)
    return {"value_pu": float(value.detach()), "autograd": auto, "finite_difference": fd,
            "max_rel_err": float(rel.max()), "entries": [list(e) for e in entries], "h_kw": h_kw}
