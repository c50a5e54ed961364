"""PPO on the batched env: the torch step path, the policy's input in numpy and torch, a tiny
training run (weights, card, learning curve, determinism), the agent in every env form, the
CLI's errors and `gridhvac bench train`."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.agents.ppo_batched import (CARD_FILE, CURVE_FILE, FEATURES, N_FEATURES, WEIGHTS_FILE,
                                             PPOBatchedAgent, PPOConfig, home_phase, policy_features)
from gridhvac_env.cli import main
from gridhvac_env.envs.batched import BatchedGridHVACVectorEnv
from gridhvac_env.envs.parallel import GridHVACParallelEnv
from gridhvac_env.observation import OBS_DIM
from gridhvac_env.scenarios import batched_env_id, env_id

TINY = ["--num-envs", "2", "--windows", "2", "--rollout", "12", "--episode-minutes", "48", "--start-minute", "960",
        "--validation-days", "1", "--validations", "1", "--home-steps", "6000", "--minibatch", "1024",
        "--no-progress"]
"""A tiny run: 2 feeders (two 24-minute windows from 16:00), 3 rollouts, one validation."""


def test_step_tensors_is_step_without_the_packaging():
    kw = dict(reward="load_step", start_minute=960, episode_minutes=4, autoreset_mode="Disabled")
    a, b = BatchedGridHVACVectorEnv(2, **kw), BatchedGridHVACVectorEnv(2, **kw)
    a.reset(seed=5)
    b.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(4):
        act = rng.random((2, a.n_agents)) < 0.3
        obs_a, _, _, trunc, info = a.step(act)
        obs_b, reward_b, done = b.step_tensors(torch.from_numpy(act))
        assert isinstance(obs_b, torch.Tensor) and obs_b.dtype == torch.float32
        assert np.array_equal(obs_a, obs_b.numpy()) and np.array_equal(info["home_reward"], reward_b.numpy())
        assert done == bool(trunc[0])
    with pytest.raises(Exception, match="ended"):
        b.step_tensors(torch.zeros(2, b.n_agents, dtype=torch.bool))
    b.reset(seed=0)
    with pytest.raises(ValueError, match="bool CPU tensor"):
        b.step_tensors(torch.zeros(2, b.n_agents))
    a.close()
    b.close()


def test_policy_features_agree_in_numpy_and_torch_and_phase_is_per_home():
    rng = np.random.default_rng(1)
    obs = rng.random((40, OBS_DIM)).astype(np.float32)
    phase = home_phase([f"home_{i}" for i in range(40)])
    assert phase.shape == (40,) and (phase >= 0).all() and (phase < 1).all() and len(set(phase)) == 40
    assert np.array_equal(phase, home_phase([f"home_{i}" for i in range(40)]))
    x_np = policy_features(obs, phase)
    x_t = policy_features(torch.from_numpy(obs), torch.from_numpy(phase).float(), torch)
    assert x_np.shape == (40, N_FEATURES) == (40, len(FEATURES)) and x_np.dtype == np.float32
    np.testing.assert_allclose(x_np, x_t.numpy(), rtol=1e-5, atol=1e-5)
    # identical observations, different homes: different inputs (the phase)
    same = policy_features(np.repeat(obs[:1], 2, axis=0), phase[:2])
    assert not np.array_equal(same[0], same[1])


def _train(tmp_path, *extra: str) -> dict:
    assert main(["train", "ppo-batched", *TINY, "--out", str(tmp_path), *extra]) == 0
    return json.loads((tmp_path / CARD_FILE).read_text())


def test_tiny_training_writes_weights_card_and_curve_and_is_deterministic(tmp_path):
    card = _train(tmp_path / "a", "--seed", "3")
    homes = 2 * 66
    assert card["home_steps"] == 48 * homes and card["env_steps"] == 48 * 2 and card["seed"] == 3
    assert card["command"].startswith("gridhvac ") and card["wall_time_s"] > 0
    assert set(card["validation"]["days"]).isdisjoint(card["env"]["training_days"])
    final = card["validation"]["final"]
    assert final["home_steps"] == card["home_steps"] and final["vfi_mean"] > 0
    assert {"vfi_mean", "tap_changes_total", "comfort_hot_deg_h"} <= set(card["validation"]["deadband"])
    assert [p["home_steps"] for p in card["validation"]["curve"]] == [0, card["home_steps"]]
    assert (tmp_path / "a" / CURVE_FILE).stat().st_size > 10_000
    _train(tmp_path / "b", "--seed", "3")
    wa, wb = np.load(tmp_path / "a" / WEIGHTS_FILE), np.load(tmp_path / "b" / WEIGHTS_FILE)
    assert wa.files == wb.files and all(np.array_equal(wa[k], wb[k]) for k in wa.files)
    init = PPOConfig(hidden=[32, 32])
    assert wa["w0"].shape == (N_FEATURES, init.hidden[0]) and wa[wa.files[-2]].shape == (init.hidden[-1], 1)


def test_the_training_tanh_is_tanh_and_its_gradient():
    from gridhvac_env.agents.ppo_batched_train import SigmoidTanh

    x = torch.linspace(-12.0, 12.0, 20001)
    assert float((SigmoidTanh.apply(x) - torch.tanh(x)).abs().max()) < 3e-7
    xd = torch.linspace(-3.0, 3.0, 41, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(SigmoidTanh.apply, (xd,))


def test_the_trainer_features_are_policy_features_of_every_window_in_order():
    from gridhvac_env.agents.ppo_batched_train import Trainer

    cfg = PPOConfig(num_envs=2, windows=2, rollout=12, episode_minutes=48, start_minute=960, validation_days=1,
                    validations=0, progress=False)
    trainer = Trainer(cfg)
    try:
        obs = trainer._reset()
        flat = torch.cat([o.reshape(trainer.b * trainer.n, -1) for o in obs])
        assert torch.equal(trainer.features(obs), policy_features(flat, trainer.phase, torch))
    finally:
        trainer.close()


def test_the_agent_acts_in_every_env_form_and_draws_per_home(tmp_path):
    _train(tmp_path)
    path = tmp_path / WEIGHTS_FILE
    window = dict(start_minute=960, episode_minutes=3)
    penv = GridHVACParallelEnv(**window)
    agent = PPOBatchedAgent(penv.agent_metadata(), model_path=path)
    obs, _ = penv.reset(seed=0)
    agent.reset(0)
    acts = agent.act(obs)
    assert set(acts) == set(penv.possible_agents) and set(acts.values()) <= {0, 1}
    for make in (lambda: gym.make(env_id("nosync"), **window), lambda: gym.make(batched_env_id("nosync"), **window)):
        env = make()
        o, _ = env.reset(seed=0)
        agent.reset(0)
        first = agent.act_array(o)
        agent.reset(0)
        assert np.array_equal(agent.act_array(o), first)           # the same seed, the same draws
        _, reward, _, _, _ = env.step(first)
        assert np.isfinite(reward)
        env.close()
    # identical homes with the same observation: each home's own draw (sampled) decides
    homes = penv.agent_metadata()[:2]
    penv.close()
    twin = PPOBatchedAgent(homes, model_path=path)
    p = twin.probabilities_on(np.repeat(o[:1], 2, axis=0))
    assert p.shape == (2,) and ((p > 0) & (p < 1)).all()


def test_bad_settings_and_missing_weights_are_one_line_errors(tmp_path, capsys):
    assert main(["train", "ppo-batched", "--rollout", "50", "--out", str(tmp_path)]) == 2
    assert "--rollout" in capsys.readouterr().err
    assert main(["train", "ppo-batched", "--num-envs", "4", "--windows", "3", "--out", str(tmp_path)]) == 2
    with pytest.raises(ValueError, match="not found"):
        PPOBatchedAgent([], model_path=tmp_path / "nope.npz")


def test_bench_train_reports_both_trainers_and_their_ratio(capsys):
    assert main(["bench", "train", "--json", "--seconds", "1", "--num-envs", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    rates = out["home_steps_per_s"]
    assert set(rates) == {"batched", "sb3_opendss"} and min(rates.values()) > 0
    assert out["ratio"] == pytest.approx(rates["batched"] / rates["sb3_opendss"], abs=0.051)
    assert out["detail"]["batched"]["feeders_per_step"] == 3


def test_the_shipped_policy_loads_acts_in_the_batched_env_and_passes_the_autonomy_probe():
    from gridhvac_env.agents.ppo_batched import load_card, shipped_model_dir
    from gridhvac_env.agents.registry import make_agent
    from gridhvac_env.leaderboard.tracks import autonomy_probe

    card = load_card()
    assert card["command"].startswith("gridhvac train ppo-batched") and card["home_steps"] > 0
    assert card["validation"]["final"] is not None and (shipped_model_dir() / CURVE_FILE).is_file()
    vec = BatchedGridHVACVectorEnv(2, start_minute=960, episode_minutes=2)
    agent = make_agent("ppo-batched", vec)
    obs, _ = vec.reset(seed=0)
    actions = np.stack([agent.act_array(o) for o in obs])
    assert actions.shape == (2, vec.n_agents) and set(np.unique(actions)) <= {0, 1}
    vec.close()
    assert autonomy_probe("ppo-batched") == []
