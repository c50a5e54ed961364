"""Batched three-phase power flow in torch: B independent feeders, one fixed-point iteration each.

The network is linear apart from the loads: with ``Z0 = Y0^-1`` (all regulators at tap 0) and
E the incidence of the loads' terminal pairs (pair k from node a_k to b_k), every node voltage is
``V = Z(t) (i_src - E c)``, c the pairs' total currents (:mod:`gridhvac_env.torchfeeder.loads`). The
iteration runs on what the nonlinearity and the regulators see: the pair voltages
``vb = E^T V`` and the 2R regulator nodes P. Regulators at taps t change Y by a small
block-diagonal ``D(t)`` on P; by the Woodbury identity

    Z(t) = Z0 - Z0_P M(t) Z0_P^T,   M(t) = (I + D(t) W)^-1 D(t),   W = Z0_PP   (2R x 2R),

so B feeders with different taps share one factorisation and differ only by M (B, 2R, 2R complex).
One iteration (row form, batch first)::

    c            = currents(vb)                          # elementwise
    [vb, vP]_pre = [vb, vP]_nl0 + c @ A                  # taps at 0: one GEMM for all feeders
    d            = M vP_pre                              # (B, 2R) per feeder
    [vb, vP]     = [vb, vP]_pre - d @ C                  # tap correction (rank 2R)

iterated (with Anderson acceleration) from a warm start until the largest change of a pair or
regulator-node voltage is ``<= tol`` p.u. (the state is per unit of the node bases). Every op is a tensor op over
(B, ...): no Python loop over feeders, no gather or scatter in the loop. Autograd flows through
the iterations. All node voltages follow from the final c and d by one more GEMM.

Complex quantities are real tensors: n complex entries are (B, 2n) [real | imaginary]; a complex
matrix A acting on row vectors is ``[[Re A, Im A], [-Im A, Re A]]`` (`row_matrix`; M too, one
(2nP, 2nP) matrix per feeder). torch's CPU complex128 matmul and several
complex elementwise ops are an order of magnitude slower than these real ones.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from gridhvac_env.torchfeeder.loads import SlotLayout, SlotModel, pair_currents, slot_layout, slot_model
from gridhvac_env.torchfeeder.network import GROUND, Network


class PowerFlowError(RuntimeError):
    """The fixed-point iteration did not converge for some feeders of the batch."""

    def __init__(self, feeders: list[int], iterations: int, err_pu: float):
        self.feeders, self.iterations = feeders, iterations
        shown = feeders[:10]
        why = "diverged (non-finite voltages)" if err_pu != err_pu else f"max |dV| {err_pu:.3g} pu"
        super().__init__(f"torch power flow did not converge in {iterations} iterations for "
                         f"feeders {shown}{' ...' if len(feeders) > 10 else ''} ({why})")


def row_matrix(a: np.ndarray) -> np.ndarray:
    """Real (2n, 2m) form of complex (n, m) `a` acting on row vectors [re | im]."""
    return np.block([[a.real, a.imag], [-a.imag, a.real]])


def halves(x: torch.Tensor) -> torch.Tensor:
    """Complex (B, n) from a real (B, 2n) [re | im] tensor."""
    n = x.shape[-1] // 2
    return torch.complex(x[..., :n], x[..., n:])


@dataclass(frozen=True)
class Operators:
    """Everything the iteration needs, as real tensors on one device/dtype (see `operators`)."""

    nb: int                     # branch pairs (the loads' terminal pairs; see loads.SlotLayout)
    np_: int                    # regulator nodes P (2R)
    nx: int                     # nb + nP: the state is x = [vb | u] p.u., real (B, 2 nx) [Re x | Im x]
    a_x: torch.Tensor           # (2nb, 2nx) pair currents c -> x at taps 0
    c_x: torch.Tensor           # (2nP, 2nx) d -> tap correction of x
    x_nl0: torch.Tensor         # (2nx,) no-load x at taps 0
    p_index: torch.Tensor       # (2nP,) columns of [Re vP | Im vP] in the state
    a_n: torch.Tensor           # (2nb, 2n) c -> all node voltages (p.u.) at taps 0
    layout: SlotLayout
    c_n: torch.Tensor           # (2nP, 2n) d -> their tap correction
    v_nl0: torch.Tensor         # (2n,) no-load node voltages (p.u.) at taps 0
    base_x: torch.Tensor        # (nx,) float64, voltage base of each state entry (V)
    base_p: torch.Tensor        # (nP,) complex128, that of the u entries (to scale M)
    wt_pp: torch.Tensor         # (nP, nP) complex128, Z0_PP T (for M)
    t_mat: torch.Tensor         # (nP, nP) complex128, T (d = T d')
    branches: SlotModel
    dy_by_tap: torch.Tensor     # (R, n_taps, 2, 2) complex128, Yprim(tap) - Yprim(0)
    dyu_by_tap: torch.Tensor    # (R, n_taps, 2, 2) complex128, the same times U^-1 (per block)
    yprim_by_tap: torch.Tensor  # (R, n_taps, 2, 2) complex128
    tap_min: int

    def vp(self, x: torch.Tensor) -> torch.Tensor:
        """(B, nP) complex128 regulator-node voltages (V; in, out per regulator) from a state x."""
        base = self.base_x[self.nb:]
        u = torch.complex(x[:, self.nb:self.nx].double() * base, x[:, self.nx + self.nb:].double() * base)
        vp = u.clone()
        vp[:, 1::2] = u[:, 0::2] + u[:, 1::2]                  # V_out = V_in + (V_out - V_in)
        return vp

    def vb(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 2nb) branch voltages [re | im] from a state x (a copy)."""
        return torch.cat([x[:, :self.nb], x[:, self.nx:self.nx + self.nb]], dim=1)


