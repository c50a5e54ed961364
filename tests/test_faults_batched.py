"""Faults of building the batched env: a batch too big for the machine is refused up front
with its memory estimate, a bad ``device`` is one ValueError, and ``regulator_delay_s=0`` is
accepted and gives OpenDSS's taps."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
import torch

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.envs.batched.env import available_memory_bytes, check_memory

BATCHED = "GridHVAC-Batched-NoSync-v1"


def _child(code: str, timeout_s: float) -> dict:
    """Run `code` in a fresh Python (address space capped at 8 GB, so that a build that does
    not refuse cannot take the machine) and return the JSON object it prints last."""
    prelude = ("import resource\n"
               "resource.setrlimit(resource.RLIMIT_AS, (8 * 2**30, 8 * 2**30))\n")
    proc = subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout_s)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(available_memory_bytes() is None, reason="no /proc/meminfo or cgroup memory here")
def test_a_million_sub_envs_are_refused_at_once_naming_the_memory_estimate():
    out = _child("""
        import json, time
        import gymnasium as gym, gridhvac_env, gridhvac_env.envs.batched.env
        t0 = time.perf_counter()
        try:
            gym.make_vec("GridHVAC-Batched-NoSync-v1", num_envs=10**6)
            err = None
        except ValueError as exc:
            err = str(exc)
        print(json.dumps({"wall_s": time.perf_counter() - t0, "error": err}))
        """, timeout_s=120)
    assert out["error"] is not None and out["wall_s"] < 5.0, out
    assert out["error"].startswith("num_envs=1000000: the batched env would need about ")
    assert "GB" in out["error"] and "of memory available here" in out["error"]


def test_the_memory_estimate_covers_what_a_batch_takes_and_counts_day_tables():
    """The estimate (its basis: MEMORY_BYTES_* docstrings) against the RSS growth measured in a
    fresh process over build + reset + 5 steps, B = 256 (record off: what the estimate counts
    at that point)."""
    out = _child("""
        import json, numpy as np, torch, gymnasium as gym, gridhvac_env
        from gridhvac_env.envs.batched.env import check_memory
        torch.set_num_threads(1)
        def rss():
            return int(next(l for l in open("/proc/self/status") if l.startswith("VmRSS:")).split()[1]) * 1024
        w = gym.make_vec("GridHVAC-Batched-NoSync-v1", num_envs=1, day="07-15")
        w.reset(seed=0); w.step(np.zeros(w.action_space.shape, bool)); w.close(); del w
        r0 = rss()
        env = gym.make_vec("GridHVAC-Batched-NoSync-v1", num_envs=256, day="07-15", record=False)
        env.reset(seed=0)
        for _ in range(5):
            env.step(np.zeros(env.action_space.shape, bool))
        print(json.dumps({"grew": rss() - r0, "estimate": env.memory_estimate_bytes}))
        """, timeout_s=300)
    assert 0.6 * out["estimate"] <= out["grew"] <= 1.4 * out["estimate"], out
    one_day = check_memory(64, {"day": "07-15"}, None, None, "float32", False)
    per_seed = check_memory(64, {"day": "07-15"}, None, list(range(64)), "float32", False)
    recorded = check_memory(64, {"day": "07-15"}, None, None, "float32", True)
    assert per_seed > 10 * one_day and recorded > one_day       # 64 day tables; the record's day


@pytest.mark.parametrize("device", ["cuda", "cuda:0", "gpu", 3])
def test_a_device_torch_cannot_use_is_one_value_error_naming_the_valid_ones(device):
    if torch.cuda.is_available() and str(device).startswith("cuda"):
        pytest.skip("this torch build has CUDA")
    with pytest.raises(ValueError, match=r"unknown or unavailable device .*valid here: cpu") as err:
        gym.make_vec(BATCHED, num_envs=1, device=device)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="valid here: cpu"):
        gym.make(BATCHED, device=device)


def _taps(env_id: str, **kwargs) -> np.ndarray:
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.episode import columns

    env = gym.make(env_id, day="07-15", start_minute=600, episode_minutes=60, **kwargs)
    try:
        agent = DeadbandAgent(env.unwrapped.agent_metadata())
        obs, _ = env.reset(seed=0)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(agent.act_array(obs))
            done = terminated or truncated
        return columns(env.unwrapped.timeseries(), "tap").to_numpy().astype(int)
    finally:
        env.close()


def test_a_zero_regulator_delay_is_accepted_and_gives_the_opendss_taps():
    """0 s: the tap moves in the control iteration that found the voltage out of band (OpenDSS
    queues the action at the sample's own time); 60 minutes of the design day from 10:00."""
    zero = {"RG10": 0.0, "RG11": 0.0}
    opendss = _taps("GridHVAC-NoSync-v1", regulator_delay_s=zero)
    batched = _taps(BATCHED, regulator_delay_s=zero, dtype="float64")
    default = _taps(BATCHED, dtype="float64")
    changes = np.abs(np.diff(opendss, axis=0)).sum()
    assert changes > 20 and changes > np.abs(np.diff(default, axis=0)).sum()     # the delay mattered
    assert (batched == opendss).mean() >= 0.99
    with pytest.raises(ValueError, match=">= 0"):
        gym.make(BATCHED, regulator_delay_s={"RG10": -1.0})
