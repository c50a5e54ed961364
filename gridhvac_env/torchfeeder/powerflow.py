"""Batched three-phase power flow in torch: B independent feeders, one fixed-point iteration each.

The network is linear apart from the loads, so with ``Z0 = Y0^-1`` (all regulators at tap 0)
every node voltage is ``V = Z(t) (i_src + J(V))``, ``J`` the load/PV injection currents (see
:mod:`gridhvac_env.torchfeeder.loads`). Only the *port* nodes K (where a branch or a regulator
connects; 62 of IEEE 34's 138) enter the iteration. Regulators at taps t change Y by a small
block-diagonal ``D(t)`` on their 2R port nodes P; by the Woodbury identity

    Z(t) = Z0 - Z0_P M(t) Z0_P^T,   M(t) = (I + D(t) W)^-1 D(t),   W = Z0_PP   (2R x 2R),

so B feeders with different taps share one factorisation and differ only by M (B, 2R, 2R).
One iteration (row form, batch first)::

    V_pre = vnl0_K + J @ A_KK           # taps at 0 (one GEMM shared by all feeders)
    V     = V_pre - (M V_pre[:, P]) @ A_PK   # tap correction (rank 2R)

iterated from a warm start until ``max |dV| / vbase <= tol`` (per feeder; a converged feeder is
frozen, so its result does not depend on the rest of the batch). Every op is a tensor op over
(B, ...): no Python loop over feeders. Ports carry an extra zero slot (index nK) standing for
ground, so that wye branches need no special case. Autograd flows through the iterations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gridhvac_env.torchfeeder.loads import BranchModel, branch_currents, branch_model
from gridhvac_env.torchfeeder.network import GROUND, Network


class PowerFlowError(RuntimeError):
    """The fixed-point iteration did not converge for some feeders of the batch."""

    def __init__(self, feeders: list[int], iterations: int, err_pu: float):
        self.feeders, self.iterations = feeders, iterations
        shown = feeders[:10]
        super().__init__(f"torch power flow did not converge in {iterations} iterations for "
                         f"feeders {shown}{' ...' if len(feeders) > 10 else ''} (max |dV| {err_pu:.3g} pu)")


@dataclass(frozen=True)
class Operators:
    """Everything the iteration needs, as tensors on one device/dtype (built by `operators`)."""

    n_ports: int                # nK (+1 ground slot in every port-sized tensor)
    port_nodes: torch.Tensor    # (nK,) network node of each port
    a_kk: torch.Tensor          # (nK+1, nK+1) complex, Z0_KK^T, ground row/col zero
    a_pk: torch.Tensor          # (nP, nK+1) complex, Z0_KP^T
    a_kn: torch.Tensor          # (nK+1, n) complex, Z0_NK^T (all nodes, for the output)
    a_pn: torch.Tensor          # (nP, n) complex, Z0_NP^T
    w_pp: torch.Tensor          # (nP, nP) complex, Z0_PP
    vnl0_k: torch.Tensor        # (nK+1,) complex, no-load port voltages at tap 0 (0 at ground)
    vnl0_n: torch.Tensor        # (n,) complex, no-load node voltages at tap 0
    inv_vbase_k: torch.Tensor   # (nK+1,) real, 1/vbase of each port (0 at ground)
    inv_vbase_n: torch.Tensor   # (n,) real
    p_slot: torch.Tensor        # (nP,) port slot of regulator node 2r (in) and 2r+1 (out)
    branch_a: torch.Tensor      # (nb,) port slot of each branch's first node
    branch_b: torch.Tensor      # (nb,) port slot of its second node (nK = ground)
    branches: BranchModel
    dy_by_tap: torch.Tensor     # (R, n_taps, 2, 2) complex, Yprim(tap) - Yprim(0) per regulator
    yprim_by_tap: torch.Tensor  # (R, n_taps, 2, 2) complex
    tap_min: int


def operators(net: Network, dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu") -> Operators:
    """Factor the network once (float64 numpy) and move the operators to `dtype`/`device`."""
    cdtype = torch.complex128 if dtype == torch.float64 else torch.complex64
    b, regs = net.branches, net.regulators
    p_nodes = np.stack([regs.node_in, regs.node_out], axis=1).reshape(-1)          # (2R,)
    ports = np.array(sorted(set(b.node_a) | set(b.node_b[b.node_b != GROUND]) | set(p_nodes)), dtype=int)
    slot = {int(n): k for k, n in enumerate(ports)}
    nk = len(ports)
    z0 = np.linalg.inv(net.y0)
    vnl0 = z0 @ net.i_src
    pad = lambda a, rows, cols: np.pad(a, ((0, rows), (0, cols)))  # noqa: E731
    a_kk = pad(z0[np.ix_(ports, ports)].T, 1, 1)
    a_pk = pad(z0[np.ix_(ports, p_nodes)].T, 0, 1)
    a_kn = pad(z0[:, ports].T, 1, 0)
    a_pn = z0[:, p_nodes].T
    inv_vb_n = 1.0 / net.node_vbase_v
    t = lambda a, dt=cdtype: torch.as_tensor(a, dtype=dt, device=device)  # noqa: E731
    k0 = -int(regs.tap_min[0]) if len(regs.names) else 0
    dy = regs.yprim_by_tap - regs.yprim_by_tap[:, k0:k0 + 1]
    return Operators(
        n_ports=nk, port_nodes=t(ports, torch.long), a_kk=t(a_kk), a_pk=t(a_pk), a_kn=t(a_kn), a_pn=t(a_pn),
        w_pp=t(z0[np.ix_(p_nodes, p_nodes)]), vnl0_k=t(np.append(vnl0[ports], 0.0)), vnl0_n=t(vnl0),
        inv_vbase_k=t(np.append(inv_vb_n[ports], 0.0), dtype), inv_vbase_n=t(inv_vb_n, dtype),
        p_slot=t([slot[int(n)] for n in p_nodes], torch.long),
        branch_a=t([slot[int(n)] for n in b.node_a], torch.long),
        branch_b=t([slot[int(n)] if n != GROUND else nk for n in b.node_b], torch.long),
        branches=branch_model(b, dtype, device), dy_by_tap=t(dy), yprim_by_tap=t(regs.yprim_by_tap),
        tap_min=-k0,
    )


def woodbury(ops: Operators, taps: torch.Tensor) -> torch.Tensor:
    """(B, 2R, 2R) complex M(t) = (I + D W)^-1 D for integer taps (B, R)."""
    bsz, nr = taps.shape
    sel = ops.dy_by_tap[torch.arange(nr, device=taps.device), taps - ops.tap_min]   # (B, R, 2, 2)
    d = torch.zeros(bsz, nr, 2, nr, 2, dtype=sel.dtype, device=sel.device)
    r = torch.arange(nr, device=taps.device)
    d[:, r, :, r, :] = sel.permute(1, 0, 2, 3)
    d = d.reshape(bsz, 2 * nr, 2 * nr)
    eye = torch.eye(2 * nr, dtype=d.dtype, device=d.device)
    return torch.linalg.solve(eye + d @ ops.w_pp, d)


def injections(ops: Operators, y_nom: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """(B, nK+1) complex port injection currents J(V) of the branches at port voltages v."""
    vb = v.index_select(1, ops.branch_a) - v.index_select(1, ops.branch_b)       # (B, nb)
    i = branch_currents(ops.branches, y_nom, vb)                                 # a -> b
    j = torch.zeros_like(v)
    return j.index_add(1, ops.branch_a, -i).index_add(1, ops.branch_b, i)


def fixed_point(ops: Operators, j: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """(B, nK+1) port voltages produced by injections j with tap correction m."""
    v_pre = ops.vnl0_k + j @ ops.a_kk
    d = torch.bmm(m, v_pre[:, ops.p_slot].unsqueeze(2)).squeeze(2)               # (B, 2R)
    return v_pre - d @ ops.a_pk


def solve(ops: Operators, y_nom: torch.Tensor, m: torch.Tensor, v0: torch.Tensor, *,
          tol_pu: float = 1e-6, max_iter: int = 100) -> tuple[torch.Tensor, torch.Tensor, int]:
    """Iterate ``v <- fixed_point(J(v))`` from v0 (B, nK+1) to ``max |dv|/vbase <= tol_pu``.

    Returns (v, j, iterations): the port voltages, the injections that produced them (so that
    `node_voltages(ops, j, m)` agrees with v at the ports) and the iterations done (max over
    the batch). Raises `PowerFlowError` naming the feeders that did not converge."""
    v = v0
    active = torch.ones(v.shape[0], dtype=torch.bool, device=v.device)
    j = torch.zeros_like(v)
    it = 0
    err = None
    for it in range(1, max_iter + 1):
        j_new = injections(ops, y_nom, v)
        v_new = fixed_point(ops, j_new, m)
        err = ((v_new - v).abs() * ops.inv_vbase_k).amax(dim=1)                 # (B,)
        keep = active.unsqueeze(1)
        v = torch.where(keep, v_new, v)
        j = torch.where(keep, j_new, j)
        active = active & (err > tol_pu)
        if not bool(active.any()):
            return v, j, it
    bad = torch.nonzero(active).flatten().tolist()
    raise PowerFlowError(bad, it, float(err[active].max()))


def node_voltages(ops: Operators, j: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """(B, n) complex voltage of every node (V) from the injections j and tap correction m."""
    u = (ops.vnl0_k + j @ ops.a_kk)[:, ops.p_slot]                               # (B, 2R)
    d = torch.bmm(m, u.unsqueeze(2)).squeeze(2)
    return ops.vnl0_n + j @ ops.a_kn - d @ ops.a_pn
