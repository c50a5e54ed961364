"""Compare one sub-env of the batched env with the OpenDSS env over a whole deadband day.

    python examples/batched_compare_day.py [--dtype float32] [--seed 0] [--scenario nosync]

Both envs are reset with the same seed and stepped with the deadband agent's actions (taken on
the OpenDSS env's observations); prints JSON: the largest node-voltage difference over the day
(p.u.), the tap-change totals of both per regulator, the largest difference of every
voltage-derived metric, and the metrics that differ otherwise (none expected). The numbers in
docs/torch_feeder.md ("The batched env against the OpenDSS env") come from this script.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.envs.episode import columns
from gridhvac_env.scenarios import batched_env_id, env_id


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dtype", default="float64", choices=("float64", "float32"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="nosync")
    args = p.parse_args()
    t0 = time.perf_counter()
    batched = gym.make(batched_env_id(args.scenario), dtype=args.dtype)
    reference = gym.make(env_id(args.scenario))
    agent = DeadbandAgent(reference.unwrapped.agent_metadata())
    o_b, _ = batched.reset(seed=args.seed)
    o_r, _ = reference.reset(seed=args.seed)
    done, obs_diff = False, 0.0
    while not done:
        action = agent.act_array(o_r)
        o_b, _, _, done, info_b = batched.step(action)
        o_r, _, _, _, info_r = reference.step(action)
        obs_diff = max(obs_diff, float(np.abs(o_b - o_r).max()))
    v_b = columns(batched.unwrapped.timeseries(), "v_pu").to_numpy()
    v_r = columns(reference.unwrapped.timeseries(), "v_pu").to_numpy()
    taps_b, taps_r = info_b["metrics"]["tap_changes_by_regulator"], info_r["metrics"]["tap_changes_by_regulator"]
    fb, fr = _flat(info_b["metrics"]), _flat(info_r["metrics"])
    voltage_keys = [k for k in fr if k.startswith(("vfi", "violations.max_pu", "violations.min_pu",
                                                     "violations.over.max_pu", "violations.under.min_pu"))]
    other = {k: (fb[k], fr[k]) for k in fr if k not in voltage_keys and fb[k] != fr[k]}
    print(json.dumps({
        "scenario": args.scenario, "seed": args.seed, "dtype": args.dtype, "minutes": int(v_b.shape[0]),
        "max_abs_node_v_err_pu": float(np.abs(v_b - v_r).max()),
        "max_abs_obs_diff": obs_diff,
        "tap_changes_batched": taps_b, "tap_changes_opendss": taps_r,
        "tap_changes_total_err_pct": {k: abs(taps_b[k] - taps_r[k]) / taps_r[k] * 100 if taps_r[k] else 0.0
                                      for k in taps_r},
        "max_abs_diff_voltage_metrics": max(abs(fb[k] - fr[k]) for k in voltage_keys if k != "vfi_tap_minutes_share"),
        "vfi_tap_minutes_share": [fb["vfi_tap_minutes_share"], fr["vfi_tap_minutes_share"]],
        "violations_count": [fb["violations.count"], fr["violations.count"]],
        "other_metrics_differing": other,
        "seconds": round(time.perf_counter() - t0, 1),
    }, indent=2, default=str))


if __name__ == "__main__":
    main()
