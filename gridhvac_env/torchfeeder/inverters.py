"""Smart-inverter PV in the torch feeder: the curves of :mod:`gridhvac_env.grid.inverters` settled
as OpenDSS's InvControl settles them within one minute's solution.

What OpenDSS does with the project's settings (InvControl.pas, PVSystem.pas; the commands of
``gridhvac_env.grid.inverters``): at every control iteration each InvControl reads its PVSystem's
voltage (``monVoltageCalc=AVG``: the mean of the phase-to-ground magnitudes over the element's
voltage base; the single-phase delta systems: the line-to-line magnitude over
``MonBusesVBase``), and moves the kvar (``RefReactivePower=VARMAX``: target = volt-var(V) ×
kvarMax, kvarMax = kVA) and the kW limit (``VoltwattYAxis=PMPPPU``: target = volt-watt(V) ×
Pmpp) part of the way to its target (``deltaQ_factor``/``deltaP_factor`` adapted by OpenDSS),
acting again while V moved more than ``VoltageChangeTolerance`` or the output is off its
target by more than ``VarChangeTolerance``/``ActivePChangeTolerance``. The PVSystem delivers
``P = min(available kW, kW limit, sqrt(kVA² - Q²))`` (var priority) and Q (within ±kvarMax);
with ``%cutin = %cutout = 0`` the inverter stays on, so Q follows the curve at night too.

The batched feeder runs the InvControls inside its control loop, one `InverterState.control_step`
per control iteration, beside the regulators (sampled at every iteration, as OpenDSS's are):

- the kvar (``volt-var``, ``volt-var+volt-watt``) follows OpenDSS's own volt-var iteration
  (`InverterState.opendss_volt_var_step`: the triggers, the adaptive ``deltaQ_factor`` carried
  from step to step, the fresh state of a rebuilt circuit), so the regulators see the
  intermediate voltages OpenDSS's see and tap where OpenDSS taps;
- the volt-watt kW limit takes the plain fixed point ``limit = Pmpp · vw(V)``
  (`InverterState.limit_step`: the settled state OpenDSS converges to, the loop gain being
  well below 1), not OpenDSS's damped ``deltaP_factor`` path to it.

`BatchedFeeder.solve_voltages` (control-free, taps given) settles the fixed point with
`settle_step`; the step is differentiable (min, clamp, abs), so the unrolled iteration carries
autograd to the kW inputs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from gridhvac_env.grid.inverters import (CATEGORY_B_VOLT_VAR, CATEGORY_B_VOLT_WATT, PV_KVA_PER_KW,
                                    VAR_CHANGE_TOLERANCE_PU, VOLTAGE_CHANGE_TOLERANCE_PU, InverterCurve,
                                    check_inverter_control)
from gridhvac_env.torchfeeder.network import GROUND, Network

__all__ = ["TORCH_INVERTER_TOL_PU", "InverterModel", "InverterState", "curve_values", "inverter_model"]

TORCH_INVERTER_TOL_PU = 1e-7
"""`settle_step`'s fixed point is settled when no inverter's kvar moved more than this × its
kVA and no kW limit more than this × its Pmpp in a step (tighter than OpenDSS's tolerances, so
the state is the curve's own point and the difference to OpenDSS is OpenDSS's stopping error)."""


def curve_values(curve: InverterCurve, v_pu: torch.Tensor) -> torch.Tensor:
    """`curve` at `v_pu` (any shape): linear between its points, constant outside, as
    ``InverterCurve.__call__`` (a sum of clamped ramps, differentiable)."""
    out = torch.full_like(v_pu, curve.y[0])
    for (a, ya), (b, yb) in zip(zip(curve.v_pu, curve.y), zip(curve.v_pu[1:], curve.y[1:])):
        out = out + (yb - ya) / (b - a) * torch.clamp(v_pu - a, 0.0, b - a)
    return out


@dataclass(frozen=True)
class InverterModel:
    """The inverters of a torch feeder under one mode of ``inverters.INVERTER_CONTROLS`` (not
    ``none``)."""

    mode: str
    volt_var: bool
    volt_watt: bool
    kva: torch.Tensor          # (n_pv,) kVA rating
    pmpp_kw: torch.Tensor      # (n_pv,) kW rating
    mon_w: torch.Tensor        # (n_nodes, n_pv) node |V| p.u. -> monitored p.u. (own terminals)
    ll_pv: torch.Tensor        # (n_ll,) long, the PV systems monitored line to line (single-phase delta)
    ll_a: torch.Tensor         # (n_ll,) long, first node of each one's line-to-line pair
    ll_b: torch.Tensor         # (n_ll,) long, second node
    ll_scale_a: torch.Tensor   # (n_ll,) node base / line-to-line base (V/V)
    ll_scale_b: torch.Tensor
    c_pq: torch.Tensor         # (2 n_pv, 2 ns) slot map of [kW delivered | kvar injected]
    curves: tuple[InverterCurve, InverterCurve]   # (volt-var, volt-watt)

    def monitored_v_pu(self, v_real: torch.Tensor) -> torch.Tensor:
        """(B, n_pv) the voltage each InvControl reads (p.u.) from node voltages [Re | Im] p.u.
        (B, 2 n_nodes)."""
        n = v_real.shape[1] // 2
        vr, vi = v_real[:, :n], v_real[:, n:]
        own = torch.sqrt(vr * vr + vi * vi) @ self.mon_w
        if not self.ll_pv.numel():
            return own
        dr = vr[:, self.ll_a] * self.ll_scale_a - vr[:, self.ll_b] * self.ll_scale_b
        di = vi[:, self.ll_a] * self.ll_scale_a - vi[:, self.ll_b] * self.ll_scale_b
        return own.index_copy(1, self.ll_pv, torch.sqrt(dr * dr + di * di))

    def targets(self, v_mon: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """((B, n_pv) kvar, (B, n_pv) kW limit) the curves ask at the monitored voltages."""
        vv, vw = self.curves
        q = self.kva * curve_values(vv, v_mon) if self.volt_var else torch.zeros_like(v_mon)
        lim = (self.pmpp_kw * curve_values(vw, v_mon) if self.volt_watt
               else self.pmpp_kw.expand_as(v_mon))
        return q, lim

    def delivered_kw(self, pv_kw: torch.Tensor, q_kvar: torch.Tensor, limit_kw: torch.Tensor) -> torch.Tensor:
        """(B, n_pv) kW delivered: available, capped by the kW limit and by the kVA left beside
        the kvar (var priority)."""
        room = torch.sqrt(torch.clamp(self.kva * self.kva - q_kvar * q_kvar, min=0.0))
        return torch.minimum(torch.minimum(pv_kw, limit_kw), room)


def inverter_model(net: Network, mode: str, c_pv: torch.Tensor, *,
                   kva_per_kw: float = PV_KVA_PER_KW, volt_var: InverterCurve = CATEGORY_B_VOLT_VAR,
                   volt_watt: InverterCurve = CATEGORY_B_VOLT_WATT) -> InverterModel | None:
    """The `InverterModel` of `net`'s PV under `mode` (None for ``none``): monitored nodes from
    its PV branches (a PV system with one branch between two nodes is single-phase delta),
    ratings from its tables, and the slot map of the injected kvar from `c_pv` (n_pv, 2 ns), the
    feeder's [re | im] map of unity-power-factor PV kW."""
    check_inverter_control(mode)
    if mode == "none":
        return None
    if net.n_pv == 0:
        raise ValueError(f"inverter_control={mode!r} needs a feeder with PV")
    if np.any(net.pv_tan_phi != 0.0):
        raise NotImplementedError("the torch inverters start from unity-power-factor PV generators")
    rated = np.asarray(net.tables.pv_kw_rated, dtype=float)
    if not (rated > 0).all():
        raise ValueError(f"inverter_control={mode!r} needs every PV system's kW rating > 0")
    b, n = net.branches, len(net.node_names)
    mon = np.zeros((n, net.n_pv))
    ll: list[tuple[int, int, int, float, float]] = []    # (pv, node a, node b, scale a, scale b)
    for j in range(net.n_pv):
        rows = np.nonzero(b.pv_index == j)[0]
        if len(rows) == 1 and b.node_b[rows[0]] != GROUND:        # single-phase delta: line to line
            r = rows[0]
            ll.append((j, b.node_a[r], b.node_b[r], net.node_vbase_v[b.node_a[r]] / b.vbase_v[r],
                       net.node_vbase_v[b.node_b[r]] / b.vbase_v[r]))
            continue
        for r in rows:                                            # mean phase-to-ground |V| / Vbase
            mon[b.node_a[r], j] += net.node_vbase_v[b.node_a[r]] / b.vbase_v[r] / len(rows)
    dt, dev = c_pv.dtype, c_pv.device
    t = lambda a, d=dt: torch.as_tensor(a, dtype=d, device=dev)  # noqa: E731
    ns = c_pv.shape[1] // 2
    c_q = torch.cat([c_pv[:, ns:], -c_pv[:, :ns]], dim=1)          # -j × the kW map
    col = lambda k, d=torch.long: t([x[k] for x in ll], d)  # noqa: E731
    return InverterModel(
        mode=mode, volt_var="volt-var" in mode, volt_watt="volt-watt" in mode,
        kva=t(rated * kva_per_kw), pmpp_kw=t(rated), mon_w=t(mon), ll_pv=col(0), ll_a=col(1), ll_b=col(2),
        ll_scale_a=col(3, dt), ll_scale_b=col(4, dt),
        c_pq=torch.cat([c_pv, c_q], dim=0), curves=(volt_var, volt_watt))


