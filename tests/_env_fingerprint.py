"""Fingerprint of whole simulated days, to prove that the default dynamics stay bit-identical.

``python tests/_env_fingerprint.py`` writes ``tests/data/env_fingerprint.json`` from the code
checked out now; ``tests/test_env_versions.py`` recomputes it and compares. The fixture was
written from the code before the data options were added (commit a5900c5), so the test shows
that the defaults of the v1 envs give the same taps, voltages, temperatures, observations and
rewards as the v0 code, bit for bit.

Per configuration: per-minute tap totals, SHA-256 digests of the full per-minute arrays (node
voltages, taps, indoor temperatures, AC states, observations, rewards), and the per-minute and
per-column sums of the float arrays. The test compares the integers (tap totals, the taps' and
AC states' digests) exactly and the float sums within ``tests/_golden.RTOL``; the float digests
stay for information, since bit-identity holds only within one environment. The sums were
added to the fixture by a run whose every digest equalled the stored v0 ones.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from _golden import float_summary

FIXTURE = Path(__file__).parent / "data" / "env_fingerprint.json"

CONFIGS: dict[str, dict] = {
    # the default env: no-sync, paper layout, 07-15, the scenario's home seed; deadband, seed 0
    "nosync_paper_default_day": {"env": {"scenario": "nosync", "layout": "paper"},
                                 "seed": 0, "policy": "deadband"},
    # individual layout, another day and home seed
    "sync_individual_0804": {"env": {"scenario": "sync", "layout": "individual", "day": "08-04",
                                     "home_seed": 3}, "seed": 1, "policy": "deadband"},
    # noisy forecast and random requests (lockout overrides), two hours from 10:00
    "nosync_paper_noisy_random": {"env": {"scenario": "nosync", "layout": "paper",
                                          "forecast": "noisy", "start_minute": 600,
                                          "episode_minutes": 120},
                                  "seed": 7, "policy": "random"},
}


def fingerprint(config: dict) -> dict:
    """Run one configuration through ``GridHVACEnv`` and return its fingerprint dict."""
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.gym import GridHVACEnv

    env = GridHVACEnv(**config["env"])
    obs, _ = env.reset(seed=config["seed"])
    agent = DeadbandAgent(env.agent_metadata())
    rng = np.random.default_rng(config["seed"])
    digests = {k: hashlib.sha256() for k in ("obs", "reward")}
    digests["obs"].update(obs.tobytes())
    obs_rows = [obs.astype(np.float64).sum(axis=0)]
    rewards = []
    done = False
    while not done:
        if config["policy"] == "deadband":
            action = agent.act_array(obs)
        else:
            action = rng.integers(0, 2, env.n_agents)
        obs, reward, _, done, _ = env.step(action)
        digests["obs"].update(obs.tobytes())
        obs_rows.append(obs.astype(np.float64).sum(axis=0))
        rewards.append(reward)
    digests["reward"].update(np.asarray(rewards, np.float64).tobytes())
    rec = env.core.record
    k = env.core.steps_done
    arrays = {"node_v_pu": rec.node_v_pu[:k], "tap_positions": rec.tap_positions[:k + 1],
              "t_air_c": rec.t_air_c[:k], "ac_on": rec.ac_on[:k],
              "residential_kw": rec.residential_kw[:k], "hvac_kw": rec.hvac_kw[:k]}
    out = {
        "steps": k,
        "tap_total_per_minute": rec.tap_positions[1:k + 1].sum(axis=1).tolist(),
        "v_sum_per_minute": [float(x) for x in rec.node_v_pu[:k].sum(axis=1)],
        "t_air_sum_per_minute": [float(x) for x in rec.t_air_c[:k].sum(axis=1)],
        "sha256": {name: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
                   for name, a in arrays.items()},
    }
    out["sha256"].update({k_: d.hexdigest() for k_, d in digests.items()})
    out["float_sums"] = {name: float_summary(arrays[name])
                         for name in ("node_v_pu", "t_air_c", "residential_kw", "hvac_kw")}
    out["float_sums"]["reward"] = float_summary(np.asarray(rewards, np.float64))
    out["float_sums"]["obs_sum_over_homes"] = float_summary(np.asarray(obs_rows))
    return out


def main() -> int:
    from gridhvac_env.provenance import library_versions

    data = {"comment": "written by tests/_env_fingerprint.py; see its docstring",
            "versions": library_versions(), "configs": CONFIGS,
            "fingerprints": {name: fingerprint(cfg) for name, cfg in CONFIGS.items()}}
    FIXTURE.write_text(json.dumps(data, indent=0) + "\n", encoding="utf-8")
    print(f"wrote {FIXTURE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
