"""Agents × scenarios × paired cells (days × home seeds): run, pair with the references, tabulate.

Every agent runs the same cells (env id, day, home seed, reset seed) as the two references
(:data:`~gridhvac_env.evaluation.REFERENCE_AGENTS`: the deadband base case and ``dithered``)
through :func:`gridhvac_env.evaluation.run_cell`; :func:`aggregate` gives the mean of every
metric over the cells and, per metric and reference, the mean paired percent change with its
95 % t interval (:func:`gridhvac_env.evaluation.paired_by_reference`); the table shows them,
next to the paper's published changes (:mod:`gridhvac_env.baselines.reference`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from gridhvac_env.baselines.reference import PAPER_REFERENCE
from gridhvac_env.evaluation import (REFERENCE_AGENTS, Cell, CellRunner, Job, env_id_for,
                                     has_metric, mean_metrics, metric_value, paired_by_reference, run_cell,
                                     run_cells)
from gridhvac_env.scenarios import get_variant

SCENARIOS: tuple[str, ...] = ("nosync", "sync")
"""The paper's two scenarios, compared by default."""

DEFAULT_FEEDER = "ieee34"
"""The feeder compared by default (the paper's)."""


def _scenario_pair(feeder: str, inverter_control: str = "none") -> tuple[str, str] | None:
    from gridhvac_env.scenarios import SCENARIOS as TABLE, scenario_names

    rows = [TABLE[n] for n in scenario_names(feeder=feeder, pv_timing="paper")
            if TABLE[n].inverter_control == inverter_control]
    nosync = [r.name for r in rows if r.pv_stagger_min > 0]
    sync = [r.name for r in rows if r.pv_stagger_min == 0]
    return (nosync[0], sync[0]) if len(nosync) == 1 and len(sync) == 1 else None


def compare_feeders() -> tuple[str, ...]:
    """Feeders with a no-sync and a sync scenario in the scenario table (``--feeder`` choices)."""
    from gridhvac_env.scenarios import SCENARIOS as TABLE

    return tuple(f for f in dict.fromkeys(r.feeder for r in TABLE.values()) if _scenario_pair(f))


def feeder_scenarios(feeder: str = DEFAULT_FEEDER) -> tuple[str, str]:
    """The no-sync and the sync scenario of `feeder`, in that order, from the scenario table
    (its unity-power-factor rows of the paper's PV timing: staggered, then synchronized
    irradiance); ValueError naming the feeders that have both."""
    pair = _scenario_pair(feeder)
    if pair is None:
        raise ValueError(f"no no-sync/sync scenario pair for feeder {feeder!r} in the scenario table; "
                         f"feeders: {', '.join(compare_feeders())}")
    return pair


COMPARE_REWARD = "dpc_objective"
"""Env reward of every compare cell: its return gives ``dpc_objective_per_home``."""

PAIRED_KEYS: tuple[str, ...] = (
    "net_energy_kwh", "pv_exported_kwh", "self_consumption", "vfi_mean", "vfi_tap_minutes_share",
    "tap_changes_total", "violations.count", "violations.minutes", "violations.over.count",
    "violations.under.count", "violations.bus_level.over_count", "violations.bus_level.under_count",
    "violations.bus_level.over_minutes", "violations.bus_level.under_minutes",
    "violations.max_pu", "violations.min_pu", "comfort_hot_deg_h", "comfort_cold_deg_h",
    "comfort_violation_deg_h", "hvac_energy_kwh", "synchrony.max_fraction_switching",
    "synchrony.minutes_with_25pct_switching", "synchrony.residential_step_kw_total",
    "dpc_objective_per_home",
)
"""Metrics with paired statistics in ``compare.json``."""


