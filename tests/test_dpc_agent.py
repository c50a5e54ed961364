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


class _ChunkedReference:
    """The DPCAgent decision as shipped before the speed work (commit a5900c5): homes of one
    archetype in padded chunks of 16 rows, one stacked matmul per layer. Kept here only to
    check that the faster agent takes the same actions."""

    def __init__(self, homes, weights_dir=None, chunk=16):
        from gridhvac_env.agents.dpc.agent import USED_COLUMNS, fold_first_layer

        arch = np.array([h.archetype for h in homes], dtype=int)
        archetypes = np.unique(arch)
        weights = [load_archetype(int(a), weights_dir) for a in archetypes]
        rows, valid, owner = [], [], []
        for g, a in enumerate(archetypes):
            members = np.flatnonzero(arch == a)
            for start in range(0, members.size, chunk):
                part = members[start:start + chunk]
                rows.append(np.concatenate([part, np.repeat(part[:1], chunk - part.size)]))
                valid.append(np.arange(chunk) < part.size)
                owner.append(g)
        self._rows, self._valid = np.stack(rows), np.stack(valid)
        self._dest = self._rows[self._valid]
        own = np.asarray(owner)
        folded = [fold_first_layer(w) for w in weights]
        self._pw = [np.stack([f[0][USED_COLUMNS] for f in folded])[own]] + [
            np.stack([w.policy[f"w{i}"] for w in weights])[own] for i in (1, 2)]
        self._pb = [np.stack([f[1] for f in folded])[own, None, :]] + [
            np.stack([w.policy[f"b{i}"] for w in weights])[own, None, :] for i in (1, 2)]
        self._cw = [np.stack([w.classifier[f"w{i}"] for w in weights])[own] for i in (0, 1, 2)]
        self._cb = [np.stack([w.classifier[f"b{i}"] for w in weights])[own, None, :] for i in (0, 1, 2)]
        self._gather = (self._rows[:, :, None], USED_COLUMNS[None, None, :])
        self.n = len(homes)

    @staticmethod
    def _mlp(x, ws, bs):
        for i, (w, b) in enumerate(zip(ws, bs)):
            x = x * w if w.shape[1] == 1 else np.matmul(x, w)
            x += b
            if i < len(ws) - 1:
                np.maximum(x, 0.0, out=x)
        return 1.0 / (1.0 + np.exp(-x))

    def act_array(self, obs):
        x = np.asarray(obs, dtype=np.float32)[self._gather]
        mode = self._mlp(self._mlp(x, self._pw, self._pb), self._cw, self._cb)
        out = np.empty(self.n, dtype=np.float32)
        out[self._dest] = mode[..., 0][self._valid]
        return (out > 0.5).astype(np.int64)


def _same_actions_over_episode(env_id, start_minute, minutes):
    import gymnasium as gym

    import gridhvac_env  # noqa: F401

    env = gym.make(env_id, day="07-15", start_minute=start_minute, episode_minutes=minutes)
    homes = env.unwrapped.agent_metadata()
    fast, ref = DPCAgent(homes), _ChunkedReference(homes)
    obs, _ = env.reset(seed=0)
    truncated, decisions, switches = False, 0, 0
    while not truncated:
        a_fast, a_ref = fast.act_array(obs), ref.act_array(obs)
        np.testing.assert_array_equal(a_fast, a_ref)
        mode = fast.mode(obs)
        np.testing.assert_array_equal(a_fast, (mode > 0.5).astype(np.int64))
        decisions += a_fast.size
        switches += int((a_fast != (obs[:, ob.AC_ON] >= 0.5)).sum())
        obs, _, _, truncated, _ = env.step(a_ref)
    env.close()
    return decisions, switches


def test_fast_agent_takes_the_previous_agents_actions_on_real_observations():
    from gridhvac_env.scenarios import ENV_VARIANTS

    env_id = next(v.env_id for v in ENV_VARIANTS if v.scenario == "nosync" and v.layout == "paper")
    decisions, switches = _same_actions_over_episode(env_id, start_minute=600, minutes=120)
    assert decisions == 120 * 66 and switches > 0          # the window has real decisions


@pytest.mark.slow
def test_fast_agent_takes_the_previous_agents_actions_over_a_whole_day_individual():
    from gridhvac_env.scenarios import ENV_VARIANTS

    env_id = next(v.env_id for v in ENV_VARIANTS if v.scenario == "nosync" and v.layout == "individual")
    decisions, switches = _same_actions_over_episode(env_id, start_minute=0, minutes=1440)
    assert decisions == 1440 * 477 and switches > 1000


def test_act_array_decides_exactly_like_mode_near_the_threshold(tmp_path):
    """act_array tests the classifier's pre-activation; where the sigmoid rounds to exactly
    0.5 it must still agree with mode() > 0.5."""
    from gridhvac_env.agents.dpc import agent as dpc_agent

    z = np.array([-1e-3, -5e-8, -1e-9, 0.0, 1e-9, 5e-8, 1e-7, 1e-3], dtype=np.float32)
    exact = dpc_agent._sigmoid(z.copy()) > 0.5
    assert not exact[4] and not exact[5]                     # sigmoid(tiny z > 0) == 0.5 in float32
    _random_weights(tmp_path, [3])
    agent = DPCAgent(_homes([3] * z.size), weights_dir=tmp_path)
    agent._pre_activation = lambda obs: z[:, None].copy()  # the classifier's output, given
    np.testing.assert_array_equal(agent.act_array(_observations(z.size)), exact.astype(np.int64))
