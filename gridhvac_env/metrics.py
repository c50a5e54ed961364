"""Grid, comfort and cause metrics of an episode: pure functions over arrays.

Used by the environment, the evaluation harness, compare and the leaderboard. Conventions:
time is axis 0 (one row per step of `step_minutes`), so voltages are ``(T, n_nodes)``, taps
``(T, n_reg)``, powers ``(T, n_load)`` in kW, home arrays ``(T, n_homes)``. Definitions
(paper, Sec. "Evaluation metrics"; docs/design.md):

Voltage (customer nodes only: every node except the source bus and the substation bus the
source holds at its set point, ``Feeder.source_held_buses``; IEEE 34: bus 800 at 1.05 p.u.):

- ANSI range A violation: |V| strictly above 1.05 p.u. (*over*) or strictly below 0.95 (*under*).
- node event: a maximal run of consecutive steps in which one node is in the same violation
  (over or under). ``violations.count`` = over + under node events; ``minutes`` = node-minutes
  in violation; ``max_pu`` / ``min_pu`` = highest / lowest customer-node voltage of the episode
  (also ``over.max_pu`` / ``under.min_pu``).
- bus event (``violations.bus_level``): per direction, a maximal run of consecutive steps in
  which ANY phase (customer node) of a bus is in that violation; ``over_minutes`` /
  ``under_minutes`` = bus-minutes with at least one phase over / under.
- VFI of a node = Σ_{i=2..N} |V_i − V_{i−1}| / (N − 1) (p.u.); of a bus = mean over its nodes;
  ``vfi_mean`` = mean over the customer buses. ``vfi_tap_minutes_share`` = the part of
  Σ_{i≥2} Σ_nodes |V_i − V_{i−1}| (customer nodes) that falls in steps i where any regulator's
  tap differs from step i − 1 (NaN if the voltages never move).
- tap changes = Σ |Δtap| per regulator phase (a jump of 2 steps counts 2; the first step is
  compared with the taps after reset).

Energy (per residential load, PV summed onto its load):

- net energy = Σ max(load − PV, 0)·Δt (kWh drawn from the grid); ``pv_exported_kwh`` =
  Σ max(PV − load, 0)·Δt (kWh pushed back: the ceiling on what self-consumption can save);
  self-consumption = Σ min(load, PV) / Σ PV.

Comfort (°C·h per home-day, mean over represented homes, i.e. weighted by instance weight):

- ``comfort_hot_deg_h`` = Σ max(T_air − high, 0)·Δt (above the band: what a cooling-only AC
  can change; scores and targets use it); ``comfort_cold_deg_h`` = Σ max(low − T_air, 0)·Δt;
  ``comfort_violation_deg_h`` = hot + cold (exactly their sum).

Synchrony (causes of grid events). Homes are counted as represented homes: an instance
counts its weight (``paper``: the Table IV scaling of its building model; ``individual``:
1, i.e. homes). A *switch* of a home at step i is a change of its APPLIED AC state (after
the compressor lockout) between step i − 1 and step i, on→off or off→on; step 0 is compared
with the state at reset.

- ``max_homes_switching_same_minute``: per load, the most homes of that load switching in one
  step; ``max_fraction_switching``: the largest share of a load's homes switching in one step,
  over loads and steps; ``minutes_with_25pct_switching``: Σ over loads of the steps in which
  at least 25 % of the load's homes switch; ``residential_step_kw_total`` =
  Σ_{i≥2} Σ_loads |P_i − P_{i−1}| of the residential kW sent to the feeder.

Inverters (:func:`inverter_metrics`; reported only by the configurations whose PV inverters
run a control, ``inverter_control`` other than ``none``, so the other ids' metrics stay v1's):

- ``inverter_kvarh`` = Σ_t Σ_pv |Q|·Δt, the reactive energy the inverters exchanged (kvarh,
  either direction); ``inverter_kvarh_absorbed`` = Σ max(−Q, 0)·Δt (Q injected positive);
- ``pv_curtailed_kwh`` = Σ max(P_available − P_delivered, 0)·Δt: PV energy not delivered
  (volt-watt, or the kVA limit under reactive-power priority); the energy keys above use the
  available PV, as for every id;
- ``losses_kwh`` = Σ_t P_loss·Δt, the feeder's active losses (kWh).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gridhvac_env.constants import ANSI_HIGH_PU, ANSI_LOW_PU, STEP_MINUTES

__all__ = [
    "violation_state", "violation_events", "voltage_violations", "bus_violations", "run_count",
    "vfi_by_node", "vfi_by_bus", "vfi_tap_minutes_share", "tap_changes", "pv_by_load",
    "net_energy_kwh", "pv_exported_kwh", "self_consumption", "comfort_distance_c", "comfort_hot_cold_deg_h",
    "comfort_violation_deg_h", "hvac_energy_kwh", "switches", "switching_homes_by_load",
    "synchrony", "episode_metrics", "inverter_metrics", "SWITCHING_SHARE_THRESHOLD",
]

SWITCHING_SHARE_THRESHOLD: float = 0.25
"""``minutes_with_25pct_switching`` counts steps where at least this share of a load's homes switch."""


