"""Grid and comfort metrics of an episode: pure functions over arrays (owned by the feeder area).

Used by the environment, the compare scripts and the leaderboard. Conventions: time is axis 0
(one row per step of `step_minutes`), so voltages are ``(T, n_nodes)``, taps ``(T, n_reg)``,
powers ``(T, n_load)`` in kW. Definitions (paper, Sec. "Evaluation metrics"; docs/design.md):

- ANSI range A violation: |V| strictly below 0.95 or above 1.05 p.u. on a customer node; an
  *event* is a maximal run of consecutive steps in the same violation (over or under) on one node.
- VFI of a node = Σ_{i=2..N} |V_i − V_{i−1}| / (N − 1) (p.u.); of a bus = mean over its nodes;
  ``vfi_mean`` = mean over the customer buses.
- tap changes = Σ |Δtap| per regulator phase (a jump of 2 steps counts 2).
- net energy = Σ max(load − PV, 0)·Δt (kWh drawn from the grid by a residential load);
  self-consumption = Σ min(load, PV) / Σ PV.
- comfort violation = Σ distance of t_air outside [low, high] · Δt (°C·h) per home; reported as the
  mean over represented homes (weights).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gridhvac_env.constants import ANSI_HIGH_PU, ANSI_LOW_PU, STEP_MINUTES

__all__ = [
    "violation_state", "violation_events", "voltage_violations", "vfi_by_node", "vfi_by_bus",
    "tap_changes", "pv_by_load", "net_energy_kwh", "self_consumption", "comfort_violation_deg_h",
    "hvac_energy_kwh", "episode_metrics",
]


def _as_2d(x: np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"{what} must be 2-D (steps, items), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what} contains NaN or inf")
    return arr


def violation_state(v_pu: np.ndarray, low_pu: float = ANSI_LOW_PU, high_pu: float = ANSI_HIGH_PU) -> np.ndarray:
    """(T, n) int8: +1 where v > high (over), −1 where v < low (under), 0 inside (strict limits)."""
    v = np.asarray(v_pu, dtype=np.float64)
    return (v > high_pu).astype(np.int8) - (v < low_pu).astype(np.int8)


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
    (extremes over the selected nodes), ``count_by_node``/``minutes_by_node`` (n_nodes,) (0 on
    unselected nodes) and ``events`` (see `violation_events`; node indices are of the full array).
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
    return {
        "count": int(len(ev["node"])),
        "minutes": float(minutes_by_node.sum()),
        "max_pu": float(sel.max()) if sel.size else float("nan"),
        "min_pu": float(sel.min()) if sel.size else float("nan"),
        "count_by_node": count_by_node,
        "minutes_by_node": minutes_by_node,
        "events": ev,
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
    """(T, n_loads) PV power summed onto the residential load each PV system sits on (kW)."""
    pv = _as_2d(pv_kw, "pv_kw")
    onehot = np.zeros((pv.shape[1], n_loads))
    onehot[np.arange(pv.shape[1]), np.asarray(pv_load_index, dtype=np.int64)] = 1.0
    return pv @ onehot


def net_energy_kwh(load_kw: np.ndarray, pv_kw: np.ndarray, step_minutes: float = STEP_MINUTES) -> np.ndarray:
    """(n_loads,) energy imported from the grid, Σ max(load − PV, 0)·Δt (kWh); both (T, n_loads)."""
    load, pv = _as_2d(load_kw, "load_kw"), _as_2d(pv_kw, "pv_kw")
    if load.shape != pv.shape:
        raise ValueError(f"load_kw {load.shape} and pv_kw {pv.shape} must have the same shape")
    return np.maximum(load - pv, 0.0).sum(axis=0) * (step_minutes / 60.0)


def self_consumption(load_kw: np.ndarray, pv_kw: np.ndarray, axis: int | None = 0) -> np.ndarray | float:
    """Σ min(load, PV) / Σ PV per load (axis=0, (n_loads,)) or overall (axis=None); NaN if no PV."""
    load, pv = _as_2d(load_kw, "load_kw"), _as_2d(pv_kw, "pv_kw")
    used = np.minimum(load, pv).sum(axis=axis)
    produced = pv.sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(produced > 0, used / np.where(produced > 0, produced, 1.0), np.nan)
    return float(out) if axis is None else out


def comfort_violation_deg_h(t_air_c: np.ndarray, low_c: np.ndarray, high_c: np.ndarray,
                            step_minutes: float = STEP_MINUTES) -> np.ndarray:
    """(n_homes,) Σ distance of indoor air outside [low, high] · Δt (°C·h) for (T, n_homes) temps."""
    t = _as_2d(t_air_c, "t_air_c")
    lo = np.broadcast_to(np.asarray(low_c, dtype=np.float64), t.shape[1:])
    hi = np.broadcast_to(np.asarray(high_c, dtype=np.float64), t.shape[1:])
    if (lo > hi).any():
        raise ValueError("comfort low_c must not exceed high_c")
    dist = np.maximum(lo - t, 0.0) + np.maximum(t - hi, 0.0)
    return dist.sum(axis=0) * (step_minutes / 60.0)


def hvac_energy_kwh(hvac_kw: np.ndarray, weights: np.ndarray | None = None,
                    step_minutes: float = STEP_MINUTES) -> float:
    """Total HVAC energy of the represented homes: Σ_t Σ_h w_h·P_h·Δt (kWh), P (T, n_homes)."""
    p = _as_2d(hvac_kw, "hvac_kw")
    w = np.ones(p.shape[1]) if weights is None else np.asarray(weights, dtype=np.float64)
    return float(p.sum(axis=0) @ w * (step_minutes / 60.0))


def _weighted_mean(x: np.ndarray, weights: np.ndarray | None) -> float:
    w = np.ones_like(x) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != x.shape or w.sum() <= 0:
        raise ValueError(f"weights must have shape {x.shape} and a positive sum")
    return float((x * w).sum() / w.sum())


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
    step_minutes: float = STEP_MINUTES,
) -> dict:
    """All episode metrics, with exactly the keys of docs/design.md.

    Home arguments are optional: without them ``comfort_violation_deg_h`` and ``hvac_energy_kwh``
    are NaN (JSON null). ``violations`` covers the customer nodes only (source bus excluded).
    """
    v = _as_2d(voltages_pu, "voltages_pu")
    steps = v.shape[0]
    for name, arr in (("tap_positions", tap_positions), ("residential_kw", residential_kw), ("pv_kw", pv_kw)):
        if np.shape(arr)[0] != steps:
            raise ValueError(f"{name} has {np.shape(arr)[0]} steps, voltages_pu has {steps}")
    mask = np.asarray(customer_node_mask, dtype=bool)
    load = _as_2d(residential_kw, "residential_kw")
    pv_load = pv_by_load(pv_kw, pv_load_index, load.shape[1])
    net = net_energy_kwh(load, pv_load, step_minutes)
    bus_idx = np.asarray(node_bus_index, dtype=np.int64)
    bus_vfi = vfi_by_bus(v[:, mask], bus_idx[mask], len(bus_names))
    customer_buses = np.unique(bus_idx[mask])
    taps = tap_changes(tap_positions, initial_taps)
    viol = voltage_violations(v, mask, step_minutes=step_minutes)
    if t_air_c is not None:
        if comfort_low_c is None or comfort_high_c is None:
            raise ValueError("t_air_c needs comfort_low_c and comfort_high_c")
        comfort = _weighted_mean(comfort_violation_deg_h(t_air_c, comfort_low_c, comfort_high_c, step_minutes),
                                 home_weight)
    else:
        comfort = float("nan")
    hvac = hvac_energy_kwh(hvac_kw, home_weight, step_minutes) if hvac_kw is not None else float("nan")
    return {
        "net_energy_kwh": float(net.sum()),
        "net_energy_kwh_by_bus": {n: float(x) for n, x in zip(load_names, net)},
        "self_consumption": self_consumption(load, pv_load, axis=None),
        "vfi_mean": float(np.mean(bus_vfi[customer_buses])),
        "vfi_by_bus": {bus_names[b]: float(bus_vfi[b]) for b in customer_buses},
        "violations": {k: viol[k] for k in ("count", "minutes", "max_pu", "min_pu")},
        "tap_changes_total": int(taps.sum()),
        "tap_changes_by_regulator": {n: int(x) for n, x in zip(regulator_names, taps)},
        "comfort_violation_deg_h": comfort,
        "hvac_energy_kwh": hvac,
        "steps": int(steps),
    }
