"""The paper's figures, as functions over an episode's time series and metrics dicts.

Every function returns a :class:`matplotlib.figure.Figure` (no pyplot state, so it works
headless and in threads). Functions over metrics accept one metrics dict or a mapping
``{label: metrics}`` to compare runs side by side (e.g. base case vs DPC, as in the paper's
Figs. 9-11). The time series is the DataFrame of ``env.unwrapped.timeseries()`` (column
names in :mod:`gridhvac_env.envs.episode`).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from gridhvac_env.constants import ANSI_HIGH_PU, ANSI_LOW_PU
from gridhvac_env.envs.episode import columns

FIGURE_FILES: dict[str, str] = {
    "bus_voltages": "bus_voltages.png",
    "vfi_by_bus": "vfi_by_bus.png",
    "tap_changes": "tap_changes.png",
    "net_energy": "net_energy_by_bus.png",
    "load_panel": "{panel_load}_panel.png",
}
"""File name of each figure written by :func:`save_figures` (``{panel_load}``: the feeder's panel
load, lower case, from ``ts.attrs["panel_load"]``)."""


def safe_name(text: str) -> str:
    """`text` as a file-name part: every character outside ``A-Za-z0-9._-`` becomes ``_``
    (``"my_agents:PreCool"`` -> ``"my_agents_PreCool"``)."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", text)


def _hours(ts: pd.DataFrame) -> np.ndarray:
    return np.asarray(ts.index, dtype=float) / 60.0


def _runs(metrics: Mapping[str, Any]) -> dict[str, Mapping[str, Any]]:
    """One metrics dict -> {"": it}; a mapping of label -> metrics dict -> as is."""
    if "steps" in metrics and "vfi_by_bus" in metrics:
        return {"": metrics}
    return dict(metrics)


def _grouped_bars(runs: dict[str, Mapping[str, Any]], key: str, title: str, ylabel: str) -> Figure:
    names = list(next(iter(runs.values()))[key])
    fig = Figure(figsize=(max(6.0, 0.45 * len(names) + 2), 3.8), layout="constrained")
    ax = fig.add_subplot()
    width = 0.8 / len(runs)
    x = np.arange(len(names))
    for i, (label, m) in enumerate(runs.items()):
        ax.bar(x + (i - (len(runs) - 1) / 2) * width, [m[key][n] for n in names], width,
               label=label or None)
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=8)
    ax.set_title(title)
    ax.set_ylabel(ylabel)
    if len(runs) > 1:
        ax.legend()
    ax.grid(axis="y", alpha=0.3)
    return fig


def customer_voltages(ts: pd.DataFrame) -> pd.DataFrame:
    """The ``v_pu`` columns of customer nodes: without the buses the source holds
    (``ts.attrs["source_held_buses"]``)."""
    held = set(ts.attrs.get("source_held_buses", ()))
    v = columns(ts, "v_pu")
    return v[[c for c in v.columns if c.split(".")[0] not in held]]


