"""Stored results of every IEEE 34 id: the proof that the composition root changed no number.

``python tests/_golden_ieee34.py`` writes ``tests/data/golden_ieee34.json`` from the code checked
out now; ``tests/test_golden_ieee34.py`` recomputes and compares exactly. The fixture was written
from the code before the composition-root restructure (branch ``root``, its first commit), for every v1 id
of the IEEE 34 feeder then registered, under the deadband agent from ``reset(seed=0)`` on the
default day:

* ``day``: the whole day (1440 minutes), compared by the slow test;
* ``window``: 120 minutes from 10:00 (PV rising, taps moving), compared by the quick test.

``python tests/_golden_ieee34.py ieee123`` writes ``tests/data/golden_ieee123.json`` the same way
(stored from aacd142, the commit that added the IEEE 123 ids), and ``python tests/_golden_ieee34.py
v0`` writes ``tests/data/golden_v0.json`` for the v0 ids (v0's metrics; tests/test_env_versions.py).

Each run stores the full ``env.metrics()`` dict and a fingerprint: per-minute tap totals,
SHA-256 digests of the per-minute taps and AC states (integers, compared exactly), and the
per-minute and per-column sums of the node voltages, indoor temperatures, residential kW,
observations (summed over homes) and rewards (floats, compared within ``tests/_golden.RTOL``);
the float arrays' digests are kept for information (bit-identity holds only within one
environment) with the library versions that wrote them.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from _golden import float_summary, sha256

def fixture_path(feeder: str = "ieee34") -> Path:
    """The stored results of the ids of `feeder` (``tests/data/golden_<feeder>.json``)."""
    return Path(__file__).parent / "data" / f"golden_{feeder}.json"


FIXTURE = fixture_path("ieee34")
RUNS: dict[str, dict] = {
    "day": {},
    "window": {"start_minute": 600, "episode_minutes": 120},
}
SEED = 0


def ieee34_ids() -> tuple[str, ...]:
    """The registered ids whose env runs on the IEEE 34 feeder."""
    return feeder_ids("ieee34")


def feeder_ids(feeder: str) -> tuple[str, ...]:
    """The registered ids whose env runs on `feeder` with unity-pf PV (``inverter_control``
    ``none``: the dynamics the fixtures store; the inverter-control ids are tested in
    tests/test_inverter_control.py)."""
    import gymnasium as gym

    import gridhvac_env  # noqa: F401 - registers the ids
    from gridhvac_env.scenarios import ENV_IDS

    out = []
    for env_id in ENV_IDS:
        env = gym.make(env_id, episode_minutes=2)
        f = env.unwrapped.core.feeder
        if f.name == feeder and f.inverter_control == "none":
            out.append(env_id)
        env.close()
    return tuple(out)


def run(env_id: str, run_name: str) -> dict:
    """The metrics dict and the fingerprint of one deadband run of `env_id`."""
    import gymnasium as gym

    import gridhvac_env  # noqa: F401
    from gridhvac_env.agents.deadband import DeadbandAgent

    env = gym.make(env_id, **RUNS[run_name])
    base = env.unwrapped
    agent = DeadbandAgent(base.agent_metadata())
    obs, _ = env.reset(seed=SEED)
    obs_digest = hashlib.sha256(obs.tobytes())
    obs_rows = [obs.astype(np.float64).sum(axis=0)]
    rewards = []
    truncated = False
    while not truncated:
        obs, reward, _, truncated, info = env.step(agent.act_array(obs))
        obs_digest.update(obs.tobytes())
        obs_rows.append(obs.astype(np.float64).sum(axis=0))
        rewards.append(reward)
    core = base.core
    rec, k = core.record, core.steps_done
    arrays = {"tap_positions": rec.tap_positions[:k + 1], "node_v_pu": rec.node_v_pu[:k],
              "t_air_c": rec.t_air_c[:k], "ac_on": rec.ac_on[:k],
              "residential_kw": rec.residential_kw[:k], "reward": np.asarray(rewards, np.float64)}
    sha = {name: sha256(a) for name, a in arrays.items()}
    sha["obs"] = obs_digest.hexdigest()
    floats = {name: float_summary(arrays[name]) for name in ("node_v_pu", "t_air_c", "residential_kw", "reward")}
    floats["obs_sum_over_homes"] = float_summary(np.asarray(obs_rows))
    metrics = json.loads(json.dumps(info["metrics"]))
    env.close()
    return {"steps": k, "metrics": metrics,
            "tap_total_per_minute": rec.tap_positions[1:k + 1].sum(axis=1).tolist(), "sha256": sha,
            "float_sums": floats}


def main(argv: list[str]) -> int:
    """``python tests/_golden_ieee34.py [FEEDER] [OUT]``: the fixture of FEEDER (ieee34), or
    with FEEDER ``v0`` of the out-of-date v0 ids (``tests/data/golden_v0.json``)."""
    from gridhvac_env.provenance import library_versions

    feeder = argv[0] if argv else "ieee34"
    out = Path(argv[1]) if len(argv) > 1 else fixture_path(feeder)
    if feeder == "v0":
        from gridhvac_env.scenarios import LEGACY_ENV_IDS as ids
    else:
        ids = feeder_ids(feeder)
    data = {"comment": "written by tests/_golden_ieee34.py; see its docstring",
            "versions": library_versions(), "seed": SEED, "runs": RUNS, "env_ids": list(ids),
            "results": {run_name: {env_id: run(env_id, run_name) for env_id in ids} for run_name in RUNS}}
    out.write_text(json.dumps(data, indent=0, sort_keys=True) + "\n", encoding="utf-8")
    print(f"wrote {out} ({len(ids)} ids)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
