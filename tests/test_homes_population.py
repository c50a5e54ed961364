"""Archetype table, paper / individual layouts, seeding."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gridhvac_env.exogenous.baseload import daily_baseload
from gridhvac_env.homes import archetype_params, load_archetypes, make_population
from gridhvac_env.paths import feeder_dir

HUD_ZONE3_UO_W_M2K = 0.079 * 5.678263   # 24 CFR 3280.506, Uo-value Zone 3 (Colorado)


@pytest.fixture(scope="module")
def table():
    return pd.read_csv(feeder_dir("ieee34") / "residential_loads.csv", comment="#")


def _pop(table, layout, seed=0):
    return make_population(layout, tuple(table["load"]), table["n_models"].to_numpy(),
                           table["scaling"].to_numpy(), seed)


def test_archetypes_are_18_manufactured_homes_within_hud_limits():
    t = load_archetypes()
    assert len(t) == 18 and set(t["width"]) == {"single", "double"}
    assert np.all(t["u_o_w_m2k"] <= HUD_ZONE3_UO_W_M2K + 1e-4)
    p = archetype_params(np.arange(18))
    assert np.all(p.ua_w_k > t["u_o_w_m2k"].to_numpy() * t["envelope_area_m2"].to_numpy())  # + infiltration
    assert np.all((p.ac_rated_kw > 1.0) & (p.ac_rated_kw < 7.0))


def test_paper_layout_is_66_instances_representing_477_homes(table):
    pop = _pop(table, "paper")
    assert pop.n == 66
    assert pop.weight.sum() == 477
    assert pop.names[0] == "s860_00" and "s890_14" in pop.names and len(set(pop.names)) == 66
    for i, load in enumerate(table["load"]):
        mine = pop.load_index == i
        assert mine.sum() == table["n_models"][i]
        assert len(set(pop.archetype[mine])) == mine.sum()   # distinct models per load
        assert np.all(pop.weight[mine] == table["scaling"][i])


def test_individual_layout_samples_every_home_around_the_same_archetypes(table):
    paper, ind = _pop(table, "paper"), _pop(table, "individual")
    assert ind.n == 477 and np.all(ind.weight == 1.0)
    for i in range(len(table)):
        assert set(ind.archetype[ind.load_index == i]) == set(paper.archetype[paper.load_index == i])
    nominal = archetype_params(ind.archetype)
    ratio = ind.params.ua_w_k / nominal.ua_w_k
    assert 0.05 < np.std(np.log(ratio)) < 0.2          # spread around the archetype
    np.testing.assert_array_equal(ind.params.floor_area_m2, nominal.floor_area_m2)
    assert np.all(ind.comfort_high_c - ind.comfort_low_c == pytest.approx(ind.deadband_c))
    assert np.std(ind.setpoint_c) > 0.5 and np.all((ind.deadband_c >= 1.0) & (ind.deadband_c <= 2.0))


def test_population_and_baseload_depend_only_on_the_seed(table):
    a, b, c = _pop(table, "individual", 7), _pop(table, "individual", 7), _pop(table, "individual", 8)
    np.testing.assert_array_equal(a.params.ua_w_k, b.params.ua_w_k)
    np.testing.assert_array_equal(a.setpoint_c, b.setpoint_c)
    assert not np.array_equal(a.setpoint_c, c.setpoint_c)
    x = daily_baseload(a.params.floor_area_m2, a.params.floor_area_m2 > 100, seed=3)
    y = daily_baseload(a.params.floor_area_m2, a.params.floor_area_m2 > 100, seed=3)
    np.testing.assert_array_equal(x.electric_kw, y.electric_kw)
    daily_kwh = x.electric_kw[:1440].sum(axis=0) / 60
    assert 5.0 < np.median(daily_kwh) < 25.0
    assert 0.02 < x.hpwh_on.mean() < 0.4                 # the water heater cycles


def test_bad_layout_inputs_raise_value_error(table):
    with pytest.raises(ValueError, match="layout"):
        _pop(table, "aggregate")
    with pytest.raises(ValueError, match="same length"):
        make_population("paper", ("S860",), np.array([3, 3]), np.array([8]), 0)
    with pytest.raises(ValueError, match="n_models"):
        make_population("paper", ("S860",), np.array([19]), np.array([8]), 0)


def test_training_day_with_random_schedules_and_ac_off_homes(table):
    from gridhvac_env.exogenous.weather import day_weather
    from gridhvac_env.homes.day import simulate_homes_day
    from gridhvac_env.homes.thermostat import random_setpoint_schedule

    pop = _pop(table, "paper")
    sp, db = random_setpoint_schedule(pop.n, 1440, np.random.default_rng(0))
    avail = np.arange(pop.n) % 5 != 0                    # every fifth home without AC
    tr = simulate_homes_day(pop, day_weather("07-12"), setpoint_c=sp, deadband_c=db, ac_available=avail)
    assert tr.t_air_c.shape == (1440, pop.n)
    assert not tr.ac_on[:, ~avail].any() and np.all(tr.hvac_kw[:, ~avail] == 0)
    assert tr.ac_on[:, avail].any()
    # homes without AC drift well above where the cooled homes are held
    assert tr.t_air_c[:, ~avail].max() > tr.t_air_c[:, avail].max() - 1.0
    np.testing.assert_allclose(tr.comfort_high_c - tr.comfort_low_c, db, rtol=1e-12)
