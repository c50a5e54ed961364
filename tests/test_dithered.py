"""DitheredAgent: the deadband rule with a seeded per-home 0..max minute delay on every switch."""

from __future__ import annotations

import numpy as np
import pytest

import gridhvac_env
from gridhvac_env import observation as ob
from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.agents.dithered import DitheredAgent
from gridhvac_env.agents.registry import make_agent
from gridhvac_env.constants import HORIZON_STEPS
from gridhvac_env.envs.gym import GridHVACEnv

H = HORIZON_STEPS


def _homes(n, load="S890"):
    return [HomeInfo(agent=f"{load.lower()}_{i:02d}", load=load, bus="890", archetype=i % 18, weight=1.0)
            for i in range(n)]


def _obs(t_in_c, ac_on, locked=None):
    """Observations of homes with band 22-24 °C at `t_in_c` (n,)."""
    t = np.asarray(t_in_c, dtype=float)
    n = t.size
    out = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
    ob.build_observations(out, t_in_c=t, comfort_low_c=np.full(H, 22.0), comfort_high_c=np.full(H, 24.0),
                          t_out_c=np.full(H, 30.0), pv_fraction=np.zeros(H), pv_signal=np.zeros(H),
                          minute=600, ac_on=np.asarray(ac_on, dtype=float),
                          locked=np.zeros(n) if locked is None else locked, v_bus_pu=np.ones(n))
    return out


def _minutes_until_switch_on(agent, n):
    """Feed hot, unlocked, off homes until each requests cooling; minutes waited per home."""
    waited = np.full(n, -1)
    obs = _obs(np.full(n, 24.5), np.zeros(n))
    for minute in range(10):
        act = agent.act_array(obs)
        newly = (act == 1) & (waited < 0)
        waited[newly] = minute
    return waited


def test_delays_are_whole_minutes_in_range_and_all_values_occur():
    agent = DitheredAgent(_homes(200), max_delay_min=3)
    agent.reset(seed=7)
    waited = _minutes_until_switch_on(agent, 200)
    assert ((waited >= 0) & (waited <= 3)).all()
    assert set(waited.tolist()) == {0, 1, 2, 3}
    drawn = np.concatenate(agent.delays_drawn_min)
    assert np.array_equal(np.sort(drawn), np.sort(waited))        # one delay per started switch


def test_zero_delay_is_the_deadband_thermostat():
    rng = np.random.default_rng(0)
    obs = _obs(rng.uniform(21, 25, 50), rng.integers(0, 2, 50))
    homes = _homes(50)
    np.testing.assert_array_equal(DitheredAgent(homes, max_delay_min=0).act_array(obs),
                                  DeadbandAgent(homes).act_array(obs))


def test_same_seed_same_delays_other_seed_other_delays():
    a, b, c = (DitheredAgent(_homes(100)) for _ in range(3))
    a.reset(seed=1)
    b.reset(seed=1)
    c.reset(seed=2)
    wa, wb, wc = (_minutes_until_switch_on(x, 100) for x in (a, b, c))
    np.testing.assert_array_equal(wa, wb)
    assert not np.array_equal(wa, wc)


def test_a_homes_delays_do_not_depend_on_the_other_homes():
    everyone = DitheredAgent(_homes(30))
    alone = DitheredAgent(_homes(30)[12:13])
    everyone.reset(seed=3)
    alone.reset(seed=3)
    assert _minutes_until_switch_on(everyone, 30)[12] == _minutes_until_switch_on(alone, 1)[0]


def test_a_pending_switch_is_requested_until_the_lockout_lets_it_through():
    agent = DitheredAgent(_homes(1), max_delay_min=0)
    hot_locked = _obs([24.5], [0], locked=np.ones(1))
    assert agent.act_array(hot_locked)[0] == 1        # requested (the env's lockout overrides it)
    assert agent.act_array(hot_locked)[0] == 1        # and requested again next minute


def test_bad_delay_is_rejected():
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="max_delay_min"):
            DitheredAgent(_homes(2), max_delay_min=bad)


def test_whole_day_is_reproducible_and_comfort_stays_sane():
    metrics = []
    for _ in range(2):
        env = GridHVACEnv(day="07-15")
        agent = make_agent("dithered", env)
        agent.reset(seed=0)
        obs, _ = env.reset(seed=0)
        truncated = False
        while not truncated:
            obs, _, _, truncated, _ = env.step(agent.act_array(obs))
        core = env.core
        hot = np.maximum(core.record.t_air_c - core.comfort_high_c, 0.0).sum(axis=0) / 60.0
        metrics.append((env.metrics()["vfi_mean"], env.metrics()["tap_changes_total"],
                        float(hot @ core.weight / core.weight.sum()),
                        float(core.record.t_air_c.max() - core.comfort_high_c.max())))
    assert metrics[0] == metrics[1]
    _, _, hot_deg_h, worst_c = metrics[0]
    assert 0.0 < hot_deg_h < 0.2          # °C·h above the band per home-day: small
    assert worst_c < 1.5                  # at most a few minutes of drift above the band


def test_parallel_env_dict_form_runs_and_matches_the_array_form():
    penv = gridhvac_env.parallel_env(start_minute=600, episode_minutes=20)
    homes = penv.agent_metadata()
    dict_agent, array_agent = DitheredAgent(homes), DitheredAgent(homes)
    dict_agent.reset(seed=5)
    array_agent.reset(seed=5)
    obs, _ = penv.reset(seed=0)
    ids = penv.possible_agents
    for _ in range(20):
        acts = dict_agent.act(obs)
        arr = array_agent.act_array(np.stack([obs[a] for a in ids]))
        assert [acts[a] for a in ids] == arr.tolist()
        obs, *_ = penv.step(acts)