def operators(net: Network, dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu") -> Operators:
    """Factor the network once (float64 numpy) and move the operators to `dtype`/`device`."""
    b, regs = net.branches, net.regulators
    lay = slot_layout(b)
    n, nb = len(net.node_names), len(lay.pair_a)
    p_nodes = np.stack([regs.node_in, regs.node_out], axis=1).reshape(-1)          # (nP,)
    e = np.zeros((n, nb))                                   # pair incidence
    e[lay.pair_a, np.arange(nb)] = 1.0
    grounded = lay.pair_b == GROUND
    e[lay.pair_b[~grounded], np.nonzero(~grounded)[0]] = -1.0
    z0 = np.linalg.inv(net.y0)
    v_nl0 = z0 @ net.i_src
    z_e = z0 @ e                                            # (n, nb): node voltage per unit current
    # Regulator coordinates, per regulator (in, out): the state holds u = U vP = (V_in, V_out - V_in)
    # and the correction currents are d' = T^-1 d = (d_in + d_out, d_out), so that neither the
    # nearly equal voltages nor the large, nearly opposite correction currents of a nearly ideal
    # regulator are ever subtracted at run time (float32 would lose them).
    nr = len(regs.names)
    u_blk, t_blk = np.array([[1.0, 0.0], [-1.0, 1.0]]), np.array([[1.0, -1.0], [0.0, 1.0]])
    u_mat, t_mat = np.kron(np.eye(nr), u_blk), np.kron(np.eye(nr), t_blk)
    # column form: vb = E^T V, u = U V[P]; V = v_nl0 - Z0 E c - Z0_P T d'
    z_pt = z0[:, p_nodes] @ t_mat                           # (n, nP)
    a_b, a_p = -(e.T @ z_e), -(u_mat @ z_e[p_nodes])        # (nb, nb), (nP, nb)
    c_b, c_p = e.T @ z_pt, u_mat @ z_pt[p_nodes]            # (nb, nP), (nP, nP)
    w_pp = z0[np.ix_(p_nodes, p_nodes)]

    def state_matrix(col_b: np.ndarray, col_p: np.ndarray) -> np.ndarray:
        """Row-form real matrix of (column-form) x = [col_b; col_p] u: rows [Re u | Im u],
        columns the state [Re x | Im x]."""
        return row_matrix(np.concatenate([col_b, col_p], axis=0).T)

    # The state is per unit: each pair voltage of its first node's base, both entries of a
    # regulator's u of its input node's base; node outputs per unit of their own base.
    base_x = np.concatenate([net.node_vbase_v[lay.pair_a], net.node_vbase_v[np.repeat(regs.node_in, 2)]])
    base_x2, base_n2 = np.tile(base_x, 2), np.tile(net.node_vbase_v, 2)
    t = lambda a, dt=dtype: torch.as_tensor(np.ascontiguousarray(a), dtype=dt, device=device)  # noqa: E731
    k0 = -int(regs.tap_min[0]) if len(regs.names) else 0
    dy = regs.yprim_by_tap - regs.yprim_by_tap[:, k0:k0 + 1]
    nx = nb + len(p_nodes)
    x_nl0 = np.concatenate([e.T @ v_nl0, u_mat @ v_nl0[p_nodes]])
    return Operators(
        nb=nb, np_=len(p_nodes), nx=nx,
        a_x=t(state_matrix(a_b, a_p) / base_x2), c_x=t(-state_matrix(c_b, c_p) / base_x2),
        x_nl0=t(np.concatenate([x_nl0.real, x_nl0.imag]) / base_x2),
        p_index=t(np.concatenate([np.arange(nb, nx), np.arange(nx + nb, 2 * nx)]), torch.long),
        a_n=t(row_matrix(-z_e.T) / base_n2), c_n=t(row_matrix(-z_pt.T) / base_n2),
        v_nl0=t(np.concatenate([v_nl0.real, v_nl0.imag]) / base_n2),
        base_x=t(base_x, torch.float64), base_p=t(base_x[nb:], torch.complex128),
        wt_pp=t(w_pp @ t_mat, torch.complex128), t_mat=t(t_mat, torch.complex128),
        dyu_by_tap=t(dy @ np.linalg.inv(u_blk), torch.complex128),
        layout=lay, branches=slot_model(b, lay, base_x[:nb], dtype, device), dy_by_tap=t(dy, torch.complex128),
        yprim_by_tap=t(regs.yprim_by_tap, torch.complex128), tap_min=-k0,
    )


def woodbury(ops: Operators, taps: torch.Tensor) -> torch.Tensor:
    """(B, 2nP, 2nP) row form (`row_matrix`, batched) of T^-1 M(t) U^-1, M(t) = (I + D W)^-1 D,
    for integer taps (B, R): ``[Re u | Im u] @ it`` gives the correction currents
    ``[Re d' | Im d']`` of the state's u. Computed in complex128 as
    ``solve((I + D W) T, D U^-1)`` with D block diagonal (one 2x2 block per regulator)."""
    bsz, nr = taps.shape
    k = taps - ops.tap_min
    r = torch.arange(nr, device=taps.device)
    d, du = ops.dy_by_tap[r, k], ops.dyu_by_tap[r, k]                              # (B, R, 2, 2)
    wt = ops.wt_pp.view(nr, 2, 2 * nr)                                            # rows of W T
    lhs = (d[..., 0:1] * wt[:, 0].unsqueeze(1) + d[..., 1:2] * wt[:, 1].unsqueeze(1)).reshape(bsz, 2 * nr, 2 * nr)
    lhs = lhs + ops.t_mat
    rhs = torch.zeros(bsz, nr, 2, nr, 2, dtype=du.dtype, device=du.device)
    rhs.diagonal(dim1=1, dim2=3).copy_(du.permute(0, 2, 3, 1))                      # block diagonal
    mt = (torch.linalg.solve(lhs, rhs.reshape(bsz, 2 * nr, 2 * nr)) * ops.base_p).mT   # u in p.u.
    rows = torch.cat([torch.cat([mt.real, mt.imag], dim=2), torch.cat([-mt.imag, mt.real], dim=2)], dim=1)
    return rows.to(ops.a_x.dtype)


def tap_correction(ops: Operators, x_pre: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """(B, 2nP) correction currents d' = (T^-1 M U^-1) u_pre (real [re | im]), m as `woodbury`."""
    return torch.bmm(x_pre.index_select(1, ops.p_index).unsqueeze(1), m).squeeze(1)


def linear_part(ops: Operators, c: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """(B, 2nx) state produced by pair currents c (B, 2nb) with tap correction m (two GEMMs)."""
    x_pre = torch.addmm(ops.x_nl0, c, ops.a_x)
    return torch.addmm(x_pre, tap_correction(ops, x_pre, m), ops.c_x)


def no_load_state(ops: Operators, m: torch.Tensor) -> torch.Tensor:
    """(B, 2nx) state of the no-load feeders at the taps of m (the cold start)."""
    return linear_part(ops, torch.zeros(m.shape[0], 2 * ops.nb, dtype=ops.a_x.dtype, device=m.device), m)


def change_pu(dx: torch.Tensor) -> torch.Tensor:
    """(B,) largest |dv| (p.u.) over the pair and regulator-node voltages of a state change."""
    return (dx * dx).view(dx.shape[0], 2, -1).sum(1).amax(dim=1).sqrt()


def _ratio(num: torch.Tensor, den: torch.Tensor) -> torch.Tensor:
    """num / den where den > 0, else 0 (no inf or NaN in any dtype)."""
    pos = den > 0
    return torch.where(pos, num, torch.zeros_like(num)) / torch.where(pos, den, torch.ones_like(den))


def anderson(r: torch.Tensor, dr: list[torch.Tensor], dg: list[torch.Tensor]) -> torch.Tensor:
    """(B, 2nx) Anderson correction ``dG gamma``, gamma minimising |r - dR gamma| over the last
    one or two iterate differences (closed-form 2x2 least squares per row; a singular system
    falls back to the latest difference, a zero one to no correction)."""
    if len(dr) == 1:
        return _ratio((r * dr[0]).sum(1), (dr[0] * dr[0]).sum(1)).unsqueeze(1) * dg[0]
    a11, a12, a22 = (dr[0] * dr[0]).sum(1), (dr[0] * dr[1]).sum(1), (dr[1] * dr[1]).sum(1)
    b1, b2 = (r * dr[0]).sum(1), (r * dr[1]).sum(1)
    det = a11 * a22 - a12 * a12
    ok = det > 1e-6 * a11 * a22
    g1 = torch.where(ok, _ratio(a22 * b1 - a12 * b2, det), torch.zeros_like(det))
    g2 = torch.where(ok, _ratio(a11 * b2 - a12 * b1, det), _ratio(b2, a22))
    return g1.unsqueeze(1) * dg[0] + g2.unsqueeze(1) * dg[1]


ANDERSON_DEPTH = 2
CHORD_FD_STEP_PU = 1e-3
"""Finite-difference step (p.u.) of the load currents' derivative in :func:`chord_matrix`."""
CHORD_SLOW_RATIO = 0.5
"""A row whose residual shrank by less than this factor takes a plain step next (safeguard)."""


def chord_evaluation(ops: Operators, y_nom: torch.Tensor, x: torch.Tensor, m: torch.Tensor,
                     chord: torch.Tensor, err_prev: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """One chord iteration from x (B, 2nx): (the next x, g = F(x), the pair currents c that gave
    it, the residual |F(x) - x| (B,) p.u.). The next x is ``x + (g - x) P``, or ``g`` for a
    row whose residual shrank by less than `CHORD_SLOW_RATIO` since `err_prev` (B,)."""
    c = pair_currents(ops.branches, y_nom, x, ops.nx)
    g = linear_part(ops, c, m)
    r = g - x
    err = change_pu(r)
    x_next = torch.where((err > CHORD_SLOW_RATIO * err_prev).unsqueeze(1), g, torch.addmm(x, r, chord))
    return x_next, g, c, err


@dataclass(frozen=True)
class Kernels:
    """The parts of an iteration, eager or fused by ``torch.compile``: the load currents (the
    Anderson iteration) and one whole chord evaluation (currents, linear part, residual, step;
    the GEMMs become calls to the BLAS inside the fused code)."""

    currents: Callable = pair_currents
    chord_evaluation: Callable = chord_evaluation


EAGER = Kernels()


def compiled_kernels() -> Kernels:
    """`Kernels` through ``torch.compile`` (dynamic batch size; compiled at first use)."""
    return Kernels(currents=torch.compile(pair_currents, dynamic=True),
                   chord_evaluation=torch.compile(chord_evaluation, dynamic=True))


def chord_matrix(ops: Operators, y_nom: torch.Tensor, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """(2nx, 2nx) row-form ``(I - J)^-1``, J the Jacobian of the iteration map at the batch's mean
    state (mean injections `y_nom`, state `x`, tap matrices `m`): the preconditioner of the
    chord (fixed-Jacobian Newton) iteration ``x <- x + (F(x) - x) P``.

    The load currents of a pair depend only on that pair's voltage, so their 2x2 derivative
    blocks come from four evaluations (every pair's real, then imaginary, part moved by
    +-`CHORD_FD_STEP_PU` at once); the linear part's matrix from the unit pair currents. The
    inverse is taken in float64. Not differentiated (a constant of the iteration)."""
    with torch.no_grad():
        nx, nb = ops.nx, ops.nb
        y1, x1, m1 = y_nom.mean(0, keepdim=True), x.mean(0, keepdim=True), m.mean(0, keepdim=True)
        h = CHORD_FD_STEP_PU
        step = torch.zeros(4, 2 * nx, dtype=x.dtype, device=x.device)
        step[0, :nb], step[1, :nb], step[2, nx:nx + nb], step[3, nx:nx + nb] = h, -h, h, -h
        c = pair_currents(ops.branches, y1.expand(4, -1), x1 + step, nx)          # (4, 2nb)
        d_re, d_im = (c[0] - c[1]) / (2 * h), (c[2] - c[3]) / (2 * h)             # (2nb,) each
        p = torch.arange(nb, device=x.device)
        dc = torch.zeros(2 * nx, 2 * nb, dtype=x.dtype, device=x.device)         # dc = dx @ dc
        dc[p, p], dc[p, nb + p] = d_re[:nb], d_re[nb:]
        dc[nx + p, p], dc[nx + p, nb + p] = d_im[:nb], d_im[nb:]
        eye = torch.eye(2 * nb, dtype=x.dtype, device=x.device)
        lin = linear_part(ops, eye, m1.expand(2 * nb, -1, -1)) - linear_part(ops, eye[:1] * 0, m1)   # (2nb, 2nx)
        jac = (dc @ lin).double()
        inv = torch.linalg.inv(torch.eye(2 * nx, dtype=torch.float64, device=x.device) - jac)
        return inv.to(x.dtype)


def solve(ops: Operators, y_nom: torch.Tensor, m: torch.Tensor, x0: torch.Tensor, *,
          tol_pu: float = 1e-6, max_iter: int = 100, kernels: Kernels = EAGER,
          chord: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, int]:
    """Iterate from state x0 until the fixed-point residual ``|F(x) - x|`` is ``<= tol_pu`` p.u.
    on every pair and regulator-node voltage. With `chord` (a :func:`chord_matrix`) the step is
    the chord iteration ``x + (F(x) - x) P`` (a row whose residual shrank by less than
    `CHORD_SLOW_RATIO` takes the plain step ``F(x)`` instead); without, the plain step with
    Anderson acceleration of depth `ANDERSON_DEPTH` (the iteration map's dominant eigenvalues
    are real and negative here; this saves a quarter of the iterations).

    Returns (x, c, iterations): x = F(x_last), the pair currents c that produced it (so that
    `node_voltages(ops, c, m)` is consistent with x) and the iterations done (max over the
    batch). All rows in work iterate until half of them have converged; the converged ones are
    then written out and the rest continue alone (so a row may iterate past its own
    convergence; its result then moves by less than the tolerance). Raises `PowerFlowError`
    naming the feeders that did not converge."""
    bsz = x0.shape[0]
    x_out = torch.empty_like(x0)
    c_out = torch.empty(bsz, 2 * ops.nb, dtype=x0.dtype, device=x0.device)
    rows = None                                         # indices of the rows in work (None: all)
    x, y, mm = x0, y_nom, m
    r_prev = g_prev = err_prev = None
    dr: list[torch.Tensor] = []
    dg: list[torch.Tensor] = []
    it, err, live = 0, None, None
    if chord is not None:
        err_prev = torch.full((bsz,), float("inf"), dtype=x0.dtype, device=x0.device)
    for it in range(1, max_iter + 1):
        if chord is not None:
            x_next, g, c, err = kernels.chord_evaluation(ops, y, x, mm, chord, err_prev)
        else:
            c = kernels.currents(ops.branches, y, x, ops.nx)
            g = linear_part(ops, c, mm)
            r = g - x
            err = change_pu(r)
        live = ~(err <= tol_pu)                         # NaN (a diverged row) counts as live
        n_live = int(live.sum())
        if n_live and not bool(torch.isfinite(err).all()):     # a converged row's err is finite
            bad = (rows if rows is not None else torch.arange(bsz, device=x0.device))[~torch.isfinite(err)]
            raise PowerFlowError(bad.tolist(), it, float("nan"))
        if chord is not None:
            x, err_prev = x_next, err
        elif ANDERSON_DEPTH and r_prev is not None:
            dr, dg = (dr + [r - r_prev])[-ANDERSON_DEPTH:], (dg + [g - g_prev])[-ANDERSON_DEPTH:]
            x = g - anderson(r, dr, dg)
            r_prev, g_prev = r, g
        else:
            x = g
            r_prev, g_prev = r, g
        if n_live == 0 or 2 * n_live <= live.shape[0]:  # write the rows out; continue with the live
            x_out = g if rows is None else x_out.index_copy(0, rows, g)
            c_out = c if rows is None else c_out.index_copy(0, rows, c)
            if n_live == 0:
                return x_out, c_out, it
            keep = torch.nonzero(live).squeeze(1)
            rows = keep if rows is None else rows[keep]
            x, y, mm = x[keep], y[keep], mm[keep]
            if chord is None:
                r_prev, g_prev = r_prev[keep], g_prev[keep]
                dr, dg = [t[keep] for t in dr], [t[keep] for t in dg]
            else:
                err_prev = err_prev[keep]
            live = live[keep]
    bad = rows if rows is not None else torch.arange(bsz)
    raise PowerFlowError(bad[live].tolist(), it, float(err.max()))


def node_voltages_real(ops: Operators, c: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """(B, 2n) [Re V | Im V] p.u. of every node from the pair currents c."""
    x_pre = torch.addmm(ops.x_nl0, c, ops.a_x)
    return torch.addmm(torch.addmm(ops.v_nl0, c, ops.a_n), tap_correction(ops, x_pre, m), ops.c_n)


def magnitude_pu(v_real: torch.Tensor) -> torch.Tensor:
    """(B, n) |V| p.u. from [Re V | Im V] p.u. (B, 2n)."""
    n = v_real.shape[1] // 2
    return torch.sqrt(v_real[:, :n] ** 2 + v_real[:, n:] ** 2)


def node_voltages(ops: Operators, c: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """(B, n) complex voltage (p.u.) of every node from the pair currents c."""
    return halves(node_voltages_real(ops, c, m))