def plot_bus_voltages(ts: pd.DataFrame, title: str = "Node voltages over the day") -> Figure:
    """Every customer node's voltage (p.u.) against the hour of day, with the ANSI range A
    limits."""
    v = customer_voltages(ts)
    fig = Figure(figsize=(8, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(_hours(ts), v.to_numpy(), lw=0.6, alpha=0.7)
    for limit in (ANSI_LOW_PU, ANSI_HIGH_PU):
        ax.axhline(limit, color="red", ls="--", lw=1.0)
    ax.set_xlabel("hour of day")
    ax.set_ylabel("voltage (p.u.)")
    ax.set_title(f"{title} ({v.shape[1]} nodes; dashed: ANSI {ANSI_LOW_PU}-{ANSI_HIGH_PU} p.u.)")
    ax.grid(alpha=0.3)
    return fig


def plot_vfi_by_bus(metrics: Mapping[str, Any]) -> Figure:
    """Voltage fluctuation index of every customer bus (p.u. per minute), one row per bus in
    feeder order: horizontal bars for one run, one marker per run to compare several."""
    runs = _runs(metrics)
    names = list(next(iter(runs.values()))["vfi_by_bus"])
    y = np.arange(len(names))
    fig = Figure(figsize=(7.0, 1.4 + 0.16 * len(names)), layout="constrained")
    ax = fig.add_subplot()
    if len(runs) == 1:
        m = next(iter(runs.values()))
        ax.barh(y, [m["vfi_by_bus"][n] for n in names], height=0.7, color="C0")
    else:
        markers = "os^Dv<>p"
        for i, (label, m) in enumerate(runs.items()):
            ax.plot([m["vfi_by_bus"][n] for n in names], y, ls="none", marker=markers[i % len(markers)],
                    ms=4.5, alpha=0.85, label=label, color=f"C{i}")
        fig.legend(fontsize=8, loc="outside lower center", ncol=min(len(runs), 4))
    ax.set_yticks(y, [f"bus {n}" for n in names], fontsize=7)
    ax.set_ylim(len(names) - 0.5, -0.5)  # first bus (nearest the substation) on top
    ax.set_xlim(left=0)
    ax.set_xlabel("VFI: mean |ΔV| per minute (p.u.)")
    ax.set_title("Voltage fluctuation index by bus (feeder order)")
    ax.grid(axis="x", alpha=0.3)
    return fig


def plot_tap_changes(metrics: Mapping[str, Any]) -> Figure:
    """Tap changes of every regulator phase over the episode."""
    return _grouped_bars(_runs(metrics), "tap_changes_by_regulator",
                         "Tap changes by regulator", "tap changes")


def plot_net_energy(metrics: Mapping[str, Any]) -> Figure:
    """Energy drawn from the grid by every residential load (kWh)."""
    return _grouped_bars(_runs(metrics), "net_energy_kwh_by_bus",
                         "Net energy by residential load", "net energy (kWh)")


def plot_load_panel(ts: pd.DataFrame, load: str | None = None, home: str | None = None) -> Figure:
    """The paper's panel of one residential load (default: the feeder's panel load,
    ``ts.attrs["panel_load"]``): one home's indoor temperature and comfort band, the load's
    bus voltage, and its residential load, PV and net load over the day."""
    load = load or ts.attrs["panel_load"]
    t_in = columns(ts, "t_in_c")
    prefix = load.lower() + "_"
    candidates = [c for c in t_in.columns if c.startswith(prefix)]
    if home is None:
        if not candidates:
            raise ValueError(f"no home of load {load!r} in the time series")
        home = candidates[0]
    if home not in t_in.columns:
        raise ValueError(f"home {home!r} not in the time series; sampled homes: {list(t_in.columns)[:20]}")
    hours = _hours(ts)
    bus = ts.attrs.get("load_bus", {}).get(load, load.lower().lstrip("sd"))
    v = columns(ts, "v_pu")
    v_bus = v[[c for c in v.columns if c.split(".")[0] == bus]]
    fig = Figure(figsize=(8, 7), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    ax1.plot(hours, t_in[home], label=f"indoor ({home})")
    low = ts.attrs.get("comfort_low_c", {}).get(home)
    high = ts.attrs.get("comfort_high_c", {}).get(home)
    if low is not None and high is not None:
        ax1.axhspan(low, high, color="green", alpha=0.12, label="comfort band")
    if "t_out_c" in ts:
        ax1.plot(hours, ts["t_out_c"], color="gray", lw=0.8, label="outdoor")
    ax1.set_ylabel("temperature (°C)")
    ax1.legend(fontsize=8, loc="upper left")
    for j, node in enumerate(v_bus.columns):
        ax2.plot(hours, v_bus[node].to_numpy(), lw=0.8, color=f"C{j}",
                 label=f"phase {node.split('.', 1)[-1]}")
    for k, limit in enumerate((ANSI_LOW_PU, ANSI_HIGH_PU)):
        ax2.axhline(limit, color="red", ls="--", lw=0.8, label="ANSI range A" if k == 0 else None)
    ax2.set_ylabel(f"bus {bus} voltage (p.u.)")
    ax2.legend(fontsize=8, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=v_bus.shape[1] + 1,
               frameon=False, borderaxespad=0.2)
    ax3.plot(hours, ts[f"res_kw:{load}"], label="residential load")
    ax3.plot(hours, -ts[f"pvload_kw:{load}"], label="PV (generation < 0)")
    ax3.plot(hours, ts[f"net_kw:{load}"], label="net load", color="black", lw=0.9)
    ax3.set_ylabel("power (kW)")
    ax3.set_xlabel("hour of day")
    ax3.legend(fontsize=8, loc="upper left")
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
    fig.suptitle(f"Load {load} (bus {bus})")
    return fig


def save_figures(ts: pd.DataFrame, metrics: Mapping[str, Any], out_dir: str | Path,
                 dpi: int = 120) -> list[Path]:
    """Write the five figures of :data:`FIGURE_FILES` as PNG into `out_dir`; their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = {
        "bus_voltages": plot_bus_voltages(ts),
        "vfi_by_bus": plot_vfi_by_bus(metrics),
        "tap_changes": plot_tap_changes(metrics),
        "net_energy": plot_net_energy(metrics),
        "load_panel": plot_load_panel(ts),
    }
    paths = []
    for key, fig in figures.items():
        path = out / FIGURE_FILES[key].format(panel_load=safe_name(str(ts.attrs["panel_load"]).lower()))
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths
