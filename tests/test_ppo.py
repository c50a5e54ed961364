"""PPO: the PettingZoo -> SB3 VecEnv adapter, a tiny training run with its card, the agent."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from gridhvac_env.agents.ppo import (CARD_FILE, MODEL_FILE, PPOAgent, SharedPolicyVecEnv,
                                     add_train_arguments, shipped_model_dir, train_from_args)
from gridhvac_env.envs.parallel import GridHVACParallelEnv
from gridhvac_env.observation import OBS_DIM


def test_vec_env_steps_every_home_and_resets_at_the_end_of_the_day():
    penv = GridHVACParallelEnv(scenario="nosync", layout="paper", start_minute=600, episode_minutes=3)
    venv = SharedPolicyVecEnv(penv, seed=1)
    obs = venv.reset()
    assert obs.shape == (venv.num_envs, OBS_DIM) and venv.num_envs == len(penv.possible_agents)
    for step in range(3):
        venv.step_async(np.zeros(venv.num_envs, dtype=np.int64))
        obs, rewards, dones, infos = venv.step_wait()
        assert rewards.shape == (venv.num_envs,) and np.isfinite(rewards).all()
        assert dones.all() == (step == 2)
    assert infos[0]["TimeLimit.truncated"] and infos[0]["terminal_observation"].shape == (OBS_DIM,)
    assert venv.episode_mean_returns and penv.agents  # reset to a new episode


def _args(tmp_path, **kw) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_train_arguments(p)
    args = p.parse_args(["--timesteps", "1", "--out", str(tmp_path), "--n-steps", "8"])
    for k, v in kw.items():
        setattr(args, k, v)
    return args


def test_tiny_training_writes_model_and_card_that_the_agent_loads(tmp_path):
    assert train_from_args(_args(tmp_path)) == 0
    card = json.loads((tmp_path / CARD_FILE).read_text())
    for key in ("timesteps", "wall_time_s", "seed", "final_reward", "command", "reward", "observation"):
        assert key in card
    assert card["timesteps"] >= 8 * card["homes_per_env_step"]
    penv = GridHVACParallelEnv(start_minute=700, episode_minutes=2)
    agent = PPOAgent(penv.agent_metadata(), model_path=tmp_path / MODEL_FILE)
    obs, _ = penv.reset(seed=0)
    actions = agent.act(obs)
    assert set(actions) == set(penv.possible_agents) and set(actions.values()) <= {0, 1}


def test_training_rejects_nonpositive_timesteps(tmp_path):
    with pytest.raises(ValueError, match="timesteps"):
        train_from_args(_args(tmp_path, timesteps=0))


def test_missing_model_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        PPOAgent([], model_path=tmp_path / "nope.zip")


def test_shipped_model_has_an_honest_card():
    folder = shipped_model_dir()
    if not (folder / MODEL_FILE).is_file():
        pytest.skip("no shipped PPO model")
    card = json.loads((folder / CARD_FILE).read_text())
    assert card["command"].startswith("gridhvac train ppo")
    assert card["timesteps"] > 0 and card["wall_time_s"] > 0
    assert (folder / MODEL_FILE).stat().st_size < 5_000_000
