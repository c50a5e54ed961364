"""Agents × scenarios × evaluation days: run, aggregate (mean and spread over days), tabulate.

Every agent runs the same episodes (same env id, day and reset seed) as the deadband base
case; the table shows each agent against it, next to the paper's published changes
(:mod:`gridhvac_env.baselines.reference`).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from gridhvac_env.baselines.reference import PAPER_REFERENCE
from gridhvac_env.constants import W1_CONTROL, W2_PV_TRACKING, W_COMFORT

BASE_AGENT = "deadband"
SCENARIO_IDS: dict[str, tuple[str, str]] = {
    "paper": ("GridHVAC-NoSync-v0", "GridHVAC-Sync-v0"),
    "individual": ("GridHVAC-NoSync-Individual-v0", "GridHVAC-Sync-Individual-v0"),
}
"""Env ids of the two scenarios, by layout."""


def dpc_objective_reward(inputs) -> np.ndarray:
    """Minus the DPC's training objective of the minute, per home (binary PV signal, squared
    °C distance outside the band; :mod:`gridhvac_env.agents.dpc.objective`): the quantity the
    MPC oracle minimizes, so the day's sum shows how far each agent is from that optimum."""
    track = (inputs.pv_signal - inputs.pv_signal_prev) - (inputs.ac_on - inputs.ac_on_prev)
    v = inputs.comfort_violation_c
    return -(W1_CONTROL * inputs.ac_on + W2_PV_TRACKING * track * track + W_COMFORT * v * v)


def run_one(agent_spec: str, env_id: str, day: str, seed: int = 0, progress: bool = True,
            keep_timeseries: bool = False, episode_minutes: int | None = None) -> dict[str, Any]:
    """One episode (the whole day unless `episode_minutes`): {"metrics", "wall_time_s",
    "timeseries" (if kept)}. The metrics gain ``dpc_objective_per_home``: the day's sum of
    the DPC objective, mean over the simulated homes (lower is better)."""
    from tqdm import tqdm

    from gridhvac_env.agents.base import as_array_policy
    from gridhvac_env.agents.registry import make_agent
    from gridhvac_env.cli.simulate_cmd import make_env

    kwargs = {} if episode_minutes is None else {"episode_minutes": episode_minutes}
    env = make_env(env_id, day=day, reward=dpc_objective_reward, **kwargs)
    try:
        t0 = time.perf_counter()
        agent = make_agent(agent_spec, env)
        policy = agent.act_array if hasattr(agent, "act_array") else as_array_policy(
            agent, tuple(env.unwrapped.possible_agents))
        if hasattr(agent, "reset"):
            agent.reset(seed=seed)
        obs, _ = env.reset(seed=seed)
        objective, truncated, info = 0.0, False, {}
        total = env.unwrapped.core.episode_minutes
        with tqdm(total=total, desc=f"{agent_spec:>8} {env_id} {day}", unit="min",
                  disable=not progress, leave=False) as bar:
            while not truncated:
                obs, reward_mean, _, truncated, info = env.step(np.asarray(policy(obs)))
                objective -= float(reward_mean)
                bar.update(1)
        wall = time.perf_counter() - t0
        metrics = dict(info["metrics"])
        metrics["dpc_objective_per_home"] = objective
        ts = env.unwrapped.timeseries() if keep_timeseries else None
    finally:
        env.close()
    out = {"metrics": metrics, "wall_time_s": wall}
    if keep_timeseries:
        out["timeseries"] = ts
    return out


def _mean_tree(values: list[Any]) -> Any:
    """Element-wise mean of equally shaped nested dicts of numbers."""
    first = values[0]
    if isinstance(first, dict):
        return {k: _mean_tree([v[k] for v in values]) for k in first}
    return float(np.mean([float(v) for v in values]))


def _std_tree(values: list[Any]) -> Any:
    first = values[0]
    if isinstance(first, dict):
        return {k: _std_tree([v[k] for v in values]) for k in first}
    return float(np.std([float(v) for v in values]))


def percent_changes(metrics: dict[str, Any], base: dict[str, Any]) -> dict[str, float | None]:
    """The paper's headline changes of `metrics` against `base` (percent)."""

    def pct(x: float, b: float) -> float | None:
        return None if b == 0 else 100.0 * (x - b) / b

    return {
        "net_energy_pct": pct(metrics["net_energy_kwh"], base["net_energy_kwh"]),
        "vfi_pct": pct(metrics["vfi_mean"], base["vfi_mean"]),
        "taps_pct": pct(metrics["tap_changes_total"], base["tap_changes_total"]),
        "hvac_energy_pct": pct(metrics["hvac_energy_kwh"], base["hvac_energy_kwh"]),
        "violation_minutes_pct": pct(metrics["violations"]["minutes"], base["violations"]["minutes"]),
    }


