"""Derive the factors of ``load_sizing="table_iv"`` (feeders/<feeder>/load_sizing_table_iv.csv).

For each layout, run the deadband base case (``DeadbandAgent``) on the design day (07-15) with
the default seeds (the scenario's home seed, reset seed 0) and ``load_sizing="instances"``, on
the feeder's first scenario row (IEEE 34: ``nosync``; IEEE 123: ``ieee123_nosync``);
each residential load's factor is Table IV's Max Load (``max_load_kw``) over that load's peak
residential kW of the day (HVAC + base load × weight, what the feeder receives). With the
factors, the load's homes are re-weighted, so its peak on the design day equals Max Load
(the homes' dynamics do not depend on their weight; tests/test_scenarios.py checks 2 %).

    python scripts/derive_load_sizing.py                    # writes feeders/ieee34's table
    python scripts/derive_load_sizing.py --feeder ieee123   # ... IEEE 123's
    python scripts/derive_load_sizing.py --check            # exit 1 if the shipped table differs
"""

from __future__ import annotations

import argparse
import datetime as dt
import subprocess
import sys
from pathlib import Path

import numpy as np

DESIGN_DAY = "07-15"
RESET_SEED = 0


def feeder_scenario(feeder: str) -> str:
    """The first scenario row on `feeder` (its no-sync row)."""
    from gridhvac_env.scenarios import scenario_names

    names = scenario_names(feeder=feeder)
    if not names:
        raise ValueError(f"no scenario row runs on feeder {feeder!r}")
    return names[0]


def deadband_peaks(layout: str, scenario: str = "nosync") -> tuple[np.ndarray, np.ndarray, tuple[str, ...], np.ndarray]:
    """(peak kW (n_loads,), minute of each peak, load names, Table IV max kW) of one layout."""
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.gym import GridHVACEnv
    from gridhvac_env.evaluation import run_episode

    env = GridHVACEnv(scenario=scenario, layout=layout, day=DESIGN_DAY, load_sizing="instances")
    run_episode(env, DeadbandAgent(env.agent_metadata()), seed=RESET_SEED, progress=False)
    core = env.core
    res = core.record.residential_kw[:core.steps_done]                    # (T, n_loads)
    return (res.max(axis=0), core.record.minute[res.argmax(axis=0)], core.tables.load_names,
            core.tables.max_load_kw)


def table_text(feeder: str = "ieee34") -> str:
    from gridhvac_env.constants import LAYOUTS

    scenario = feeder_scenario(feeder)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=Path(__file__).parent).stdout.strip() or "unknown"
    lines = [
        f"# load_sizing='table_iv' factors of feeder {feeder} (made by scripts/derive_load_sizing.py).",
        f"# Deadband base case (agents.deadband.DeadbandAgent), scenario {scenario}, design day "
        f"{DESIGN_DAY}, the scenario's home seed,",
        f"# reset seed {RESET_SEED}, load_sizing='instances'; code at commit {commit}, "
        f"{dt.date.today().isoformat()}.",
        "# factor = max_load_kw (Table IV Max Load) / deadband_peak_kw (the load's peak residential "
        "kW, HVAC + base load x weight,",
        "# at peak_minute); load_sizing='table_iv' multiplies the weight of each of the load's "
        "homes by it.",
        "layout,load,factor,deadband_peak_kw,peak_minute,max_load_kw",
    ]
    for layout in LAYOUTS:
        peak, minute, names, max_kw = deadband_peaks(layout, scenario)
        for name, p, m, target in zip(names, peak, minute, max_kw):
            lines.append(f"{layout},{name},{target / p:.10g},{p:.6f},{int(m)},{target:g}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    from gridhvac_env.paths import feeder_dir
    from gridhvac_env.scenarios import LOAD_SIZING_FILE

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--feeder", default="ieee34", help="feeder package (default ieee34)")
    parser.add_argument("--check", action="store_true",
                        help="compare the factors with the shipped table instead of writing it")
    args = parser.parse_args(argv)
    path = feeder_dir(args.feeder) / LOAD_SIZING_FILE
    text = table_text(args.feeder)
    if args.check:
        def rows(t: str) -> list[str]:
            return [line for line in t.splitlines() if not line.startswith("#")]
        same = path.is_file() and rows(path.read_text(encoding="utf-8")) == rows(text)
        print(f"{path}: {'up to date' if same else 'DIFFERS'}")
        return 0 if same else 1
    path.write_text(text, encoding="utf-8")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