def _as_2d(x: np.ndarray, what: str) -> np.ndarray:
    """float64, C-ordered (so every sum runs in one order: the same bits whatever the input's
    memory layout, e.g. a DataFrame's), 2-D and finite; ValueError naming `what` otherwise."""
    arr = np.ascontiguousarray(x, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"{what} must be 2-D (steps, items), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what} contains NaN or inf")
    return arr


def violation_state(v_pu: np.ndarray, low_pu: float = ANSI_LOW_PU, high_pu: float = ANSI_HIGH_PU) -> np.ndarray:
    """(T, n) int8: +1 where v > high (over), −1 where v < low (under), 0 inside (strict limits)."""
    v = np.asarray(v_pu, dtype=np.float64)
    return (v > high_pu).astype(np.int8) - (v < low_pu).astype(np.int8)


def run_count(state: np.ndarray) -> np.ndarray:
    """(n,) number of maximal runs of True along axis 0 of a (T, n) bool array."""
    s = np.asarray(state, dtype=bool)
    if s.shape[0] == 0:
        return np.zeros(s.shape[1:], dtype=np.int64)
    starts = s.copy()
    starts[1:] &= ~s[:-1]
    return starts.sum(axis=0)


def violation_events(v_pu: np.ndarray, low_pu: float = ANSI_LOW_PU, high_pu: float = ANSI_HIGH_PU,
                     step_minutes: float = STEP_MINUTES) -> dict[str, np.ndarray]:
    """Every violation event of a ``(T, n)`` voltage array, ordered by node then start.

    Returns arrays (one entry per event): ``node`` (column index), ``start_step``,
    ``duration_min``, ``kind`` (+1 over, −1 under) and ``worst_pu`` (max |V| of an over event,
    min of an under event).
    """
    v = _as_2d(v_pu, "v_pu")
    t, n = v.shape
    state = violation_state(v, low_pu, high_pu)
    # node-major with one 0 pad per node, so no run crosses from one node into the next
    flat_state = np.zeros((n, t + 1), dtype=np.int8)
    flat_state[:, :t] = state.T
    flat_state = flat_state.ravel()
    flat_v = np.zeros((n, t + 1))
    flat_v[:, :t] = v.T
    flat_v = flat_v.ravel()
    prev = np.concatenate(([0], flat_state[:-1]))
    nxt = np.concatenate((flat_state[1:], [0]))
    active = flat_state != 0
    starts = np.flatnonzero(active & (flat_state != prev))
    ends = np.flatnonzero(active & (flat_state != nxt)) + 1          # exclusive
    kind = flat_state[starts].astype(np.int64)
    if len(starts):
        bounds = np.empty(2 * len(starts), dtype=np.int64)
        bounds[0::2], bounds[1::2] = starts, ends
        vmax = np.maximum.reduceat(flat_v, bounds)[0::2]
        vmin = np.minimum.reduceat(flat_v, bounds)[0::2]
        worst = np.where(kind > 0, vmax, vmin)
    else:
        worst = np.zeros(0)
    return {
        "node": starts // (t + 1),
        "start_step": starts % (t + 1),
        "duration_min": (ends - starts) * step_minutes,
        "kind": kind,
        "worst_pu": worst,
    }