def inverter_scenarios(feeder: str, inverter_control: str) -> tuple[tuple[str, str], tuple[tuple[str, Any], ...]]:
    """((no-sync, sync) scenario names, extra ``gym.make`` kwargs) that run `feeder`'s pair with
    the PV inverters under `inverter_control`: the scenario table's rows of that control where
    it has them (``volt-var``: the ``*_voltvar`` rows, the VoltVar ids), else the unity rows
    with ``inverter_control`` passed as a kwarg (``none``: the unity rows as they are)."""
    from gridhvac_env.grid.inverters import check_inverter_control

    check_inverter_control(inverter_control)
    base = feeder_scenarios(feeder)
    rows = _scenario_pair(feeder, inverter_control)
    if rows is not None:
        return rows, ()
    return base, (("inverter_control", inverter_control),)


def inverter_paired(per_cell: Mapping[str, Mapping[str, Mapping[str, Mapping[str, Any]]]],
                    pairs: Mapping[str, Sequence[tuple[str, str]]], base_agent: str = REFERENCE_AGENTS[0],
                    keys: Sequence[str] = PAIRED_KEYS) -> dict[str, Any]:
    """Each agent under an inverter control against the same cells without it: ``{mode: {env
    id under mode: {"without": env id, "vs_base_without": {agent: stats}, "vs_self_without":
    {agent: stats}}}}`` (stats as ``evaluation.paired_stats``; base: `base_agent` on the
    unity-power-factor env id, self: the same agent there). `pairs`: ``{mode: [(env id
    without, env id with)]}``; cells are aligned by label."""
    from gridhvac_env.evaluation import paired_stats

    out: dict[str, Any] = {}
    for mode, env_pairs in pairs.items():
        out[mode] = {}
        for without, with_ in env_pairs:
            plain, smart = per_cell[without], per_cell[with_]
            labels = list(plain[base_agent])
            block: dict[str, Any] = {"without": without, "vs_base_without": {}, "vs_self_without": {}}
            for agent, cells in smart.items():
                if set(cells) != set(labels) or agent not in plain:
                    raise ValueError(f"{agent} on {with_} and {without} ran different cells; "
                                     "a paired comparison needs the same cells")
                runs = [cells[c]["metrics"] for c in labels]
                present = [k for k in keys if has_metric(runs[0], k)]
                block["vs_base_without"][agent] = paired_stats(
                    runs, [plain[base_agent][c]["metrics"] for c in labels], present)
                block["vs_self_without"][agent] = paired_stats(
                    runs, [plain[agent][c]["metrics"] for c in labels], present)
            out[mode][with_] = block
    return out


def scenario_env_ids(layout: str, scenarios: Sequence[str] = SCENARIOS) -> tuple[str, ...]:
    """Env ids of `scenarios` in `layout` (from the scenario table)."""
    return tuple(env_id_for(s, layout) for s in scenarios)


def run_compare_cell(agent_spec: str, cell: Cell, *, progress: bool = False,
                     keep_timeseries: bool = False) -> dict[str, Any]:
    """:func:`run_cell` with the compare reward; the metrics gain ``dpc_objective_per_home``:
    the day's sum of the DPC objective (squared comfort, PV signal), mean over the simulated
    homes (lower is better; the quantity the MPC oracle minimizes)."""
    if cell.reward != COMPARE_REWARD:
        raise ValueError(f"compare cells use reward {COMPARE_REWARD!r}, got {cell.reward!r}")
    out = run_cell(agent_spec, cell, progress=progress, keep_timeseries=keep_timeseries)
    out["metrics"]["dpc_objective_per_home"] = -out["return"]
    return out


