"""Deadband thermostat and compressor lockout."""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env.homes import HomeThermalModel, archetype_params
from gridhvac_env.homes.thermostat import (
    MIN_OFF_MIN,
    MIN_ON_MIN,
    CompressorLockout,
    deadband_request,
    random_setpoint_schedule,
)


def test_deadband_request_has_hysteresis():
    low, high = np.full(4, 23.0), np.full(4, 25.0)
    t = np.array([25.1, 22.9, 24.0, 24.0])
    on = np.array([False, True, True, False])
    np.testing.assert_array_equal(deadband_request(t, low, high, on), [True, False, True, False])


def test_lockout_holds_state_for_the_minimum_time():
    lock = CompressorLockout(min_on_min=5, min_off_min=3)
    on = np.array([False])
    minutes = np.array([100])
    states = []
    for _ in range(30):
        on, _, minutes = lock.apply(~on, on, minutes)   # ask to flip every minute
        states.append(bool(on[0]))
    runs = np.diff(np.flatnonzero(np.diff(np.r_[-1, np.array(states, int), -1]) != 0))
    assert list(runs[:-1]) == [5, 3, 5, 3, 5, 3, 5][: len(runs) - 1]
    applied, overridden, _ = lock.apply(np.array([False]), np.array([True]), np.array([2]))
    assert overridden[0] and applied[0]


def test_thermostat_cycles_within_its_deadband_and_honours_lockout():
    params = archetype_params(np.arange(18))
    model = HomeThermalModel(params)
    lock = CompressorLockout()
    low, high = np.full(18, 23.5), np.full(18, 25.0)
    ta = np.full(18, 24.0)
    tm = ta.copy()
    on = np.zeros(18, bool)
    minutes = np.full(18, 100)
    hist_t, hist_on = [], []
    for _ in range(6 * 60):
        on, _, minutes = lock.apply(deadband_request(ta, low, high, on), on, minutes)
        hist_on.append(on.copy())
        ta, tm, _ = model.step(ta, tm, on, 33.0, 800.0, 600.0)
        hist_t.append(ta.copy())
    t = np.array(hist_t)[60:]
    ons = np.array(hist_on)
    assert np.all(t > low - 0.6) and np.all(t < high + 0.6)
    for i in range(18):
        edges = np.flatnonzero(np.diff(ons[:, i].astype(int)) != 0)
        assert len(edges) >= 6                           # it cycles
        runs = np.diff(edges)
        assert np.all(runs[ons[edges[:-1] + 1, i]] >= MIN_ON_MIN)
        assert np.all(runs[~ons[edges[:-1] + 1, i]] >= MIN_OFF_MIN)


def test_random_setpoint_schedule_ranges_and_seed():
    sp, db = random_setpoint_schedule(5, 1440, np.random.default_rng(1))
    sp2, _ = random_setpoint_schedule(5, 1440, np.random.default_rng(1))
    np.testing.assert_array_equal(sp, sp2)
    assert sp.shape == (1440, 5) and np.all((sp >= 22) & (sp <= 28)) and np.all((db >= 1) & (db <= 3))
    changes = (np.diff(sp, axis=0) != 0).sum(axis=0)
    assert np.all((changes >= 5) & (changes <= 12))      # 2-4 hour holds over a day


def test_lockout_rejects_negative_times():
    with pytest.raises(ValueError):
        CompressorLockout(min_on_min=-1)
