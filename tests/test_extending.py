"""The worked examples of docs/extending.md, kept as tests: a new feeder is one folder plus one
scenario row, a new home backend is one class plus its registry line, a new scenario is one row.

Each example is added the way a contributor would add it (a folder on the feeders' path, an
entry in the scenario table / home-model registry), here through ``monkeypatch`` so that the
shipped tables stay as they are."""

from __future__ import annotations

import shutil
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import gridhvac_env.feeders as feeders_pkg
import gridhvac_env.paths as paths
from gridhvac_env import scenarios
from gridhvac_env.scenarios import SCENARIOS, Scenario
from gridhvac_env.sim.compose import compose
from gridhvac_env.types import DayData, HomeModel

START, MINUTES = 720, 4


def _run(core, seed: int = 0, steps: int = MINUTES):
    core.reset(np.random.default_rng(seed), "07-15")
    for _ in range(steps):
        core.step(np.zeros(core.n_homes, dtype=bool))
    return core.record


# --- a new scenario: one row -------------------------------------------------------------------
def test_a_new_scenario_is_one_row(monkeypatch):
    row = Scenario(name="nosync_late", id_name="NoSync-Late", description="a load's PV models 10 min apart",
                   pv_stagger_min=10)
    monkeypatch.setitem(SCENARIOS, row.name, row)
    core = compose(scenario="nosync_late", start_minute=START, episode_minutes=MINUTES)
    t = core.tables
    offsets = dict(zip(t.pv_names, core.days.pv_offsets_min.tolist()))
    assert {k: v for k, v in offsets.items() if v} == {"PV_S844_2": 10, "PV_S844_3": 20,
                                                      "PV_S890_2": 10, "PV_S890_3": 20}
    rec = _run(core)
    assert rec.node_v_pu[:MINUTES].min() > 0.9
    # its ids follow from the table (what scenarios.py does at import for every row)
    assert scenarios._make_env_id(row, "individual") == "GridHVAC-NoSync-Late-Individual-v1"


# --- a new home backend: one class (+ its registry line) -----------------------------------------
class FirstOrderHomes:
    """A one-state (indoor air) RC home: dT/dt = (T_out - T) / tau - u * cooling; 2.5 kW when on."""

    retry_safe = True
    state_names = ("t_air_c",)
    TAU_MIN, COOLING_C_PER_MIN, AC_KW = 300.0, 0.08, 2.5

    def __init__(self, population):
        self.population, self.n_homes = population, population.n

    def precompute_day(self, data: DayData, weight: np.ndarray):
        return data, np.asarray(weight, dtype=np.float64)

    def initial_state(self, day, seed: int, start_minute: int = 0):
        rng = np.random.default_rng(seed)
        t_air = rng.uniform(self.population.comfort_low_c, self.population.comfort_high_c)
        return (t_air,), np.zeros(self.n_homes, dtype=bool)

    def step(self, day, state, applied_on, minute):
        data, weight = day
        t_air = state[0] + (data.t_out_c[minute] - state[0]) / self.TAU_MIN - applied_on * self.COOLING_C_PER_MIN
        hvac_kw = applied_on * self.AC_KW
        return (t_air,), hvac_kw, (hvac_kw + data.baseload_kw[minute]) * weight


def test_a_new_home_backend_is_one_class_and_one_registry_line(monkeypatch):
    import gymnasium as gym

    import gridhvac_env  # noqa: F401

    monkeypatch.setitem(scenarios.HOME_MODELS, "first_order", f"{__name__}:FirstOrderHomes")
    env = gym.make("GridHVAC-NoSync-v1", home_model="first_order", start_minute=START, episode_minutes=MINUTES)
    core = env.unwrapped.core
    assert isinstance(core.homes, FirstOrderHomes) and isinstance(core.homes, HomeModel)
    obs, _ = env.reset(seed=0)
    for _ in range(MINUTES):
        obs, _, _, truncated, info = env.step(np.ones(env.unwrapped.n_agents, dtype=np.int64))
    assert truncated and info["metrics"]["hvac_energy_kwh"] > 0
    # the lockout and the core's bookkeeping apply to any backend; the oracle has no affine model
    assert env.unwrapped.oracle().thermal_model is None


# --- a new feeder: one folder + one scenario row -------------------------------------------------
SPEC_PY = '''
    """A copy of the IEEE 34 feeder under another name (tests/test_extending.py)."""
    from pathlib import Path

    from gridhvac_env.feeders.ieee34 import spec as ieee34_spec
    from gridhvac_env.grid.build import open_switch_buses, read_circuit, regulator_facts, source_held_buses
    from gridhvac_env.types import FeederSpec

    FOLDER = Path(__file__).resolve().parent


    def spec() -> FeederSpec:
        base = ieee34_spec()
        circuit = read_circuit(FOLDER)
        aliases, banks = regulator_facts(FOLDER)
        return FeederSpec(name="demo34", title="IEEE 34 (copy)", folder=FOLDER,
                          source_bus=str(circuit["source"]["bus"]).lower(),
                          source_held_buses=source_held_buses(circuit), no_customer_buses=open_switch_buses(FOLDER),
                          regulator_aliases=aliases, regulator_banks=banks, panel_loads=base.panel_loads,
                          validation=base.validation, prepare_network=base.prepare_network)
'''


@pytest.fixture
def demo_feeder(tmp_path, monkeypatch):
    """feeders/demo34/: the IEEE 34 tables copied + a spec() factory, on the feeders' path."""
    folder = tmp_path / "demo34"
    shutil.copytree(Path(feeders_pkg.__file__).parent / "ieee34", folder,
                    ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    (folder / "__init__.py").write_text(textwrap.dedent(SPEC_PY), encoding="utf-8")
    names = (*paths.feeder_names(), "demo34")
    real_dir = paths.feeder_dir

    def feeder_dir(name: str) -> Path:
        return folder if name == "demo34" else real_dir(name)

    monkeypatch.setattr(feeders_pkg, "__path__", [*feeders_pkg.__path__, str(tmp_path)])
    for mod in (paths, feeders_pkg):
        monkeypatch.setattr(mod, "feeder_dir", feeder_dir)
    monkeypatch.setattr(paths, "feeder_names", lambda: names)
    feeders_pkg.feeder_spec.cache_clear()
    yield folder
    feeders_pkg.feeder_spec.cache_clear()
    sys.modules.pop("gridhvac_env.feeders.demo34", None)


def test_a_new_feeder_is_one_folder_and_one_scenario_row(demo_feeder, monkeypatch):
    monkeypatch.setitem(SCENARIOS, "demo34_sync", Scenario(name="demo34_sync", id_name="Demo34-Sync",
                                                           description="IEEE 34 copy, sync", feeder="demo34"))
    new = compose(scenario="demo34_sync", start_minute=START, episode_minutes=MINUTES)
    assert new.feeder.name == "demo34"
    ref = compose(scenario="sync", start_minute=START, episode_minutes=MINUTES)
    a, b = _run(new), _run(ref)
    # the same tables give the same feeder: GridHVAC-Sync-v1's voltages and taps, bit for bit
    assert np.array_equal(a.node_v_pu, b.node_v_pu) and np.array_equal(a.tap_positions, b.tap_positions)
