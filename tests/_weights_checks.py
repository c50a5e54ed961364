"""Checks shared by the tests of shipped learned weights: the card beside them, and an agent
acting through a short episode of the gymnasium and the PettingZoo env forms."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gridhvac_env.agents.dpc.feeder_policy import CARD_FILE, POLICY_FILE


def check_shipped_card(folder: Path, command: str) -> dict:
    """The card in `folder` (returned): written by `command` (its prefix) with seed 0, home-steps
    trained, finite validation metrics of the selected snapshot and of deadband, training and
    validation days from the training list and apart; policy.npz and the learning curve beside it."""
    from gridhvac_env.days import EVALUATION_DAYS, TRAINING_DAYS

    from gridhvac_env.agents.dpc.feeder_train import CURVE_FILE

    card = json.loads((folder / CARD_FILE).read_text())
    assert card["run"]["command"].startswith(command)
    assert card["run"]["seed"] == 0 and card["training"]["home_steps"] > 0
    for key in ("vfi_pu", "taps", "hot_deg_h"):
        assert np.isfinite(card["validation"]["best"][key]) and np.isfinite(card["validation"]["deadband"][key])
    days = card["config"]["train_days"] + card["config"]["val_days"]
    assert set(days) <= set(TRAINING_DAYS) and not set(days) & set(EVALUATION_DAYS)
    assert not set(card["config"]["val_days"]) & set(card["config"]["train_days"])
    assert (folder / POLICY_FILE).is_file() and (folder / CURVE_FILE).is_file()
    return card


def run_gymnasium_episode(name: str, env_id: str, minutes: int) -> None:
    """Agent `name` (registry) steps `env_id` for `minutes` minutes of 07-15 from 11:40 with
    binary actions of one per home."""
    import gymnasium as gym

    import gridhvac_env  # noqa: F401
    from gridhvac_env.agents.registry import make_agent

    env = gym.make(env_id, day="07-15", start_minute=700, episode_minutes=minutes)
    agent = make_agent(name, env)
    agent.reset(seed=0)
    obs, _ = env.reset(seed=0)
    truncated, n = False, 0
    while not truncated:
        a = np.asarray(agent.act_array(obs))
        assert a.shape == (obs.shape[0],) and set(np.unique(a)) <= {0, 1}
        obs, _, _, truncated, _ = env.step(a)
        n += 1
    env.close()
    assert n == minutes


def run_pettingzoo_episode(name: str, minutes: int) -> None:
    """Agent `name` (registry) answers every home of the PettingZoo env with 0 or 1 for
    `minutes` minutes of 07-15 from 11:40."""
    from gridhvac_env.agents.registry import make_agent
    from gridhvac_env.envs.parallel import GridHVACParallelEnv

    env = GridHVACParallelEnv(day="07-15", start_minute=700, episode_minutes=minutes)
    agent = make_agent(name, env)
    agent.reset(seed=0)
    obs, _ = env.reset(seed=0)
    steps = 0
    while env.agents:
        actions = agent.act(obs)
        assert set(actions) == set(obs) and set(actions.values()) <= {0, 1}
        obs, *_ = env.step(actions)
        steps += 1
    env.close()
    assert steps == minutes
