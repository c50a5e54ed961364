"""pvlib PV power, the scenarios' PV timing (per system, per rooftop) and the 5-minute irradiance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gridhvac_env.exogenous import pv
from gridhvac_env.exogenous.forecast import NoisyForecast, perfect_forecast
from gridhvac_env.exogenous.weather import block_mean_weather, day_weather
from gridhvac_env.paths import feeder_dir
from gridhvac_env.scenarios import get_scenario


@pytest.fixture(scope="module")
def systems():
    t = pd.read_csv(feeder_dir("ieee34") / "pv_systems.csv", comment="#")
    loads = pd.read_csv(feeder_dir("ieee34") / "residential_loads.csv", comment="#").set_index("load")
    per_load = t.groupby("load")["pv"].transform("count")
    ratings = loads.loc[t["load"], "pv_kw"].to_numpy(float) / per_load.to_numpy()
    return ratings, get_scenario("nosync").pv_offsets(tuple(t["load"])), t


@pytest.fixture(scope="module")
def wx():
    return day_weather("07-15", seed=0)


def test_nosync_offsets_shift_the_three_systems_on_s844_and_s890(systems, wx):
    ratings, offsets, t = systems
    assert sorted(set(offsets.tolist())) == [0, 3, 6] and np.count_nonzero(offsets) == 4
    nosync = pv.pv_systems_kw(ratings, offsets, weather=wx)
    sync = pv.pv_systems_kw(ratings, get_scenario("sync").pv_offsets(tuple(t["load"])), weather=wx)
    assert nosync.shape == sync.shape == (1470, 18)
    j1, j2, j3 = (t.index[t["pv"] == f"PV_S890_{k}"][0] for k in (1, 2, 3))
    np.testing.assert_array_equal(nosync[3:, j2], nosync[:-3, j1])
    np.testing.assert_array_equal(nosync[6:, j3], nosync[:-6, j1])
    np.testing.assert_array_equal(sync[:, j1], sync[:, j2])
    assert not np.array_equal(nosync[:, j1], nosync[:, j2])
    np.testing.assert_array_equal(nosync[:, offsets == 0], sync[:, offsets == 0])


def test_pv_power_is_bounded_by_rating_and_follows_clouds(systems, wx):
    ratings, offsets, _ = systems
    p = pv.pv_systems_kw(ratings, 0 * offsets, weather=wx)
    assert np.all(p >= 0) and np.all(p <= ratings + 1e-9)
    assert p.max(axis=0) == pytest.approx(ratings, rel=0.25)        # near rating at noon
    frac = p[:, 0] / ratings[0]
    assert np.mean(np.abs(np.diff(frac[600:900])) > 0.1) > 0.02       # cloud ramps reach PV
    clear = day_weather("07-15", clouds=False)
    # PV energy per kW on a July day in Golden: a few kWh
    assert 3.0 < pv.pv_ac_per_kw(clear)[:1440].sum() / 60 < 9.0


def test_bad_pv_inputs_raise_value_error(systems, wx):
    ratings, offsets, _ = systems
    with pytest.raises(ValueError, match="integer minutes"):
        pv.pv_systems_kw(ratings, offsets + 0.5, weather=wx)
    with pytest.raises(ValueError, match="same length"):
        pv.pv_systems_kw(ratings[:3], offsets, weather=wx)
    with pytest.raises(ValueError, match=">= 0"):
        pv.pv_systems_kw(-ratings, offsets, weather=wx)
    with pytest.raises(ValueError, match="offset_min"):
        pv.pv_systems_kw(ratings, offsets - 7, weather=wx)


def test_forecasts_perfect_and_seeded_noisy():
    series = np.arange(100.0)
    np.testing.assert_array_equal(perfect_forecast(series, 10), series[10:40])
    with pytest.raises(ValueError):
        perfect_forecast(series, 80)
    truth = np.full((30, 2), 5.0)
    a = NoisyForecast(seed=1).pv_kw(truth, np.array([10.0, 10.0]))
    b = NoisyForecast(seed=1).pv_kw(truth, np.array([10.0, 10.0]))
    np.testing.assert_array_equal(a, b)
    assert np.all(a[0] == 5.0) and np.any(a[-1] != 5.0)             # lead 0 exact, later noisy
    temps = NoisyForecast(seed=2, sigma_t_out_c=1.0)
    errs = np.array([temps.t_out_c(np.zeros(30)) for _ in range(300)])
    assert errs[:, 1].std() < errs[:, -1].std()                      # error grows with lead


@pytest.mark.skipif(not (Path(__file__).resolve().parents[1].parent / "shared" / "data").is_dir(),
                    reason="../shared/data is absent")
def test_scenarios_run_on_measured_srrl_irradiance(systems):
    from gridhvac_env.exogenous.weather import day_weather_from_measured, read_tmy3_style

    shared = Path(__file__).resolve().parents[1].parent / "shared" / "data"
    data, _ = read_tmy3_style(shared / "srrl_bms_20120517_1min.csv", year=2012)
    ghi = np.r_[data["ghi"].to_numpy(float), np.zeros(30)]
    wx = day_weather_from_measured(ghi, "07-15")
    ratings, offsets, _ = systems
    p = pv.pv_systems_kw(ratings, offsets, weather=wx)
    assert p.shape == (1470, 18) and np.all(p <= ratings + 1e-9)
    # measured ramps show up in PV: GHI steps > 100 W/m² give PV steps
    assert np.sum(np.abs(np.diff(p[:, 0])) > 0.05 * ratings[0]) > 20


def test_measured_weather_rejects_short_series():
    from gridhvac_env.exogenous.weather import day_weather_from_measured

    with pytest.raises(ValueError, match="1440"):
        day_weather_from_measured(np.zeros(100))


@pytest.mark.parametrize("mode", ["hold", "linear"])
def test_block_mean_weather_averages_the_clear_sky_index_over_5_minutes(wx, mode):
    coarse = block_mean_weather(wx, 5, mode)
    clear = wx.ghi_clear_w_m2
    lit = clear > 0
    kc = np.where(lit, wx.ghi_w_m2 / np.where(lit, clear, 1.0), 0.0)
    kc5 = np.where(lit, coarse.ghi_w_m2 / np.where(lit, clear, 1.0), np.nan)
    day = slice(600, 900)                                   # 10:00-15:00: every minute lit
    blocks = kc[day].reshape(-1, 5)
    if mode == "hold":                                     # each block is its mean
        np.testing.assert_allclose(kc5[day].reshape(-1, 5), blocks.mean(axis=1, keepdims=True)
                                   .repeat(5, axis=1), rtol=1e-12)
    else:                                                  # block centres are the means
        np.testing.assert_allclose(kc5[day][2::5], blocks.mean(axis=1), rtol=1e-12)
        inner = np.diff(kc5[day], 2)[:: 5]                 # straight within a half block
        assert np.abs(inner).max() < 1e-12
    # the minute variability goes, the energy stays (within 1 %), the rest is unchanged
    assert np.abs(np.diff(kc5[day])).mean() < 0.75 * np.abs(np.diff(kc[day])).mean()   # 0.62 measured
    assert coarse.ghi_w_m2.sum() == pytest.approx(wx.ghi_w_m2.sum(), rel=0.01)
    assert np.array_equal(coarse.t_out_c, wx.t_out_c) and np.array_equal(coarse.ghi_clear_w_m2, clear)
    assert np.all(coarse.ghi_w_m2[~lit] == 0.0) and np.all(coarse.dni_w_m2 >= 0)
    with pytest.raises(ValueError, match="mode"):
        block_mean_weather(wx, 5, "cubic")
    with pytest.raises(ValueError, match="block_minutes"):
        block_mean_weather(wx, 0, "hold")


def test_spread_rooftops_sum_to_their_load_and_group_by_offset():
    rng = np.random.default_rng(0)
    t = 1470
    per_kw = np.clip(rng.random((t, 1)), 0, 1).repeat(3, axis=1)          # 3 loads, one sky
    home_load = np.array([0, 0, 0, 1, 1, 2])
    weight = np.array([1.0, 2.0, 1.0, 4.0, 4.0, 3.0])
    share = weight / np.bincount(home_load, weights=weight)[home_load]
    offsets = np.array([0, 3, 3, 6, 0, 2])
    group, home_group, load_frac = pv.spread_rooftops(per_kw, home_load, share, offsets)
    assert group.shape == (t, 4)                                  # offsets 0, 2, 3, 6
    assert home_group[1] == home_group[2] and home_group[0] == home_group[4]
    for i in range(6):                                            # each rooftop: its own delay
        np.testing.assert_array_equal(group[:, home_group[i]], pv.shift_minutes(per_kw[:, 0], offsets[i]))
    want = np.zeros((t, 3))
    for i in range(6):                                            # the load = sum of rooftops
        want[:, home_load[i]] += share[i] * pv.shift_minutes(per_kw[:, home_load[i]], offsets[i])
    np.testing.assert_allclose(load_frac, want, rtol=1e-12, atol=1e-15)
    # no offsets at all: every rooftop and load is the sky itself
    g0, hg0, lf0 = pv.spread_rooftops(per_kw, home_load, share, np.zeros(6, int))
    assert g0.shape == (t, 1) and not hg0.any()
    np.testing.assert_allclose(lf0, per_kw, rtol=1e-12)
