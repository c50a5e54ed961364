"""The paper's comparison figures (Figs. 9-14 style), base case vs each agent, as PNG.

Bar charts and the load panel (the feeder's panel load) reuse :mod:`gridhvac_env.evaluation.plots`; the voltage envelopes and the
feeder's residential net load are drawn here. Inputs: the time series and metrics of the
first cell (day, home seed) of every (env id, agent); every figure's title names that cell
(:func:`cell_label`), since it shows one episode, not the mean over cells.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from gridhvac_env.evaluation import plots
from gridhvac_env.constants import ANSI_HIGH_PU, ANSI_LOW_PU, STEPS_PER_DAY
from gridhvac_env.envs.episode import columns


def _hours(ts: pd.DataFrame) -> np.ndarray:
    return np.asarray(ts.index, dtype=float) / 60.0


def plot_voltage_envelopes(runs: dict[str, pd.DataFrame], title: str) -> Figure:
    """Min/max over customer nodes of the voltage each minute, one pair of lines per run
    (Figs. 9, 14). The voltages outside ANSI range A are shaded rather than drawn as lines,
    so a maximum that sits on the 1.05 p.u. limit stays visible."""
    fig = Figure(figsize=(8, 4), layout="constrained")
    ax = fig.add_subplot()
    for i, (label, ts) in enumerate(runs.items()):
        v = plots.customer_voltages(ts).to_numpy()
        color = f"C{i}"
        ax.plot(_hours(ts), v.max(axis=1), lw=1.1, color=color, label=f"{label} max", zorder=3)
        ax.plot(_hours(ts), v.min(axis=1), lw=1.1, color=color, ls=":", label=f"{label} min", zorder=3)
    low, high = ax.get_ylim()
    low, high = min(low, ANSI_LOW_PU - 0.01), max(high, ANSI_HIGH_PU + 0.01)
    ax.axhspan(ANSI_HIGH_PU, high, color="red", alpha=0.10, lw=0, label="outside ANSI range A", zorder=1)
    ax.axhspan(low, ANSI_LOW_PU, color="red", alpha=0.10, lw=0, zorder=1)
    ax.set_ylim(low, high)
    ax.set_xlabel("hour of day")
    ax.set_ylabel("voltage (p.u.)")
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=3, loc="lower left")
    ax.grid(alpha=0.3)
    return fig


def plot_residential_net_load(runs: dict[str, pd.DataFrame], title: str) -> Figure:
    """Sum over the 14 residential loads of load minus PV, kW (Fig. 13's feeder view of the
    part the controllers change; negative = export)."""
    fig = Figure(figsize=(8, 3.8), layout="constrained")
    ax = fig.add_subplot()
    for label, ts in runs.items():
        ax.plot(_hours(ts), columns(ts, "net_kw").sum(axis=1), lw=0.8, label=label)
    ax.axhline(0.0, color="gray", lw=0.6)
    ax.set_xlabel("hour of day")
    ax.set_ylabel("residential net load (kW)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def cell_label(run: dict[str, Any], ts: pd.DataFrame) -> str:
    """The cell a figure shows, two title lines: ``"GridHVAC-NoSync-v1 · nosync, paper layout"`` and
    ``"first cell: day 07-08 · home seed 0"`` (``· minutes 720-740`` for a window shorter than
    the day). `run` is :func:`~gridhvac_env.evaluation.run_cell`'s ``run``; `ts` its time series."""
    parts = [f"day {run['day']}", f"home seed {run['home_seed']}"]
    start, minutes = int(run.get("start_minute") or 0), run.get("episode_minutes")
    end = STEPS_PER_DAY if minutes is None else start + int(minutes)
    if (start, end) != (0, STEPS_PER_DAY):
        parts.append(f"minutes {start}-{end}")
    return (f"{run['env_id']} · {ts.attrs['scenario']}, {ts.attrs['layout']} layout\n"
            f"first cell: {' · '.join(parts)}")


def comparison_figures(first_day: dict[str, dict[str, dict[str, Any]]],
                       base_agent: str = "deadband") -> list[tuple[str, Figure]]:
    """Every comparison figure with its file name; `first_day` is {env_id: {agent: {"metrics",
    "timeseries", "run"}}} (:func:`~gridhvac_env.baselines.compare.run_comparison`). Each title
    names the cell (:func:`cell_label`)."""
    figures: list[tuple[str, Figure]] = []
    for env_id, agents in first_day.items():
        tag = plots.safe_name(re.sub(r"-v\d+$", "", env_id.removeprefix("GridHVAC-")).lower())
        metrics = {a: r["metrics"] for a, r in agents.items()}
        ts = {a: r["timeseries"] for a, r in agents.items()}
        first = next(iter(agents.values()))
        cell = cell_label(first["run"], first["timeseries"])
        figures += [(f"{tag}_vfi_by_bus.png", plots.plot_vfi_by_bus(metrics, label=cell)),
                    (f"{tag}_tap_changes.png", plots.plot_tap_changes(metrics, label=cell)),
                    (f"{tag}_net_energy_by_bus.png", plots.plot_net_energy(metrics, label=cell)),
                    (f"{tag}_residential_net_load.png", plot_residential_net_load(ts, f"Residential net load\n{cell}"))]
        for agent in agents:
            if agent == base_agent or base_agent not in ts:
                continue
            figures.append((f"{tag}_voltage_envelope_{plots.safe_name(agent)}.png", plot_voltage_envelopes(
                {base_agent: ts[base_agent], agent: ts[agent]}, f"Voltage envelope, {base_agent} vs {agent}\n{cell}")))
            figures.append((f"{tag}_{_panel(ts[agent])}_panel_{plots.safe_name(agent)}.png",
                            plots.plot_load_panel(ts[agent], label=f"{agent} · {cell}")))
        if base_agent in ts:
            figures.append((f"{tag}_{_panel(ts[base_agent])}_panel_{plots.safe_name(base_agent)}.png",
                            plots.plot_load_panel(ts[base_agent], label=f"{base_agent} · {cell}")))
    return figures


def save_comparison_figures(first_day: dict[str, dict[str, dict[str, Any]]], out_dir: str | Path,
                            base_agent: str = "deadband", dpi: int = 110) -> list[Path]:
    """Write every figure of :func:`comparison_figures` into `out_dir`; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for name, fig in comparison_figures(first_day, base_agent):
        fig.savefig(out / name, dpi=dpi)
        paths.append(out / name)
    return paths


def _panel(ts) -> str:
    """The feeder's panel load of a time series, as a file-name part (lower case)."""
    return plots.safe_name(str(ts.attrs["panel_load"]).lower())


def plot_challenge(result: dict[str, Any]) -> Figure:
    """The challenge at a glance: per (scenario, layout) group, each agent's mean paired VFI
    and tap change vs the deadband base case (%, bars) with their 95 % CIs, and the targets
    (−20 % VFI, −14 % taps; the −40 % VFI moonshot dotted). Needs compare.json's
    ``challenge`` block."""
    from gridhvac_env.baselines.challenge import MOONSHOT, TARGETS
    from gridhvac_env.evaluation import BASE_AGENT

    groups = result["challenge"]["groups"]
    agents = [a for a in result["config"]["agents"] if a != BASE_AGENT]
    paired = result["paired"].get(BASE_AGENT, {})
    bounds = {t.metric: t.bound for t in TARGETS if t.reference == BASE_AGENT and t.stat == "pct"}
    fig = Figure(figsize=(11, 2.2 + 0.55 * len(agents) * len(groups) / 2), layout="constrained")
    axes = fig.subplots(2, (len(groups) + 1) // 2, sharex=True, squeeze=False).ravel()
    y = np.arange(len(agents))
    for ax, (group, env_id) in zip(axes, groups.items()):
        for k, (metric, label) in enumerate((("vfi_mean", "VFI"), ("tap_changes_total", "tap changes"))):
            stats = [paired.get(env_id, {}).get(a, {}).get(metric, {}) for a in agents]
            mean = np.array([np.nan if s.get("mean_pct") is None else s["mean_pct"] for s in stats], dtype=float)
            ci = np.array([np.nan if s.get("ci95_pct") is None else s["ci95_pct"] for s in stats], dtype=float)
            ax.barh(y + (k - 0.5) * 0.38, mean, height=0.36, xerr=np.nan_to_num(ci), color=f"C{k}",
                    capsize=2, label=f"{label} (target {bounds[metric]:+.0f} %)")
            ax.axvline(bounds[metric], color=f"C{k}", ls="--", lw=1)
        ax.axvline(MOONSHOT[0].bound, color="black", ls=":", lw=1, label=f"moonshot VFI {MOONSHOT[0].bound:+.0f} %")
        ax.axvline(0.0, color="gray", lw=0.6)
        ax.set_yticks(y, agents, fontsize=8)
        ax.invert_yaxis()
        ax.set_title(f"{group.replace('/', ', ')} ({env_id})", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    for ax in axes[len(groups):]:
        ax.set_visible(False)
    for ax in axes[-2:]:
        ax.set_xlabel(f"paired change vs {BASE_AGENT} (%), mean ± 95 % CI")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=8)
    return fig


def save_challenge_figure(result: dict[str, Any], out_dir: str | Path, dpi: int = 110) -> list[Path]:
    """Write ``challenge.png`` (:func:`plot_challenge`) into `out_dir`; returns its path in a list."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "challenge.png"
    plot_challenge(result).savefig(path, dpi=dpi)
    return [path]
