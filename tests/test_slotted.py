"""SlottedAgent: thermostat switches only at slot minutes, a seeded stochastic PV response."""

from __future__ import annotations

import numpy as np
import pytest

import gridhvac_env
from gridhvac_env import observation as ob
from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.agents.registry import make_agent
from gridhvac_env.agents.slotted import SlottedAgent
from gridhvac_env.constants import HORIZON_STEPS
from gridhvac_env.envs.gym import GridHVACEnv

H = HORIZON_STEPS


def _homes(n):
    return [HomeInfo(agent=f"s890_{i:02d}", load="S890", bus="890", archetype=i % 18, weight=1.0)
            for i in range(n)]


def _obs(t_in_c, ac_on, minute, pv_fraction=0.5, locked=None):
    t = np.asarray(t_in_c, dtype=float)
    n = t.size
    out = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
    ob.build_observations(out, t_in_c=t, comfort_low_c=np.full(H, 22.0), comfort_high_c=np.full(H, 24.0),
                          t_out_c=np.full(H, 30.0), pv_fraction=np.full(H, pv_fraction),
                          pv_signal=np.zeros(H), minute=minute, ac_on=np.asarray(ac_on, dtype=float),
                          locked=np.zeros(n) if locked is None else np.asarray(locked, dtype=float),
                          v_bus_pu=np.ones(n))
    return out


def test_thermostat_switches_wait_for_the_slot_minute():
    agent = SlottedAgent(_homes(2), slot_min=6, widen_c=0.1, pv_gain=0.0)
    hot_and_cold = ([24.2, 21.8], [0, 1])                    # both past the widened bounds
    for minute in (601, 602, 603, 604, 605):
        np.testing.assert_array_equal(agent.act_array(_obs(*hot_and_cold, minute)), [0, 1])
    np.testing.assert_array_equal(agent.act_array(_obs(*hot_and_cold, 606)), [1, 0])
    # inside the widened band nothing happens even at a slot
    np.testing.assert_array_equal(agent.act_array(_obs([24.05, 21.95], [0, 1], 612)), [0, 1])


def test_one_minute_slots_no_widening_no_pv_is_the_deadband():
    rng = np.random.default_rng(1)
    homes = _homes(60)
    agent, deadband = SlottedAgent(homes, slot_min=1, widen_c=0.0, pv_gain=0.0), DeadbandAgent(homes)
    for minute in range(600, 610):
        obs = _obs(rng.uniform(21, 25, 60), rng.integers(0, 2, 60), minute)
        np.testing.assert_array_equal(agent.act_array(obs), deadband.act_array(obs))


def test_pv_response_is_proportional_seeded_and_spares_locked_homes():
    n = 4000
    on_low = ([22.3] * n, [1] * n)                           # on, in the lower 30 % of the band
    agent = SlottedAgent(_homes(n), pv_gain=1.0)
    agent.reset(seed=3)
    agent.act_array(_obs(*on_low, 601, pv_fraction=0.6))
    off = 1 - agent.act_array(_obs(*on_low, 602, pv_fraction=0.4))      # PV fell by 0.2
    assert abs(off.mean() - 0.2) < 0.03                      # about gain x |change| of the homes
    again = SlottedAgent(_homes(n), pv_gain=1.0)
    again.reset(seed=3)
    again.act_array(_obs(*on_low, 601, pv_fraction=0.6))
    np.testing.assert_array_equal(1 - again.act_array(_obs(*on_low, 602, pv_fraction=0.4)), off)
    locked = SlottedAgent(_homes(n), pv_gain=1.0)
    locked.act_array(_obs(*on_low, 601, pv_fraction=0.6, locked=np.ones(n)))
    assert locked.act_array(_obs(*on_low, 602, pv_fraction=0.4, locked=np.ones(n))).all()
    # a PV rise turns nobody off; it turns on off-homes near their upper bound, not far ones
    rise = SlottedAgent(_homes(n), pv_gain=1.0)
    rise.act_array(_obs(*on_low, 601, pv_fraction=0.4))
    assert rise.act_array(_obs(*on_low, 602, pv_fraction=0.6)).all()
    near, far = SlottedAgent(_homes(n), pv_gain=1.0), SlottedAgent(_homes(n), pv_gain=1.0)
    for agent, t in ((near, 23.7), (far, 22.5)):
        agent.act_array(_obs([t] * n, [0] * n, 601, pv_fraction=0.4))
    assert abs(near.act_array(_obs([23.7] * n, [0] * n, 602, pv_fraction=0.6)).mean() - 0.2) < 0.03
    assert far.act_array(_obs([22.5] * n, [0] * n, 602, pv_fraction=0.6)).sum() == 0


def test_bad_parameters_are_rejected():
    for kwargs, match in (({"slot_min": 0}, "slot_min"), ({"slot_min": 2.5}, "slot_min"),
                          ({"widen_c": -0.1}, "widen_c"), ({"pv_gain": float("inf")}, "pv_gain"),
                          ({"pv_elig_frac": 1.5}, "pv_elig_frac")):
        with pytest.raises(ValueError, match=match):
            SlottedAgent(_homes(2), **kwargs)
    with pytest.raises(ValueError, match="observations must have shape"):
        SlottedAgent(_homes(2)).act_array(np.zeros((3, ob.OBS_DIM), dtype=np.float32))


@pytest.mark.parametrize("layout", ["paper", "individual"])
def test_afternoon_is_reproducible_and_ac_moves_between_slots_only_for_pv(layout):
    runs = []
    for _ in range(2):
        env = GridHVACEnv(layout=layout, start_minute=720, episode_minutes=90)
        agent = make_agent("slotted", env)
        agent.reset(seed=0)
        obs, _ = env.reset(seed=0)
        off_slot = []                                         # switches between slot minutes
        truncated = False
        while not truncated:
            minute = env.core.minute
            act = agent.act_array(obs)
            if minute % agent.slot_min:
                off_slot.append(int((act != (obs[:, ob.AC_ON] >= 0.5)).sum()))
            obs, _, _, truncated, _ = env.step(act)
        runs.append((env.metrics()["vfi_mean"], env.metrics()["tap_changes_total"], sum(off_slot)))
        agent_pv_off = SlottedAgent(env.agent_metadata(), pv_gain=0.0)
        env2 = GridHVACEnv(layout=layout, start_minute=720, episode_minutes=90)
        obs, _ = env2.reset(seed=0)
        quiet = 0
        for _ in range(90):
            minute = env2.core.minute
            act = agent_pv_off.act_array(obs)
            if minute % agent_pv_off.slot_min:
                quiet += int((act != (obs[:, ob.AC_ON] >= 0.5)).sum())
            obs, *_ = env2.step(act)
        assert quiet == 0                                     # without PV answers: slots only
    assert runs[0] == runs[1]


def test_dict_form_on_the_parallel_env_matches_the_array_form():
    penv = gridhvac_env.parallel_env(start_minute=700, episode_minutes=15)
    homes = penv.agent_metadata()
    a, b = SlottedAgent(homes), SlottedAgent(homes)
    a.reset(seed=2)
    b.reset(seed=2)
    obs, _ = penv.reset(seed=0)
    ids = penv.possible_agents
    for _ in range(15):
        acts = a.act(obs)
        assert [acts[i] for i in ids] == b.act_array(np.stack([obs[i] for i in ids])).tolist()
        obs, *_ = penv.step(acts)
