"""DeadbandAgent: from observations only, it must act as every home's own thermostat."""

from __future__ import annotations

import numpy as np
import pytest

import gridhvac_env
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.envs.gym import GridHVACEnv
from gridhvac_env.homes.thermostat import deadband_request


def _agent_matches_thermostat(env: GridHVACEnv, seed: int) -> tuple[int, int]:
    """Run the episode under the agent; count minutes where its request differs from
    deadband_request on the true state, and the number of AC switches."""
    agent = DeadbandAgent(env.agent_metadata())
    obs, _ = env.reset(seed=seed)
    mismatches = switches = 0
    truncated = False
    while not truncated:
        o = env.oracle()
        want = deadband_request(o.t_air_c, o.comfort_low_c, o.comfort_high_c, o.ac_on)
        action = agent.act_array(obs)
        mismatches += int((action.astype(bool) != want).sum())
        obs, _, _, truncated, _ = env.step(action)
        switches += int((env.core.ac_on != o.ac_on).sum())
    return mismatches, switches


def test_deadband_agent_reproduces_the_thermostat_for_two_hours():
    env = GridHVACEnv(start_minute=600, episode_minutes=120)
    mismatches, switches = _agent_matches_thermostat(env, seed=0)
    assert mismatches == 0
    assert switches > 50  # the homes do cycle, so the comparison means something


@pytest.mark.slow
@pytest.mark.parametrize("layout", ["paper", "individual"])
def test_deadband_agent_reproduces_the_thermostat_for_a_whole_day(layout):
    env = GridHVACEnv(layout=layout)
    mismatches, switches = _agent_matches_thermostat(env, seed=1)
    assert mismatches == 0 and switches > 500


def test_deadband_agent_keeps_homes_near_their_band_at_noon():
    env = GridHVACEnv(start_minute=720, episode_minutes=90)
    agent = DeadbandAgent(env.agent_metadata())
    obs, _ = env.reset(seed=2)
    for _ in range(90):
        obs, *_ = env.step(agent.act_array(obs))
    core = env.core
    # lockout and the one-minute step allow a small overshoot only
    assert (core.t_air_c <= core.comfort_high_c + 0.5).all()


def test_deadband_agent_dict_form_matches_array_form():
    penv = gridhvac_env.parallel_env(start_minute=600, episode_minutes=3)
    agent = DeadbandAgent(penv.agent_metadata())
    obs, _ = penv.reset(seed=0)
    acts = agent.act(obs)
    stacked = np.stack([obs[a] for a in penv.possible_agents])
    assert [acts[a] for a in penv.possible_agents] == agent.act_array(stacked).tolist()
    penv.step(acts)


def test_deadband_agent_rejects_wrong_observation_shape():
    agent = DeadbandAgent(GridHVACEnv(episode_minutes=2).agent_metadata())
    with pytest.raises(ValueError, match="shape"):
        agent.act_array(np.zeros((3, 10), dtype=np.float32))