def voltage_violations(v_pu: np.ndarray, node_mask: np.ndarray | None = None, low_pu: float = ANSI_LOW_PU,
                       high_pu: float = ANSI_HIGH_PU, step_minutes: float = STEP_MINUTES) -> dict:
    """ANSI violations of ``(T, n_nodes)`` voltages on the nodes selected by `node_mask` (n_nodes,).

    Returns ``count`` (events), ``minutes`` (node-minutes in violation), ``max_pu``/``min_pu``
    (extremes over the selected nodes), ``over`` {count, minutes, max_pu} and ``under``
    {count, minutes, min_pu} (the same split by direction), ``count_by_node``/``minutes_by_node``
    (n_nodes,) (0 on unselected nodes) and ``events`` (see `violation_events`; node indices are
    of the full array).
    """
    v = _as_2d(v_pu, "v_pu")
    mask = np.ones(v.shape[1], dtype=bool) if node_mask is None else np.asarray(node_mask, dtype=bool)
    if mask.shape != (v.shape[1],):
        raise ValueError(f"node_mask must have shape ({v.shape[1]},), got {mask.shape}")
    cols = np.flatnonzero(mask)
    ev = violation_events(v[:, cols], low_pu, high_pu, step_minutes)
    ev["node"] = cols[ev["node"]]
    count_by_node = np.bincount(ev["node"], minlength=v.shape[1])
    minutes_by_node = np.bincount(ev["node"], weights=ev["duration_min"], minlength=v.shape[1])
    sel = v[:, cols]
    vmax = float(sel.max()) if sel.size else float("nan")
    vmin = float(sel.min()) if sel.size else float("nan")
    over, under = ev["kind"] > 0, ev["kind"] < 0
    return {
        "count": int(len(ev["node"])),
        "minutes": float(minutes_by_node.sum()),
        "max_pu": vmax,
        "min_pu": vmin,
        "over": {"count": int(over.sum()), "minutes": float(ev["duration_min"][over].sum()), "max_pu": vmax},
        "under": {"count": int(under.sum()), "minutes": float(ev["duration_min"][under].sum()), "min_pu": vmin},
        "count_by_node": count_by_node,
        "minutes_by_node": minutes_by_node,
        "events": ev,
    }


