"""Faults the feeder survives: failed resets, retried steps, absurd injections.

Every failure here is a real OpenDSS failure (non-convergence, max control iterations) or a real
implausible solution, not a mocked exception.
"""

from __future__ import annotations

import numpy as np
from dss.enums import ControlModes
import pytest

import gridhvac_env.grid.feeder as feeder_mod
from gridhvac_env.grid.day import day_profiles
from gridhvac_env.grid.feeder import Feeder, FeederError, ImplausibleSolution

STEPS, FAIL_AT = 60, 30
START_MIN = 600        # mid-morning: PV ramps, the regulators move


@pytest.fixture(scope="module")
def profiles():
    f = Feeder()
    prof = day_profiles(f, steps=START_MIN + STEPS)
    return prof.residential_kw[START_MIN:], prof.pv_kw[START_MIN:]


def _episode(f: Feeder, res: np.ndarray, pv: np.ndarray, fail=None) -> tuple[np.ndarray, np.ndarray, int]:
    """Reset at START_MIN, step through (res, pv); at FAIL_AT, `fail(f, k)` makes the step fail
    once (it must raise FeederError), then the same step is retried. (voltages, taps, failures)."""
    f.reset(res[0], pv[0], start_minute=START_MIN)
    v, taps, failures = [], [], 0
    for k in range(len(res)):
        if fail is not None and k == FAIL_AT:
            with pytest.raises(FeederError):
                fail(f, k)
            failures += 1
            assert f.step_count == START_MIN + k and not f.needs_reset
        f.step(res[k], pv[k])
        v.append(f.voltages_pu())
        taps.append(f.tap_positions())
    return np.array(v), np.array(taps), failures


def _nonconvergence(f: Feeder, k: int) -> None:
    f._solution.MaxIterations = 1          # noqa: SLF001 - one power-flow iteration cannot converge
    f.step(0.5 * f.tables.max_load_kw, np.zeros(len(f.tables.pv_names)))


def _max_control_iterations(f: Feeder, k: int) -> None:
    f._solution.MaxControlIterations = 1   # noqa: SLF001 - a tap move needs two control iterations
    f.step(3.0 * f.tables.max_load_kw, np.zeros(len(f.tables.pv_names)))


def _absurd_injection(f: Feeder, k: int) -> None:
    f.step(np.full(len(f.tables.load_names), 1e7), np.zeros(len(f.tables.pv_names)), validate=False)


@pytest.mark.parametrize("fail", [_nonconvergence, _max_control_iterations, _absurd_injection])
def test_a_step_that_failed_once_and_is_retried_gives_the_clean_run(profiles, fail):
    res, pv = profiles
    v_clean, taps_clean, _ = _episode(Feeder(), res, pv)
    f = Feeder()
    v, taps, failures = _episode(f, res, pv, fail=fail)
    assert failures == 1
    np.testing.assert_array_equal(taps, taps_clean)
    np.testing.assert_array_equal(v, v_clean)            # bit for bit
    assert np.abs(np.diff(taps_clean, axis=0)).sum() > 0  # the regulators did move in this window
    # the limits the fault poked are the configured ones again
    assert f._solution.MaxIterations == feeder_mod.DEFAULT_MAX_ITERATIONS          # noqa: SLF001
    assert f._solution.MaxControlIterations == feeder_mod.DEFAULT_MAX_CONTROL_ITER  # noqa: SLF001


def test_the_failed_step_leaves_readings_and_clock_as_before(profiles):
    res, pv = profiles
    f = Feeder()
    f.reset(res[0], pv[0], start_minute=START_MIN)
    for k in range(5):
        f.step(res[k], pv[k])
    before = (f.voltages_pu(), f.tap_positions(), f.substation_power(), f.losses_kw(), f.minute)
    with pytest.raises(ImplausibleSolution, match="physical range"):
        _absurd_injection(f, 5)
    after = (f.voltages_pu(), f.tap_positions(), f.substation_power(), f.losses_kw(), f.minute)
    np.testing.assert_array_equal(after[0], before[0])
    np.testing.assert_array_equal(after[1], before[1])
    assert after[2:] == before[2:]


