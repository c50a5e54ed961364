"""Golden fingerprints of today's IEEE 34 behaviour (made before the FeederSpec restructure).

`python tests/feeder_golden.py` writes ``tests/data/feeder_golden_ieee34.npz`` and
``tests/data/feeder_validate_ieee34.json``; ``tests/test_feeder_golden.py`` compares the
present code against them: names, masks and taps exactly, float arrays by their per-row and
per-column sums within ``tests/_golden.RTOL`` (the sha256 digests stay for information:
bit-identity holds only within one environment). Rewrite them only for an intended change of
dynamics (which also bumps the env ids).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from _golden import float_summary

DATA = Path(__file__).resolve().parent / "data"
GOLDEN_NPZ = DATA / "feeder_golden_ieee34.npz"
GOLDEN_VALIDATE = DATA / "feeder_validate_ieee34.json"
ENV_START_MIN, ENV_MINUTES, ENV_SEED = 600, 120, 0


def digest(a: np.ndarray) -> str:
    """sha256 of an array's dtype, shape and bytes (C order)."""
    a = np.ascontiguousarray(a)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def feeder_day() -> dict[str, np.ndarray]:
    """`gridhvac feeder day` (1440 steps, default profiles) of the modified IEEE 34 feeder."""
    from gridhvac_env.grid.day import day_profiles, run_day
    from gridhvac_env.grid.feeder import Feeder

    f = Feeder("ieee34")
    rec = run_day(f, day_profiles(f))
    return {"day_v_pu": rec.voltages_pu, "day_taps": rec.taps, "day_initial_taps": rec.initial_taps,
            "day_substation_kw": rec.substation_kw, "day_losses_kw": rec.losses_kw,
            "node_names": np.array(f.node_names), "bus_names": np.array(f.bus_names),
            "node_bus_index": f.node_bus_index, "customer_node_mask": f.customer_node_mask,
            "regulator_names": np.array(f.regulator_names), "regulator_elements": np.array(f.regulator_elements),
            "capacitor_names": np.array(f.capacitor_names), "load_node_weights": f._load_node_weights}  # noqa: SLF001


def env_episode() -> dict[str, np.ndarray]:
    """A 120-minute deadband episode of the default env (paper layout, seed 0, from 10:00)."""
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.gym import GridHVACEnv

    env = GridHVACEnv(start_minute=ENV_START_MIN, episode_minutes=ENV_MINUTES)
    agent = DeadbandAgent(env.agent_metadata())
    obs, _ = env.reset(seed=ENV_SEED)
    truncated = False
    while not truncated:
        obs, _, _, truncated, _ = env.step(agent.act_array(obs))
    rec = env.core.record
    return {"env_v_pu": np.array(rec.node_v_pu), "env_taps": np.array(rec.tap_positions),
            "env_residential_kw": np.array(env.core.record.residential_kw)}


def fingerprints(arrays: dict[str, np.ndarray]) -> dict[str, str]:
    return {k: digest(v) for k, v in arrays.items() if v.dtype.kind != "U"}


def float_sums(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``rows:<key>`` and ``cols:<key>`` sums of every float array (see tests/_golden.py)."""
    out = {}
    for k, v in arrays.items():
        if v.dtype.kind == "f":
            summary = float_summary(v)
            out[f"rows:{k}"] = np.asarray(summary["row_sums"])
            out[f"cols:{k}"] = np.asarray(summary["col_sums"])
    return out


def write() -> None:
    from gridhvac_env.grid.validate import validate

    arrays = {**feeder_day(), **env_episode()}
    keep = {"day_taps": arrays["day_taps"].astype(np.int8), "env_taps": arrays["env_taps"].astype(np.int8),
            **{k: arrays[k] for k in ("node_names", "bus_names", "regulator_names", "regulator_elements",
                                      "capacitor_names", "customer_node_mask", "node_bus_index")},
            "day_v_pu_hourly": arrays["day_v_pu"][::60], "env_v_pu_every10": arrays["env_v_pu"][::10]}
    sha = fingerprints(arrays)
    np.savez_compressed(GOLDEN_NPZ, **keep, **float_sums(arrays), sha_keys=np.array(list(sha)), sha_values=np.array(list(sha.values())))
    GOLDEN_VALIDATE.write_text(json.dumps(validate("ieee34"), indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN_NPZ.name} ({GOLDEN_NPZ.stat().st_size} bytes) and {GOLDEN_VALIDATE.name}")


if __name__ == "__main__":
    write()