def bus_violations(v_pu: np.ndarray, node_bus_index: np.ndarray, node_mask: np.ndarray | None = None,
                   n_buses: int | None = None, low_pu: float = ANSI_LOW_PU, high_pu: float = ANSI_HIGH_PU,
                   step_minutes: float = STEP_MINUTES) -> dict:
    """Bus-level events: per direction, maximal runs of steps in which any selected node of a bus
    is out of range. Returns ``over_count``, ``under_count``, ``over_minutes``,
    ``under_minutes`` (totals) and ``over_count_by_bus`` / ``under_count_by_bus`` /
    ``over_minutes_by_bus`` / ``under_minutes_by_bus`` (n_buses,)."""
    v = _as_2d(v_pu, "v_pu")
    idx = np.asarray(node_bus_index, dtype=np.int64)
    mask = np.ones(v.shape[1], dtype=bool) if node_mask is None else np.asarray(node_mask, dtype=bool)
    if idx.shape != (v.shape[1],) or mask.shape != (v.shape[1],):
        raise ValueError(f"node_bus_index and node_mask must have shape ({v.shape[1]},)")
    n = int(idx.max()) + 1 if n_buses is None else int(n_buses)
    onehot = np.zeros((v.shape[1], n))                     # (n_nodes, n_buses), selected nodes only
    onehot[np.flatnonzero(mask), idx[mask]] = 1.0
    state = violation_state(v, low_pu, high_pu)
    out: dict = {}
    for name, side in (("over", state > 0), ("under", state < 0)):
        bus_state = (side.astype(np.float64) @ onehot) > 0                     # (T, n_buses)
        out[f"{name}_count_by_bus"] = run_count(bus_state)
        out[f"{name}_minutes_by_bus"] = bus_state.sum(axis=0) * float(step_minutes)
    return {
        "over_count": int(out["over_count_by_bus"].sum()),
        "under_count": int(out["under_count_by_bus"].sum()),
        "over_minutes": float(out["over_minutes_by_bus"].sum()),
        "under_minutes": float(out["under_minutes_by_bus"].sum()),
        **out,
    }


def vfi_by_node(v_pu: np.ndarray) -> np.ndarray:
    """(n_nodes,) voltage fluctuation index: mean |V_i − V_{i−1}| over consecutive steps (p.u.)."""
    v = _as_2d(v_pu, "v_pu")
    if v.shape[0] < 2:
        raise ValueError("VFI needs at least two steps")
    return np.abs(np.diff(v, axis=0)).mean(axis=0)


