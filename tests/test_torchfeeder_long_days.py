"""The torch feeder under heavy switching: the Woodbury cache stays right when it fills up, and a
policy switching half the homes at random every minute runs (regulator queue and cache alike)."""

from __future__ import annotations

import numpy as np
import torch

from gridhvac_env.days import TRAINING_DAYS
from gridhvac_env.envs.batched import BatchedGridHVACVectorEnv
from gridhvac_env.torchfeeder import powerflow as pf
from gridhvac_env.torchfeeder.batched import WoodburyCache


def test_woodbury_cache_that_fills_up_keeps_the_hits_of_the_same_call():
    env = BatchedGridHVACVectorEnv(1, start_minute=960, episode_minutes=5)
    ops = env.core.feeder.ops
    env.close()
    cache = WoodburyCache(ops, size=2)
    r = ops.yprim_by_tap.shape[0]
    a, b, c = (torch.full((1, r), k, dtype=torch.int64) for k in (0, 1, 2))
    cache(torch.cat([a, b]))                                   # the cache is full
    taps = torch.cat([a, c, a])                                # a hit and a miss that overflows it
    assert torch.equal(cache(taps), pf.woodbury(ops, taps))


def test_random_switching_runs_a_batch_past_the_start_of_the_day():
    """Half the homes switching at random every minute (B = 32, from midnight): the regulators
    queue several follow-up taps in one minute (more than 4 at minute 32 here); the feeders solve
    every minute."""
    b = 32
    env = BatchedGridHVACVectorEnv(b, day=list(TRAINING_DAYS[:-3]), reward="load_step", record=False, copy=False,
                                   autoreset_mode="Disabled", start_minute=0, episode_minutes=40)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    done = False
    while not done:
        obs, reward, done = env.step_tensors(torch.from_numpy(rng.random((b, env.n_agents)) < 0.5))
        assert torch.isfinite(reward).all()
    assert env.core.steps_done == 40
    env.close()
