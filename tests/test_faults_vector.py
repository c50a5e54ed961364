"""A dead worker of the async vector env: named by sub-env, and ``close()`` ends every other
worker and returns (real OpenDSS envs in two worker processes)."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from gridhvac_env.envs.vector import GridHVACAsyncVectorEnv, SubEnvDiedError, make_vec_env


def test_a_killed_worker_is_named_and_close_ends_every_other_worker():
    env = make_vec_env("GridHVAC-NoSync-v1", num_envs=2, vectorization_mode="async", day="07-15",
                       start_minute=600, episode_minutes=30)
    assert isinstance(env, GridHVACAsyncVectorEnv)
    try:
        env.reset(seed=0)
        actions = np.zeros(env.action_space.shape, dtype=np.int64)
        env.step(actions)
        victim, other = env.processes[1], env.processes[0]
        os.kill(victim.pid, signal.SIGKILL)
        victim.join(10)
        with pytest.raises(SubEnvDiedError) as err:
            env.step(actions)
        msg = str(err.value)
        assert err.value.indices == (1,) and f"sub-env 1 of 2 (worker pid {victim.pid}, exit code -9) died" in msg
        assert "step failed" in msg and "\n" not in msg
        with pytest.raises(SubEnvDiedError, match="sub-env 1 of 2"):    # and again, not a stale pipe
            env.reset(seed=1)
        assert other.is_alive()
    finally:
        t0 = time.perf_counter()
        env.close()
        closed_s = time.perf_counter() - t0
    assert closed_s < 15.0
    assert not other.is_alive() and other.exitcode is not None
    assert all(p is None or p.closed for p in env.parent_pipes)


def test_a_healthy_async_env_still_closes_in_order():
    env = make_vec_env("GridHVAC-NoSync-v1", num_envs=2, vectorization_mode="async", day="07-15",
                       start_minute=600, episode_minutes=5)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, dtype=np.int64))
    procs = list(env.processes)
    env.close()
    assert all(p.exitcode == 0 for p in procs)        # each worker left its loop on "close"