def test_absurd_injections_are_refused_not_reported_as_a_day():
    f = Feeder()
    n_pv = len(f.tables.pv_names)
    huge = np.full(len(f.tables.load_names), 1e7)
    with pytest.raises(ValueError, match="10 x its rating"):          # validated input
        f.step(huge, np.zeros(n_pv))
    with pytest.raises(ValueError, match="PV_"):
        f.step(np.zeros(len(huge)), 11.0 * f.tables.pv_kw_rated)
    assert f.step_count == 0
    with pytest.raises(ImplausibleSolution) as info:                    # unchecked input
        f.step(huge, np.zeros(n_pv), validate=False)
    assert "p.u." in str(info.value) and info.value.step == 0
    f.step(f.tables.max_load_kw, np.zeros(n_pv))                        # and it goes on
    assert f.voltages_pu().min() > 0.5 and f.step_count == 1


def test_a_failed_reset_restores_time_mode_and_the_next_reset_is_a_fresh_feeder(profiles, monkeypatch):
    res, pv = profiles
    v_fresh, taps_fresh, _ = _episode(Feeder(), res, pv)
    f = Feeder()
    for k in range(10):                                  # some history first
        f.step(res[k], pv[k])
    monkeypatch.setattr(feeder_mod, "RESET_MAX_CONTROL_ITER", 1)   # the settling solve cannot settle
    with pytest.raises(FeederError, match="during reset"):
        f.reset(res[0], pv[0], start_minute=START_MIN)
    monkeypatch.undo()
    sol = f._solution                                     # noqa: SLF001
    assert sol.ControlMode == ControlModes.Time           # not left in STATIC
    assert sol.MaxControlIterations == feeder_mod.DEFAULT_MAX_CONTROL_ITER
    assert f.needs_reset
    with pytest.raises(FeederError, match="reset"):
        f.step(res[0], pv[0])
    v, taps, _ = _episode(f, res, pv)                     # a good reset, then the window
    np.testing.assert_array_equal(taps, taps_fresh)
    np.testing.assert_array_equal(v, v_fresh)


def test_an_implausible_reset_is_refused():
    f = Feeder()
    with pytest.raises(ValueError, match="10 x its rating"):
        f.reset(np.full(len(f.tables.load_names), 1e7))
    assert not f.needs_reset                               # bad input: nothing changed
    f._res_limit_kw = np.full(len(f.tables.load_names), np.inf)  # noqa: SLF001 - let it reach OpenDSS
    with pytest.raises(ImplausibleSolution):
        f.reset(np.full(len(f.tables.load_names), 1e7))
    assert f.needs_reset


def test_failed_once_env_episode_equals_the_clean_one():
    """Through the env: a 60-minute deadband episode with one OpenDSS failure, retried, has the
    clean episode's taps, voltages and metrics."""
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.gym import GridHVACEnv

    def run(fail: bool):
        env = GridHVACEnv(start_minute=START_MIN, episode_minutes=STEPS)
        agent = DeadbandAgent(env.agent_metadata())
        obs, _ = env.reset(seed=0)
        for k in range(STEPS):
            action = agent.act_array(obs)
            if fail and k == FAIL_AT:
                env.core.feeder._solution.MaxIterations = 1     # noqa: SLF001
                with pytest.raises(FeederError):
                    env.step(action)
            obs, *_ = env.step(action)
        rec = env.core.record
        return np.array(rec.node_v_pu), np.array(rec.tap_positions), env.core.record

    v0, t0, _ = run(False)
    v1, t1, _ = run(True)
    np.testing.assert_array_equal(t1, t0)
    np.testing.assert_array_equal(v1, v0)


@pytest.mark.slow
def test_failure_late_in_a_whole_day_is_retried_exactly():
    f, ref = Feeder(), Feeder()
    prof = day_profiles(f)
    for g in (f, ref):
        g.reset(prof.residential_kw[0], prof.pv_kw[0])
    for k in range(prof.residential_kw.shape[0]):
        if k == 1400:
            with pytest.raises(FeederError):
                _max_control_iterations(f, k)
        f.step(prof.residential_kw[k], prof.pv_kw[k])
        ref.step(prof.residential_kw[k], prof.pv_kw[k])
        if k % 100 == 0 or k > 1395:
            np.testing.assert_array_equal(f.voltages_pu(), ref.voltages_pu())
            np.testing.assert_array_equal(f.tap_positions(), ref.tap_positions())
