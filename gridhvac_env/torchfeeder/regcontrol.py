"""OpenDSS RegControl semantics, batched over B feeders x R regulators (torch, no Python loop
over feeders or regulators).

What OpenDSS does (RegControl.pas, ControlQueue.pas, Solution.pas), reproduced here:

* **Sample** (after every solution of a control iteration): control voltage
  ``Vc = V_out / PT + (R + jX) * I_in / CT`` (``I_in`` the current *into* the regulated winding, so
  this is the line-drop-compensated ``V - Z I_load``); if ``|Vreg - |Vc|| > band / 2`` the
  pending change is ``round((Vreg - |Vc|) * PT / Vbase_winding / increment)`` taps and, unless
  already armed, an action is queued at ``now + delay`` (only if the tap can still move that
  way) and the regulator is armed; in band, the pending change is cleared and the queued action
  (the one this regulator last queued from a sample) is deleted and the regulator disarmed.
* **TIME mode** (``do_actions``): every queued action due at ``now`` runs: with a pending change
  it moves **one** tap toward it (clamped to the tap range) and, if taps remain pending, queues
  the next at ``now + tapdelay`` (that action is *not* the one a later in-band sample deletes,
  as in OpenDSS); without, it disarms. A feeder whose queue ran something solves again.
* **STATIC mode** (``do_nearest_actions``, the reset settling): only the queued actions with the
  earliest time run (IEEE 34: the 15 s bank before the 30 s one), each moving ``max(1, trunc(0.7 * |pending|))``
  taps (at most ``maxtapchange``), then disarming; the loop ends when the queue is empty.

The queue holds, per regulator, up to ``QUEUE_SLOTS`` actions (time in s, inf = empty) and which
of them is the one the regulator's sample queued (its "handle"). The tap is kept as OpenDSS
keeps it, a per-unit ratio accumulated by +-increment and clamped, and reported as the rounded
tap number.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

from gridhvac_env.torchfeeder.network import Regulators

QUEUE_SLOTS = 16
"""Queued actions per regulator (OpenDSS's queue is unbounded). A follow-up tap at
``now + tapdelay`` waits for the next minute's solve, so a minute in which the loop runs several
taps leaves as many queued: a policy switching half the homes at random every minute left 4
(IEEE 34, B = 32, minute 32); 16 leaves room for that."""


@dataclass(frozen=True)
class RegParams:
    """RegControl settings as (R,) tensors (float64; taps int64)."""

    vreg_v: torch.Tensor
    half_band_v: torch.Tensor
    pt_ratio: torch.Tensor
    inv_ct_a: torch.Tensor
    z_ldc: torch.Tensor          # complex R + jX
    delay_s: torch.Tensor
    tap_delay_s: torch.Tensor
    winding_vbase_v: torch.Tensor  # base voltage of the regulated winding (boost in p.u. of it)
    increment: torch.Tensor
    ratio_min: torch.Tensor      # per-unit tap ratio limits
    ratio_max: torch.Tensor
    ratio_mid: torch.Tensor
    max_tap_change: torch.Tensor

    @classmethod
    def from_regulators(cls, regs: Regulators, device: torch.device | str = "cpu") -> "RegParams":
        f = lambda a: torch.as_tensor(np.asarray(a, dtype=float), dtype=torch.float64, device=device)  # noqa: E731
        inc = regs.tap_increment_pu
        return cls(vreg_v=f(regs.vreg_v), half_band_v=f(regs.band_v / 2.0), pt_ratio=f(regs.pt_ratio),
                   inv_ct_a=f(1.0 / regs.ct_primary_a),
                   z_ldc=torch.as_tensor(regs.r_v + 1j * regs.x_v, dtype=torch.complex128, device=device),
                   delay_s=f(regs.delay_s), tap_delay_s=f(regs.tap_delay_s),
                   winding_vbase_v=f(regs.winding_vbase_v), increment=f(inc),
                   ratio_min=f(regs.ratio_min), ratio_max=f(regs.ratio_max), ratio_mid=f(regs.ratio_mid),
                   max_tap_change=torch.as_tensor(regs.max_tap_change, dtype=torch.int64, device=device))


@dataclass
class RegState:
    """Per-feeder regulator state, (B, R) tensors (queue: (B, R, QUEUE_SLOTS))."""

    ratio: torch.Tensor          # float64, OpenDSS PresentTap of the regulated winding
    pending: torch.Tensor        # int64, pending tap change (taps)
    armed: torch.Tensor          # bool
    q_time: torch.Tensor         # float64, due time (s since midnight), inf = empty slot
    q_handle: torch.Tensor       # bool, the action the last sample queued

    @classmethod
    def neutral(cls, batch: int, p: RegParams) -> "RegState":
        nr, dev = p.vreg_v.shape[0], p.vreg_v.device
        return cls(ratio=p.ratio_mid.expand(batch, nr).clone(),
                   pending=torch.zeros(batch, nr, dtype=torch.int64, device=dev),
                   armed=torch.zeros(batch, nr, dtype=torch.bool, device=dev),
                   q_time=torch.full((batch, nr, QUEUE_SLOTS), float("inf"), dtype=torch.float64, device=dev),
                   q_handle=torch.zeros(batch, nr, QUEUE_SLOTS, dtype=torch.bool, device=dev))

    def taps(self, p: RegParams) -> torch.Tensor:
        """(B, R) int64 tap numbers (OpenDSS TapNum: round((ratio - mid) / increment))."""
        return torch.round((self.ratio - p.ratio_mid) / p.increment).to(torch.int64)

    def set_taps(self, taps: torch.Tensor, p: RegParams) -> None:
        """Put the taps at `taps` (B, R) as OpenDSS's TapNumber setter does; nothing queued."""
        self.ratio = torch.clamp(taps.to(torch.float64) * p.increment + p.ratio_mid, p.ratio_min, p.ratio_max)
        self.clear_queue()

    def clear_queue(self) -> None:
        """OpenDSS ``CtrlQueue.ClearQueue``: drops the actions; armed flags and pending stay."""
        self.q_time.fill_(float("inf"))
        self.q_handle.fill_(False)

    def clone(self) -> "RegState":
        return RegState(**{f.name: getattr(self, f.name).clone() for f in fields(self)})


def control_voltage(p: RegParams, v_in: torch.Tensor, v_out: torch.Tensor, y_reg: torch.Tensor) -> torch.Tensor:
    """(B, R) |Vc| (volts on the PT secondary): V_out / PT plus line-drop compensation from the
    current into the regulated winding (row 2 of the regulator's 2x2 Yprim y_reg (B, R, 2, 2))."""
    i_in = y_reg[..., 1, 0] * v_in + y_reg[..., 1, 1] * v_out
    return (v_out / p.pt_ratio + p.z_ldc * i_in * p.inv_ct_a).abs()


def _push(s: RegState, where: torch.Tensor, due_s: torch.Tensor, handle: bool) -> None:
    """Queue one action at due_s (B, R) for every (feeder, regulator) in `where` (B, R; at
    least one True: the callers check)."""
    empty = torch.isinf(s.q_time)
    slot = torch.argmax(empty.to(torch.int8), dim=2, keepdim=True)                  # first empty (0: none)
    put = torch.zeros_like(s.q_handle).scatter_(2, slot, where.unsqueeze(2))
    if bool((put & ~empty).any()):                          # a queue without an empty slot
        raise RuntimeError(f"regulator action queue full ({QUEUE_SLOTS} slots)")
    s.q_time = torch.where(put, due_s.unsqueeze(2), s.q_time)
    if handle:
        s.q_handle = torch.where(where.unsqueeze(2), put, s.q_handle)


def _now(now_s: torch.Tensor | float, s: RegState) -> torch.Tensor:
    """(B, 1) float64 solution time of each feeder (s since midnight)."""
    t = torch.as_tensor(now_s, dtype=torch.float64, device=s.ratio.device)
    return t.expand(s.ratio.shape[0]).reshape(-1, 1)


def sample(s: RegState, p: RegParams, v_ctrl: torch.Tensor, now_s: torch.Tensor | float,
           feeders: torch.Tensor) -> None:
    """RegControl.Sample for the feeders in `feeders` (B,) bool, control voltages (B, R),
    at solution time `now_s` (s, scalar or (B,))."""
    on = feeders.unsqueeze(1)
    err = p.vreg_v - v_ctrl
    need = on & (err.abs() > p.half_band_v)
    calm = on & ~need
    change = torch.round(err * p.pt_ratio / p.winding_vbase_v / p.increment).to(torch.int64)
    s.pending = torch.where(need, change, torch.where(calm, 0, s.pending))
    can_move = torch.where(change > 0, s.ratio < p.ratio_max, s.ratio > p.ratio_min)    # (change != 0 below)
    push = need & (change != 0) & ~s.armed & can_move
    if bool(push.any()):
        _push(s, push, _now(now_s, s) + p.delay_s, handle=True)
        s.armed = s.armed | push
    # back in band: delete the sample's queued action (if still queued), disarm
    back = calm & s.armed
    if bool(back.any()):
        drop = back.unsqueeze(2) & s.q_handle
        s.q_time = torch.where(drop, float("inf"), s.q_time)
        s.q_handle = s.q_handle & ~drop
        s.armed = s.armed & ~calm


def _move(s: RegState, p: RegParams, where: torch.Tensor, taps: torch.Tensor) -> None:
    """PresentTap += taps * increment (clamped) where `where`."""
    new = torch.clamp(s.ratio + taps.to(torch.float64) * p.increment, p.ratio_min, p.ratio_max)
    s.ratio = torch.where(where, new, s.ratio)


def do_actions(s: RegState, p: RegParams, now_s: torch.Tensor | float, feeders: torch.Tensor) -> torch.Tensor:
    """TIME mode: run every queued action due at now_s (one per regulator per pass, until none
    is due, as OpenDSS pops them); (B,) bool, feeders that ran at least one."""
    now = _now(now_s, s)
    due_now = (s.q_time <= now.unsqueeze(2)) & feeders.view(-1, 1, 1)
    ran = torch.zeros(s.ratio.shape[0], dtype=torch.bool, device=s.ratio.device)
    while True:
        run = due_now.any(dim=2)                                                    # (B, R)
        if not bool(run.any()):
            return ran
        ran = ran | run.any(dim=1)
        first = torch.zeros_like(due_now).scatter_(2, torch.argmax(due_now.to(torch.int8), dim=2, keepdim=True),
                                                   run.unsqueeze(2))
        s.q_time = torch.where(first, float("inf"), s.q_time)
        s.q_handle = s.q_handle & ~first
        due_now = due_now & ~first
        has = run & (s.pending != 0)
        step = torch.sign(s.pending)
        _move(s, p, has, step)
        s.pending = torch.where(has, s.pending - step, s.pending)
        more = has & (s.pending != 0)
        s.armed = torch.where(run & ~more, False, s.armed)
        if bool(more.any()):
            due = now + p.tap_delay_s
            _push(s, more, due, handle=False)
            if bool((due <= now).any()):                     # a zero tap delay: due at once
                due_now = (s.q_time <= now.unsqueeze(2)) & feeders.view(-1, 1, 1)


def do_nearest_actions(s: RegState, p: RegParams, feeders: torch.Tensor) -> torch.Tensor:
    """STATIC mode: run the queued actions with the earliest time; (B,) bool, feeders that ran one."""
    t_min = s.q_time.amin(dim=(1, 2), keepdim=True)                                # (B, 1, 1)
    due = (s.q_time <= t_min) & torch.isfinite(s.q_time) & feeders.view(-1, 1, 1)
    run = due.any(dim=2)                                                            # (B, R)
    s.q_time = torch.where(due, float("inf"), s.q_time)
    s.q_handle = s.q_handle & ~due
    has = run & (s.pending != 0)
    proposed = s.pending.to(torch.float64) * p.increment
    n = torch.trunc(0.7 * proposed.abs() / p.increment).to(torch.int64)
    n = torch.minimum(torch.clamp(n, min=1), p.max_tap_change)
    _move(s, p, has, torch.sign(s.pending) * n)
    s.pending = torch.where(run, 0, s.pending)
    s.armed = s.armed & ~run
    return run.any(dim=1)
