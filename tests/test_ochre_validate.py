"""The ETP side of the OCHRE check (no OCHRE needed): closed loop, fit, weather file, error paths."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from gridhvac_env.homes import archetype_params, initial_state, make_population
from gridhvac_env.homes.validate import (FIT_FIELDS, EtpHomes, HomeDays, check_days, closed_loop_etp,
                                         cycles_per_hour, fit_etp, prior_params, run_deadband, schedule_bounds)
from gridhvac_env.exogenous.weather import day_weather
from gridhvac_env.ochre.weather import sky_temperature_c, weather_frame


def test_run_deadband_with_etp_homes_reproduces_the_homes_simulator_bit_for_bit():
    from gridhvac_env.exogenous.baseload import daily_baseload
    from gridhvac_env.homes import load_archetypes
    from gridhvac_env.homes.day import simulate_homes_day

    pop = make_population("paper", ("S860", "S844"), np.array([3, 4]), np.array([2, 5]), seed=3)
    wx = day_weather("07-12", seed=1)
    n_t = 300
    double = load_archetypes()["width"].to_numpy()[pop.archetype] == "double"
    base = daily_baseload(pop.params.floor_area_m2, double, seed=5, n_minutes=n_t)
    ref = simulate_homes_day(pop, wx, seed=5, n_steps=n_t, baseload=base)
    t_air, t_mass, _ = initial_state(pop, 5)
    homes = EtpHomes(pop.params, wx.t_out_c[:n_t], wx.ghi_w_m2[:n_t], base.internal_gain_w[:n_t])
    homes.reset(t_air, t_mass)
    low = np.broadcast_to(pop.comfort_low_c, (n_t, pop.n))
    high = np.broadcast_to(pop.comfort_high_c, (n_t, pop.n))
    trace = run_deadband(homes.step, t_air, low, high)
    np.testing.assert_array_equal(trace.t_air_c, ref.t_air_c)
    np.testing.assert_array_equal(trace.ac_on, ref.ac_on)
    np.testing.assert_array_equal(trace.hvac_kw, ref.hvac_kw)


def test_run_deadband_keeps_unavailable_ac_off_and_respects_the_lockout():
    params = archetype_params(np.array([4, 4]))
    homes = EtpHomes(params, np.full(200, 33.0), np.zeros(200), np.full(200, 500.0))
    homes.reset(np.array([26.0, 26.0]), np.array([26.0, 26.0]))
    trace = run_deadband(homes.step, np.array([26.0, 26.0]), np.full((200, 2), 23.0), np.full((200, 2), 24.0),
                         available=np.array([True, False]))
    assert trace.ac_on[:, 0].any() and not trace.ac_on[:, 1].any()
    assert np.all(trace.hvac_kw[:, 1] == 0)
    on = trace.ac_on[:, 0].astype(int)
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, on, 0])))[::2]           # lengths of on-runs
    assert runs[:-1].min() >= 5                                             # 5-minute minimum on time


def _synthetic_days(params, days=("07-12",), seed=0) -> HomeDays:
    """ETP-generated 'measurements' of one home under a random schedule (a known truth)."""
    rec = {k: [] for k in ("t_air_c", "ac_on", "hvac_kw", "t_out_c", "ghi_w_m2", "internal_w", "low_c", "high_c")}
    for day in days:
        wx = day_weather(day, seed=seed)
        t_out, ghi = wx.t_out_c[:1440], wx.ghi_w_m2[:1440]
        gains = 400.0 + 150.0 * np.sin(np.arange(1440) / 90.0)
        low, high = schedule_bounds(seed, 0, day)
        homes = EtpHomes(params, t_out, ghi, gains)
        homes.reset(np.array([25.0]), np.array([24.0]))
        tr = run_deadband(homes.step, np.array([25.0]), low[:, None], high[:, None])
        for k, v in (("t_air_c", np.append(tr.t_air_c[:, 0], tr.t_air_end_c)), ("ac_on", tr.ac_on[:, 0]),
                     ("hvac_kw", tr.hvac_kw[:, 0]), ("t_out_c", t_out), ("ghi_w_m2", ghi), ("internal_w", gains),
                     ("low_c", low), ("high_c", high)):
            rec[k].append(v)
    rated = {"volume_m3": 300.0, "ac_capacity_w": float(params.ac_capacity_w[0]), "ac_cop": 3.0, "fan_w": 300.0}
    return HomeDays(days=tuple(days), rated=rated, **{k: np.stack(v) for k, v in rec.items()})


def test_fit_recovers_an_etp_home_from_its_own_trajectory():
    truth = archetype_params(np.array([10])).scaled({"ua_w_k": np.array([1.3]), "mass_capacitance_j_k": np.array([0.7])})
    data = _synthetic_days(truth)
    prior, k = prior_params(volume_m3=float(truth.floor_area_m2[0] * 2.438), ac_capacity_w=9000.0, ac_cop=3.0,
                            fan_w=float(truth.fan_w[0]))
    fit = fit_etp(data, prior, k)
    assert fit.prior_rmse_c > 0.3                      # the prior is off ...
    assert fit.rmse_c < 0.02                           # ... the fit reproduces the trajectory
    assert fit.rmse_c < fit.prior_rmse_c / 20
    for name in ("ua_w_k", "ac_capacity_w"):
        assert getattr(fit.params, name)[0] == pytest.approx(getattr(truth, name)[0], rel=0.05), name
    # electric side: the fitted ETP draws the same power as the truth when on
    t_out = np.array([30.0])
    from gridhvac_env.homes import HomeThermalModel
    assert HomeThermalModel(fit.params).hvac_power_kw(1.0, t_out)[0] == pytest.approx(
        HomeThermalModel(truth).hvac_power_kw(1.0, t_out)[0], rel=1e-6)
    assert set(fit.at_bound) <= set(FIT_FIELDS)


def test_closed_loop_of_the_true_parameters_matches_its_own_data():
    truth = archetype_params(np.array([3]))
    data = _synthetic_days(truth)
    trace = closed_loop_etp(truth, data)[0]
    assert trace.t_air_c.shape == (1440, 1)
    # same model, same schedule: the trajectories meet once the warm-up mass difference decays
    assert np.mean(np.abs(trace.t_air_c[720:, 0] - data.t_air_c[0, 720:-1])) < 0.2


def test_cycles_per_hour_counts_off_to_on_switches():
    on = np.zeros(120, dtype=bool)
    on[10:20] = on[50:55] = on[100:] = True
    assert cycles_per_hour(on) == pytest.approx(3 / 2.0)
    assert cycles_per_hour(np.zeros((2, 60), dtype=bool)) == 0.0


def test_check_days_rejects_overlap_unknown_and_empty():
    check_days(("07-11",), ("07-15",))
    with pytest.raises(ValueError, match="overlap"):
        check_days(("07-15",), ("07-15",))
    with pytest.raises(ValueError, match="07-01..08-31"):
        check_days(("06-15",), ("07-15",))
    with pytest.raises(ValueError, match="07-01..08-31"):
        check_days((), ("07-15",))


def test_weather_frame_is_the_env_day_in_ochre_units():
    wx = day_weather("07-15", seed=2)
    df = weather_frame(wx)
    assert list(df.columns) == ["temp_air", "relative_humidity", "pressure", "ghi", "dni", "dhi", "wind_speed",
                                "sky_temperature"]
    assert len(df) == wx.n_minutes and str(df.index[0]) == "2023-07-15 00:00:00"
    np.testing.assert_array_equal(df["temp_air"].to_numpy(), wx.t_out_c)
    np.testing.assert_array_equal(df["ghi"].to_numpy(), wx.ghi_w_m2)
    assert df["relative_humidity"].between(0, 1).all()
    assert df["pressure"].between(80.0, 86.0).all()                          # Golden, 1829 m (kPa)
    assert (df["sky_temperature"] < df["temp_air"]).all()


def test_sky_temperature_clear_sky_is_cold_and_overcast_is_near_ambient():
    clear = sky_temperature_c(np.array([25.0]), np.array([5.0]), np.array([0.0]))[0]
    cloudy = sky_temperature_c(np.array([25.0]), np.array([5.0]), np.array([10.0]))[0]
    assert 25.0 - 30.0 < clear < 25.0 - 10.0
    assert clear < cloudy <= 25.0


def test_ochre_missing_gives_one_error_naming_the_extra(monkeypatch):
    from gridhvac_env.ochre import require_ochre

    monkeypatch.setitem(sys.modules, "ochre", None)
    with pytest.raises(ValueError, match=r"gridhvac-env\[ochre\]"):
        require_ochre()


def test_cli_validate_without_ochre_is_a_user_error(monkeypatch, tmp_path, capsys):
    from gridhvac_env.cli import main

    monkeypatch.setitem(sys.modules, "ochre", None)
    argv = ["homes", "validate", "--backend", "ochre", "--json", "--out", str(tmp_path / "o")]
    try:
        code = main(argv)
    except ValueError as exc:                           # before the CLI turns user errors into exit 2
        assert "gridhvac-env[ochre]" in str(exc)
    else:
        assert code == 2 and "gridhvac-env[ochre]" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()                # nothing written


def test_cli_rejects_unknown_home_and_bad_days_before_running(tmp_path, cli_error):
    cli_error(["homes", "validate", "--homes", "no_such_home", "--out", str(tmp_path)], "")
    cli_error(["homes", "validate", "--fit-days", "07-15", "--days", "07-15", "--out", str(tmp_path)], "")
    cli_error(["homes", "node", "--days", "2", "--out", str(tmp_path)], "")
