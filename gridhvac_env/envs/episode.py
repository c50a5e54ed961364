"""An episode's record as metrics (through :func:`gridhvac_env.metrics.episode_metrics`) and
as a pandas time series.

Time-series columns (one row per simulated minute; index ``minute`` = minute of day):

===========================  ===========================================================
column                       meaning
===========================  ===========================================================
``t_out_c``                  outdoor temperature, °C
``ghi_w_m2``                 global horizontal irradiance (the day's, no offset), W/m²
``v_pu:<bus.phase>``         every node's voltage magnitude after the solve, p.u.
``res_kw:<load>``            residential kW sent to each Table IV load (homes x weight)
``pv_kw:<pv system>``        PV power of each of the 18 PV systems, kW
``pvload_kw:<load>``         PV summed onto each load, kW
``net_kw:<load>``            ``res_kw - pvload_kw`` (negative = export), kW
``tap:<regulator>``          regulator tap position after the step (-16..16)
``cap:<capacitor>``          capacitor in service (0/1)
``hvac_kw_total``            HVAC power of all represented homes, kW
``comfort_violation_c``      mean over represented homes of °C outside the band
``comfort_hot_c``            the part above the band (``comfort_cold_c``: below it), °C
``switching_homes:<load>``   represented homes of the load whose applied AC state changed
                             this minute (the first minute: against the state at reset)
``reward_mean``              mean reward over homes
``n_overridden``             homes whose request the lockout overrode
``t_in_c:<agent>``           indoor temperature of sampled homes, °C (``homes="all"``: all)
``ac_on:<agent>``            their AC state (0/1)
``hvac_kw:<agent>``          their HVAC power (one home), kW
===========================  ===========================================================

``DataFrame.attrs`` carries what is constant over the episode: ``initial_taps`` (taps
before the first step), ``comfort_low_c`` / ``comfort_high_c`` / ``home_weight`` of the
homes in the columns (dicts by agent), ``initial_ac_on`` (their AC state at reset, 0/1),
``home_load`` (their load), ``load_homes`` (represented homes of each load), ``load_bus``
(load -> bus), ``source_held_buses`` (buses the source holds, not customer nodes), ``day``,
``scenario``, ``layout``, ``data_options``, ``feeder`` (its name) and ``panel_load`` (the
residential load of the feeder's panel figure, ``FeederSpec.panel_load``). Every metric can be recomputed from the
frame (``homes="all"``) with :func:`gridhvac_env.metrics.episode_metrics` (tested).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from gridhvac_env import metrics as gm
from gridhvac_env.constants import STEP_MINUTES

if TYPE_CHECKING:
    from gridhvac_env.core import CoSimulation

MIN_STEPS_FOR_METRICS = 2
"""VFI compares consecutive minutes: metrics need at least two simulated minutes."""


def episode_metrics_of(core: CoSimulation) -> dict[str, Any]:
    """The metrics dict of the episode so far (ValueError before two steps)."""
    k = core.steps_done
    if k < MIN_STEPS_FOR_METRICS:
        raise ValueError(f"metrics need at least {MIN_STEPS_FOR_METRICS} simulated minutes; "
                         f"the episode has {k}")
    rec, f, t = core.record, core.feeder, core.tables
    minutes = rec.minute[:k]
    if getattr(core, "metrics_version", 1) == 0:
        return _episode_metrics_v0(core, k)
    return {**gm.episode_metrics(
        voltages_pu=rec.node_v_pu[:k],
        node_bus_index=f.node_bus_index,
        bus_names=f.bus_names,
        customer_node_mask=f.customer_node_mask,
        tap_positions=rec.tap_positions[1:k + 1],
        regulator_names=f.regulator_names,
        residential_kw=rec.residential_kw[:k],
        pv_kw=core.data.pv_kw[minutes],
        pv_load_index=t.pv_load_index,
        load_names=t.load_names,
        initial_taps=rec.tap_positions[0],
        t_air_c=rec.t_air_c[:k],
        comfort_low_c=core.comfort_low_c,
        comfort_high_c=core.comfort_high_c,
        home_weight=core.weight,
        hvac_kw=rec.hvac_kw[:k],
        ac_on=rec.ac_on[:k],
        initial_ac_on=core.initial_ac_on,
        home_load_index=core.load_index,
        step_minutes=STEP_MINUTES,
    ), "data_options": core.data_options}


def _episode_metrics_v0(core: CoSimulation, k: int) -> dict[str, Any]:
    """The v0 ids' metrics of the first `k` minutes (:mod:`gridhvac_env.metrics_v0`)."""
    from gridhvac_env import metrics_v0

    rec, f, t = core.record, core.feeder, core.tables
    return metrics_v0.episode_metrics_v0(
        voltages_pu=rec.node_v_pu[:k], node_bus_index=f.node_bus_index, bus_names=f.bus_names,
        customer_node_mask=metrics_v0.customer_node_mask_v0(f.node_names, f.source_held_buses[0]),
        tap_positions=rec.tap_positions[1:k + 1], regulator_names=f.regulator_names,
        residential_kw=rec.residential_kw[:k], pv_kw=core.data.pv_kw[rec.minute[:k]],
        pv_load_index=t.pv_load_index, load_names=t.load_names, initial_taps=rec.tap_positions[0],
        t_air_c=rec.t_air_c[:k], comfort_low_c=core.comfort_low_c, comfort_high_c=core.comfort_high_c,
        home_weight=core.weight, hvac_kw=rec.hvac_kw[:k], step_minutes=STEP_MINUTES)


def sample_home_index(core: CoSimulation) -> np.ndarray:
    """Indices of the sampled homes: the first home of every load (in load order)."""
    _, first = np.unique(core.load_index, return_index=True)
    return first


def timeseries_of(core: CoSimulation, homes: str = "sample") -> pd.DataFrame:
    """The episode so far as a DataFrame (columns in the module docstring)."""
    if homes not in ("sample", "all"):
        raise ValueError(f"homes must be 'sample' or 'all', got {homes!r}")
    k = core.steps_done
    rec, f, t, d = core.record, core.feeder, core.tables, core.data
    minutes = rec.minute[:k]
    pv = d.pv_kw[minutes]                                         # (k, n_pv)
    pv_load = gm.pv_by_load(pv, t.pv_load_index, core.n_loads) if k else np.zeros((0, core.n_loads))
    res = rec.residential_kw[:k]
    idx = sample_home_index(core) if homes == "sample" else np.arange(core.n_homes)
    names = [core.population.names[i] for i in idx]
    t_air = rec.t_air_c[:k]
    hot = np.maximum(t_air - core.comfort_high_c, 0.0) @ core.weight / core.weight.sum()
    cold = np.maximum(core.comfort_low_c - t_air, 0.0) @ core.weight / core.weight.sum()
    switching = (gm.switching_homes_by_load(rec.ac_on[:k], core.initial_ac_on, core.load_index,
                                            core.weight, core.n_loads)
                 if k else np.zeros((0, core.n_loads)))
    blocks = [
        pd.DataFrame({
            "t_out_c": d.t_out_c[minutes],
            "ghi_w_m2": d.ghi_w_m2[minutes],
            "hvac_kw_total": rec.hvac_kw[:k] @ core.weight,
            "comfort_violation_c": _weighted_violation(core, t_air),
            "comfort_hot_c": hot,
            "comfort_cold_c": cold,
            "reward_mean": rec.reward_mean[:k],
            "n_overridden": rec.overridden[:k].sum(axis=1),
        }),
        _block("v_pu", f.node_names, rec.node_v_pu[:k]),
        _block("res_kw", t.load_names, res),
        _block("pv_kw", t.pv_names, pv),
        _block("pvload_kw", t.load_names, pv_load),
        _block("net_kw", t.load_names, res - pv_load),
        _block("tap", f.regulator_names, rec.tap_positions[1:k + 1]),
        _block("cap", f.capacitor_names, rec.capacitor_states[:k]),
        _block("switching_homes", t.load_names, switching),
        _block("t_in_c", names, rec.t_air_c[:k, idx]),
        _block("ac_on", names, rec.ac_on[:k, idx].astype(np.int8)),
        _block("hvac_kw", names, rec.hvac_kw[:k, idx]),
    ]
    frame = pd.concat(blocks, axis=1)
    frame.index = pd.Index(minutes, name="minute")
    frame.attrs.update({
        "day": core.day,
        "scenario": core.scenario.name,
        "layout": core.layout,
        "data_options": core.data_options,
        "feeder": f.name,
        "panel_load": f.spec.panel_load,
        "load_bus": dict(zip(t.load_names, t.load_bus)),
        "source_held_buses": list(f.source_held_buses),
        "initial_taps": dict(zip(f.regulator_names, rec.tap_positions[0].tolist())),
        "comfort_low_c": dict(zip(names, core.comfort_low_c[idx].tolist())),
        "comfort_high_c": dict(zip(names, core.comfort_high_c[idx].tolist())),
        "home_weight": dict(zip(names, core.weight[idx].tolist())),
        "initial_ac_on": dict(zip(names, core.initial_ac_on[idx].astype(int).tolist())),
        "home_load": dict(zip(names, [t.load_names[i] for i in core.load_index[idx]])),
        "load_homes": dict(zip(t.load_names, np.bincount(core.load_index, weights=core.weight,
                                                          minlength=core.n_loads).tolist())),
    })
    return frame


def columns(frame: pd.DataFrame, prefix: str) -> pd.DataFrame:
    """The columns ``<prefix>:<name>`` of a time series, renamed to ``<name>``."""
    head = prefix + ":"
    sub = frame[[c for c in frame.columns if c.startswith(head)]]
    return sub.rename(columns=lambda c: c[len(head):])


def _block(prefix: str, names, values: np.ndarray) -> pd.DataFrame:
    return pd.DataFrame(np.asarray(values), columns=[f"{prefix}:{n}" for n in names])


def _weighted_violation(core: CoSimulation, t_air_c: np.ndarray) -> np.ndarray:
    dist = gm.comfort_distance_c(t_air_c, core.comfort_low_c, core.comfort_high_c)
    return dist @ core.weight / core.weight.sum()
