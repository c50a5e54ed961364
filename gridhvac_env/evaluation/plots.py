"""The paper's figures, as functions over an episode's time series and metrics dicts.

Every function returns a :class:`matplotlib.figure.Figure` (no pyplot state, so it works
headless and in threads). Functions over metrics accept one metrics dict or a mapping
``{label: metrics}`` to compare runs side by side (e.g. base case vs DPC, as in the paper's
Figs. 9-11). The time series is the DataFrame of ``env.unwrapped.timeseries()`` (column
names in :mod:`gridhvac_env.envs.episode`). ``label`` (e.g. :func:`run_label`: agent, env id,
day, home seed) is a second title line naming the run a figure shows; legends sit outside the
axes, so they cover no data.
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


def run_label(run: Mapping[str, Any]) -> str:
    """The identity of one run, for figure titles: ``"deadband · GridHVAC-NoSync-v1 · day 07-15 ·
    home seed 0"`` (from a run.json dict: agent, env, day, home_seed; missing keys are left out)."""
    parts = [str(run["agent"])] if run.get("agent") is not None else []
    env = run.get("env", run.get("env_id"))
    if env is not None:
        parts.append(str(env))
    if run.get("day") is not None:
        parts.append(f"day {run['day']}")
    if run.get("home_seed") is not None:
        parts.append(f"home seed {run['home_seed']}")
    return " · ".join(parts)


def _title(title: str, label: str | None) -> str:
    return f"{title}\n{label}" if label else title


def _grouped_bars(runs: dict[str, Mapping[str, Any]], key: str, title: str, ylabel: str,
                  label: str | None = None) -> Figure:
    names = list(next(iter(runs.values()))[key])
    fig = Figure(figsize=(max(6.0, 0.45 * len(names) + 2), 3.8), layout="constrained")
    ax = fig.add_subplot()
    width = 0.8 / len(runs)
    x = np.arange(len(names))
    for i, (run, m) in enumerate(runs.items()):
        ax.bar(x + (i - (len(runs) - 1) / 2) * width, [m[key][n] for n in names], width,
               label=run or None)
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=8)
    ax.set_title(_title(title, label), fontsize=10)
    ax.set_ylabel(ylabel)
    if len(runs) > 1:           # above the axes: never over a bar
        fig.legend(fontsize=8, loc="outside upper center", ncol=min(len(runs), 5), frameon=False)
    ax.grid(axis="y", alpha=0.3)
    return fig


def customer_voltages(ts: pd.DataFrame) -> pd.DataFrame:
    """The ``v_pu`` columns of customer nodes: without the buses the source holds and those no
    customer sees (``ts.attrs["source_held_buses"]``, ``ts.attrs["no_customer_buses"]``)."""
    held = set(ts.attrs.get("source_held_buses", ())) | set(ts.attrs.get("no_customer_buses", ()))
    v = columns(ts, "v_pu")
    return v[[c for c in v.columns if c.split(".")[0] not in held]]


SAME_TRACE_PU = 1e-3
"""Buses whose voltage traces differ by less than this (p.u.) at every minute share one line."""
DISTINCT_TRACE_PU = 5e-3
"""A further worst bus is drawn only if its trace differs from every drawn one by at least this
(p.u.) at some minute; closer ones would hide under the drawn line."""