DELTA_Q_START = 0.5
"""OpenDSS's starting ``deltaQ_factor`` (DELTAQDEFAULT) when the InvControl's own is the
automatic -1 (the project's setting): each action then adapts it (`_adapt_delta_q`)."""


def _adapt_delta_q(factor: torch.Tensor, dv: torch.Tensor, dv_old: torch.Tensor) -> torch.Tensor:
    """OpenDSS's ``Change_deltaQ_factor`` (float64, the same operations, so the same bits): the
    factor falls by 0.1 / 0.05 when the voltage moved more than 0.8 / 0.6 of its last move
    (while above 0.2) and rises by 0.1 / 0.05 below 0.2 / 0.4 of it (while below 0.9); no
    change before the first move (``dv_old`` < 0)."""
    seen = dv_old >= 0.0
    c1 = seen & (dv > 0.8 * dv_old) & (factor > 0.2)
    c2 = seen & ~c1 & (dv > 0.6 * dv_old) & (factor > 0.2)
    c3 = seen & ~c1 & ~c2 & (dv < 0.2 * dv_old) & (factor < 0.9)
    c4 = seen & ~c1 & ~c2 & ~c3 & (dv < 0.4 * dv_old) & (factor < 0.9)
    out = torch.where(c1, factor - 0.1, factor)
    out = torch.where(c2, factor - 0.05, out)
    out = torch.where(c3, factor + 0.1, out)
    return torch.where(c4, factor + 0.05, out)


@dataclass
class InverterState:
    """The inverters of B feeders (B, n_pv) arrays: available kW, the kvar and kW limit in
    effect, OpenDSS's volt-var iteration state, and the slot injections of everything but the
    PV (`y_rest`, (B, 2 ns), replaced every step)."""

    model: InverterModel
    pv_kw: torch.Tensor        # (B, n_pv) available kW (irradiance × Pmpp)
    q_kvar: torch.Tensor       # (B, n_pv) kvar injected (+) / absorbed (-)
    limit_kw: torch.Tensor     # (B, n_pv) kW limit (volt-watt; Pmpp otherwise)
    y_rest: torch.Tensor       # (B, 2 ns)
    q_old: torch.Tensor        # (B, n_pv) float64 kvar of the last action (OpenDSS QOldVV; -1 fresh)
    v_prior: torch.Tensor      # (B, n_pv) float64 p.u. at the last action (FAvgpVpuPrior)
    v_seen: torch.Tensor       # (B, n_pv) float64 p.u. of the last sample (FPresentVpu; 0 fresh)
    q_end_pu: torch.Tensor     # (B, n_pv) float64 the last action's target, p.u. of kVA (QDesireEndpu)
    factor: torch.Tensor       # (B, n_pv) float64 deltaQ factor (FdeltaQFactor; kept across steps)
    dv_old: torch.Tensor       # (B, n_pv) float64 |dV| of the last action (DeltaV_old; -1 fresh)

    @classmethod
    def fresh(cls, model: InverterModel, pv_kw: torch.Tensor, y_rest: torch.Tensor) -> InverterState:
        """As a newly built circuit: 0 kvar, limit Pmpp, OpenDSS's initial controller state."""
        f64 = lambda x: torch.full(pv_kw.shape, x, dtype=torch.float64, device=pv_kw.device)  # noqa: E731
        return cls(model, pv_kw, torch.zeros_like(pv_kw), model.pmpp_kw.expand_as(pv_kw).clone(), y_rest,
                   q_old=f64(-1.0), v_prior=f64(0.0), v_seen=f64(0.0), q_end_pu=f64(0.0), factor=f64(DELTA_Q_START),
                   dv_old=f64(-1.0))

    def next_step(self, pv_kw: torch.Tensor, y_rest: torch.Tensor) -> InverterState:
        """The state carried into the next step, with its available kW and other injections."""
        return dataclasses.replace(self, pv_kw=pv_kw, y_rest=y_rest)

    def delivered_kw(self) -> torch.Tensor:
        """(B, n_pv) kW the PV delivers now."""
        return self.model.delivered_kw(self.pv_kw, self.q_kvar, self.limit_kw)

    def y_nom(self) -> torch.Tensor:
        """(B, 2 ns) slot injections of the whole feeder with the inverters' present output."""
        return torch.addmm(self.y_rest, torch.cat([self.delivered_kw(), self.q_kvar], dim=1), self.model.c_pq)

    def control_step(self, v_real: torch.Tensor, rows: torch.Tensor, first: bool) -> torch.Tensor:
        """One control iteration of the InvControls after a solve: node voltages [Re | Im] p.u.
        (B, 2 n_nodes), the feeders in the loop `rows` (B,) bool, `first` the step's first
        iteration. The kvar follows OpenDSS's volt-var iteration (`opendss_volt_var_step`), the
        volt-watt kW limit a fixed-point step (`limit_step`). (B,) bool: feeders whose inverters
        acted (the loop solves them again)."""
        acted = self.opendss_volt_var_step(v_real, rows, first) if self.model.volt_var else None
        if not self.model.volt_watt:
            return acted
        moved = self.limit_step(v_real, rows)
        return moved if acted is None else acted | moved

    def limit_step(self, v_real: torch.Tensor, rows: torch.Tensor, tol_pu: float = TORCH_INVERTER_TOL_PU) -> torch.Tensor:
        """The kW limit set to ``Pmpp · vw(V)`` where it moved more than `tol_pu` × Pmpp (only
        the feeders `rows`); (B,) bool, feeders where it moved."""
        m = self.model
        lim = m.pmpp_kw * curve_values(m.curves[1], m.monitored_v_pu(v_real))
        moved = ((lim - self.limit_kw).abs() > tol_pu * m.pmpp_kw).any(1) & rows
        self.limit_kw = torch.where(moved.unsqueeze(1), lim, self.limit_kw)
        return moved

    def opendss_volt_var_step(self, v_real: torch.Tensor, rows: torch.Tensor, first: bool) -> torch.Tensor:
        """InvControl ``Sample`` + ``DoPendingAction`` in VOLTVAR mode: an inverter acts at the
        first iteration (whose "prior" voltage is the last one sampled, in the step before)
        and whenever V moved more than VoltageChangeTolerance since its last action or its
        output is off that action's target by more than VarChangeTolerance; it then moves
        ``factor`` of the way from its last kvar to ``kVA · vv(V)`` (within ±kVA)."""
        m = self.model
        v = m.monitored_v_pu(v_real).double()
        on = rows.unsqueeze(1)
        if first:
            self.v_prior = torch.where(on, self.v_seen, self.v_prior)
        self.v_seen = torch.where(on, v, self.v_seen)
        kva = m.kva.double()
        dv = (v - self.v_prior).abs()
        q_out_pu = self.q_kvar.double() / kva
        act = on & ((dv > VOLTAGE_CHANGE_TOLERANCE_PU)
                    | ((q_out_pu.abs() - self.q_end_pu.abs()).abs() > VAR_CHANGE_TOLERANCE_PU) | first)
        target_pu = torch.clamp(curve_values(m.curves[0], v), -1.0, 1.0)
        factor = _adapt_delta_q(self.factor, dv, self.dv_old)
        kvar = torch.clamp(self.q_old + (target_pu * kva - self.q_old) * factor, -kva, kva)
        self.factor = torch.where(act, factor, self.factor)
        self.dv_old = torch.where(act, dv, self.dv_old)
        self.q_end_pu = torch.where(act, target_pu, self.q_end_pu)
        self.v_prior = torch.where(act, v, self.v_prior)
        self.q_old = torch.where(act, kvar, self.q_old)
        self.q_kvar = torch.where(act, kvar.to(self.q_kvar.dtype), self.q_kvar)
        return act.any(1)

    def settle_step(self, v_real: torch.Tensor, rows: torch.Tensor | None = None,
                    tol_pu: float = TORCH_INVERTER_TOL_PU) -> torch.Tensor:
        """One step of the plain fixed point ``Q = kVA · vv(V)``, ``limit = Pmpp · vw(V)`` from
        node voltages [Re | Im] p.u. (B, 2 n_nodes) (only the feeders `rows`, (B,) bool, None =
        all, move); (B,) bool, feeders whose output moved more than `tol_pu` (of kVA / Pmpp)."""
        m = self.model
        q, lim = m.targets(m.monitored_v_pu(v_real))
        moved = (((q - self.q_kvar).abs() > tol_pu * m.kva) | ((lim - self.limit_kw).abs() > tol_pu * m.pmpp_kw)).any(1)
        if rows is not None:
            moved = moved & rows
        keep = ~moved.unsqueeze(1)
        self.q_kvar = torch.where(keep, self.q_kvar, q)
        self.limit_kw = torch.where(keep, self.limit_kw, lim)
        return moved
