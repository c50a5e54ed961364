"""TMY3 days, day lists, 1-minute cloud model (against the calibration and the measured data)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gridhvac_env.exogenous import weather
from gridhvac_env.days import DEFAULT_DAY, EVALUATION_DAYS, TRAINING_DAYS, check_training_days, parse_day
from gridhvac_env.paths import package_data_dir

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/data is absent")


def test_default_day_spans_the_papers_17_to_32_C():
    t = weather.outdoor_temperature_c(DEFAULT_DAY)[:1440]
    assert 16.0 <= t.min() <= 18.0 and 31.0 <= t.max() <= 33.0


def test_day_lists_are_disjoint_and_checked():
    assert len(TRAINING_DAYS) == 40 and DEFAULT_DAY in EVALUATION_DAYS
    assert not set(TRAINING_DAYS) & set(EVALUATION_DAYS)
    with pytest.raises(ValueError, match="evaluation"):
        check_training_days([TRAINING_DAYS[0], DEFAULT_DAY])
    with pytest.raises(ValueError, match="unknown day"):
        parse_day("09-15")


def test_day_weather_is_deterministic_and_padded_for_the_horizon():
    a = weather.day_weather("07-20", seed=4)
    b = weather.day_weather("07-20", seed=4)
    c = weather.day_weather("07-20", seed=5)
    assert a.n_minutes == 1470
    np.testing.assert_array_equal(a.ghi_w_m2, b.ghi_w_m2)
    assert not np.array_equal(a.ghi_w_m2, c.ghi_w_m2)
    assert np.all(a.ghi_w_m2[:240] == 0) and a.ghi_w_m2.max() > 700   # night, then sun
    smooth = weather.day_weather("07-20", clouds=False)
    # hourly means follow the TMY3 hours in expectation: daily clearness within a few %
    kd = [weather.daily_clearness(weather.day_weather("07-20", seed=s).ghi_w_m2[:1440],
                                  a.ghi_clear_w_m2[:1440]) for s in range(8)]
    ks = weather.daily_clearness(smooth.ghi_w_m2[:1440], a.ghi_clear_w_m2[:1440])
    assert abs(np.mean(kd) - ks) < 0.05


def _generated_ramp_stats(hourly_kc, clear, seeds=10):
    rows = []
    for s in range(seeds):
        kc = weather.clear_sky_index_1min(hourly_kc, np.random.default_rng(100 + s))[: len(clear)]
        r = np.abs(weather.clear_sky_index_ramps(kc, clear))
        rows.append(((r > 0.1).mean(), *np.percentile(r, [50, 90, 99]),
                     (kc * clear).sum() / clear.sum()))
    return np.mean(rows, axis=0)


def test_cloud_model_reproduces_its_calibration_targets():
    cal = json.loads((package_data_dir() / "cloud_model.json").read_text())
    meas = cal["measured_srrl_20120517"]
    day = weather.day_weather("07-15", clouds=False)
    r = np.abs(weather.clear_sky_index_ramps(weather.day_weather("07-15").clear_sky_index,
                                             day.ghi_clear_w_m2))
    assert 0.05 < (r > 0.1).mean() < 0.35      # a variable-cloud day, not a clear one
    assert meas["fraction_ramps_gt_0p1"] == pytest.approx(cal["simulated_srrl_hours"]["fraction_ramps_gt_0p1"], abs=0.03)


@needs_shared
def test_generated_ramps_and_clearness_match_measured_srrl_day():
    ghi_df, _ = weather.read_tmy3_style(SHARED / "srrl_bms_20120517_1min.csv", year=2012)
    ghi = ghi_df["ghi"].to_numpy(float)
    import pandas as pd
    import pvlib
    from gridhvac_env.constants import SITE_ALTITUDE_M, SITE_LATITUDE_DEG, SITE_LONGITUDE_DEG, SITE_TZ
    times = pd.date_range("2012-05-17 00:00:30", periods=1440, freq="1min", tz=SITE_TZ)
    site = pvlib.location.Location(SITE_LATITUDE_DEG, SITE_LONGITUDE_DEG, SITE_TZ, SITE_ALTITUDE_M)
    clear = site.get_clearsky(times)["ghi"].to_numpy(float)
    kc = np.where(clear > 1, ghi / np.maximum(clear, 1), 1.0)
    r = np.abs(weather.clear_sky_index_ramps(kc, clear))
    measured = np.array([(r > 0.1).mean(), *np.percentile(r, [50, 90, 99]), ghi.sum() / clear.sum()])
    hourly = weather.hourly_clear_sky_index(ghi.reshape(24, 60).mean(axis=1), clear)
    gen = _generated_ramp_stats(hourly, clear)
    assert gen[0] == pytest.approx(measured[0], abs=0.04)         # share of ramps > 10 % of clear sky
    assert gen[1] == pytest.approx(measured[1], abs=0.02)         # median |ramp|
    assert gen[2] == pytest.approx(measured[2], rel=0.3)          # 90th percentile
    assert gen[3] == pytest.approx(measured[3], rel=0.4)          # 99th percentile
    assert gen[4] == pytest.approx(measured[4], abs=0.03)         # daily clearness
    # the smooth (hour-constant) index would miss the ramps entirely
    flat = np.abs(weather.clear_sky_index_ramps(np.repeat(hourly, 60), clear))
    assert (flat > 0.1).mean() < measured[0] / 3


@needs_shared
def test_tmy3_summer_clearness_is_comparable_to_nsrdb_2023_colorado():
    data, _ = weather.read_nsrdb_psm(SHARED / "nsrdb_psm4_2023_30min_co.csv")
    summer = data[data.index.month.isin([7, 8])]
    daily = summer.groupby(summer.index.date)[["ghi", "ghi_clear"]].sum()
    nsrdb = (daily["ghi"] / daily["ghi_clear"]).to_numpy()
    ours = [weather.daily_clearness(d.ghi_w_m2[:1440], d.ghi_clear_w_m2[:1440])
            for d in (weather.day_weather(x) for x in EVALUATION_DAYS + TRAINING_DAYS[::4])]
    # Golden (Front Range, afternoon storms) is cloudier than NW Colorado: same range, lower mean
    assert 0.6 < np.mean(ours) < np.mean(nsrdb) < 0.95
    assert np.percentile(ours, 90) > 0.85 and np.percentile(nsrdb, 10) < 0.75


def test_measured_series_resampling_checks_coverage():
    import pandas as pd
    idx = pd.date_range("2023-07-15 00:00", periods=48, freq="30min", tz="Etc/GMT+7")
    s = pd.Series(np.arange(48.0), index=idx)
    out = weather.measured_to_minutes(s, idx[0], 1440)
    assert out[0] == pytest.approx(0.5 / 30) and out.shape == (1440,)
    with pytest.raises(ValueError, match="cover"):
        weather.measured_to_minutes(s, idx[0] + pd.Timedelta(days=2), 60)
