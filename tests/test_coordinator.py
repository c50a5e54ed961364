"""CoordinatorAgent: pairs the switches of each load's homes, never touches a locked home."""

from __future__ import annotations

import numpy as np
import pytest

import gridhvac_env
from gridhvac_env import observation as ob
from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.coordinator import CoordinatorAgent, feeder_pv_kw
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.agents.registry import make_agent
from gridhvac_env.constants import HORIZON_STEPS
from gridhvac_env.envs.gym import GridHVACEnv

H = HORIZON_STEPS


def _homes(loads):
    return [HomeInfo(agent=f"h{i:02d}", load=load, bus="890", archetype=3, weight=1.0)
            for i, load in enumerate(loads)]


def _obs(t_in_c, ac_on, locked=None, pv_fraction=0.0):
    t = np.asarray(t_in_c, dtype=float)
    n = t.size
    out = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
    ob.build_observations(out, t_in_c=t, comfort_low_c=np.full(H, 22.0), comfort_high_c=np.full(H, 24.0),
                          t_out_c=np.full(H, 30.0), pv_fraction=np.full(H, pv_fraction),
                          pv_signal=np.zeros(H), minute=600, ac_on=np.asarray(ac_on, dtype=float),
                          locked=np.zeros(n) if locked is None else np.asarray(locked, dtype=float),
                          v_bus_pu=np.ones(n))
    return out


def _warm_up(agent, t_first, t_then, ac_on):
    """Two minutes of observations so the agent learns each home's rate (t_then - t_first)."""
    agent.act_array(_obs(t_first, ac_on))
    return _obs(t_then, ac_on)


def test_a_due_turn_on_pairs_with_a_due_turn_off_of_the_same_load():
    agent = CoordinatorAgent(_homes(["S890", "S890"]), pv_kw_by_load=None)
    obs = _warm_up(agent, [23.95, 22.05], [24.05, 21.95], [0, 1])   # home 0 heats, 1 cools
    np.testing.assert_array_equal(agent.act_array(obs), [1, 0])    # both switch together
    alone = CoordinatorAgent(_homes(["S890"]), pv_kw_by_load=None)
    alone.act_array(_obs([23.95], [0]))
    np.testing.assert_array_equal(alone.act_array(_obs([24.05], [0])), [0])   # waits (blind)


def test_a_lone_due_home_waits_for_a_predicted_partner_then_goes_alone():
    homes = _homes(["S890", "S890"])
    kwargs = dict(pv_kw_by_load=None, blind_hot_c=0.0, early_off_min=1.0)
    # home 0 just passed its upper bound (heating 0.1 °C/min: its 0.3 °C slack lasts 2.5 min);
    # home 1 (on) cools 0.1 °C/min and reaches 22 °C in 2 minutes -> home 0 waits for it
    agent = CoordinatorAgent(homes, **kwargs)
    obs = _warm_up(agent, [23.95, 22.3], [24.05, 22.2], [0, 1])
    np.testing.assert_array_equal(agent.act_array(obs), [0, 1])          # nobody switches yet
    # with home 1 ten minutes from its bound there is nobody to wait for: home 0 goes alone
    agent = CoordinatorAgent(homes, **kwargs)
    obs = _warm_up(agent, [23.95, 23.1], [24.05, 23.0], [0, 1])
    np.testing.assert_array_equal(agent.act_array(obs), [1, 1])


def test_a_home_past_its_slack_must_switch():
    agent = CoordinatorAgent(_homes(["S890"]), pv_kw_by_load=None, hot_slack_c=0.3)
    np.testing.assert_array_equal(agent.act_array(_obs([24.35], [0])), [1])
    agent = CoordinatorAgent(_homes(["S890"]), pv_kw_by_load=None, cold_slack_c=0.1)
    np.testing.assert_array_equal(agent.act_array(_obs([21.85], [1])), [0])


def test_homes_of_different_loads_are_never_paired():
    agent = CoordinatorAgent(_homes(["S890", "S844"]), pv_kw_by_load=None, blind_hot_c=0.5,
                             hot_slack_c=0.5, cold_slack_c=0.5)
    obs = _warm_up(agent, [23.95, 22.05], [24.05, 21.95], [0, 1])
    # each is alone in its load: home 0 waits (within blind_hot_c), home 1 turns off alone
    np.testing.assert_array_equal(agent.act_array(obs), [0, 0])