def aggregate(per_day: dict[str, dict[str, dict[str, dict[str, Any]]]]) -> dict[str, Any]:
    """{scenario: {agent: {day: run}}} -> the compare.json body (means, spread, changes)."""
    out: dict[str, Any] = {}
    spread: dict[str, Any] = {}
    changes: dict[str, Any] = {}
    for env_id, agents in per_day.items():
        out[env_id], spread[env_id], changes[env_id] = {}, {}, {}
        for agent, days in agents.items():
            runs = list(days.values())
            mean = _mean_tree([r["metrics"] for r in runs])
            mean["wall_time_per_day_s"] = float(np.mean([r["wall_time_s"] for r in runs]))
            out[env_id][agent] = mean
            spread[env_id][agent] = _std_tree([r["metrics"] for r in runs])
            if BASE_AGENT in agents:
                per = [percent_changes(days[d]["metrics"], agents[BASE_AGENT][d]["metrics"]) for d in days]
                changes[env_id][agent] = {
                    k: (None if any(p[k] is None for p in per) else float(np.mean([p[k] for p in per])))
                    for k in per[0]
                } | {k + "_std": (None if any(p[k] is None for p in per) else float(np.std([p[k] for p in per])))
                     for k in ("net_energy_pct", "vfi_pct", "taps_pct")}
    out["per_day"] = {env_id: {a: {d: r["metrics"] | {"wall_time_s": r["wall_time_s"]} for d, r in days.items()}
                               for a, days in agents.items()} for env_id, agents in per_day.items()}
    out["spread_over_days"] = spread
    out["change_vs_base"] = changes
    out["paper_reference"] = PAPER_REFERENCE
    return out


TABLE_ROWS: tuple[tuple[str, str, str], ...] = (
    ("net energy from grid (kWh)", "net_energy_kwh", "{:.0f}"),
    ("self-consumption of PV", "self_consumption", "{:.3f}"),
    ("VFI mean (p.u./min)", "vfi_mean", "{:.5f}"),
    ("tap changes", "tap_changes_total", "{:.0f}"),
    ("ANSI violation events", "violations.count", "{:.0f}"),
    ("ANSI violation node-minutes", "violations.minutes", "{:.0f}"),
    ("worst overvoltage (p.u.)", "violations.max_pu", "{:.4f}"),
    ("worst undervoltage (p.u.)", "violations.min_pu", "{:.4f}"),
    ("comfort violation (°C·h/home)", "comfort_violation_deg_h", "{:.2f}"),
    ("HVAC energy (kWh)", "hvac_energy_kwh", "{:.0f}"),
    ("DPC objective per home-day", "dpc_objective_per_home", "{:.0f}"),
    ("wall time per day (s)", "wall_time_per_day_s", "{:.1f}"),
)
"""(label, key, format) of the printed table; dotted keys index nested metrics."""


def _get(m: dict[str, Any], key: str) -> float:
    for part in key.split("."):
        m = m[part]
    return float(m)


def _has(m: dict[str, Any], key: str) -> bool:
    for part in key.split("."):
        if not isinstance(m, dict) or part not in m:
            return False
        m = m[part]
    return True


def _pct(x: float, b: float) -> str:
    return "" if b == 0 else f" ({100.0 * (x - b) / b:+.1f}%)"


def format_table(result: dict[str, Any], n_days: int) -> str:
    """The comparison as plain text: per scenario, one column per agent (vs base case),
    then the paper's published changes."""
    lines = []
    for env_id in [k for k in result if k.startswith("GridHVAC-")]:
        agents = result[env_id]
        names = list(agents)
        base = agents.get(BASE_AGENT)
        lines.append(f"\n== {env_id}  (mean over {n_days} day(s); % vs {BASE_AGENT}) ==")
        width = 24
        lines.append(f"{'metric':<32}" + "".join(f"{a:>{width}}" for a in names))
        for label, key, fmt in TABLE_ROWS:
            if not all(_has(agents[a], key) for a in names):
                continue
            cells = []
            for a in names:
                x = _get(agents[a], key)
                rel = _pct(x, _get(base, key)) if base is not None and a != BASE_AGENT and key in (
                    "net_energy_kwh", "vfi_mean", "tap_changes_total", "hvac_energy_kwh",
                    "violations.count", "violations.minutes", "dpc_objective_per_home") else ""
                cells.append(f"{fmt.format(x) + rel:>{width}}")
            lines.append(f"{label:<32}" + "".join(cells))
        ref = PAPER_REFERENCE.get(env_id)
        if ref:
            ours = result.get("change_vs_base", {}).get(env_id, {})
            lines.append("paper (DPC vs base): " + ", ".join(f"{k.replace('_pct', '')} {v:+.0f}%" for k, v in ref.items()))
            for agent, ch in ours.items():
                if agent == BASE_AGENT:
                    continue
                parts = []
                for k in ref:
                    v, s = ch.get(k), ch.get(k + "_std")
                    parts.append(f"{k.replace('_pct', '')} " + ("n/a" if v is None else f"{v:+.1f}%"
                                 + (f" ±{s:.1f}" if n_days > 1 and s is not None else "")))
                lines.append(f"ours  ({agent} vs base):".ljust(21) + ", ".join(parts))
    return "\n".join(lines)
