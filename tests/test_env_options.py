"""The paper's data options as env kwargs: what each changes, and that it is recorded."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gridhvac_env
from gridhvac_env import observation as ob
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.envs.gym import GridHVACEnv
from gridhvac_env.exogenous.pv import pv_ac_per_kw, shift_minutes
from gridhvac_env.exogenous.weather import block_mean_weather, day_weather
from gridhvac_env.grid.feeder import Feeder
from gridhvac_env.scenarios import PV_RESOLUTIONS, PV_TIMINGS, env_id

NOON, WINDOW = 660, 90
DEFAULT_OPTIONS = {"pv_resolution": "1min", "load_sizing": "instances",
                   "regulator_delay_s": {"RG10": 15.0, "RG11": 30.0}, "pv_timing": "paper",
                   "pv_spread_max_min": None}


def _run(env, seed: int = 0, agent: str = "ones"):
    obs, _ = env.reset(seed=seed)
    n = env.unwrapped.n_agents
    deadband = DeadbandAgent(env.unwrapped.agent_metadata())
    done = False
    while not done:
        action = deadband.act_array(obs) if agent == "deadband" else np.ones(n, dtype=np.int64)
        obs, _, _, done, info = env.step(action)
    return info["metrics"], env.unwrapped.core


def test_default_data_options_are_recorded_in_metrics():
    m, core = _run(gym.make(env_id(), start_minute=NOON, episode_minutes=3))
    assert m["data_options"] == DEFAULT_OPTIONS == core.data_options
    spread = gym.make(env_id("spread"), episode_minutes=2).unwrapped
    assert spread.data_options()["pv_timing"] == "spread"
    assert spread.data_options()["pv_spread_max_min"] == 6


# --- pv_resolution -----------------------------------------------------------------------
@pytest.mark.parametrize("resolution", [r for r in PV_RESOLUTIONS if r != "1min"])
def test_pv_resolution_drives_pv_and_the_homes_with_the_5_minute_sky(resolution):
    env = gym.make(env_id(), start_minute=NOON, episode_minutes=WINDOW, pv_resolution=resolution)
    m, core = _run(env)
    base_m, base = _run(gym.make(env_id(), start_minute=NOON, episode_minutes=WINDOW))
    assert m["data_options"]["pv_resolution"] == resolution
    coarse = block_mean_weather(day_weather("07-15", seed=0), *PV_RESOLUTIONS[resolution])
    assert np.array_equal(core.data.ghi_w_m2, coarse.ghi_w_m2)        # the homes' solar gains too
    assert not np.array_equal(core.data.pv_kw, base.data.pv_kw)
    # PV per kW follows the coarse sky: minute-to-minute PV steps shrink
    steps = np.abs(np.diff(core.data.pv_kw[600:900, 0])).mean()
    assert steps < 0.75 * np.abs(np.diff(base.data.pv_kw[600:900, 0])).mean()
    assert m != base_m                                                # and the feeder sees it


# --- pv_timing="spread" ------------------------------------------------------------------
def test_spread_rooftops_each_see_their_own_delay_and_sum_to_the_load():
    env = gym.make(env_id("spread"), start_minute=NOON, episode_minutes=5).unwrapped
    core = env.core
    env.reset(seed=0)
    off = core.home_pv_offset_min
    assert off.min() == 0 and off.max() == 6 and len(np.unique(off)) == 7
    sky = pv_ac_per_kw(day_weather("07-15", seed=0))[:1470]          # PV per kW, no delay
    d = core.data
    for i in range(core.n_homes):                                     # each rooftop: own offset
        np.testing.assert_allclose(d.pv_fraction_home_major[i], shift_minutes(sky, off[i]),
                                   rtol=1e-12, atol=1e-15)
    # the load's PV (what OpenDSS receives, per PV system) is the sum of its rooftops
    t = core.tables
    rated_load = np.bincount(t.pv_load_index, weights=t.pv_kw_rated)
    load_kw = np.zeros((1470, core.n_loads))
    np.add.at(load_kw.T, t.pv_load_index, d.pv_kw.T)
    share = core.weight / np.bincount(core.load_index, weights=core.weight)[core.load_index]
    rooftops = np.zeros_like(load_kw)
    np.add.at(rooftops.T, core.load_index, (d.pv_fraction_home_major * share[:, None]))
    np.testing.assert_allclose(load_kw, rooftops * rated_load, rtol=1e-10, atol=1e-9)
    assert d.obs_exogenous.shape[1] == 7                              # one block row per offset
    # observations and reward inputs are each home's own
    obs, *_ = env.step(np.zeros(core.n_homes, dtype=np.int64))
    m = core.minute
    np.testing.assert_array_equal(obs[:, ob.PV_FRACTION],
                                  np.clip(d.pv_fraction_home_major[:, m:m + ob.HORIZON_STEPS], 0, 1)
                                  .astype(np.float32))
    np.testing.assert_array_equal(obs[:, ob.PV_SIGNAL], d.pv_signal_home_major[:, m:m + ob.HORIZON_STEPS])
    np.testing.assert_array_equal(core.reward_inputs.pv_fraction, d.pv_fraction_home_major[:, m - 1])
    assert len({tuple(r) for r in obs[:, ob.PV_FRACTION]}) > 1        # homes differ at noon


def test_spread_offsets_are_seeded_by_the_home_seed_and_bounded_by_the_kwarg():
    def offsets(**kw):
        return GridHVACEnv(episode_minutes=2, pv_timing="spread", **kw).core.home_pv_offset_min

    assert np.array_equal(offsets(), offsets())
    assert not np.array_equal(offsets(), offsets(home_seed=1))
    wide = offsets(pv_spread_max_min=20)
    assert wide.max() <= 20 and wide.max() > 6
    assert not offsets(pv_spread_max_min=0).any()


def test_spread_with_no_offsets_is_the_sync_sky_and_spread_paper_timing_is_sync():
    sync = GridHVACEnv(scenario="sync", episode_minutes=2).core
    zero = GridHVACEnv(scenario="spread", pv_spread_max_min=0, episode_minutes=2).core
    paper = GridHVACEnv(scenario="spread", pv_timing="paper", episode_minutes=2).core
    for core in (sync, zero, paper):
        core.reset(np.random.default_rng(0), "07-15")
    np.testing.assert_allclose(zero.data.pv_kw, sync.data.pv_kw, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(zero.data.pv_fraction_home_major, sync.data.pv_fraction_home_major,
                               rtol=1e-12, atol=1e-12)
    assert np.array_equal(paper.data.pv_kw, sync.data.pv_kw)
    assert paper.data_options["pv_timing"] == "paper"


def test_spread_runs_with_noisy_forecasts_exact_at_lead_0():
    env = gym.make(env_id("spread"), start_minute=NOON, episode_minutes=3, forecast="noisy")
    obs, _ = env.reset(seed=1)
    core = env.unwrapped.core
    m = core.minute
    truth = core.data.pv_fraction_home_major[:, m:m + ob.HORIZON_STEPS]
    np.testing.assert_array_equal(obs[:, ob.PV_FRACTION.start], truth[:, 0].astype(np.float32))
    assert not np.array_equal(obs[:, ob.PV_FRACTION], truth.astype(np.float32))
    assert env.observation_space.contains(obs)


# --- regulator_delay_s -------------------------------------------------------------------
def test_regulator_delay_is_set_in_opendss_per_bank():
    feeder = Feeder(regulator_delay_s={"RG11": 90.0})
    assert feeder.regulator_delay_s == {"RG10": 15.0, "RG11": 90.0}
    regs = feeder._circuit.RegControls  # noqa: SLF001 - read back from OpenDSS itself
    got = {}
    for element in feeder.regulator_elements:
        regs.Name = element
        got[element] = regs.Delay
    assert sorted(got.values()) == [15.0, 15.0, 15.0, 90.0, 90.0, 90.0]
    assert Feeder().regulator_delay_s == {"RG10": 15.0, "RG11": 30.0}
    with pytest.raises(ValueError, match=r"regulator_delay_s names unknown regulator bank\(s\) \['REG1A'\]; valid: RG10, RG11"):
        Feeder(regulator_delay_s={"REG1A": 1.0})


def test_regulator_delay_acts_in_whole_minutes_of_the_one_minute_step():
    """0 s moves a tap in the minute the voltage leaves the band; (0, 60] s in the next
    minute (the tables' 15 / 30 s act alike); more than 60 s later still."""
    def taps(delays):
        _, core = _run(gym.make(env_id(), start_minute=NOON, episode_minutes=WINDOW,
                                regulator_delay_s=delays))
        return core.record.tap_positions[:core.steps_done + 1]

    default = taps(None)
    assert np.array_equal(taps({"RG10": 45.0, "RG11": 60.0}), default)
    assert not np.array_equal(taps({"RG10": 0.0, "RG11": 0.0}), default)
    assert not np.array_equal(taps({"RG10": 120.0, "RG11": 120.0}), default)


def test_regulator_delay_is_recorded():
    m, _ = _run(gym.make(env_id(), start_minute=NOON, episode_minutes=3,
                         regulator_delay_s={"RG10": 0}))
    assert m["data_options"]["regulator_delay_s"] == {"RG10": 0.0, "RG11": 30.0}


# --- every value runs a whole day ---------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("kwargs", [{"pv_resolution": r} for r in PV_RESOLUTIONS]
                         + [{"pv_timing": t} for t in PV_TIMINGS]
                         + [{"load_sizing": "table_iv"}, {"regulator_delay_s": {"RG10": 0, "RG11": 0}}],
                         ids=str)
@pytest.mark.parametrize("layout", ["paper", "individual"])
def test_every_data_option_value_runs_a_deadband_day(kwargs, layout):
    m, core = _run(gym.make(env_id(layout=layout), **kwargs), agent="deadband")
    assert m["steps"] == 1440 and core.done
    for key, value in kwargs.items():
        got = m["data_options"][key]
        assert got == value or (key == "regulator_delay_s" and got == {"RG10": 0.0, "RG11": 0.0})
    assert m["tap_changes_total"] > 0 and np.isfinite(m["vfi_mean"])


def test_parallel_env_takes_the_data_options_too():
    penv = gridhvac_env.parallel_env(scenario="spread", start_minute=NOON, episode_minutes=2,
                                     pv_resolution="5min-linear")
    penv.reset(seed=0)
    assert penv.data_options()["pv_resolution"] == "5min-linear"
    assert penv.data_options()["pv_timing"] == "spread"