def worst_buses(v: pd.DataFrame, n: int = 2) -> dict[str, list[tuple[str, float, int]]]:
    """The `n` buses furthest under and over ANSI range A, from customer-node voltages (T, nodes):
    ``{"under": [(bus, lowest p.u., node-minutes below 0.95)], "over": [(bus, highest p.u.,
    node-minutes above 1.05)]}``, ranked by node-minutes outside the range, then by the
    extreme voltage; a direction with no violation names the one bus nearest its limit."""
    buses = pd.Index([c.split(".")[0] for c in v.columns])
    arr = v.to_numpy()
    low = pd.Series((arr < ANSI_LOW_PU).sum(axis=0), index=buses).groupby(level=0, sort=False).sum()
    high = pd.Series((arr > ANSI_HIGH_PU).sum(axis=0), index=buses).groupby(level=0, sort=False).sum()
    vmin = pd.Series(arr.min(axis=0), index=buses).groupby(level=0, sort=False).min()
    vmax = pd.Series(arr.max(axis=0), index=buses).groupby(level=0, sort=False).max()
    under = sorted(vmin.index, key=lambda b: (-low[b], vmin[b]))
    over = sorted(vmax.index, key=lambda b: (-high[b], -vmax[b]))
    under = [b for b in under if low[b]][:n] or under[:1]
    over = [b for b in over if high[b]][:n] or over[:1]
    return {"under": [(b, float(vmin[b]), int(low[b])) for b in under],
            "over": [(b, float(vmax[b]), int(high[b])) for b in over]}


def plot_bus_voltages(ts: pd.DataFrame, title: str = "Customer-node voltages",
                      label: str | None = None, n_worst: int = 2) -> Figure:
    """The band of customer-node voltages (p.u.) each minute: min-max and 5-95 percentiles
    over nodes, the median, the ANSI range A limits, and the lowest (highest) phase of the
    `n_worst` buses furthest under (over) the range (:func:`worst_buses`), named in the legend."""
    v = customer_voltages(ts)
    arr = v.to_numpy()
    hours = _hours(ts)
    p5, p50, p95 = np.percentile(arr, [5, 50, 95], axis=1)
    fig = Figure(figsize=(8, 5.2), layout="constrained")
    ax = fig.add_subplot()
    ax.fill_between(hours, arr.min(axis=1), arr.max(axis=1), color="C0", alpha=0.18, lw=0,
                    label="min-max over nodes")
    ax.fill_between(hours, p5, p95, color="C0", alpha=0.45, lw=0, label="5-95 percentile")
    ax.plot(hours, p50, color="C0", lw=1.0, label="median")
    for k, limit in enumerate((ANSI_LOW_PU, ANSI_HIGH_PU)):
        ax.axhline(limit, color="red", ls="--", lw=1.0,
                   label=f"ANSI range A ({ANSI_LOW_PU}-{ANSI_HIGH_PU} p.u.)" if k == 0 else None)
    buses = [c.split(".")[0] for c in v.columns]
    worst = worst_buses(v, 3 * n_worst)                 # spares: buses drawn as one line
    colors = iter(("C3", "C1", "C2", "C4", "C5", "C6"))
    for side, pick, sign in (("under", np.min, "<"), ("over", np.max, ">")):
        limit = ANSI_LOW_PU if side == "under" else ANSI_HIGH_PU
        lines: list[tuple[np.ndarray, list[str], float, int]] = []
        for bus, extreme, minutes in worst[side]:
            trace = pick(v[[c for c, b in zip(v.columns, buses) if b == bus]].to_numpy(), axis=1)
            gap = [np.abs(trace - ln[0]).max() for ln in lines]
            if gap and min(gap) < SAME_TRACE_PU:
                lines[int(np.argmin(gap))][1].append(bus)   # the same line: both names
            elif len(lines) < n_worst and (not gap or min(gap) >= DISTINCT_TRACE_PU):
                lines.append((trace, [bus], extreme, minutes))
        for trace, names, extreme, minutes in lines:
            ax.plot(hours, trace, lw=0.9, color=next(colors),
                    label=f"bus {' = '.join(names)}: {extreme:.4f} p.u., {minutes} node-min {sign} {limit}")
    ax.set_xlabel("hour of day")
    ax.set_ylabel("voltage (p.u.)")
    ax.set_title(_title(f"{title} ({v.shape[1]} nodes, {len(set(buses))} buses)", label), fontsize=10)
    ax.grid(alpha=0.3)
    fig.legend(fontsize=7, loc="outside lower center", ncol=3, frameon=False)
    return fig


