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
``pv_out_kw:<pv system>``    (inverter-control ids only) PV kW delivered after the control
``inverter_kvar:<pv system>`` (inverter-control ids only) kvar injected (absorbed: < 0)
``losses_kw``                (inverter-control ids only) feeder active losses, kW
===========================  ===========================================================

``DataFrame.attrs`` carries what is constant over the episode: ``initial_taps`` (taps
before the first step), ``comfort_low_c`` / ``comfort_high_c`` / ``home_weight`` of the
homes in the columns (dicts by agent), ``initial_ac_on`` (their AC state at reset, 0/1),
``home_load`` (their load), ``load_homes`` (represented homes of each load), ``load_bus``
(load -> bus), ``pv_load`` (PV system -> load), ``source_held_buses`` (buses the source holds)
and ``no_customer_buses`` (other buses no customer sees; neither has customer nodes),
``homes`` (``"sample"`` or ``"all"``), ``day``, ``scenario``, ``layout``, ``data_options``,
``feeder`` (its name) and ``panel_load`` (the residential load of the feeder's panel figure,
``FeederSpec.panel_load``).

Written files (:func:`write_timeseries`, read back by :func:`read_timeseries`) hold every
float64 value exactly: CSV with the shortest text that parses back to the same bits (pandas'
``float_format=None``), parquet (pyarrow) binary, with ``attrs`` in its metadata (a CSV's
``attrs`` are in the ``timeseries_attrs`` of the ``run.json`` beside it).
:func:`metrics_of_timeseries` recomputes the metrics from a frame alone, through
:func:`gridhvac_env.metrics.episode_metrics`: with ``homes="all"`` every key equals the env's
bit for bit (tested, also after a write and a read); with the sampled homes only the comfort
and HVAC keys come from the aggregate columns instead (the same sums in another order: equal
to ~1e-12 relative, not bit for bit).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from gridhvac_env import metrics as gm
from gridhvac_env.constants import STEP_MINUTES

if TYPE_CHECKING:
    from gridhvac_env.sim.core import CoSimulation

TIMESERIES_FORMATS: tuple[str, ...] = ("csv", "parquet")
"""File formats of :func:`write_timeseries` (the file suffix names the format)."""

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
    if core.metrics_version == 0:
        return _episode_metrics_v0(core, k)
    extra: dict[str, Any] = {}
    if getattr(f, "inverter_control", "none") != "none":       # gated: v1's keys otherwise
        losses, pv_out, kvar = _inverter_rows(core, k)
        extra = gm.inverter_metrics(kvar, core.data.pv_kw[minutes], pv_out, losses, STEP_MINUTES)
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
    ), **extra, "data_options": core.data_options}


def _inverter_rows(core: CoSimulation, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Losses (k,) kW, delivered PV (k, n_pv) kW and inverter kvar (k, n_pv) of the episode's
    first `k` minutes, from the feeder's per-step history since the episode's reset."""
    losses, pv_out, kvar = core.feeder.step_history()
    if losses.shape[0] < k:
        raise ValueError(f"the feeder holds {losses.shape[0]} steps, the episode {k}")
    return losses[:k], pv_out[:k], kvar[:k]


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
    if getattr(f, "inverter_control", "none") != "none":
        losses, pv_out, kvar = _inverter_rows(core, k)
        blocks += [_block("pv_out_kw", t.pv_names, pv_out), _block("inverter_kvar", t.pv_names, kvar),
                   pd.DataFrame({"losses_kw": losses})]
    frame = pd.concat(blocks, axis=1)
    frame.index = pd.Index(minutes, name="minute")
    frame.attrs.update({
        "day": core.day,
        "scenario": core.scenario.name,
        "layout": core.layout,
        "data_options": core.data_options,
        **({"inverter_control": f.inverter_control}
           if getattr(f, "inverter_control", "none") != "none" else {}),
        "feeder": f.name,
        "panel_load": f.spec.panel_load,
        "homes": homes,
        "load_bus": dict(zip(t.load_names, t.load_bus)),
        "pv_load": dict(zip(t.pv_names, [t.load_names[i] for i in t.pv_load_index])),
        "source_held_buses": list(f.source_held_buses),
        "no_customer_buses": list(f.spec.no_customer_buses),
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


def parquet_available() -> bool:
    """Whether parquet files can be written and read here (pyarrow is importable)."""
    return importlib.util.find_spec("pyarrow") is not None


def write_timeseries(frame: pd.DataFrame, path: str | Path) -> Path:
    """Write `frame` to `path` (``.csv`` or ``.parquet``) so that every value reads back
    exactly (module docstring); ValueError for another suffix or parquet without pyarrow."""
    path = Path(path)
    kind = path.suffix.lstrip(".")
    if kind not in TIMESERIES_FORMATS:
        raise ValueError(f"time-series file {path} must end in one of "
                         f"{', '.join('.' + k for k in TIMESERIES_FORMATS)}")
    if kind == "csv":
        frame.to_csv(path, float_format=None)          # repr: shortest round-trip text
    else:
        if not parquet_available():
            raise ValueError(f"writing {path.name} needs pyarrow (pip install pyarrow)")
        out = frame.copy(deep=False)
        out.attrs = json.loads(json.dumps(frame.attrs, default=_plain))   # JSON-able metadata
        out.to_parquet(path, engine="pyarrow")
    return path


def read_timeseries(path: str | Path, attrs: dict[str, Any] | None = None) -> pd.DataFrame:
    """A time series written by :func:`write_timeseries` (``gridhvac simulate``), values exact.

    ``attrs``: the frame's attrs; by default a parquet file's own (pandas >= 2.1 stores them),
    else the ``timeseries_attrs`` of the ``run.json`` beside the file (none without one).
    """
    path = Path(path)
    if path.suffix == ".parquet":
        if not parquet_available():
            raise ValueError(f"reading {path.name} needs pyarrow (pip install pyarrow)")
        frame = pd.read_parquet(path, engine="pyarrow")
    elif path.suffix == ".csv":
        # pandas 3's default parser is exact; older ones are exact only with "round_trip"
        exact = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
        frame = pd.read_csv(path, index_col="minute", **exact)
    else:
        raise ValueError(f"time-series file {path} must end in one of "
                         f"{', '.join('.' + k for k in TIMESERIES_FORMATS)}")
    run = path.with_name("run.json")
    if attrs is None and not frame.attrs and run.is_file():
        attrs = json.loads(run.read_text()).get("timeseries_attrs")
    if attrs is not None:
        frame.attrs = dict(attrs)
    return frame


def metrics_of_timeseries(frame: pd.DataFrame) -> dict[str, Any]:
    """The episode metrics recomputed from a time series and its ``attrs`` alone (module
    docstring: exact with ``homes="all"``; comfort and HVAC keys from the aggregate columns
    for sampled homes). KeyError names a missing attr."""
    a = frame.attrs
    nodes = list(columns(frame, "v_pu").columns)
    bus_names = list(dict.fromkeys(n.split(".")[0] for n in nodes))      # as Feeder.bus_names
    no_customer = set(a["source_held_buses"]) | set(a["no_customer_buses"])
    load_names = list(columns(frame, "res_kw").columns)
    pv = columns(frame, "pv_kw")
    kwargs: dict[str, Any] = dict(
        voltages_pu=columns(frame, "v_pu").to_numpy(),
        node_bus_index=np.array([bus_names.index(n.split(".")[0]) for n in nodes]),
        bus_names=bus_names,
        customer_node_mask=np.array([n.split(".")[0] not in no_customer for n in nodes]),
        tap_positions=columns(frame, "tap").to_numpy(),
        regulator_names=list(columns(frame, "tap").columns),
        residential_kw=columns(frame, "res_kw").to_numpy(),
        pv_kw=pv.to_numpy(),
        pv_load_index=np.array([load_names.index(a["pv_load"][p]) for p in pv.columns]),
        load_names=load_names,
        initial_taps=np.array([a["initial_taps"][r] for r in columns(frame, "tap").columns]),
        step_minutes=STEP_MINUTES,
    )
    extra: dict[str, Any] = {}
    if "losses_kw" in frame.columns:                       # an inverter-control id's series
        extra = gm.inverter_metrics(columns(frame, "inverter_kvar")[list(pv.columns)].to_numpy(), pv.to_numpy(),
                                    columns(frame, "pv_out_kw")[list(pv.columns)].to_numpy(),
                                    frame["losses_kw"].to_numpy(), STEP_MINUTES)
    if a["homes"] == "all":
        homes = list(columns(frame, "t_in_c").columns)
        kwargs.update(
            t_air_c=columns(frame, "t_in_c").to_numpy(),
            comfort_low_c=np.array([a["comfort_low_c"][h] for h in homes]),
            comfort_high_c=np.array([a["comfort_high_c"][h] for h in homes]),
            home_weight=np.array([a["home_weight"][h] for h in homes]),
            hvac_kw=columns(frame, "hvac_kw").to_numpy(),
            ac_on=columns(frame, "ac_on").to_numpy().astype(bool),
            initial_ac_on=np.array([a["initial_ac_on"][h] for h in homes], dtype=bool),
            home_load_index=np.array([load_names.index(a["home_load"][h]) for h in homes]),
        )
        return {**gm.episode_metrics(**kwargs), **extra, "data_options": a["data_options"]}
    out = gm.episode_metrics(**kwargs)
    hours = STEP_MINUTES / 60.0
    hot = float(frame["comfort_hot_c"].sum() * hours)
    cold = float(frame["comfort_cold_c"].sum() * hours)
    out.update(
        comfort_hot_deg_h=hot, comfort_cold_deg_h=cold, comfort_violation_deg_h=hot + cold,
        hvac_energy_kwh=float(frame["hvac_kw_total"].sum() * hours),
        synchrony=gm.synchrony(columns(frame, "switching_homes")[load_names].to_numpy(),
                               np.array([a["load_homes"][n] for n in load_names]),
                               kwargs["residential_kw"], load_names),
    )
    return {**out, **extra, "data_options": a["data_options"]}


def _plain(obj: Any) -> Any:
    """numpy scalars and arrays as JSON types (for the parquet metadata)."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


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
