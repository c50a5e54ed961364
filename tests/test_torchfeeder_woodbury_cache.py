"""WoodburyCache: a call that overflows the cache keeps the entries it hit (it used to drop
them and index past the end)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")


def test_woodbury_cache_overflow_keeps_the_hits_of_the_call():
    from gridhvac_env.torchfeeder import powerflow as pf
    from gridhvac_env.torchfeeder.batched import WoodburyCache
    from gridhvac_env.envs.batched.core import _NETWORKS, compose_batched
    from gridhvac_env.scenarios import EnvConfig

    core = compose_batched([EnvConfig(day="07-02")], record=False)
    ops = core.feeder.ops
    cache = WoodburyCache(ops, size=3)
    base = torch.zeros(1, ops.yprim_by_tap.shape[0], dtype=torch.long)
    taps = torch.cat([base + k for k in range(3)])                        # 3 distinct tap vectors
    cache(taps[:2])
    both = torch.cat([taps[1:2], taps[2:3], base + 5, base - 4])          # one hit, three misses: overflow
    got = cache(both)
    torch.testing.assert_close(got, pf.woodbury(ops, both))
    assert len(cache._keys) == 4 and _NETWORKS
