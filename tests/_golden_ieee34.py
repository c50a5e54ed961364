"""Stored results of every IEEE 34 id: the proof that the composition root changed no number.

``python tests/_golden_ieee34.py`` writes ``tests/data/golden_ieee34.json`` from the code checked
out now; ``tests/test_golden_ieee34.py`` recomputes and compares exactly. The fixture was written
from the code before issue 12's restructure (branch ``root``, its first commit), for every v1 id
of the IEEE 34 feeder then registered, under the deadband agent from ``reset(seed=0)`` on the
default day:

* ``day``: the whole day (1440 minutes), compared by the slow test;
* ``window``: 120 minutes from 10:00 (PV rising, taps moving), compared by the quick test.

``python tests/_golden_ieee34.py ieee123`` writes ``tests/data/golden_ieee123.json`` the same way
(stored from aacd142, the commit that added the IEEE 123 ids).

Each run stores the full ``env.metrics()`` dict and a fingerprint: per-minute tap totals and
SHA-256 digests of the per-minute taps, node voltages, indoor temperatures, AC states,
residential kW, observations and rewards.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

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
    """The registered ids whose env runs on `feeder`."""
    import gymnasium as gym

    import gridhvac_env  # noqa: F401 - registers the ids
    from gridhvac_env.scenarios import ENV_IDS

    out = []
    for env_id in ENV_IDS:
        env = gym.make(env_id, episode_minutes=2)
        if env.unwrapped.core.feeder.name == feeder:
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
    rewards = []
    truncated = False
    while not truncated:
        obs, reward, _, truncated, info = env.step(agent.act_array(obs))
        obs_digest.update(obs.tobytes())
        rewards.append(reward)
    core = base.core
    rec, k = core.record, core.steps_done
    arrays = {"tap_positions": rec.tap_positions[:k + 1], "node_v_pu": rec.node_v_pu[:k],
              "t_air_c": rec.t_air_c[:k], "ac_on": rec.ac_on[:k],
              "residential_kw": rec.residential_kw[:k], "reward": np.asarray(rewards, np.float64)}
    sha = {name: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest() for name, a in arrays.items()}
    sha["obs"] = obs_digest.hexdigest()
    metrics = json.loads(json.dumps(info["metrics"]))
    env.close()
    return {"steps": k, "metrics": metrics,
            "tap_total_per_minute": rec.tap_positions[1:k + 1].sum(axis=1).tolist(), "sha256": sha}


def main(argv: list[str]) -> int:
    """``python tests/_golden_ieee34.py [FEEDER] [OUT]``: the fixture of FEEDER (ieee34)."""
    feeder = argv[0] if argv else "ieee34"
    out = Path(argv[1]) if len(argv) > 1 else fixture_path(feeder)
    ids = feeder_ids(feeder)
    data = {"comment": "written by tests/_golden_ieee34.py; see its docstring",
            "seed": SEED, "runs": RUNS, "env_ids": list(ids),
            "results": {run_name: {env_id: run(env_id, run_name) for env_id in ids} for run_name in RUNS}}
    out.write_text(json.dumps(data, indent=0, sort_keys=True) + "\n", encoding="utf-8")
    print(f"wrote {out} ({len(ids)} ids)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
