"""Every built-in agent runs a short episode through the protocol in both env forms."""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env.agents.base import Agent
from gridhvac_env.agents.registry import make_agent
from gridhvac_env.envs.gym import GridHVACEnv
from gridhvac_env.envs.parallel import GridHVACParallelEnv

KW = dict(scenario="sync", layout="paper", start_minute=690, episode_minutes=3)


def _make(spec, env):
    try:
        return make_agent(spec, env)
    except ValueError as exc:  # e.g. DPC weights not shipped yet
        pytest.skip(f"{spec}: {exc}")


@pytest.mark.parametrize("spec", ["deadband", "dpc", "ppo", "mpc"])
def test_agent_runs_short_episode_in_pettingzoo_form(spec):
    env = GridHVACParallelEnv(**KW)
    agent = _make(spec, env)
    assert isinstance(agent, Agent)
    agent.reset(seed=0)
    obs, _ = env.reset(seed=0)
    steps = 0
    while env.agents:
        actions = agent.act(obs)
        assert set(actions) == set(env.agents) and set(actions.values()) <= {0, 1}
        obs, *_ = env.step(actions)
        steps += 1
    assert steps == 3


@pytest.mark.parametrize("spec", ["deadband", "dpc", "ppo", "mpc"])
def test_agent_runs_short_episode_in_gymnasium_form_and_predicts(spec):
    env = GridHVACEnv(**KW)
    agent = _make(spec, env)
    obs, _ = env.reset(seed=0)
    truncated = False
    while not truncated:
        action, state = agent.predict(obs, deterministic=True)
        assert state is None and action.shape == (env.n_agents,) and action.dtype == np.int64
        assert set(np.unique(action)) <= {0, 1}
        obs, _, _, truncated, info = env.step(action)
    assert "metrics" in info


def test_unknown_agent_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown agent"):
        make_agent("nonsense", GridHVACParallelEnv(**KW))