def aggregate(per_cell: Mapping[str, Mapping[str, Mapping[str, Mapping[str, Any]]]],
              references: Sequence[str] = REFERENCE_AGENTS) -> dict[str, Any]:
    """{env_id: {agent: {cell label: run}}} (runs with ``metrics``, ``wall_time_s``) -> the
    compare.json body: per env id and agent the mean metrics over cells; ``paired`` =
    ``{reference: {env_id: {agent: {metric: stats}}}}`` (each agent against each reference
    that ran, on the same cells); ``per_cell``; ``paper_reference``."""
    out: dict[str, Any] = {}
    paired: dict[str, Any] = {ref: {} for ref in references
                              if any(ref in agents for agents in per_cell.values())}
    for env_id, agents in per_cell.items():
        out[env_id] = {}
        for agent, cells in agents.items():
            mean = mean_metrics([cells[c]["metrics"] for c in cells])
            mean["wall_time_per_day_s"] = float(np.mean([cells[c]["wall_time_s"] for c in cells]))
            out[env_id][agent] = mean
        metrics = {a: {c: r["metrics"] for c, r in cells.items()} for a, cells in agents.items()}
        for ref, stats in paired_by_reference(metrics, PAIRED_KEYS, references).items():
            paired[ref][env_id] = stats
    out["paired"] = paired
    out["per_cell"] = {env_id: {a: {c: r["metrics"] | {"wall_time_s": r["wall_time_s"]} for c, r in cells.items()}
                                for a, cells in agents.items()} for env_id, agents in per_cell.items()}
    out["paper_reference"] = {e: PAPER_REFERENCE[get_variant(e).scenario] for e in per_cell
                              if get_variant(e).scenario in PAPER_REFERENCE}
    return out


# -- the printed table -------------------------------------------------------------------------------

TABLE_ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("net energy from grid (kWh)", "net_energy_kwh", "{:.0f}", "pct"),
    ("PV exported (kWh)", "pv_exported_kwh", "{:.0f}", "pct"),
    ("self-consumption of PV", "self_consumption", "{:.3f}", "pct"),
    ("VFI mean (p.u./min)", "vfi_mean", "{:.5f}", "pct"),
    ("  share in tap minutes", "vfi_tap_minutes_share", "{:.2f}", "diff"),
    ("tap changes", "tap_changes_total", "{:.0f}", "pct"),
    ("over-voltage node events", "violations.over.count", "{:.0f}", "pct"),
    ("under-voltage node events", "violations.under.count", "{:.0f}", "pct"),
    ("violation node-minutes", "violations.minutes", "{:.0f}", "pct"),
    ("over-voltage bus events", "violations.bus_level.over_count", "{:.0f}", "pct"),
    ("under-voltage bus events", "violations.bus_level.under_count", "{:.0f}", "pct"),
    ("worst overvoltage (p.u.)", "violations.max_pu", "{:.4f}", "diff"),
    ("worst undervoltage (p.u.)", "violations.min_pu", "{:.4f}", "diff"),
    ("comfort above band (°C·h/home)", "comfort_hot_deg_h", "{:.2f}", "diff"),
    ("comfort below band (°C·h/home)", "comfort_cold_deg_h", "{:.2f}", "diff"),
    ("HVAC energy (kWh)", "hvac_energy_kwh", "{:.0f}", "pct"),
    ("max share of a load switching", "synchrony.max_fraction_switching", "{:.2f}", "diff"),
    ("load-minutes >= 25 % switching", "synchrony.minutes_with_25pct_switching", "{:.0f}", "pct"),
    ("residential steps Σ|ΔP| (kW)", "synchrony.residential_step_kw_total", "{:.0f}", "pct"),
    ("DPC objective per home-day", "dpc_objective_per_home", "{:.0f}", "pct"),
    ("wall time per day (s)", "wall_time_per_day_s", "{:.1f}", ""),
)
"""(label, dotted metric key, value format, paired column: "pct" change, "diff" or none)."""


def _finite(x: Any) -> bool:
    return x is not None and bool(np.isfinite(x))


