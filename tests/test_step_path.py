"""The fast per-step path equals the definitions it replaces, bit for bit.

The env step evaluates the built-in rewards by :class:`~gridhvac_env.rewards.FormReward`
(no RewardInputs, the PV change precomputed per day), keeps the compressor lockout as a
count-down, sets OpenDSS from its retry record and writes the observation from (n,) constant
operands. Each must give exactly what the plain definitions give (signed zeros included:
the golden fixtures hash the bytes).
"""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env.envs.gym import GridHVACEnv
from gridhvac_env.homes.thermostat import CompressorLockout
from gridhvac_env.rewards import REWARD_FORMS, REWARDS, FormReward, RewardInputs
from gridhvac_env.sim import core as core_module

START, SHORT = 690, 12


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _random_inputs(rng: np.random.Generator, n: int) -> RewardInputs:
    """Reward inputs with the edge cases mixed in: no change of AC or PV, no violation,
    the bus exactly at 1 p.u., binary and fractional PV."""
    u = rng.integers(0, 2, n).astype(np.float64)
    u_prev = np.where(rng.random(n) < 0.5, u, 1.0 - u)
    pvf = rng.random(n)
    pvf_prev = np.where(rng.random(n) < 0.3, pvf, rng.random(n))
    pvs, pvs_prev = (rng.random(n) < 0.5).astype(np.float64), (rng.random(n) < 0.5).astype(np.float64)
    viol = np.where(rng.random(n) < 0.5, 0.0, rng.random(n) * 3.0)
    v = np.where(rng.random(n) < 0.2, 1.0, 0.94 + 0.12 * rng.random(n))
    return RewardInputs(u, u_prev, pvf, pvf_prev, pvs, pvs_prev, viol, v)


@pytest.mark.parametrize("name", sorted(n for n, fn in REWARDS.items() if fn in REWARD_FORMS))
def test_form_reward_is_the_reward_function_bit_for_bit(name):
    fn = REWARDS[name]
    form = REWARD_FORMS[fn]
    rng = np.random.default_rng(13)
    n = 257
    fast = FormReward(form, n)
    for _ in range(20):
        ri = _random_inputs(rng, n)
        now, before = ((ri.pv_signal, ri.pv_signal_prev) if form.pv == "signal"
                       else (ri.pv_fraction, ri.pv_fraction_prev))
        got = fast(ri.ac_on, ri.ac_on_prev, now - before, ri.comfort_violation_c, ri.v_bus_pu)
        assert _same_bits(got, fn(ri))
    assert set(REWARD_FORMS) <= set(REWARDS.values())          # forms only of built-ins


@pytest.mark.parametrize("name", sorted(REWARDS))
def test_env_rewards_equal_the_function_on_the_minutes_inputs(name):
    env = GridHVACEnv(start_minute=START, episode_minutes=SHORT, reward=name)
    env.reset(seed=3)
    core = env.core
    rng = np.random.default_rng(3)
    for _ in range(SHORT):
        _, reward, *_ = env.step(rng.integers(0, 2, env.n_agents))
        want = REWARDS[name](core.reward_inputs)               # the inputs of that minute
        assert _same_bits(core.rewards, want)
        assert reward == float(np.add.reduce(want)) / env.n_agents
    ri = core.reward_inputs
    m = core.minute - 1
    assert _same_bits(ri.pv_fraction, core.data.pv_fraction_home_major[:, m])
    assert _same_bits(ri.pv_signal_prev, core.data.pv_signal_home_major[:, m - 1])


def test_custom_reward_sees_the_same_inputs_as_the_built_in_path():
    seen = []

    def custom(ri: RewardInputs) -> np.ndarray:
        seen.append(tuple(np.array(x, copy=True) for x in (ri.ac_on, ri.ac_on_prev, ri.pv_fraction,
                                                           ri.pv_fraction_prev, ri.comfort_violation_c,
                                                           ri.v_bus_pu)))
        return REWARDS["linear_comfort"](ri)

    runs = {}
    for reward in ("linear_comfort", custom):
        env = GridHVACEnv(start_minute=START, episode_minutes=SHORT, reward=reward)
        env.reset(seed=5)
        rng = np.random.default_rng(5)
        out = []
        for _ in range(SHORT):
            env.step(rng.integers(0, 2, env.n_agents))
            ri = env.core.reward_inputs
            out.append((env.core.rewards.copy(), ri.ac_on.copy(), ri.ac_on_prev.copy()))
        runs[reward if isinstance(reward, str) else "custom"] = out
    assert len(seen) == SHORT + 1                              # + the shape check at reset
    for (r_a, u_a, p_a), (r_b, u_b, p_b), inputs in zip(runs["linear_comfort"], runs["custom"], seen[1:]):
        assert _same_bits(r_a, r_b) and _same_bits(u_a, u_b) and _same_bits(p_a, p_b)
        assert _same_bits(inputs[0], u_a) and _same_bits(inputs[1], p_a)


@pytest.mark.parametrize("times", [(5, 5), (3, 7), (0, 4)])
def test_lockout_count_down_equals_the_thermostat_rule(monkeypatch, times):
    """Symmetric (the default) and asymmetric minimum on/off times: applied states, overrides,
    minutes in state and the lockout flag as CompressorLockout.apply / .locked give them."""
    on_min, off_min = times
    monkeypatch.setattr(core_module, "CompressorLockout",
                        lambda: CompressorLockout(min_on_min=on_min, min_off_min=off_min))
    env = GridHVACEnv(start_minute=START, episode_minutes=40)
    env.reset(seed=1)
    core = env.core
    lk = core.lockout
    assert (lk.min_on_min, lk.min_off_min) == (on_min, off_min)
    rng = np.random.default_rng(on_min * 10 + off_min)
    n_over = 0
    for _ in range(40):
        requested = rng.random(env.n_agents) < 0.5
        want_applied, want_over, want_minutes = lk.apply(requested, core.ac_on, core.minutes_in_state)
        env.step(requested.astype(np.int64))
        assert np.array_equal(core.ac_on, want_applied)
        assert np.array_equal(core.overridden, want_over)
        assert np.array_equal(core.minutes_in_state, want_minutes)
        assert np.array_equal(core.locked(), lk.locked(core.ac_on, core.minutes_in_state))
        n_over += int(want_over.sum())
    assert n_over > 0 or on_min == off_min == 0


def test_record_rows_known_at_reset_and_the_observation_copy():
    env = GridHVACEnv(start_minute=START, episode_minutes=SHORT)
    obs0, _ = env.reset(seed=0)
    rec = env.core.record
    assert np.array_equal(rec.minute, np.arange(START, START + SHORT))
    assert (rec.capacitor_states == env.core.feeder.capacitor_states()).all()
    obs1, *_ = env.step(np.zeros(env.n_agents, dtype=np.int64))
    obs2, *_ = env.step(np.ones(env.n_agents, dtype=np.int64))
    assert not np.shares_memory(obs1, obs2) and not np.shares_memory(obs1, env.core.obs)
    assert not np.array_equal(obs1, obs2)
