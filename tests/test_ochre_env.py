"""OCHRE dwellings as the env's home model (``home_model="ochre"``): the HomeModel protocol with a
second backend. The runs need the 'ochre' extra (skipped without it); the missing-extra error
is tested whatever is installed (OCHRE hidden from the import system)."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.ochre import INSTALL_HINT, ochre_available
from gridhvac_env.scenarios import DEFAULT_ENV_ID, EnvConfig

_skip = pytest.mark.skipif(not ochre_available(), reason=f"OCHRE not installed ({INSTALL_HINT})")


def needs_ochre(test):
    """OCHRE runs: slow (14 dwellings built and warmed up, ~40 s on the loaded machine)."""
    return pytest.mark.slow(_skip(test))
WARMUP_MIN, START, MINUTES = 30, 5, 6


def _small_core(monkeypatch=None):
    """A CoSimulation of the IEEE 34 feeder with the first home of each load of the paper layout
    (14 homes) as OCHRE dwellings, composed by hand from the parts."""
    from gridhvac_env.feeders import feeder_spec
    from gridhvac_env.grid.feeder import Feeder
    from gridhvac_env.homes import HomePopulation
    from gridhvac_env.ochre.model import OchreHomeModel
    from gridhvac_env.sim.compose import make_day_source, make_population_of
    from gridhvac_env.sim.core import CoSimulation

    cfg = EnvConfig(start_minute=START, episode_minutes=MINUTES, home_model="ochre")
    feeder = Feeder(feeder_spec("ieee34"))
    pop = make_population_of(cfg, feeder)
    i = np.unique(pop.load_index, return_index=True)[1]
    sub = HomePopulation(names=tuple(pop.names[k] for k in i), load_index=pop.load_index[i],
                         weight=pop.weight[i], archetype=pop.archetype[i], params=pop.params.take(i),
                         setpoint_c=pop.setpoint_c[i], deadband_c=pop.deadband_c[i])
    homes = OchreHomeModel(sub, warmup_minutes=WARMUP_MIN)
    return CoSimulation(feeder, sub, homes, make_day_source(cfg, feeder, sub), cfg)


@pytest.fixture(scope="module")
def core():
    return _small_core()


def _run(core, seed: int = 0):
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.types import HomeInfo

    core.reset(np.random.default_rng(seed), "07-15")
    agent = DeadbandAgent([HomeInfo(n, "", "", 0, 1.0) for n in core.population.names])
    while not core.done:
        core.step(agent.act_array(core.obs))
    return core.record


@needs_ochre
def test_ochre_homes_run_in_the_core_and_report_the_full_metrics(core):
    from gridhvac_env.envs.episode import episode_metrics_of
    from gridhvac_env.homes import EtpHomes
    from gridhvac_env.types import HomeModel

    assert isinstance(core.homes, HomeModel) and isinstance(EtpHomes(core.population), HomeModel)
    rec = _run(core)
    t_air = rec.t_air_c[:MINUTES]
    assert np.isfinite(t_air).all() and 15.0 < t_air.min() and t_air.max() < 35.0
    # the feeder received the homes' load: OCHRE cooling kW + base load, times the weight
    kw = (rec.hvac_kw[:MINUTES] + core.data.baseload_kw[START:START + MINUTES]) * core.weight
    want = np.zeros((MINUTES, core.n_loads))
    np.add.at(want.T, core.load_index, kw.T)
    np.testing.assert_allclose(rec.residential_kw[:MINUTES], want, rtol=1e-12)
    m = episode_metrics_of(core)
    assert m["steps"] == MINUTES and {"violations", "comfort_hot_deg_h", "tap_changes_total"} <= set(m)
    assert core.minute == START + MINUTES


@needs_ochre
def test_same_seed_same_ochre_episode(core):
    a = _run(core).t_air_c[:MINUTES].copy()
    b = _run(core).t_air_c[:MINUTES].copy()
    np.testing.assert_array_equal(a, b)


@needs_ochre
def test_mpc_refuses_a_home_model_without_the_affine_capability(core):
    from gridhvac_env.agents.mpc import MPCAgent
    from gridhvac_env.envs.oracle import make_oracle_view

    core.reset(np.random.default_rng(0), "07-15")
    view = make_oracle_view(core)
    assert view.thermal_model is None and view.t_mass_c is None
    agent = MPCAgent([], lambda: view)
    agent.agent_ids = view.population.names
    with pytest.raises(ValueError, match="affine"):
        agent.act_array(np.zeros((core.n_homes, 155), np.float32))


@needs_ochre
def test_a_feeder_failure_ends_an_ochre_episode(core, monkeypatch):
    from gridhvac_env.grid.feeder import Feeder, FeederError

    core.reset(np.random.default_rng(0), "07-15")
    core.step(np.zeros(core.n_homes, bool))

    def failing(self, *args, **kwargs):
        raise FeederError("injected", step=0)

    monkeypatch.setattr(Feeder, "step", failing)
    with pytest.raises(FeederError, match="cannot be rolled back"):
        core.step(np.zeros(core.n_homes, bool))
    assert not core.ready
    with pytest.raises(gym.error.ResetNeeded):
        core.step(np.zeros(core.n_homes, bool))


def test_without_the_extra_the_env_refuses_with_one_line_naming_it(monkeypatch):
    for name in [m for m in sys.modules if m == "ochre" or m.startswith("ochre.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "ochre", None)           # import ochre -> ImportError
    with pytest.raises(ValueError, match=r"needs the 'ochre' extra") as err:
        gym.make(DEFAULT_ENV_ID, home_model="ochre")
    assert "\n" not in str(err.value) and "pip install" in str(err.value)
    with pytest.raises(ValueError, match="unknown home_model 'gridlabd'; valid: etp, ochre"):
        gym.make(DEFAULT_ENV_ID, home_model="gridlabd")
