"""DPCAgent: batched decisions over homes grouped by archetype, equal to the plain model path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS

from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.dpc.agent import DPCAgent
from gridhvac_env.agents.dpc.models import (StackedMLP, TempScale, make_classifier, make_node_mlp, make_policy,
                                            policy_features)
from gridhvac_env.agents.dpc.store import ArchetypeWeights, load_archetype

H = HORIZON_STEPS


def _random_weights(folder, archetypes, seed=0):
    """Untrained but distinct weights per archetype (so grouping mistakes would show)."""
    for a in archetypes:
        w = ArchetypeWeights(archetype=a, node=make_node_mlp(1, seeds=[seed + a]).arrays(0),
                             classifier=make_classifier(1, seeds=[seed + 100 + a]).arrays(0),
                             policy=make_policy(1, seeds=[seed + 200 + a]).arrays(0),
                             t_low_c=8.0 + a, t_high_c=38.0 + a / 2, use_ghi=False)
        w.save(folder, {"archetype": a})


def _observations(n, seed=0):
    rng = np.random.default_rng(seed)
    obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
    setpoint = rng.uniform(22, 27, n)
    ob.build_observations(
        obs, t_in_c=setpoint + rng.normal(0, 2, n), comfort_low_c=np.repeat((setpoint - 1)[:, None], H, 1),
        comfort_high_c=np.repeat((setpoint + 1)[:, None], H, 1), t_out_c=rng.uniform(15, 35, (n, H)),
        pv_fraction=rng.uniform(0, 1, (n, H)), pv_signal=(rng.uniform(0, 1, (n, H)) > 0.5).astype(float),
        minute=600, ac_on=rng.integers(0, 2, n), locked=np.zeros(n), v_bus_pu=np.ones(n))
    return obs


def _homes(archetypes):
    return [HomeInfo(agent=f"h{i:03d}", load="S890", bus="890", archetype=int(a), weight=1.0)
            for i, a in enumerate(archetypes)]


def _reference_mode(weights: ArchetypeWeights, obs: np.ndarray) -> np.ndarray:
    """The unfolded path: observation -> °C -> model encoding -> policy -> classifier (torch)."""
    scale = TempScale(np.array([weights.t_low_c]), np.array([weights.t_high_c]))
    low, span = scale.to_torch()
    def norm(y):
        return torch.as_tensor((ob.denormalize_temperature(y) - weights.t_low_c) / (weights.t_high_c - weights.t_low_c),
                               dtype=torch.float32)[None]
    x = norm(obs[:, [ob.T_IN]])
    feats = policy_features(x, norm(obs[:, ob.COMFORT_LOW]), norm(obs[:, ob.COMFORT_HIGH]),
                            torch.as_tensor(obs[:, ob.PV_SIGNAL])[None], norm(obs[:, ob.T_OUT]), span)
    policy = StackedMLP.from_arrays([weights.policy], "relu", "sigmoid")
    clf = StackedMLP.from_arrays([weights.classifier], "relu", "sigmoid")
    with torch.no_grad():
        return clf(policy(feats))[0, :, 0].numpy()


def test_batched_decision_equals_the_per_archetype_model(tmp_path):
    arch = [3, 0, 3, 7, 0, 3, 11]
    _random_weights(tmp_path, set(arch))
    agent = DPCAgent(_homes(arch), weights_dir=tmp_path)
    obs = _observations(len(arch))
    mode = agent.mode(obs)
    for i, a in enumerate(arch):
        ref = _reference_mode(load_archetype(a, tmp_path), obs[i:i + 1])
        assert mode[i] == pytest.approx(float(ref[0]), abs=2e-5)
    acts = agent.act_array(obs)
    assert acts.dtype == np.int64 and acts.shape == (len(arch),)
    np.testing.assert_array_equal(acts, (mode > 0.5).astype(np.int64))


def test_dict_form_and_sb3_predict_agree_with_act_array(tmp_path):
    arch = [1, 2, 1]
    _random_weights(tmp_path, set(arch))
    agent = DPCAgent(_homes(arch), weights_dir=tmp_path)
    obs = _observations(3, seed=1)
    acts = agent.act_array(obs)
    as_dict = agent.act({h.agent: obs[i] for i, h in enumerate(agent.homes)})
    assert [as_dict[h.agent] for h in agent.homes] == list(acts)
    pred, _ = agent.predict(obs[None])
    np.testing.assert_array_equal(pred[0], acts)


def test_agent_reads_only_its_observation_columns(tmp_path):
    _random_weights(tmp_path, [4])
    agent = DPCAgent(_homes([4, 4]), weights_dir=tmp_path)
    obs = _observations(2, seed=2)
    other = obs.copy()
    other[:, ob.PV_FRACTION] = 0.123   # not a policy input
    other[:, ob.V_BUS] = 0.9
    np.testing.assert_array_equal(agent.mode(obs), agent.mode(other))
    hotter = obs.copy()
    hotter[:, ob.T_IN] += 0.05
    assert not np.array_equal(agent.mode(obs), agent.mode(hotter))


def test_bad_inputs_raise_clear_errors(tmp_path):
    _random_weights(tmp_path, [5])
    agent = DPCAgent(_homes([5, 5]), weights_dir=tmp_path)
    with pytest.raises(ValueError, match="observations must be"):
        agent.act_array(np.zeros((3, ob.OBS_DIM), dtype=np.float32))
    with pytest.raises(ValueError, match="no DPC weights for archetype 6"):
        DPCAgent(_homes([5, 6]), weights_dir=tmp_path)
    with pytest.raises(ValueError, match="at least one home"):
        DPCAgent([], weights_dir=tmp_path)


def test_corrupt_weights_file_is_rejected(tmp_path):
    _random_weights(tmp_path, [2])
    path = tmp_path / "archetype_02.npz"
    with np.load(path) as z:
        arrays = {k: z[k] for k in z}
    arrays["policy_w0"] = arrays["policy_w0"][:-1]
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match="wrong shape"):
        load_archetype(2, tmp_path)
