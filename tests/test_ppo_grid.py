"""The grid reward ``load_step``, the step fields the core fills for it, and ``ppo-grid``
(the shipped model, greedy and sampled actions, the card)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gridhvac_env.agents.ppo import (CARD_FILE, GRID_MODEL_DIR, MODEL_FILE, PPOAgent, PPOGridAgent,
                                     shipped_model_dir)
from gridhvac_env.agents.registry import make_agent
from gridhvac_env.constants import W1_CONTROL, W_COMFORT
from gridhvac_env.envs.gym import GridHVACEnv
from gridhvac_env.envs.parallel import GridHVACParallelEnv
from gridhvac_env.metrics import pv_by_load
from gridhvac_env.rewards import (P_REF_KW, REWARDS, W_LOAD_STEP, RewardInputs, load_step_reward,
                                  load_step_share)

WINDOW = {"start_minute": 660, "episode_minutes": 6}


def _inputs(**kw) -> RewardInputs:
    n = len(kw["ac_on"])
    base = {"pv_fraction": np.zeros(n), "pv_fraction_prev": np.zeros(n), "pv_signal": np.zeros(n),
            "pv_signal_prev": np.zeros(n), "comfort_violation_c": np.zeros(n), "v_bus_pu": np.ones(n)}
    return RewardInputs(**(base | {k: np.asarray(v, dtype=float) for k, v in kw.items()}))


def test_load_step_reward_by_hand():
    p = P_REF_KW
    ri = _inputs(
        #        alone on | off as the PV drops 2p | on with another on | no switch, hot
        ac_on=[1, 0, 1, 1], ac_on_prev=[0, 1, 0, 1],
        load_net_step_kw=[p, 2 * p - p, 2 * p, 10.0],
        home_ac_step_kw=[p, -p, p, 0.01],
        comfort_violation_c=[0, 0, 0, 0.5])
    # share = ((dL)^2 - (dL - dh)^2) / (|dh| p): 1 alone; (p^2 - 4p^2)/p^2 = -3 (cancels the PV
    # step); (4p^2 - p^2)/p^2 = 3 (joins a herd); 0 without a switch
    np.testing.assert_allclose(load_step_share(ri), [1.0, -3.0, 3.0, 0.0], rtol=0, atol=1e-12)
    want = -(W1_CONTROL * np.array([1, 0, 1, 1]) + W_COMFORT * np.array([0, 0, 0, 0.5])
             + W_LOAD_STEP * np.array([1.0, -3.0, 3.0, 0.0]))
    np.testing.assert_allclose(REWARDS["load_step"](ri), want, rtol=0, atol=1e-12)


def test_load_step_share_is_the_change_of_the_squared_load_step_per_kw_of_the_switch():
    rng = np.random.default_rng(4)
    n = 200
    on, prev = rng.integers(0, 2, n), rng.integers(0, 2, n)
    dh = (on - prev) * rng.uniform(1.0, 60.0, n)           # a paper-layout instance: weight x kW
    d_load = dh + rng.normal(0.0, 40.0, n)
    share = load_step_share(_inputs(ac_on=on, ac_on_prev=prev, load_net_step_kw=d_load,
                                    home_ac_step_kw=dh))
    sw = on != prev
    want = (d_load[sw] ** 2 - (d_load[sw] - dh[sw]) ** 2) / (np.abs(dh[sw]) * P_REF_KW)
    np.testing.assert_allclose(share[sw], want, rtol=1e-10, atol=1e-9)
    assert np.all(share[~sw] == 0.0)


def test_load_step_needs_the_step_fields():
    ri = _inputs(ac_on=[1.0], ac_on_prev=[0.0])
    with pytest.raises(ValueError, match="load_net_step_kw"):
        load_step_reward(ri)


def test_other_rewards_ignore_the_step_fields():
    rng = np.random.default_rng(0)
    kw = {"ac_on": rng.integers(0, 2, 9), "ac_on_prev": rng.integers(0, 2, 9)}
    plain = _inputs(**kw)
    with_steps = _inputs(**kw, load_net_step_kw=rng.normal(size=9), home_ac_step_kw=rng.normal(size=9))
    for name, fn in REWARDS.items():
        if name != "load_step":
            assert np.array_equal(fn(plain), fn(with_steps)), name


@pytest.mark.parametrize("layout", ["paper", "individual"])
def test_core_fills_the_step_fields_from_what_the_feeder_received(layout):
    env = GridHVACEnv(layout=layout, reward="load_step", **WINDOW)
    env.reset(seed=2)
    core = env.core
    rng = np.random.default_rng(2)
    pv_load = pv_by_load(core.data.pv_kw, core.tables.pv_load_index, core.n_loads)
    steps = []
    for _ in range(WINDOW["episode_minutes"]):
        m = core.minute
        env.step(rng.integers(0, 2, env.n_agents))
        ri = core.reward_inputs
        steps.append((m, ri.load_net_step_kw.copy(), ri.home_ac_step_kw.copy(), core.rewards.copy(),
                      load_step_reward(ri)))
    rec, k = core.record, core.steps_done
    net = rec.residential_kw[:k] - pv_load[rec.minute[:k]]                 # (k, n_loads)
    ac_kw = rec.hvac_kw[:k] * core.weight                                  # (k, n)
    for i, (m, d_load, d_home, rewards, want) in enumerate(steps[1:], start=1):
        np.testing.assert_allclose(d_load, (net[i] - net[i - 1])[core.load_index], rtol=0, atol=1e-9)
        np.testing.assert_allclose(d_home, ac_kw[i] - ac_kw[i - 1], rtol=0, atol=1e-12)
        assert np.array_equal(rewards, want)
    # the first step counts from the reset's solve (same minute, same PV, every ETP home off):
    # each home's AC step is its AC kW, each load's step the sum of its homes'
    assert not core.initial_ac_on.any()
    np.testing.assert_allclose(steps[0][2], ac_kw[0], rtol=0, atol=1e-12)
    by_load = np.bincount(core.load_index, weights=ac_kw[0], minlength=core.n_loads)
    np.testing.assert_allclose(steps[0][1], by_load[core.load_index], rtol=0, atol=1e-9)


def _grid_model() -> str:
    path = shipped_model_dir(GRID_MODEL_DIR) / MODEL_FILE
    if not path.is_file():
        pytest.skip("no shipped ppo-grid model")
    return str(path)


def _episode(agent, env, seed: int) -> np.ndarray:
    obs, _ = env.reset(seed=0)
    agent.reset(seed=seed)
    taken, done = [], False
    while not done:
        a = agent.act_array(obs)
        taken.append(a)
        obs, _, _, done, _ = env.step(a)
    return np.array(taken)


def test_ppo_grid_is_built_by_name_and_loads_the_grid_model():
    _grid_model()
    env = GridHVACEnv(**WINDOW)
    agent = make_agent("ppo-grid", env)
    assert isinstance(agent, PPOGridAgent) and agent.model_path.parent.name == GRID_MODEL_DIR
    assert agent.sample is PPOGridAgent.SAMPLE


def test_sampled_actions_are_seeded_per_reset_and_per_home():
    model = _grid_model()
    env = GridHVACEnv(layout="individual", **WINDOW)
    agent = PPOAgent(env.agent_metadata(), model_path=model, sample=True)
    first = _episode(agent, env, seed=5)
    assert np.array_equal(first, _episode(agent, env, seed=5))
    assert not np.array_equal(first, _episode(agent, env, seed=6))
    # a home's draws do not depend on the other homes: an agent over a reversed list of homes
    # gives every home the same uniforms
    rev = PPOAgent(env.agent_metadata()[::-1], model_path=model, sample=True)
    agent.reset(seed=3)
    rev.reset(seed=3)
    assert np.array_equal(agent._next_uniforms(), rev._next_uniforms()[::-1])


def test_sampled_and_greedy_actions_follow_the_policy_probabilities():
    model = _grid_model()
    env = GridHVACEnv(layout="individual", **WINDOW)
    obs, _ = env.reset(seed=1)
    greedy = PPOAgent(env.agent_metadata(), model_path=model)
    sampled = PPOAgent(env.agent_metadata(), model_path=model, sample=True)
    p_on = greedy.probabilities_on(obs)
    assert p_on.shape == (env.n_agents,) and np.all((p_on >= 0) & (p_on <= 1))
    assert np.array_equal(greedy.act_array(obs), (p_on > 0.5).astype(np.int64)) or np.any(p_on == 0.5)
    # over many draws of the same minute the sampled share of "on" matches the probabilities
    draws = np.array([sampled.act_array(obs) for _ in range(400)])
    assert np.abs(draws.mean(axis=0) - p_on).max() < 0.1


def test_sampled_agent_acts_the_same_in_both_env_forms():
    model = _grid_model()
    penv = GridHVACParallelEnv(**WINDOW)
    genv = GridHVACEnv(**WINDOW)
    a_dict = PPOGridAgent(penv.agent_metadata(), model_path=model, sample=True)
    a_arr = PPOGridAgent(genv.agent_metadata(), model_path=model, sample=True)
    obs_d, _ = penv.reset(seed=0)
    obs_a, _ = genv.reset(seed=0)
    a_dict.reset(seed=9)
    a_arr.reset(seed=9)
    for _ in range(WINDOW["episode_minutes"]):
        act_d = a_dict.act(obs_d)
        act_a = a_arr.act_array(obs_a)
        assert [act_d[a] for a in penv.possible_agents] == act_a.tolist()
        obs_d, *_ = penv.step(act_d)
        obs_a, *_ = genv.step(act_a)


def test_sample_option_is_checked(tmp_path):
    model = _grid_model()
    with pytest.raises(ValueError, match="sample"):
        PPOAgent([], model_path=model, sample="yes")


def test_shipped_grid_model_has_an_honest_card():
    _grid_model()
    card = json.loads((shipped_model_dir(GRID_MODEL_DIR) / CARD_FILE).read_text())
    assert card["command"].startswith("gridhvac train ppo") and "--reward load_step" in card["command"]
    assert card["reward"] == "load_step" and card["env"]["days"].startswith("training")
    assert card["timesteps"] > 1_000_000 and card["wall_time_s"] > 0 and "seed" in card
    assert card["versions"]["gridhvac_env"] and card["versions"]["source"]
    assert (shipped_model_dir(GRID_MODEL_DIR) / MODEL_FILE).stat().st_size < 5_000_000
