"""pvlib PV power and the sync / nosync scenario profiles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gridhvac_env import pv
from gridhvac_env.forecast import NoisyForecast, perfect_forecast
from gridhvac_env.paths import feeder_dir
from gridhvac_env.weather import day_weather


@pytest.fixture(scope="module")
def systems():
    t = pd.read_csv(feeder_dir("ieee34") / "pv_systems.csv", comment="#")
    loads = pd.read_csv(feeder_dir("ieee34") / "residential_loads.csv", comment="#").set_index("load")
    per_load = t.groupby("load")["pv"].transform("count")
    ratings = loads.loc[t["load"], "pv_kw"].to_numpy(float) / per_load.to_numpy()
    return ratings, t["nosync_offset_min"].to_numpy(int), t


@pytest.fixture(scope="module")
def wx():
    return day_weather("07-15", seed=0)


def test_nosync_offsets_shift_the_three_systems_on_s844_and_s890(systems, wx):
    ratings, offsets, t = systems
    nosync = pv.scenario_pv_kw("nosync", ratings, offsets, weather=wx)
    sync = pv.scenario_pv_kw("sync", ratings, offsets, weather=wx)
    assert nosync.shape == sync.shape == (1470, 18)
    j1, j2, j3 = (t.index[t["pv"] == f"PV_S890_{k}"][0] for k in (1, 2, 3))
    np.testing.assert_array_equal(nosync[3:, j2], nosync[:-3, j1])
    np.testing.assert_array_equal(nosync[6:, j3], nosync[:-6, j1])
    np.testing.assert_array_equal(sync[:, j1], sync[:, j2])
    assert not np.array_equal(nosync[:, j1], nosync[:, j2])
    np.testing.assert_array_equal(nosync[:, offsets == 0], sync[:, offsets == 0])


def test_pv_power_is_bounded_by_rating_and_follows_clouds(systems, wx):
    ratings, offsets, _ = systems
    p = pv.scenario_pv_kw("sync", ratings, offsets, weather=wx)
    assert np.all(p >= 0) and np.all(p <= ratings + 1e-9)
    assert p.max(axis=0) == pytest.approx(ratings, rel=0.25)        # near rating at noon
    frac = p[:, 0] / ratings[0]
    assert np.mean(np.abs(np.diff(frac[600:900])) > 0.1) > 0.02       # cloud ramps reach PV
    clear = day_weather("07-15", clouds=False)
    # PV energy per kW on a July day in Golden: a few kWh
    assert 3.0 < pv.pv_ac_per_kw(clear)[:1440].sum() / 60 < 9.0


def test_bad_pv_inputs_raise_value_error(systems, wx):
    ratings, offsets, _ = systems
    with pytest.raises(ValueError, match="scenario"):
        pv.scenario_pv_kw("offset", ratings, offsets, weather=wx)
    with pytest.raises(ValueError, match="same length"):
        pv.scenario_pv_kw("sync", ratings[:3], offsets, weather=wx)
    with pytest.raises(ValueError, match=">= 0"):
        pv.scenario_pv_kw("sync", -ratings, offsets, weather=wx)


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
    from gridhvac_env.weather import day_weather_from_measured, read_tmy3_style

    shared = Path(__file__).resolve().parents[1].parent / "shared" / "data"
    data, _ = read_tmy3_style(shared / "srrl_bms_20120517_1min.csv", year=2012)
    ghi = np.r_[data["ghi"].to_numpy(float), np.zeros(30)]
    wx = day_weather_from_measured(ghi, "07-15")
    ratings, offsets, _ = systems
    p = pv.scenario_pv_kw("nosync", ratings, offsets, weather=wx)
    assert p.shape == (1470, 18) and np.all(p <= ratings + 1e-9)
    # measured ramps show up in PV: GHI steps > 100 W/m² give PV steps
    assert np.sum(np.abs(np.diff(p[:, 0])) > 0.05 * ratings[0]) > 20


def test_measured_weather_rejects_short_series():
    from gridhvac_env.weather import day_weather_from_measured

    with pytest.raises(ValueError, match="1440"):
        day_weather_from_measured(np.zeros(100))
