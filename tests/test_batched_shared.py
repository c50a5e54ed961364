"""Batched envs on one shared torch feeder (``share_feeders`` / ``step_tensors_together``, what
``gridhvac train ppo-batched`` steps its windows with): the same episodes as separate feeders."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gridhvac_env.envs.batched import BatchedGridHVACVectorEnv, share_feeders, step_tensors_together

KW = dict(scenario="nosync", day=["07-01", "07-15", "08-03"], reward="load_step", episode_minutes=12,
          autoreset_mode="Disabled", copy=False)


def _windows(share: bool) -> list[BatchedGridHVACVectorEnv]:
    envs = [BatchedGridHVACVectorEnv(2, start_minute=m, **KW) for m in (0, 600)]
    if share:
        share_feeders(envs)
    for k, env in enumerate(envs):
        env.reset(seed=10 * k)
    return envs


def test_shared_feeder_steps_the_windows_as_separate_feeders_do():
    apart, shared = _windows(False), _windows(True)
    gen = torch.Generator().manual_seed(0)
    n = apart[0].n_agents
    for _ in range(KW["episode_minutes"]):
        acts = [torch.rand(2, n, generator=gen) < 0.5 for _ in apart]
        out_a = step_tensors_together(apart, acts)
        out_s = step_tensors_together(shared, acts)
        for (oa, ra, da), (os_, rs, ds) in zip(out_a, out_s):
            assert da == ds
            np.testing.assert_allclose(rs.numpy(), ra.numpy(), rtol=1e-6, atol=1e-9)
            np.testing.assert_allclose(os_.numpy(), oa.numpy(), atol=2e-5)   # voltages: float32 rounding
        for ea, es in zip(apart, shared):
            assert torch.equal(ea.core.feeder.tap_positions(), es.core.feeder.tap_positions())
            assert float((ea.core.feeder.voltages_pu() - es.core.feeder.voltages_pu()).abs().max()) < 1e-5
    assert shared[0].core.done and shared[1].core.minute == 612
    ma, ms = apart[1].metrics(1), shared[1].metrics(1)          # record kept through the shared rows
    assert ma["tap_changes_total"] == ms["tap_changes_total"]
    assert ms["vfi_mean"] == pytest.approx(ma["vfi_mean"], rel=1e-4)


def test_shared_feeder_resets_one_window_alone_and_refuses_a_lone_step():
    envs = _windows(True)
    n = envs[0].n_agents
    step_tensors_together(envs, [torch.ones(2, n, dtype=torch.bool)] * 2)
    other = envs[1].core.feeder.voltages_pu().clone()
    envs[0].reset(seed=3)
    assert torch.equal(envs[1].core.feeder.voltages_pu(), other) and envs[0].core.minute == 0
    with pytest.raises(ValueError, match="step together"):
        envs[0].step_tensors(torch.ones(2, n, dtype=torch.bool))
    with pytest.raises(ValueError, match="step together"):
        step_tensors_together(envs[::-1], [torch.ones(2, n, dtype=torch.bool)] * 2)
