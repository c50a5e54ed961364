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
branch's first node; generation enters it.

Branches are grouped by their two terminals into *pairs* (IEEE 34: 90 branches, 48 pairs):
all branches of a pair see the same voltage, so only pair voltages and the pairs' total currents
enter the power flow. Within a pair, each distinct model is a *slot* (branches with identical
terminals and model merge, their powers add: the three PV systems of S844, ...); slot j of pair p
is entry (j, p) of (k, n_pairs) tensors, k the most slots of any pair (empty slots carry no
power). Pure functions over real tensors, a complex quantity of n entries being a (B, 2n)
tensor of [real | imaginary] halves; no state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gridhvac_env.torchfeeder.network import GEN_PQ, LOAD_I, LOAD_PQ, LOAD_Z, Branches


@dataclass(frozen=True)
class SlotLayout:
    """Which pair and slot each branch belongs to."""

    pair_a: np.ndarray          # (n_pairs,) first node of each pair
    pair_b: np.ndarray          # (n_pairs,) second node (GROUND for wye)
    slot: np.ndarray            # (nb,) flat slot index j * n_pairs + p of each branch
    k: int                      # slots per pair
    rep: np.ndarray             # (k * n_pairs,) a branch of each slot, -1 for an empty slot


def slot_layout(b: Branches) -> SlotLayout:
    """Group branches into pairs (same two nodes) and slots (same model within a pair)."""
    pairs: dict[tuple[int, int], int] = {}
    models: dict[tuple, int] = {}
    per_pair: dict[int, int] = {}
    pair_slot = np.empty(len(b.kind), dtype=int)
    slot_j = np.empty(len(b.kind), dtype=int)
    for i in range(len(b.kind)):
        p = pairs.setdefault((int(b.node_a[i]), int(b.node_b[i])), len(pairs))
        key = (p, int(b.kind[i]), round(float(b.vbase_v[i]), 9), float(b.vlow_pu[i]), float(b.vmin_pu[i]),
               float(b.vmax_pu[i]), round(float(b.vcmp_scale[i]), 12), round(float(b.z_scale[i]), 12))
        if key not in models:
            models[key] = per_pair.get(p, 0)
            per_pair[p] = models[key] + 1
        pair_slot[i], slot_j[i] = p, models[key]
    n_pairs, k = len(pairs), max(per_pair.values()) if per_pair else 1
    ab = np.array(list(pairs.keys()), dtype=int).reshape(-1, 2)
    flat = slot_j * n_pairs + pair_slot
    rep = np.full(k * n_pairs, -1)
    rep[flat[::-1]] = np.arange(len(b.kind))[::-1]          # first branch of each slot
    return SlotLayout(pair_a=ab[:, 0], pair_b=ab[:, 1], slot=flat, k=k, rep=rep)


@dataclass(frozen=True)
class SlotModel:
    """Per-slot constants of the factor g, (k, n_pairs) real tensors.

    g is evaluated without branches: ``g = min(c0 * min(1/x, 1/lo) + c1, k0 + (k1 + k2 u) u)``
    with ``u = max(1/x, 1/hi)``. For loads the interpolation line (first term) lies below the
    model's curve below vmin and above it beyond, and equals the constant-Z value 1 below vlow
    (1/x clamped there); clamping u at 1/vmax gives the constant-Z value above vmax. Generators
    whose low/high constants continue their constant-PQ curve (wye, 3-phase delta) fit the same
    form; the others (1-phase delta: OpenDSS divides their impedance by 3 there too) are
    `exact`: recomputed with the table's thresholds. Empty slots: g = 1, no power."""

    inv_vbase2: torch.Tensor    # (vcmp_scale * pair base / vbase)**2: s = |v_pu|**2 * inv_vbase2 = x**2
    inv_lo: torch.Tensor
    inv_hi: torch.Tensor
    c0: torch.Tensor
    c1: torch.Tensor
    k0: torch.Tensor
    k1: torch.Tensor
    k2: torch.Tensor
    exact: torch.Tensor         # (n_exact,) long, flat slots with a discontinuous g
    exact_lo: torch.Tensor      # (n_exact,) vmin**2, vmax**2, g below vmin, g above vmax, k2
    exact_hi: torch.Tensor
    exact_g_lo: torch.Tensor
    exact_g_hi: torch.Tensor
    exact_k2: torch.Tensor


_BIG = 1e30


