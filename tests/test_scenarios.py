"""The scenario table, variants and agent registry are data with clear errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.agents.registry import BUILTIN_AGENTS, make_agent
from gridhvac_env.core import load_day_data
from gridhvac_env.envs.gym import GridHVACEnv
from gridhvac_env.feeder import load_feeder_tables
from gridhvac_env.homes import make_population
from gridhvac_env.scenarios import (ENV_IDS, ENV_VARIANTS, LAYOUTS, SCENARIOS, check_layout,
                                    get_scenario, get_variant, pv_offsets_min)


def test_every_scenario_times_every_layout_is_registered():
    assert {(v.scenario, v.layout) for v in ENV_VARIANTS} == {
        (s, lay) for s in SCENARIOS for lay in LAYOUTS}
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        assert spec.entry_point == "gridhvac_env.envs.gym:GridHVACEnv"
        assert spec.kwargs == {"scenario": get_variant(env_id).scenario,
                               "layout": get_variant(env_id).layout}


@pytest.mark.parametrize("call, arg, needle", [
    (get_scenario, "Sync", "valid scenarios: nosync, sync"),
    (check_layout, "paperr", "valid layouts: paper, individual"),
    (get_variant, "GridHVAC-Foo-v0", "valid ids: GridHVAC-NoSync-v0"),
])
def test_unknown_names_raise_value_error_listing_valid_ones(call, arg, needle):
    with pytest.raises(ValueError, match=needle):
        call(arg)


def test_pv_offsets_nosync_uses_the_table_and_sync_none():
    table = load_feeder_tables().pv_nosync_offset_min
    assert pv_offsets_min(get_scenario("nosync"), table).tolist() == table.tolist()
    assert sorted(set(table.tolist())) == [0, 3, 6]
    assert not pv_offsets_min(get_scenario("sync"), table).any()


def test_nosync_pv_systems_of_s890_lag_each_other_by_three_minutes_sync_do_not():
    tables = load_feeder_tables()
    pop = make_population("paper", tables.load_names, tables.n_models, tables.scaling, 0)
    names = list(tables.pv_names)
    j1, j2, j3 = (names.index(f"PV_S890_{i}") for i in (1, 2, 3))
    nosync = load_day_data(get_scenario("nosync"), pop, tables, 0, "07-15").pv_kw
    sync = load_day_data(get_scenario("sync"), pop, tables, 0, "07-15").pv_kw
    assert np.array_equal(sync[:, j1], sync[:, j2]) and np.array_equal(sync[:, j1], sync[:, j3])
    assert np.array_equal(nosync[3:, j2], nosync[:-3, j1])
    assert np.array_equal(nosync[6:, j3], nosync[:-6, j1])
    assert not np.array_equal(nosync[:, j1], nosync[:, j2])
    assert nosync[:, j1].max() > 0.5 * tables.pv_kw_rated[j1]


def test_make_agent_builds_deadband_and_module_class_specs():
    env = GridHVACEnv(episode_minutes=2)
    agent = make_agent("deadband", env)
    assert isinstance(agent, DeadbandAgent) and agent.agent_ids == tuple(env.possible_agents)
    same = make_agent("gridhvac_env.agents.deadband:DeadbandAgent", gym.make("GridHVAC-NoSync-v0", episode_minutes=2))
    assert isinstance(same, DeadbandAgent)
    assert set(BUILTIN_AGENTS) == {"deadband", "dpc", "ppo", "mpc", "dithered", "coordinator", "slotted"}


class _OracleAgent(BatchAgent):
    built_from_env = False

    @classmethod
    def from_env(cls, env):
        agent = cls(env.unwrapped.agent_metadata())
        agent.built_from_env = True
        return agent


def test_make_agent_prefers_from_env():
    agent = make_agent(f"{__name__}:_OracleAgent", GridHVACEnv(episode_minutes=2))
    assert agent.built_from_env


@pytest.mark.parametrize("spec, needle", [
    ("nosuch", "unknown agent 'nosuch'; built-in agents: deadband, dpc, ppo, mpc"),
    ("gridhvac_env.no_module:X", "cannot import module 'gridhvac_env.no_module'"),
    ("gridhvac_env.agents.deadband:Nope", "has no class 'Nope'"),
])
def test_make_agent_errors_name_the_problem(spec, needle):
    with pytest.raises(ValueError, match=needle):
        make_agent(spec, GridHVACEnv(episode_minutes=2))


def test_import_registers_ids_without_loading_the_simulator():
    import subprocess
    import sys

    code = ("import sys, gymnasium, gridhvac_env; "
            "assert 'GridHVAC-Sync-Individual-v0' in gymnasium.registry; "
            "heavy = [m for m in ('dss', 'pvlib', 'gridhvac_env.core', 'gridhvac_env.feeder') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
