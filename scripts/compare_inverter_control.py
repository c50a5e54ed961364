"""Rule controllers with and without volt-var PV inverters on the same cells (one day, one
home seed): VFI, tap changes, voltage violations and the inverter keys, as a Markdown table.

    python scripts/compare_inverter_control.py [--day 07-15] [--agents deadband slotted]
        [--scenarios nosync sync] [--inverter-control volt-var]

Each row pairs ``GridHVAC-<Scenario>-v1`` (unity-pf PV) with the same scenario under
``inverter_control`` (what the ``*_voltvar`` ids set for volt-var), same day, home seed 0,
reset seed 0, the default reward; changes are in % of the unity-pf run of the same agent.
The unity-pf runs' losses are read from the feeder (their ids do not report ``losses_kwh``).
"""

from __future__ import annotations

import argparse

from typing import Any

from gridhvac_env.agents.registry import make_agent
from gridhvac_env.constants import STEP_MINUTES
from gridhvac_env.evaluation import env_id_for, make_env, percent_change, run_episode
from gridhvac_env.grid.inverters import INVERTER_CONTROLS


def _run(agent: str, env_id: str, day: str, **kwargs: Any) -> dict[str, Any]:
    """The metrics of one whole day, with ``losses_kwh`` from the feeder's per-step losses."""
    env = make_env(env_id, day=day, home_seed=0, **kwargs)
    try:
        metrics, _ = run_episode(env, make_agent(agent, env), seed=0, progress=False, agent_name=agent)
        losses_kw = env.unwrapped.core.feeder.step_history()[0]
    finally:
        env.close()
    metrics.setdefault("losses_kwh", float(losses_kw.sum() * STEP_MINUTES / 60.0))
    return metrics


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--day", default="07-15")
    p.add_argument("--agents", nargs="+", default=["deadband", "slotted"])
    p.add_argument("--scenarios", nargs="+", default=["nosync", "sync"])
    p.add_argument("--inverter-control", default="volt-var", choices=INVERTER_CONTROLS[1:])
    args = p.parse_args(argv)
    print(f"day {args.day}, home seed 0, reset seed 0; inverter control: {args.inverter_control}\n")
    print("VFI, taps and violations over the day's customer nodes; in brackets: % of unity pf\n")
    print("| scenario | agent | inverters | VFI mean (p.u.) | tap changes | violations (node events) "
          "| inverter kvarh | PV curtailed kWh | losses kWh |")
    print("|---|---|---|---|---|---|---|---|---|")
    for scenario in args.scenarios:
        for agent in args.agents:
            env_id = env_id_for(scenario, "paper")
            base = _run(agent, env_id, args.day)
            smart = _run(agent, env_id, args.day, inverter_control=args.inverter_control)
            for label, m in (("unity pf", base), (args.inverter_control, smart)):
                def pct(key: str, m: dict = m) -> str:
                    return "" if m is base else f" ({percent_change(_get(m, key), _get(base, key)):+.1f} %)"
                print(f"| {scenario} | {agent} | {label} | {m['vfi_mean']:.6f}{pct('vfi_mean')} "
                      f"| {m['tap_changes_total']}{pct('tap_changes_total')} "
                      f"| {m['violations']['count']}{pct('violations.count')} "
                      f"| {m.get('inverter_kvarh', float('nan')):.1f} "
                      f"| {m.get('pv_curtailed_kwh', float('nan')):.3f} | {m.get('losses_kwh', float('nan')):.1f} |")
    return 0


def _get(m: dict[str, Any], key: str) -> float:
    for part in key.split("."):
        m = m[part]
    return float(m)  # type: ignore[arg-type]


if __name__ == "__main__":
    raise SystemExit(main())