def slot_model(b: Branches, lay: SlotLayout, pair_base_v: np.ndarray, dtype: torch.dtype,
               device: torch.device | str) -> SlotModel:
    """The constants of `SlotModel` (see the module table) from each slot's branch parameters,
    for pair voltages in per unit of `pair_base_v` (n_pairs,)."""
    ns = lay.k * len(lay.pair_a)
    used = lay.rep >= 0
    i = np.where(used, lay.rep, 0)
    kind = np.where(used, b.kind[i], LOAD_Z)
    vlow, vmin, vmax = b.vlow_pu[i], b.vmin_pu[i], b.vmax_pu[i]
    vcmp, zs = b.vcmp_scale[i], b.z_scale[i]
    inv_lo, inv_hi = np.full(ns, _BIG), np.zeros(ns)
    c0, c1 = np.zeros(ns), np.full(ns, _BIG)
    k0, k1, k2 = np.zeros(ns), np.zeros(ns), np.zeros(ns)
    for kd, top in ((LOAD_PQ, 1.0 / vmin), (LOAD_I, np.ones(ns))):
        m = kind == kd
        if np.any(m & ~((vlow < vmin) & (vmin < vmax))):
            raise NotImplementedError("loads need vlowpu < vminpu < vmaxpu")
        slope = (top - vlow) / np.where(m, vmin - vlow, 1.0)
        inv_lo[m], inv_hi[m] = 1.0 / vlow[m], 1.0 / vmax[m]
        c1[m] = slope[m]
        c0[m] = (vlow - slope * vlow)[m]
        (k2 if kd == LOAD_PQ else k1)[m] = 1.0
    k0[kind == LOAD_Z] = 1.0                       # g = 1 (c1 = BIG keeps the first term out)
    m = kind == GEN_PQ
    c1[m] = (zs / vmin**2)[m]
    inv_hi[m] = 1.0 / vmax[m]
    k2[m] = (vcmp**2)[m]
    e = np.nonzero(m & ~np.isclose(zs, vcmp**2))[0]
    shape = (lay.k, len(lay.pair_a))
    t = lambda a, dt=dtype: torch.as_tensor(np.asarray(a), dtype=dt, device=device)  # noqa: E731
    r = lambda a: t(np.asarray(a, dtype=float).reshape(shape))  # noqa: E731
    base = np.repeat(pair_base_v[None, :], lay.k, axis=0).reshape(-1)             # per flat slot
    inv_vb2 = np.where(used, (vcmp * base / b.vbase_v[i]) ** 2, 1.0)
    return SlotModel(
        inv_vbase2=r(inv_vb2), inv_lo=r(inv_lo), inv_hi=r(inv_hi), c0=r(c0), c1=r(c1), k0=r(k0), k1=r(k1),
        k2=r(k2), exact=t(e, torch.long), exact_lo=t(vmin[e] ** 2), exact_hi=t(vmax[e] ** 2),
        exact_g_lo=t((zs / vmin**2)[e]), exact_g_hi=t((zs / vmax**2)[e]), exact_k2=t(k2[e]),
    )


def pair_currents(m: SlotModel, y_slot: torch.Tensor, x: torch.Tensor, half: int) -> torch.Tensor:
    """(B, 2 n_pairs) total current of every pair (A, from its first node to its second) as
    [real | imaginary] halves, from ``y_slot = direction * conj(S) * pair base / vbase**2`` per
    slot (B, 2 k n_pairs; A per p.u.) and the pair voltages (p.u.): the first n_pairs columns
    of each half of `x` (B, 2 half)."""
    k, npr = m.k0.shape
    bsz = x.shape[0]
    v = x.reshape(bsz, 2, half)[:, :, :npr]                                       # (B, 2, np) [vr; vi]
    s = (v * v).sum(1, keepdim=True) * m.inv_vbase2                              # x**2, (B, k, np)
    r = torch.rsqrt(s)                                                             # 1 / x
    u = torch.maximum(r, m.inv_hi)
    g = torch.minimum(torch.addcmul(m.c1, m.c0, torch.minimum(r, m.inv_lo)),
                      torch.addcmul(m.k0, torch.addcmul(m.k1, m.k2, u), u))
    if m.exact.numel():
        se = s.reshape(bsz, -1).index_select(1, m.exact)
        ge = torch.where(se <= m.exact_lo, m.exact_g_lo,
                         torch.where(se > m.exact_hi, m.exact_g_hi, m.exact_k2 / se))
        g = g.reshape(bsz, -1).index_copy(1, m.exact, ge).reshape(bsz, k, npr)
    y = (y_slot.view(bsz, 2, k, npr) * g.unsqueeze(1)).sum(2)                     # (B, 2, np) [yr; yi]
    yr, yi, vr, vi = y[:, 0], y[:, 1], v[:, 0], v[:, 1]
    return torch.cat([yr * vr - yi * vi, yr * vi + yi * vr], dim=1)


def injection_maps(net, lay: SlotLayout, pair_base_v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Complex maps to ``y_slot = res_kw @ c_res + pv_kw @ c_pv + c_fixed[minute]``:
    (n_res, ns), (n_pv, ns), (1440, ns) with ns = k * n_pairs (pair voltages in p.u. of
    `pair_base_v`)."""
    b = net.branches
    ns = lay.k * len(lay.pair_a)
    pair_of = lay.slot % len(lay.pair_a)
    scale = np.where(b.kind == GEN_PQ, -1.0, 1.0) * pair_base_v[pair_of] / b.vbase_v**2
    c_res = np.zeros((net.n_res, ns), dtype=complex)
    c_pv = np.zeros((net.n_pv, ns), dtype=complex)
    c_fixed = np.zeros((net.shape_p.shape[1] if len(net.shape_p) else 1440, ns), dtype=complex)
    for i in range(len(b.kind)):
        j = lay.slot[i]
        per_kw = scale[i] * 1000.0 * b.share[i]
        if b.res_index[i] >= 0:
            c_res[b.res_index[i], j] += per_kw * (1.0 - 1j * net.res_tan_phi[b.res_index[i]])
        elif b.pv_index[i] >= 0:
            c_pv[b.pv_index[i], j] += per_kw * (1.0 - 1j * net.pv_tan_phi[b.pv_index[i]])
        else:
            sh = b.shape_index[i]
            mp = net.shape_p[sh] if sh >= 0 else 1.0
            mq = net.shape_q[sh] if sh >= 0 else 1.0
            c_fixed[:, j] += scale[i] * (b.p_fixed_w[i] * mp - 1j * b.q_fixed_var[i] * mq)
    return c_res, c_pv, c_fixed