def test_locked_homes_are_never_asked_to_switch_even_when_far_past_their_bounds():
    rng = np.random.default_rng(0)
    n = 40
    agent = CoordinatorAgent(_homes(["S890"] * 20 + ["S844"] * 20), pv_kw_by_load={"S890": 80, "S844": 80})
    for minute in range(30):
        on = rng.integers(0, 2, n)
        locked = rng.integers(0, 2, n)
        obs = _obs(rng.uniform(20.5, 25.5, n), on, locked, pv_fraction=rng.uniform(0, 1))
        act = agent.act_array(obs)
        assert ((act != on) <= (locked == 0)).all(), f"minute {minute}: switched a locked home"


def test_pv_rise_is_met_by_turning_on_homes_about_to_need_it():
    agent = CoordinatorAgent(_homes(["S890"] * 3), pv_kw_by_load={"S890": 40.0})
    # three off homes heating 0.1 °C/min, 1-3 minutes from their upper bound
    agent.act_array(_obs([23.6, 23.7, 23.8], [0, 0, 0], pv_fraction=0.2))
    quiet = agent.act_array(_obs([23.7, 23.8, 23.9], [0, 0, 0], pv_fraction=0.2))
    assert quiet.sum() == 0                                        # no PV change, nobody due
    rise = agent.act_array(_obs([23.8, 23.9, 24.0 - 1e-6], [0, 0, 0], pv_fraction=0.4))
    p_kw = agent.ac_kw(np.full(3, 30.0))[0]
    assert rise.sum() == round(0.2 * 40.0 / p_kw)                  # about the 8 kW of new PV


def test_feeder_pv_nameplate_and_unknown_loads():
    pv = feeder_pv_kw("ieee34")
    assert pv["S890"] == pytest.approx(155.0) and pv["S844"] == pytest.approx(175.0)
    with pytest.warns(UserWarning, match="no PV nameplate"):
        CoordinatorAgent(_homes(["NOT_A_LOAD"]))


@pytest.mark.parametrize("kwargs, match", [({"hot_slack_c": -1}, "hot_slack_c"),
                                           ({"early_on_min": float("nan")}, "early_on_min"),
                                           ({"rate_alpha": 0}, "rate_alpha"),
                                           ({"pv_kw_by_load": {"S890": -5}}, "finite kW")])
def test_bad_parameters_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CoordinatorAgent(_homes(["S890"]), **kwargs)
    with pytest.raises(ValueError, match="observations must have shape"):
        CoordinatorAgent(_homes(["S890"]), pv_kw_by_load=None).act_array(np.zeros((2, ob.OBS_DIM)))


def _episode(env, agent):
    """Run under `agent`; return (locked-home switch requests, Σ|Δ residential kW|, metrics)."""
    agent.reset(seed=0)
    obs, _ = env.reset(seed=0)
    bad = 0
    truncated = False
    while not truncated:
        act = np.asarray(agent.act_array(obs))
        asked = act != (obs[:, ob.AC_ON] >= 0.5)
        bad += int((asked & (obs[:, ob.LOCKED] >= 0.5)).sum())
        obs, _, _, truncated, _ = env.step(act)
    res = env.core.record.residential_kw[:env.core.steps_done]
    return bad, float(np.abs(np.diff(res, axis=0)).sum()), env.metrics()


@pytest.mark.parametrize("layout", ["paper", "individual"])
def test_over_the_afternoon_it_never_switches_a_locked_home_and_smooths_the_load(layout):
    env = GridHVACEnv(layout=layout, start_minute=720, episode_minutes=120)
    bad, coordinated_kw, m = _episode(env, make_agent("coordinator", env))
    _, deadband_kw, m0 = _episode(env, DeadbandAgent(env.agent_metadata()))
    assert bad == 0
    assert coordinated_kw < 0.75 * deadband_kw                   # the loads' AC steps cancel
    assert m["comfort_violation_deg_h"] < m0["comfort_violation_deg_h"] + 0.25


def test_dict_form_on_the_parallel_env_matches_the_array_form():
    penv = gridhvac_env.parallel_env(start_minute=700, episode_minutes=15)
    homes = penv.agent_metadata()
    a, b = CoordinatorAgent(homes), CoordinatorAgent(homes)
    obs, _ = penv.reset(seed=0)
    ids = penv.possible_agents
    for _ in range(15):
        acts = a.act(obs)
        assert [acts[i] for i in ids] == b.act_array(np.stack([obs[i] for i in ids])).tolist()
        obs, *_ = penv.step(acts)
