"""The minute's rules (gridhvac_env.sim.minute) on (n,) and (B, n) arrays: the lockout equals
CompressorLockout's rule and the observation columns equal observation.py's normalizations."""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env import observation as ob
from gridhvac_env.homes.thermostat import CompressorLockout
from gridhvac_env.sim import minute as mn


@pytest.mark.parametrize("shape", [(7,), (3, 5)])
@pytest.mark.parametrize("on_off", [(5, 5), (3, 6)])
def test_lockout_follows_compressor_lockout_rule(shape, on_off):
    rng = np.random.default_rng(4)
    rule = CompressorLockout(min_on_min=on_off[0], min_off_min=on_off[1])
    state = mn.lockout_state(rule, shape)
    ac_on = rng.random(shape) < 0.5
    minutes = np.full(shape, 10**6, dtype=np.int64)
    mn.reset_lockout(state, ac_on)
    for _ in range(40):
        mn.refresh_locked(state)
        assert np.array_equal(state.locked, rule.locked(ac_on, minutes))
        requested = rng.random(shape) < 0.5
        want_applied, want_over, want_minutes = rule.apply(requested, ac_on, minutes)
        applied, overridden, switched = mn.apply_lockout(state, requested, ac_on)
        mn.advance_lockout(state, applied, switched)
        assert np.array_equal(applied, want_applied) and np.array_equal(overridden, want_over)
        assert np.array_equal(mn.minutes_in_state(state, applied), want_minutes)
        ac_on, minutes = applied, want_minutes


def test_observation_writer_matches_build_observations():
    rng = np.random.default_rng(5)
    b, n = 2, 4
    t_in, v, ac, lk = rng.uniform(-5, 60, (b, n)), rng.uniform(0.85, 1.15, (b, n)), rng.random((b, n)) < 0.5, \
        rng.random((b, n)) < 0.5
    low, high = rng.uniform(20, 24, (b, n)), rng.uniform(24, 28, (b, n))
    exo = rng.random((n, 91)).astype(np.float32)
    out = np.zeros((b, n, ob.OBS_DIM), np.float32)
    mn.ObservationWriter.write_static(out, low, high)
    mn.ObservationWriter((b, n)).write(out, t_in, v, ac, lk, exo)
    for i in range(b):
        want = np.zeros((n, ob.OBS_DIM), np.float32)
        ob.build_observations(want, t_in_c=t_in[i], comfort_low_c=low[i][:, None].repeat(ob.H, 1),
                              comfort_high_c=high[i][:, None].repeat(ob.H, 1), t_out_c=np.zeros(ob.H),
                              pv_fraction=np.zeros(ob.H), pv_signal=np.zeros(ob.H), minute=0, ac_on=ac[i],
                              locked=lk[i], v_bus_pu=v[i])
        want[:, ob.T_OUT.start:ob.TIME_OF_DAY + 1] = exo
        assert np.array_equal(out[i], want)


def test_rewards_of_repeats_a_scalar_and_check_refuses_a_wrong_shape():
    ri = object()
    assert np.array_equal(mn.rewards_of(lambda _: 2.0, ri, (2, 3)), np.full((2, 3), 2.0))
    with pytest.raises(ValueError, match="returned shape"):
        mn.check_reward_fn(lambda _: np.zeros(4), ri, (3,), "expected (3,)")
