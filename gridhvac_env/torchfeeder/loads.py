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
branch's first node; generation enters it. Pure functions over real tensors, a complex quantity
of n entries being a (B, 2n) tensor of [real | imaginary] halves; no state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gridhvac_env.torchfeeder.network import GEN_PQ, LOAD_I, LOAD_PQ, LOAD_Z, Branches


@dataclass(frozen=True)
class BranchModel:
    """Per-branch constants of the factor g (all (nb,) real tensors).

    g is evaluated without branches: ``g = min(c0 * min(1/x, 1/lo) + c1, k0 + (k1 + k2 u) u)``
    with ``u = max(1/x, 1/hi)``. For loads the interpolation line (first term) lies below the
    model's curve below vmin and above it beyond, and equals the constant-Z value 1 below vlow
    (1/x clamped there); clamping u at 1/vmax gives the constant-Z value above vmax. Generators
    whose low/high constants continue their constant-PQ curve (wye, 3-phase delta) fit the same
    form; the others (1-phase delta: OpenDSS divides their impedance by 3 there too) are
    `exact`: recomputed with the table's thresholds."""

    inv_vbase2: torch.Tensor    # (vcmp_scale / vbase)**2: s = |V|**2 * inv_vbase2 = x**2
    inv_lo: torch.Tensor
    inv_hi: torch.Tensor
    c0: torch.Tensor
    c1: torch.Tensor
    k0: torch.Tensor
    k1: torch.Tensor
    k2: torch.Tensor
    exact: torch.Tensor         # (n_exact,) long, branches with a discontinuous g
    exact_lo: torch.Tensor      # (n_exact,) vmin, vmax, g below vmin, g above vmax, k2 (normal)
    exact_hi: torch.Tensor
    exact_g_lo: torch.Tensor
    exact_g_hi: torch.Tensor
    exact_k2: torch.Tensor


_BIG = 1e300


def branch_model(b: Branches, dtype: torch.dtype, device: torch.device | str) -> BranchModel:
    """The constants of `BranchModel` for the branches `b` (see the module table)."""
    nb = len(b.kind)
    vlow, vmin, vmax = b.vlow_pu, b.vmin_pu, b.vmax_pu
    inv_lo, inv_hi = np.full(nb, _BIG), np.zeros(nb)
    c0, c1 = np.zeros(nb), np.full(nb, _BIG)
    k0, k1, k2 = np.zeros(nb), np.zeros(nb), np.zeros(nb)
    exact = np.zeros(nb, dtype=bool)
    for kind, top in ((LOAD_PQ, 1.0 / vmin), (LOAD_I, np.ones(nb))):
        m = b.kind == kind
        if np.any(m & ~(vmin > vlow)) or np.any(m & ~(vmax > vmin)):
            raise NotImplementedError("loads need vlowpu < vminpu < vmaxpu")
        slope = (top - vlow) / np.where(m, vmin - vlow, 1.0)
        inv_lo[m], inv_hi[m] = 1.0 / vlow[m], 1.0 / vmax[m]
        c1[m] = slope[m]
        c0[m] = (vlow - slope * vlow)[m]
        (k2 if kind == LOAD_PQ else k1)[m] = 1.0
    k0[b.kind == LOAD_Z] = 1.0                      # g = 1 (c1 = BIG keeps the first term out)
    m = b.kind == GEN_PQ
    regular = m & np.isclose(b.z_scale, b.vcmp_scale**2)
    c1[m] = (b.z_scale / vmin**2)[m]
    inv_hi[m] = (1.0 / vmax)[m]
    k2[m] = (b.vcmp_scale**2)[m]
    exact[m & ~regular] = True
    t = lambda a, dt=dtype: torch.as_tensor(np.asarray(a), dtype=dt, device=device)  # noqa: E731
    e = np.nonzero(exact)[0]
    return BranchModel(
        inv_vbase2=t((b.vcmp_scale / b.vbase_v) ** 2), inv_lo=t(inv_lo), inv_hi=t(inv_hi), c0=t(c0), c1=t(c1),
        k0=t(k0), k1=t(k1), k2=t(k2), exact=t(e, torch.long), exact_lo=t(vmin[e] ** 2), exact_hi=t(vmax[e] ** 2),
        exact_g_lo=t((b.z_scale / vmin**2)[e]), exact_g_hi=t((b.z_scale / vmax**2)[e]), exact_k2=t(k2[e]),
    )


def branch_currents(m: BranchModel, y_nom: torch.Tensor, v: torch.Tensor, half: int | None = None) -> torch.Tensor:
    """(B, 2 nb) current of every branch (A, from its first node to its second; negative for
    generators) as [real | imaginary] halves, from ``y_nom = direction * conj(S) / vbase**2``
    (B, 2 nb) and the branch voltages: the first nb columns of each half of `v` (halves of
    width `half`, default nb: v = [Re vb | Im vb])."""
    nb = m.k0.shape[0]
    half = nb if half is None else half
    vr, vi = v[:, :nb], v[:, half:half + nb]
    s = (vr * vr + vi * vi) * m.inv_vbase2                                        # x**2, (B, nb)
    r = torch.rsqrt(s)                                                             # 1 / x
    u = torch.maximum(r, m.inv_hi)
    g = torch.minimum(m.c0 * torch.minimum(r, m.inv_lo) + m.c1, m.k0 + (m.k1 + m.k2 * u) * u)
    if m.exact.numel():
        se = s.index_select(1, m.exact)
        ge = torch.where(se <= m.exact_lo, m.exact_g_lo,
                         torch.where(se > m.exact_hi, m.exact_g_hi, m.exact_k2 / se))
        g = g.index_copy(1, m.exact, ge)
    yr, yi = y_nom[:, :nb] * g, y_nom[:, nb:] * g
    return torch.cat([yr * vr - yi * vi, yr * vi + yi * vr], dim=1)
