"""Voltage-dependent branch currents of loads and PV generators, as OpenDSS computes them.

Every load/PV phase is a *branch* with complex power S (VA, per phase) across its voltage V
(L-N for wye, L-L for delta). OpenDSS's current is ``I = conj(S) / vbase**2 * g(x) * V`` with
``x = |V| * vcmp_scale / vbase`` and a piecewise factor ``g`` (OpenDSS Load.pas / Generator.pas):

=============  =====================  ==============================  ================  ==========
kind           x <= lo                lo < x <= mid                   x > vmax          otherwise
=============  =====================  ==============================  ================  ==========
load PQ (1)    1 (const Z, lo=vlow)   |I| linear from vlow to vmin    1/vmax^2          1/x^2
load Z (2)     1 (always)             -                               -                 -
load |I| (5)   1 (lo=vlow)            |I| linear from vlow to vmin    1/vmax            1/x
generator PQ   z_scale/vmin^2 (lo=vmin)  -                            z_scale/vmax^2    vcmp^2/x^2
=============  =====================  ==============================  ================  ==========

In the interpolated band ``g = c0/x + c1`` (the current magnitude is linear in |V| between the
constant-Z current at vlow and the model's current at vmin). Consumption (loads) leaves the
branch's first node; generation enters it. Pure functions over tensors; no state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gridhvac_env.torchfeeder.network import GEN_PQ, LOAD_I, LOAD_PQ, LOAD_Z, Branches


@dataclass(frozen=True)
class BranchModel:
    """Per-branch constants of the piecewise factor g (all (nb,) tensors, real dtype)."""

    inv_vbase: torch.Tensor     # vcmp_scale / vbase: x = |V| * inv_vbase
    lo: torch.Tensor            # x <= lo: g = g_lo
    mid: torch.Tensor           # lo < x <= mid: g = c0 / x + c1
    hi: torch.Tensor            # x > hi: g = g_hi
    g_lo: torch.Tensor
    g_hi: torch.Tensor
    c0: torch.Tensor
    c1: torch.Tensor
    k1: torch.Tensor            # otherwise: g = (k1 + k2 / x) / x
    k2: torch.Tensor
    direction: torch.Tensor     # +1 consumption (load), -1 generation


def branch_model(b: Branches, dtype: torch.dtype, device: torch.device | str) -> BranchModel:
    """The constants of `BranchModel` for the branches `b` (see the module table)."""
    nb = len(b.kind)
    inf = np.full(nb, np.inf)
    lo, mid, hi = inf.copy(), inf.copy(), inf.copy()
    g_lo, g_hi = np.ones(nb), np.ones(nb)
    c0, c1, k1, k2 = np.zeros(nb), np.zeros(nb), np.zeros(nb), np.zeros(nb)
    vlow, vmin, vmax = b.vlow_pu, b.vmin_pu, b.vmax_pu
    span = np.where(vmin > vlow, vmin - vlow, 1.0)
    for kind, top, normal in ((LOAD_PQ, 1.0 / vmin, "pq"), (LOAD_I, np.ones(nb), "i")):
        m = b.kind == kind
        lo[m], mid[m], hi[m] = vlow[m], vmin[m], vmax[m]
        slope = (top - vlow) / span
        c1[m] = slope[m]
        c0[m] = (vlow - slope * vlow)[m]
        g_hi[m] = (1.0 / vmax**2 if normal == "pq" else 1.0 / vmax)[m]
        (k2 if normal == "pq" else k1)[m] = 1.0
    m = b.kind == LOAD_Z
    lo[m] = np.inf                      # always g = 1
    m = b.kind == GEN_PQ
    lo[m], mid[m], hi[m] = vmin[m], vmin[m], vmax[m]
    g_lo[m] = (b.z_scale / vmin**2)[m]
    g_hi[m] = (b.z_scale / vmax**2)[m]
    k2[m] = (b.vcmp_scale**2)[m]
    t = lambda a: torch.as_tensor(np.asarray(a, dtype=float), dtype=dtype, device=device)  # noqa: E731
    return BranchModel(
        inv_vbase=t(b.vcmp_scale / b.vbase_v), lo=t(lo), mid=t(mid), hi=t(hi), g_lo=t(g_lo), g_hi=t(g_hi),
        c0=t(c0), c1=t(c1), k1=t(k1), k2=t(k2), direction=t(np.where(b.kind == GEN_PQ, -1.0, 1.0)),
    )


def branch_currents(m: BranchModel, y_nom: torch.Tensor, v_branch: torch.Tensor) -> torch.Tensor:
    """(B, nb) complex current of every branch (A, from its first node to its second;
    negative for generators), from ``y_nom = direction * conj(S) / vbase**2`` (B, nb) and the
    branch voltages (B, nb) complex."""
    x = v_branch.abs() * m.inv_vbase                                           # (B, nb)
    inv_x = 1.0 / x
    g = torch.where(x <= m.lo, m.g_lo,
                    torch.where(x <= m.mid, m.c0 * inv_x + m.c1,
                                torch.where(x > m.hi, m.g_hi, (m.k1 + m.k2 * inv_x) * inv_x)))
    return y_nom * g * v_branch
