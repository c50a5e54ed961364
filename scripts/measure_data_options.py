"""Measure what each data option changes: deadband base case, no-sync, paper layout, 5 days.

For each option value (against the default configuration on the same day, seed and homes):
tap changes, mean VFI and voltage-violation events of ``metrics()``, summed / averaged over
the held-out days 07-08, 07-15, 07-19, 07-21, 07-26, and the range of the per-day change.

    python scripts/measure_data_options.py              # markdown table on stdout
    python scripts/measure_data_options.py --json out.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

DAYS = ("07-08", "07-15", "07-19", "07-21", "07-26")
OPTIONS: dict[str, dict] = {
    "default": {},
    "pv_resolution=5min-hold": {"pv_resolution": "5min-hold"},
    "pv_resolution=5min-linear": {"pv_resolution": "5min-linear"},
    "load_sizing=table_iv": {"load_sizing": "table_iv"},
    "regulator_delay_s=0 (both banks)": {"regulator_delay_s": {"RG10": 0, "RG11": 0}},
    "regulator_delay_s=120 (both banks)": {"regulator_delay_s": {"RG10": 120, "RG11": 120}},
    "pv_timing=spread (0..6 min)": {"pv_timing": "spread"},
}


def run_day(kwargs: dict, day: str, seed: int = 0) -> dict:
    """Metrics of one deadband day of GridHVAC-NoSync (paper layout) with `kwargs`."""
    import gymnasium as gym

    import gridhvac_env  # noqa: F401
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.evaluation import run_episode
    from gridhvac_env.scenarios import env_id

    env = gym.make(env_id("nosync", "paper"), day=day, **kwargs)
    m, _ = run_episode(env, DeadbandAgent(env.unwrapped.agent_metadata()), seed=seed, progress=False)
    return {"taps": m["tap_changes_total"], "vfi": m["vfi_mean"],
            "events": m["violations"]["count"], "minutes": m["violations"]["minutes"]}


def measure(days=DAYS) -> dict:
    out: dict = {}
    for name, kwargs in OPTIONS.items():
        t0 = time.perf_counter()
        out[name] = {d: run_day(kwargs, d) for d in days}
        print(f"{name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return out


def table(results: dict) -> str:
    base = results["default"]
    days = list(base)
    rows = ["| option | taps (5 days) | Δ taps per day | VFI mean | Δ VFI per day | violation events | Δ events per day |",
            "|---|---|---|---|---|---|---|"]
    for name, per_day in results.items():
        taps = sum(per_day[d]["taps"] for d in days)
        vfi = float(np.mean([per_day[d]["vfi"] for d in days]))
        events = sum(per_day[d]["events"] for d in days)

        def change(key: str) -> str:
            pct = [100.0 * (per_day[d][key] / base[d][key] - 1.0) for d in days if base[d][key]]
            return "—" if name == "default" else f"{np.mean(pct):+.1f} % ({min(pct):+.0f} .. {max(pct):+.0f})"
        rows.append(f"| {name} | {taps} | {change('taps')} | {vfi:.5f} | {change('vfi')} | "
                    f"{events} | {change('events')} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the per-day numbers here")
    args = parser.parse_args(argv)
    results = measure()
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=1)
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
