"""The feeder's plausibility band (`V_PHYSICAL_PU`): an overload the feeder cannot carry is
refused even when OpenDSS converges on it, and every state an on/off action reaches passes."""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env.grid.feeder import V_PHYSICAL_PU, Feeder, ImplausibleSolution


@pytest.mark.parametrize("factor, solves_at", [(3.0, "0.533"), (2.0, "0.622")])
def test_an_overload_of_every_load_is_refused_and_the_feeder_goes_on(factor, solves_at):
    f = Feeder()
    n_pv = len(f.tables.pv_names)
    with pytest.raises(ImplausibleSolution, match=rf"at {solves_at}\d p\.u\."):
        f.step(factor * f.tables.max_load_kw, np.zeros(n_pv))     # within the 10x input check
    assert f.step_count == 0
    f.step(f.tables.max_load_kw, np.zeros(n_pv))                   # Table IV max load: plausible
    v = f.voltages_pu()
    assert V_PHYSICAL_PU[0] < v.min() < 0.8 and f.step_count == 1


def test_the_band_keeps_a_margin_around_the_measured_extremes():
    lo, hi = V_PHYSICAL_PU
    assert 0.533 < lo <= 0.7216 - 0.05 and 1.2239 + 0.05 <= hi     # the docstring's measurements
    assert lo < 0.917 and hi > 1.058                                 # outside ANSI C84.1 range B


def test_every_ac_on_all_day_with_held_regulators_stays_in_the_band():
    """The lowest state measured (docstring): IEEE 34 Sync, every AC on from 10:00 with the
    regulators held by a one-day delay (two hours of it here)."""
    import gymnasium as gym

    import gridhvac_env  # noqa: F401

    env = gym.make("GridHVAC-Sync-v1", day="07-15", start_minute=600, episode_minutes=120,
                   regulator_delay_s={"RG10": 86400.0, "RG11": 86400.0})
    try:
        base = env.unwrapped
        env.reset(seed=0)
        lo = np.inf
        for _ in range(120):
            env.step(np.ones(base.n_agents, dtype=np.int64))
            lo = min(lo, base.core.feeder.voltages_pu().min())
    finally:
        env.close()
    assert V_PHYSICAL_PU[0] + 0.05 < lo < 0.75