def vfi_by_bus(v_pu: np.ndarray, node_bus_index: np.ndarray, n_buses: int | None = None) -> np.ndarray:
    """(n_buses,) VFI of each bus: mean of its nodes' VFI (NaN for a bus without nodes)."""
    node_vfi = vfi_by_node(v_pu)
    idx = np.asarray(node_bus_index, dtype=np.int64)
    if idx.shape != node_vfi.shape:
        raise ValueError(f"node_bus_index must have shape {node_vfi.shape}, got {idx.shape}")
    n = int(idx.max()) + 1 if n_buses is None else int(n_buses)
    total = np.bincount(idx, weights=node_vfi, minlength=n)
    count = np.bincount(idx, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return total / count


def vfi_tap_minutes_share(v_pu: np.ndarray, taps: np.ndarray) -> float:
    """Share of Σ_{i≥2} Σ_nodes |V_i − V_{i−1}| in steps i where any tap differs from step i − 1.

    `v_pu` (T, n_nodes) (pass the customer nodes), `taps` (T, n_reg); NaN if Σ|ΔV| is 0."""
    v, x = _as_2d(v_pu, "v_pu"), _as_2d(taps, "taps")
    if v.shape[0] != x.shape[0] or v.shape[0] < 2:
        raise ValueError(f"v_pu {v.shape} and taps {x.shape} need the same number (>= 2) of steps")
    dv = np.abs(np.diff(v, axis=0)).sum(axis=1)                      # (T - 1,)
    moved = (np.diff(x, axis=0) != 0).any(axis=1)                    # (T - 1,)
    total = float(dv.sum())
    return float(dv[moved].sum()) / total if total > 0 else float("nan")


def tap_changes(taps: np.ndarray, initial_taps: np.ndarray | None = None) -> np.ndarray:
    """(n_reg,) number of tap steps moved by each regulator phase: Σ |Δtap| over the episode.

    `taps` is ``(T, n_reg)``; `initial_taps` (n_reg,), if given, are the positions before the
    first row (e.g. after the feeder's reset), so a change at the first step is counted.
    """
    x = _as_2d(taps, "taps")
    if initial_taps is not None:
        x = np.vstack([np.asarray(initial_taps, dtype=np.float64)[None, :], x])
    return np.abs(np.diff(x, axis=0)).sum(axis=0).round().astype(np.int64)


def pv_by_load(pv_kw: np.ndarray, pv_load_index: np.ndarray, n_loads: int) -> np.ndarray:
    """(..., n_loads) PV power summed onto the residential load each PV system sits on (kW),
    from (..., n_pv): the one definition (the env's PV fractions and every metric use it)."""
    pv = _as_2d(pv_kw, "pv_kw") if np.ndim(pv_kw) == 2 else np.ascontiguousarray(pv_kw, dtype=np.float64)
    onehot = np.zeros((pv.shape[-1], n_loads))
    onehot[np.arange(pv.shape[-1]), np.asarray(pv_load_index, dtype=np.int64)] = 1.0
    return pv @ onehot


def _load_and_pv(load_kw: np.ndarray, pv_kw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    load, pv = _as_2d(load_kw, "load_kw"), _as_2d(pv_kw, "pv_kw")
    if load.shape != pv.shape:
        raise ValueError(f"load_kw {load.shape} and pv_kw {pv.shape} must have the same shape")
    return load, pv


def net_energy_kwh(load_kw: np.ndarray, pv_kw: np.ndarray, step_minutes: float = STEP_MINUTES) -> np.ndarray:
    """(n_loads,) energy imported from the grid, Σ max(load − PV, 0)·Δt (kWh); both (T, n_loads)."""
    load, pv = _load_and_pv(load_kw, pv_kw)
    return np.maximum(load - pv, 0.0).sum(axis=0) * (step_minutes / 60.0)


def pv_exported_kwh(load_kw: np.ndarray, pv_kw: np.ndarray, step_minutes: float = STEP_MINUTES) -> np.ndarray:
    """(n_loads,) PV energy exported, Σ max(PV − load, 0)·Δt (kWh); both (T, n_loads)."""
    load, pv = _load_and_pv(load_kw, pv_kw)
    return np.maximum(pv - load, 0.0).sum(axis=0) * (step_minutes / 60.0)


def self_consumption(load_kw: np.ndarray, pv_kw: np.ndarray, axis: int | None = 0) -> np.ndarray | float:
    """Σ min(load, PV) / Σ PV per load (axis=0, (n_loads,)) or overall (axis=None); NaN if no PV."""
    load, pv = _as_2d(load_kw, "load_kw"), _as_2d(pv_kw, "pv_kw")
    used = np.minimum(load, pv).sum(axis=axis)
    produced = pv.sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(produced > 0, used / np.where(produced > 0, produced, 1.0), np.nan)
    return float(out) if axis is None else out


def comfort_distance_c(t_air_c: np.ndarray, low_c: np.ndarray, high_c: np.ndarray,
                       out: np.ndarray | None = None) -> np.ndarray:
    """Distance of the indoor air outside [low, high] (°C, >= 0; the one definition): with
    low <= high at most one side is positive, so max(low − T, T − high, 0) equals
    max(low − T, 0) + max(T − high, 0) exactly. Elementwise; written into `out` if given."""
    viol = np.subtract(low_c, t_air_c, out=out)
    np.maximum(viol, t_air_c - high_c, out=viol)
    np.maximum(viol, 0.0, out=viol)
    return viol


def comfort_hot_cold_deg_h(t_air_c: np.ndarray, low_c: np.ndarray, high_c: np.ndarray,
                           step_minutes: float = STEP_MINUTES) -> tuple[np.ndarray, np.ndarray]:
    """(hot, cold), each (n_homes,): Σ max(T − high, 0)·Δt and Σ max(low − T, 0)·Δt (°C·h)
    for (T, n_homes) indoor air temperatures and (n_homes,) bands."""
    t = _as_2d(t_air_c, "t_air_c")
    lo = np.broadcast_to(np.asarray(low_c, dtype=np.float64), t.shape[1:])
    hi = np.broadcast_to(np.asarray(high_c, dtype=np.float64), t.shape[1:])
    if (lo > hi).any():
        raise ValueError("comfort low_c must not exceed high_c")
    h = step_minutes / 60.0
    return np.maximum(t - hi, 0.0).sum(axis=0) * h, np.maximum(lo - t, 0.0).sum(axis=0) * h


def comfort_violation_deg_h(t_air_c: np.ndarray, low_c: np.ndarray, high_c: np.ndarray,
                            step_minutes: float = STEP_MINUTES) -> np.ndarray:
    """(n_homes,) Σ distance of indoor air outside [low, high] · Δt (°C·h): hot + cold."""
    hot, cold = comfort_hot_cold_deg_h(t_air_c, low_c, high_c, step_minutes)
    return hot + cold


def hvac_energy_kwh(hvac_kw: np.ndarray, weights: np.ndarray | None = None,
                    step_minutes: float = STEP_MINUTES) -> float:
    """Total HVAC energy of the represented homes: Σ_t Σ_h w_h·P_h·Δt (kWh), P (T, n_homes)."""
    p = _as_2d(hvac_kw, "hvac_kw")
    w = np.ones(p.shape[1]) if weights is None else np.asarray(weights, dtype=np.float64)
    return float(p.sum(axis=0) @ w * (step_minutes / 60.0))


def switches(ac_on: np.ndarray, initial_ac_on: np.ndarray) -> np.ndarray:
    """(T, n_homes) bool: the applied AC state changed at this step (step 0 vs the reset state)."""
    on = np.asarray(ac_on, dtype=bool)
    first = np.asarray(initial_ac_on, dtype=bool)
    if on.ndim != 2 or first.shape != on.shape[1:]:
        raise ValueError(f"ac_on must be (T, n_homes) and initial_ac_on (n_homes,), got "
                         f"{on.shape} and {first.shape}")
    out = np.empty_like(on)
    out[0] = on[0] != first
    np.not_equal(on[1:], on[:-1], out=out[1:])
    return out


def switching_homes_by_load(ac_on: np.ndarray, initial_ac_on: np.ndarray, home_load_index: np.ndarray,
                            weight: np.ndarray, n_loads: int) -> np.ndarray:
    """(T, n_loads) represented homes (Σ instance weight) of each load switching at each step."""
    sw = switches(ac_on, initial_ac_on).astype(np.float64)                # (T, n_homes)
    onehot = np.zeros((sw.shape[1], n_loads))
    onehot[np.arange(sw.shape[1]), np.asarray(home_load_index, dtype=np.int64)] = np.asarray(weight, float)
    return sw @ onehot


def synchrony(switching_homes: np.ndarray | None, load_homes: np.ndarray | None,
              residential_kw: np.ndarray, load_names: Sequence[str]) -> dict:
    """The ``synchrony`` block (module docstring) from (T, n_loads) switching homes per load
    (None: home keys NaN), (n_loads,) represented homes per load, (T, n_loads) residential kW."""
    res = _as_2d(residential_kw, "residential_kw")
    step_kw = float(np.abs(np.diff(res, axis=0)).sum())
    if switching_homes is None or load_homes is None:
        nan = float("nan")
        return {"max_homes_switching_same_minute": {n: nan for n in load_names},
                "max_fraction_switching": nan, "minutes_with_25pct_switching": nan,
                "residential_step_kw_total": step_kw}
    sw = _as_2d(switching_homes, "switching_homes")
    homes = np.asarray(load_homes, dtype=np.float64)
    if sw.shape != res.shape or homes.shape != (sw.shape[1],) or (homes <= 0).any():
        raise ValueError(f"switching_homes {sw.shape} must match residential_kw {res.shape} and "
                         f"load_homes (n_loads,) must be > 0")
    share = sw / homes                                                    # (T, n_loads)
    return {
        "max_homes_switching_same_minute": {n: float(x) for n, x in zip(load_names, sw.max(axis=0))},
        "max_fraction_switching": float(share.max()),
        "minutes_with_25pct_switching": int((share >= SWITCHING_SHARE_THRESHOLD).sum()),
        "residential_step_kw_total": step_kw,
    }


def _weighted_mean(x: np.ndarray, weights: np.ndarray | None) -> float:
    w = np.ones_like(x) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != x.shape or w.sum() <= 0:
        raise ValueError(f"weights must have shape {x.shape} and a positive sum")
    return float((x * w).sum() / w.sum())


def inverter_metrics(pv_kvar: np.ndarray, pv_available_kw: np.ndarray, pv_delivered_kw: np.ndarray,
                     losses_kw: np.ndarray, step_minutes: float = STEP_MINUTES) -> dict[str, float]:
    """``inverter_kvarh``, ``inverter_kvarh_absorbed``, ``pv_curtailed_kwh`` and ``losses_kwh``
    (module docstring) from the inverters' kvar (T, n_pv; injected positive), the available
    and delivered PV kW (T, n_pv) and the feeder's losses (T,) kW."""
    q = _as_2d(pv_kvar, "pv_kvar")
    avail, out = _as_2d(pv_available_kw, "pv_available_kw"), _as_2d(pv_delivered_kw, "pv_delivered_kw")
    loss = _as_2d(np.reshape(losses_kw, (-1, 1)), "losses_kw")
    if not q.shape == avail.shape == out.shape or loss.shape[0] != q.shape[0]:
        raise ValueError(f"inverter arrays disagree in shape: kvar {q.shape}, available {avail.shape}, "
                         f"delivered {out.shape}, losses ({loss.shape[0]},)")
    h = step_minutes / 60.0
    return {
        "inverter_kvarh": float(np.abs(q).sum() * h),
        "inverter_kvarh_absorbed": float(np.maximum(-q, 0.0).sum() * h),
        "pv_curtailed_kwh": float(np.maximum(avail - out, 0.0).sum() * h),
        "losses_kwh": float(loss.sum() * h),
    }


def episode_metrics(
    *,
    voltages_pu: np.ndarray,                 # (T, n_nodes) from Feeder.voltages_pu() each step
    node_bus_index: np.ndarray,              # (n_nodes,) Feeder.node_bus_index
    bus_names: Sequence[str],                # (n_buses,) Feeder.bus_names
    customer_node_mask: np.ndarray,          # (n_nodes,) Feeder.customer_node_mask
    tap_positions: np.ndarray,               # (T, n_reg) Feeder.tap_positions() each step
    regulator_names: Sequence[str],          # (n_reg,)
    residential_kw: np.ndarray,              # (T, n_loads) kW set on each residential load
    pv_kw: np.ndarray,                       # (T, n_pv) kW set on each PV system
    pv_load_index: np.ndarray,               # (n_pv,) FeederTables.pv_load_index
    load_names: Sequence[str],               # (n_loads,) FeederTables.load_names
    initial_taps: np.ndarray | None = None,  # (n_reg,) taps after reset (counts a first-step change)
    t_air_c: np.ndarray | None = None,       # (T, n_homes) indoor air temperature
    comfort_low_c: np.ndarray | None = None,   # (n_homes,)
    comfort_high_c: np.ndarray | None = None,  # (n_homes,)
    home_weight: np.ndarray | None = None,     # (n_homes,) homes represented by each instance
    hvac_kw: np.ndarray | None = None,         # (T, n_homes) HVAC electric power per instance
    ac_on: np.ndarray | None = None,           # (T, n_homes) applied AC state after each step
    initial_ac_on: np.ndarray | None = None,   # (n_homes,) AC state at reset
    home_load_index: np.ndarray | None = None,  # (n_homes,) load of each home
    step_minutes: float = STEP_MINUTES,
) -> dict:
    """All episode metrics, with exactly the keys of docs/design.md (module docstring).

    Home arguments are optional: without them the comfort keys and ``hvac_energy_kwh`` are
    NaN (JSON null), and so are the home counts of ``synchrony`` without ``ac_on``,
    ``initial_ac_on`` and ``home_load_index``. ``violations`` covers the customer nodes only.
    """
    v = _as_2d(voltages_pu, "voltages_pu")
    steps = v.shape[0]
    for name, arr in (("tap_positions", tap_positions), ("residential_kw", residential_kw), ("pv_kw", pv_kw)):
        if np.shape(arr)[0] != steps:
            raise ValueError(f"{name} has {np.shape(arr)[0]} steps, voltages_pu has {steps}")
    mask = np.asarray(customer_node_mask, dtype=bool)
    load = _as_2d(residential_kw, "residential_kw")
    n_loads = load.shape[1]
    pv_load = pv_by_load(pv_kw, pv_load_index, n_loads)
    net = net_energy_kwh(load, pv_load, step_minutes)
    bus_idx = np.asarray(node_bus_index, dtype=np.int64)
    bus_vfi = vfi_by_bus(v[:, mask], bus_idx[mask], len(bus_names))
    customer_buses = np.unique(bus_idx[mask])
    taps = tap_changes(tap_positions, initial_taps)
    viol = voltage_violations(v, mask, step_minutes=step_minutes)
    bus_viol = bus_violations(v, bus_idx, mask, len(bus_names), step_minutes=step_minutes)
    nan = float("nan")
    hot = cold = nan
    if t_air_c is not None:
        if comfort_low_c is None or comfort_high_c is None:
            raise ValueError("t_air_c needs comfort_low_c and comfort_high_c")
        hot_h, cold_h = comfort_hot_cold_deg_h(t_air_c, comfort_low_c, comfort_high_c, step_minutes)
        hot, cold = _weighted_mean(hot_h, home_weight), _weighted_mean(cold_h, home_weight)
    hvac = hvac_energy_kwh(hvac_kw, home_weight, step_minutes) if hvac_kw is not None else nan
    switching = load_homes = None
    if ac_on is not None:
        if initial_ac_on is None or home_load_index is None:
            raise ValueError("ac_on needs initial_ac_on and home_load_index")
        w = np.ones(np.shape(ac_on)[1]) if home_weight is None else np.asarray(home_weight, float)
        switching = switching_homes_by_load(ac_on, initial_ac_on, home_load_index, w, n_loads)
        load_homes = np.bincount(np.asarray(home_load_index, dtype=np.int64), weights=w, minlength=n_loads)
    return {
        "net_energy_kwh": float(net.sum()),
        "net_energy_kwh_by_bus": {n: float(x) for n, x in zip(load_names, net)},
        "pv_exported_kwh": float(pv_exported_kwh(load, pv_load, step_minutes).sum()),
        "self_consumption": self_consumption(load, pv_load, axis=None),
        "vfi_mean": float(np.mean(bus_vfi[customer_buses])),
        "vfi_by_bus": {bus_names[b]: float(bus_vfi[b]) for b in customer_buses},
        "vfi_tap_minutes_share": vfi_tap_minutes_share(v[:, mask], tap_positions),
        "violations": {
            **{k: viol[k] for k in ("count", "minutes", "max_pu", "min_pu", "over", "under")},
            "bus_level": {k: bus_viol[k] for k in ("over_count", "under_count", "over_minutes",
                                                   "under_minutes")},
        },
        "tap_changes_total": int(taps.sum()),
        "tap_changes_by_regulator": {n: int(x) for n, x in zip(regulator_names, taps)},
        "comfort_hot_deg_h": hot,
        "comfort_cold_deg_h": cold,
        "comfort_violation_deg_h": hot + cold,
        "hvac_energy_kwh": hvac,
        "synchrony": synchrony(switching, load_homes, load, load_names),
        "steps": int(steps),
    }
