"""Every built-in reward on the batched env at B = 1 against the OpenDSS env: the rewards that do
not read a voltage (``load_step`` included) bit for bit, ``grid`` within the feeder tolerance of
tests/test_batched_env.py (1e-4 p.u. on the bus voltage). Quick tests on a 20-minute window with
the regulators moving; the whole day is slow-marked."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.constants import ANSI_HIGH_PU
from gridhvac_env.rewards import REWARDS, W_VOLTAGE, RewardInputs, load_step_inputs
from gridhvac_env.scenarios import batched_env_id, env_id

WINDOW = {"start_minute": 960, "episode_minutes": 20}          # 16:00: PV ramping, regulators moving
V_TOL_PU = 1e-4
VOLTAGE_REWARDS = ("grid",)
"""Built-in rewards that read the bus voltage (equal within W_VOLTAGE * V_TOL_PU / (ANSI - 1))."""


def _home_rewards(reward: str, seed: int, **window) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Both envs stepped with the deadband agent on the OpenDSS env's observations: every home's
    reward per step (T, n) of the batched env and of the OpenDSS env, and the OpenDSS env's taps."""
    batched = gym.make(batched_env_id("nosync"), dtype="float64", reward=reward, **window)
    reference = gym.make(env_id("nosync"), reward=reward, **window)
    core = reference.unwrapped.core
    agent = DeadbandAgent(reference.unwrapped.agent_metadata())
    batched.reset(seed=seed)
    o_r, _ = reference.reset(seed=seed)
    vec = batched.unwrapped.vec
    got, ref, done = [], [], False
    while not done:
        action = agent.act_array(o_r)
        _, r_b, _, done, _ = batched.step(action)
        o_r, r_r, _, _, info = reference.step(action)
        got.append(vec.core.rewards[0].copy())
        ref.append(core.rewards.copy())
        assert r_b == pytest.approx(r_r, abs=1e-2 if reward in VOLTAGE_REWARDS else 0.0)
    taps = info["metrics"]["tap_changes_total"]
    batched.close()
    reference.close()
    return np.array(got), np.array(ref), taps


def _assert_equal_within_the_feeder_tolerance(reward: str, got: np.ndarray, ref: np.ndarray) -> None:
    assert got.shape == ref.shape and np.isfinite(got).all()
    if reward in VOLTAGE_REWARDS:
        tol = W_VOLTAGE * V_TOL_PU / (ANSI_HIGH_PU - 1.0)
        assert np.abs(got - ref).max() <= tol
        assert not np.array_equal(got, ref)                   # the two feeders' voltages do differ
    else:
        assert np.array_equal(got, ref)


def test_every_built_in_reward_is_tested_here():
    assert set(REWARDS) == {"linear_comfort", "linear_comfort_pv_signal", "dpc_objective", "grid", "load_step"}


@pytest.mark.parametrize("reward", sorted(REWARDS))
def test_batched_env_runs_every_built_in_reward_equal_to_the_opendss_env(reward):
    got, ref, taps = _home_rewards(reward, seed=3, **WINDOW)
    assert taps > 0                                            # the regulators moved in the window
    _assert_equal_within_the_feeder_tolerance(reward, got, ref)


def test_load_step_reward_sees_switches_in_the_window():
    """The window is a real test of the load-step fields: homes switch, so the share is non-zero."""
    got, ref, _ = _home_rewards("load_step", seed=3, **WINDOW)
    plain, _, _ = _home_rewards("linear_comfort_pv_signal", seed=3, **WINDOW)
    assert not np.array_equal(got, plain)


def test_load_step_inputs_of_a_batch_are_each_rows_inputs():
    """The rule over (B, ...) arrays is the rule of each row (what the batched core relies on)."""
    rng = np.random.default_rng(0)
    b, n, loads = 3, 5, 2
    load_index = np.array([0, 1, 1, 0, 1])
    weight = rng.uniform(1, 3, n)
    args = (rng.normal(size=(b, loads)), rng.normal(size=(b, loads)), rng.normal(size=(b, loads)),
            rng.normal(size=(b, n)), weight, load_index, rng.normal(size=(b, n)))
    batch = load_step_inputs(*args)
    for i in range(b):
        row = load_step_inputs(*(a[i] if a.ndim == 2 else a for a in args))
        for x, y in zip(batch, row):
            assert np.array_equal(x[i], y)
    # unknown AC kW the minute before: this minute's AC kW times the previous AC state
    prev_on = np.array([1.0, 0.0, 1.0, 0.0, 0.0])
    _, ac_step, _, ac_kw = load_step_inputs(*args[:6], None, prev_on)
    assert np.array_equal(ac_step, ac_kw - ac_kw * prev_on)
    ri = RewardInputs(*(np.zeros((b, n)) for _ in range(8)), load_net_step_kw=batch[0], home_ac_step_kw=batch[1])
    assert REWARDS["load_step"](ri).shape == (b, n)


@pytest.mark.slow
@pytest.mark.parametrize("reward", sorted(REWARDS))
def test_a_whole_day_of_every_built_in_reward_matches_the_opendss_env(reward):
    got, ref, _ = _home_rewards(reward, seed=0)
    assert got.shape[0] == 1440
    _assert_equal_within_the_feeder_tolerance(reward, got, ref)