def plot_vfi_by_bus(metrics: Mapping[str, Any], label: str | None = None) -> Figure:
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
        for i, (run, m) in enumerate(runs.items()):
            ax.plot([m["vfi_by_bus"][n] for n in names], y, ls="none", marker=markers[i % len(markers)],
                    ms=4.5, alpha=0.85, label=run, color=f"C{i}")
        fig.legend(fontsize=8, loc="outside lower center", ncol=min(len(runs), 4))
    ax.set_yticks(y, [f"bus {n}" for n in names], fontsize=7)
    ax.set_ylim(len(names) - 0.5, -0.5)  # first bus (nearest the substation) on top
    ax.set_xlim(left=0)
    ax.set_xlabel("VFI: mean |ΔV| per minute (p.u.)")
    ax.set_title(_title("Voltage fluctuation index by bus (feeder order)", label), fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    return fig


def plot_tap_changes(metrics: Mapping[str, Any], label: str | None = None) -> Figure:
    """Tap changes of every regulator phase over the episode."""
    return _grouped_bars(_runs(metrics), "tap_changes_by_regulator",
                         "Tap changes by regulator", "tap changes", label)


def plot_net_energy(metrics: Mapping[str, Any], label: str | None = None) -> Figure:
    """Energy drawn from the grid by every residential load (kWh)."""
    return _grouped_bars(_runs(metrics), "net_energy_kwh_by_bus",
                         "Net energy by residential load", "net energy (kWh)", label)


def plot_load_panel(ts: pd.DataFrame, load: str | None = None, home: str | None = None,
                    label: str | None = None) -> Figure:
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
    _legend_above(ax1)
    for j, node in enumerate(v_bus.columns):
        ax2.plot(hours, v_bus[node].to_numpy(), lw=0.8, color=f"C{j}",
                 label=f"phase {node.split('.', 1)[-1]}")
    for k, limit in enumerate((ANSI_LOW_PU, ANSI_HIGH_PU)):
        ax2.axhline(limit, color="red", ls="--", lw=0.8, label="ANSI range A" if k == 0 else None)
    ax2.set_ylabel(f"bus {bus} voltage (p.u.)")
    _legend_above(ax2)
    ax3.plot(hours, ts[f"res_kw:{load}"], label="residential load")
    ax3.plot(hours, -ts[f"pvload_kw:{load}"], label="PV (generation < 0)")
    ax3.plot(hours, ts[f"net_kw:{load}"], label="net load", color="black", lw=0.9)
    ax3.set_ylabel("power (kW)")
    ax3.set_xlabel("hour of day")
    _legend_above(ax3)
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
    fig.suptitle(_title(f"Load {load} (bus {bus})", label), fontsize=11)
    return fig


def _legend_above(ax) -> None:
    """The axes' legend in one row just above it (outside the data)."""
    n = len(ax.get_legend_handles_labels()[1])
    ax.legend(fontsize=8, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=max(n, 1),
              frameon=False, borderaxespad=0.2)


def save_figures(ts: pd.DataFrame, metrics: Mapping[str, Any], out_dir: str | Path,
                 dpi: int = 120, run: Mapping[str, Any] | None = None) -> list[Path]:
    """Write the five figures of :data:`FIGURE_FILES` as PNG into `out_dir`; their paths.
    `run` (a run.json dict) names the run in every title (:func:`run_label`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    label = run_label(run) if run else None
    figures = {
        "bus_voltages": plot_bus_voltages(ts, label=label),
        "vfi_by_bus": plot_vfi_by_bus(metrics, label=label),
        "tap_changes": plot_tap_changes(metrics, label=label),
        "net_energy": plot_net_energy(metrics, label=label),
        "load_panel": plot_load_panel(ts, label=label),
    }
    paths = []
    for key, fig in figures.items():
        path = out / FIGURE_FILES[key].format(panel_load=safe_name(str(ts.attrs["panel_load"]).lower()))
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths
