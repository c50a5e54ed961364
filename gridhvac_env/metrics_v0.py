"""The metrics of the v0 ids (``GridHVAC-NoSync-v0`` and the other three), kept so that numbers
reported on v0 reproduce. Pure functions over the arrays of :mod:`gridhvac_env.metrics`, whose
functions they reuse.

v0 differs from v1 (:func:`gridhvac_env.metrics.episode_metrics`) in what it reports, not in the
dynamics (which are the same bit for bit, tests/test_env_versions.py):

- the customer nodes are every node but the 69 kV source bus's: the substation's low-voltage
  bus (IEEE 34: bus 800, held at 1.05 p.u.) counts, so ANSI events and VFI include it;
- ``violations`` has ``count``, ``minutes``, ``max_pu`` and ``min_pu`` only (no over / under
  split, no bus-level events);
- ``comfort_violation_deg_h`` is the weighted mean of each home's distance outside its band
  (no hot / cold split); no ``pv_exported_kwh``, ``vfi_tap_minutes_share`` or ``synchrony``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gridhvac_env import metrics as gm
from gridhvac_env.constants import STEP_MINUTES

V0_KEYS: tuple[str, ...] = (
    "net_energy_kwh", "net_energy_kwh_by_bus", "self_consumption", "vfi_mean", "vfi_by_bus",
    "violations", "tap_changes_total", "tap_changes_by_regulator", "comfort_violation_deg_h",
    "hvac_energy_kwh", "steps",
)
"""The keys of a v0 metrics dict, in order."""


def customer_node_mask_v0(node_names: Sequence[str], source_bus: str) -> np.ndarray:
    """(n_nodes,) bool: v0's customer nodes, every node not on `source_bus` (lower case names)."""
    return np.array([n.split(".")[0] != source_bus for n in node_names], dtype=bool)


def episode_metrics_v0(
    *,
    voltages_pu: np.ndarray,                 # (T, n_nodes) p.u.
    node_bus_index: np.ndarray,              # (n_nodes,)
    bus_names: Sequence[str],                # (n_buses,)
    customer_node_mask: np.ndarray,          # (n_nodes,) customer_node_mask_v0(...)
    tap_positions: np.ndarray,               # (T, n_reg)
    regulator_names: Sequence[str],          # (n_reg,)
    residential_kw: np.ndarray,              # (T, n_loads) kW
    pv_kw: np.ndarray,                       # (T, n_pv) kW
    pv_load_index: np.ndarray,               # (n_pv,)
    load_names: Sequence[str],               # (n_loads,)
    initial_taps: np.ndarray,                # (n_reg,) taps after reset
    t_air_c: np.ndarray,                     # (T, n_homes) °C
    comfort_low_c: np.ndarray,               # (n_homes,) °C
    comfort_high_c: np.ndarray,              # (n_homes,) °C
    home_weight: np.ndarray,                 # (n_homes,) homes represented by each instance
    hvac_kw: np.ndarray,                     # (T, n_homes) kW
    step_minutes: float = STEP_MINUTES,
) -> dict:
    """The v0 metrics dict (keys :data:`V0_KEYS`; definitions in the module docstring)."""
    v = gm._as_2d(voltages_pu, "voltages_pu")  # noqa: SLF001 - the one input check
    mask = np.asarray(customer_node_mask, dtype=bool)
    load = gm._as_2d(residential_kw, "residential_kw")  # noqa: SLF001
    pv_load = gm.pv_by_load(pv_kw, pv_load_index, load.shape[1])
    net = gm.net_energy_kwh(load, pv_load, step_minutes)
    bus_idx = np.asarray(node_bus_index, dtype=np.int64)
    bus_vfi = gm.vfi_by_bus(v[:, mask], bus_idx[mask], len(bus_names))
    customer_buses = np.unique(bus_idx[mask])
    taps = gm.tap_changes(tap_positions, initial_taps)
    viol = gm.voltage_violations(v, mask, step_minutes=step_minutes)
    w = np.asarray(home_weight, dtype=np.float64)
    per_home = gm.comfort_violation_deg_h(t_air_c, comfort_low_c, comfort_high_c, step_minutes)
    return {
        "net_energy_kwh": float(net.sum()),
        "net_energy_kwh_by_bus": {n: float(x) for n, x in zip(load_names, net)},
        "self_consumption": gm.self_consumption(load, pv_load, axis=None),
        "vfi_mean": float(np.mean(bus_vfi[customer_buses])),
        "vfi_by_bus": {bus_names[b]: float(bus_vfi[b]) for b in customer_buses},
        "violations": {k: viol[k] for k in ("count", "minutes", "max_pu", "min_pu")},
        "tap_changes_total": int(taps.sum()),
        "tap_changes_by_regulator": {n: int(x) for n, x in zip(regulator_names, taps)},
        "comfort_violation_deg_h": float((per_home * w).sum() / w.sum()),
        "hvac_energy_kwh": gm.hvac_energy_kwh(hvac_kw, w, step_minutes),
        "steps": int(v.shape[0]),
    }
