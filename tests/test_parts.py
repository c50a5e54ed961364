"""The parts of a co-simulation (types.py protocols) and the composition root that builds them."""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env.exogenous.daysource import TableDaySource
from gridhvac_env.homes import EtpHomes, HomeThermalModel
from gridhvac_env.sim.compose import compose
from gridhvac_env.sim.core import CoSimulation
from gridhvac_env.types import AffineHomes, DaySource, HomeModel

KW = {"start_minute": 600, "episode_minutes": 3}


@pytest.fixture(scope="module")
def core() -> CoSimulation:
    return compose(**KW)


def test_compose_builds_the_rows_parts_and_they_meet_the_protocols(core):
    assert isinstance(core.homes, EtpHomes) and isinstance(core.homes, HomeModel)
    assert isinstance(core.homes, AffineHomes) and core.homes.retry_safe
    assert isinstance(core.days, TableDaySource) and isinstance(core.days, DaySource)
    assert core.feeder.name == core.scenario.feeder == "ieee34"
    assert core.homes.population is core.population and core.homes.n_homes == core.n_homes
    other = compose(scenario="ieee123_sync", **KW)
    assert other.feeder.name == "ieee123" and other.n_homes == 297


def test_etp_homes_step_is_the_thermal_model_step_bit_for_bit(core):
    """The HomeModel step (one selection + the affine update) against HomeThermalModel.step on
    random states and AC states, over the day's minutes, with the weighted feeder kW."""
    rng = np.random.default_rng(0)
    data = core.days.day_data("07-15")
    homes, model = core.homes, HomeThermalModel(core.population.params)
    day = homes.precompute_day(data, core.weight)
    for m in (0, 300, 720, 1000, 1439):
        t_air, t_mass = rng.uniform(18, 30, core.n_homes), rng.uniform(18, 30, core.n_homes)
        on = rng.integers(0, 2, core.n_homes).astype(bool)
        (air, mass), hvac, feeder_kw = homes.step(day, (t_air, t_mass), on, m)
        want_air, want_mass, want_kw = model.step(t_air, t_mass, on, data.t_out_c[m], data.ghi_w_m2[m],
                                                  data.internal_w[m])
        assert np.array_equal(air, want_air) and np.array_equal(mass, want_mass)
        assert np.array_equal(hvac, want_kw)
        assert np.array_equal(feeder_kw, (want_kw + data.baseload_kw[m]) * core.weight)
    a, c = homes.affine_step(1.0, 30.0, 800.0, 200.0)
    assert a.shape == (core.n_homes, 2, 2) and c.shape == (core.n_homes, 2)


def test_the_core_refuses_parts_that_do_not_fit(core):
    small = EtpHomes(core.population)
    small.n_homes = core.n_homes - 1
    with pytest.raises(ValueError, match="home model has 65 homes, the population 66"):
        CoSimulation(core.feeder, core.population, small, core.days, core.config)


def test_compose_refuses_bad_configuration_before_building_anything():
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        compose(scenario="nope")
    with pytest.raises(ValueError, match="either a configuration or keyword"):
        compose({"scenario": "sync"}, layout="paper")


def test_day_sources_share_the_days_of_equal_configurations(core):
    again = compose(**KW)
    assert again.days.day_data("07-15") is core.days.day_data("07-15")
    spread = compose(scenario="spread", **KW)
    assert spread.days.day_data("07-15") is not core.days.day_data("07-15")