def paired_text(p: Mapping[str, Any] | None, mode: str, fmt: str = "{:.1f}") -> str:
    """``"-3.2% ±1.1"`` (mode "pct") or ``"+0.05 ±0.02"`` (mode "diff", in `fmt`); "" for no
    statistics, "n/a" where undefined; no "±" with a single cell."""
    if not p or not mode:
        return ""
    mean, ci = (p["mean_pct"], p["ci95_pct"]) if mode == "pct" else (p["mean_diff"], p["ci95_diff"])
    if not _finite(mean):
        return "n/a"
    if mode == "pct":
        return f"{mean:+.1f}%" + (f" ±{ci:.1f}" if _finite(ci) else "")
    sign = "+" if mean >= 0 else "-"
    return f"{sign}{fmt.format(abs(mean))}" + (f" ±{fmt.format(ci)}" if _finite(ci) else "")


def _references(result: Mapping[str, Any]) -> list[str]:
    return list(result.get("paired", {}))


def format_table(result: Mapping[str, Any], n_cells: int, cell_text: str = "") -> str:
    """The comparison as plain text, per env id: one column per agent, each value with its
    mean paired change against the first reference (the deadband base case) ± the 95 % CI
    half-width; then the changes against each further reference (``dithered``); then the
    paper's changes and ours beside them."""
    env_ids = [k for k in result.get("per_cell", {})]
    refs = _references(result)
    lines = []
    width = 28
    for env_id in env_ids:
        agents = result[env_id]
        names = list(agents)
        first = refs[0] if refs else None
        paired = {r: result["paired"][r].get(env_id, {}) for r in refs}
        lines.append(f"\n== {env_id}: mean over {n_cells} cell(s){cell_text}; (paired change vs "
                     f"{first or 'nothing'} ± 95 % CI, t over cells) ==")
        lines.append(f"{'metric':<34}" + "".join(f"{a:>{width}}" for a in names))
        for label, key, fmt, mode in TABLE_ROWS:
            if not all(has_metric(agents[a], key) for a in names):
                continue
            cells = []
            for a in names:
                x = metric_value(agents[a], key)
                text = "n/a" if x is None else fmt.format(x)
                change = paired_text(paired[first].get(a, {}).get(key), mode, fmt) if first else ""
                if change:
                    text += f" ({change})"
                cells.append(f"{text:>{width}}")
            lines.append(f"{label:<34}" + "".join(cells))
        for ref in refs[1:]:
            others = [a for a in names if a != ref]
            lines.append(f"-- {env_id}: paired change vs {ref} ± 95 % CI --")
            lines.append(f"{'metric':<34}" + "".join(f"{a:>{width}}" for a in others))
            for label, key, fmt, mode in TABLE_ROWS:
                if not mode or not all(has_metric(agents[a], key) for a in names):
                    continue
                lines.append(f"{label:<34}" + "".join(
                    f"{paired_text(paired[ref].get(a, {}).get(key), mode, fmt) or 'n/a':>{width}}" for a in others))
        ref_numbers = result.get("paper_reference", {}).get(env_id)
        if ref_numbers:
            lines.append("paper (DPC vs base): " + ", ".join(
                f"{k.replace('_pct', '')} {v:+.0f}%" for k, v in ref_numbers.items()))
            keys = {"net_energy_pct": "net_energy_kwh", "vfi_pct": "vfi_mean", "taps_pct": "tap_changes_total"}
            for ref in refs:
                for agent, stats in paired[ref].items():
                    parts = [f"{k.replace('_pct', '')} {paired_text(stats.get(keys[k]), 'pct') or 'n/a'}"
                             for k in ref_numbers if k in keys]
                    lines.append(f"ours  ({agent} vs {ref}):".ljust(21) + ", ".join(parts))
    return "\n".join(lines)


INVERTER_ROWS: tuple[str, ...] = ("vfi_mean", "tap_changes_total", "violations.over.count",
                                  "violations.under.count", "violations.minutes", "net_energy_kwh",
                                  "comfort_hot_deg_h")
"""Metrics of :func:`format_inverter_table` (rows of `TABLE_ROWS`)."""


def format_inverter_table(result: Mapping[str, Any], keys: Sequence[str] = INVERTER_ROWS) -> str:
    """Markdown: per inverter mode, no-sync/sync pair and metric, each agent's mean paired
    change ± 95 % CI on the same cells, with four bases: (A) the agent without the inverter
    control vs the deadband without it, (B) with vs the deadband with it, (C) with vs itself
    without, (D) with vs the deadband without (A + C's path: both together); "" without
    ``inverter_paired``."""
    blocks = result.get("inverter_paired") or {}
    rows = {key: (label.strip(), mode, fmt) for label, key, fmt, mode in TABLE_ROWS}
    base = REFERENCE_AGENTS[0]
    paired = result.get("paired", {}).get(base, {})
    out = []
    for mode, envs in blocks.items():
        for with_, block in envs.items():
            without = block["without"]
            out.append(f"\n**{with_}** ({mode}) vs **{without}**: mean paired change over "
                       f"{result.get('config', {}).get('cells_per_env', '?')} cell(s) ± 95 % CI\n")
            out.append(f"| metric | agent | (A) without vs {base} without | (B) with vs {base} with "
                       f"| (C) with vs itself without | (D) with vs {base} without |")
            out.append("|---|---|---|---|---|---|")
            for key in keys:
                label, kind, fmt = rows[key]
                for agent in block["vs_base_without"]:
                    a = paired.get(without, {}).get(agent, {}).get(key) if agent != base else None
                    b = paired.get(with_, {}).get(agent, {}).get(key) if agent != base else None
                    c = block["vs_self_without"][agent].get(key)
                    d = block["vs_base_without"][agent].get(key)
                    cells = [paired_text(x, kind, fmt) if x else "—" for x in (a, b, c, d)]
                    out.append(f"| {label} | {agent} | " + " | ".join(cells) + " |")
    return "\n".join(out).lstrip("\n")


def comparison_order(agents: Sequence[str], references: Sequence[str] = REFERENCE_AGENTS) -> list[str]:
    """The references first (in their order), then the other agents (duplicates dropped)."""
    return list(dict.fromkeys([*references, *agents]))


def run_comparison(agents: Sequence[str], cells: Sequence[Cell], *, progress: bool = True,
                   keep_first_timeseries: bool = True,
                   on_cell: Callable[[str, Cell, dict[str, Any]], None] | None = None,
                   runner: CellRunner | None = None) -> tuple[dict, dict]:
    """Run every agent on every cell (in the order given: :func:`comparison_order` puts the
    references first), through `runner` (default: serially here, with a progress bar if
    `progress`; a given runner's own ``progress`` applies). Returns
    (per_cell runs ``{env_id: {agent: {label: run}}}``, first cell of each env id ``{env_id:
    {agent: {"metrics", "timeseries", "run"}}}`` for the figures; ``run``: the cell's identity,
    as :func:`~gridhvac_env.evaluation.run_cell` gives it); `on_cell(agent, cell, run)` is called
    for every run, in job order, once all have run."""
    order = list(dict.fromkeys(agents))
    first_label: dict[str, str] = {}
    for cell in cells:
        first_label.setdefault(cell.env_id, cell.label)
    keep = (("keep_timeseries", True),)
    jobs = [Job(agent, cell, keep if keep_first_timeseries and first_label[cell.env_id] == cell.label else ())
            for cell in cells for agent in order]
    runs = run_cells(run_compare_cell, jobs, runner or CellRunner(progress=progress), desc="compare", unit="day")
    per_cell: dict[str, dict[str, dict[str, Any]]] = {}
    first: dict[str, dict[str, Any]] = {}
    for job, run in zip(jobs, runs):
        if job.options:
            first.setdefault(job.cell.env_id, {})[job.agent] = {
                "metrics": run["metrics"], "timeseries": run.pop("timeseries"), "run": run["run"]}
        per_cell.setdefault(job.cell.env_id, {}).setdefault(job.agent, {})[job.cell.label] = run
        if on_cell is not None:
            on_cell(job.agent, job.cell, run)
    return per_cell, first
