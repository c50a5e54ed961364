"""The scenario table, variants, load sizing and agent registry are data with clear errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.agents.registry import BUILTIN_AGENTS, make_agent
from gridhvac_env.envs.gym import GridHVACEnv
from gridhvac_env.exogenous.daysource import TableDaySource
from gridhvac_env.grid.feeder import load_feeder_tables
from gridhvac_env.homes import make_population
from gridhvac_env.scenarios import (DEFAULT_ENV_ID, ENV_IDS, ENV_VARIANTS, LAYOUTS, SCENARIOS,
                                    check_layout, env_id, env_ids, get_scenario, get_variant,
                                    load_sizing_factors, pv_offsets_min)


def test_every_scenario_times_every_layout_is_registered():
    assert {(v.scenario, v.layout) for v in ENV_VARIANTS} == {
        (s, lay) for s in SCENARIOS for lay in LAYOUTS}
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        assert spec.entry_point == "gridhvac_env.envs.gym:GridHVACEnv"
        assert spec.kwargs == {"scenario": get_variant(env_id).scenario,
                               "layout": get_variant(env_id).layout}
        assert [w.entry_point for w in spec.additional_wrappers] == [
            "gridhvac_env.envs.gym:ResetSafeEnvChecker"]


def test_ids_are_generated_from_the_table_and_found_by_helpers():
    assert ENV_IDS == ("GridHVAC-NoSync-v1", "GridHVAC-Sync-v1", "GridHVAC-Spread-v1",
                       "GridHVAC-IEEE123-NoSync-v1", "GridHVAC-IEEE123-Sync-v1",
                       "GridHVAC-NoSync-VoltVar-v1", "GridHVAC-Sync-VoltVar-v1",
                       "GridHVAC-IEEE123-NoSync-VoltVar-v1", "GridHVAC-IEEE123-Sync-VoltVar-v1",
                       "GridHVAC-NoSync-Individual-v1", "GridHVAC-Sync-Individual-v1",
                       "GridHVAC-Spread-Individual-v1", "GridHVAC-IEEE123-NoSync-Individual-v1",
                       "GridHVAC-IEEE123-Sync-Individual-v1", "GridHVAC-NoSync-VoltVar-Individual-v1",
                       "GridHVAC-Sync-VoltVar-Individual-v1", "GridHVAC-IEEE123-NoSync-VoltVar-Individual-v1",
                       "GridHVAC-IEEE123-Sync-VoltVar-Individual-v1")
    assert env_id("ieee123_nosync") == "GridHVAC-IEEE123-NoSync-v1"
    assert DEFAULT_ENV_ID == env_id() == "GridHVAC-NoSync-v1"
    assert env_id("spread", "individual") == "GridHVAC-Spread-Individual-v1"
    assert env_ids("paper") == ("GridHVAC-NoSync-v1", "GridHVAC-Sync-v1")
    assert env_ids() == env_ids("paper") + env_ids("individual")
    with pytest.raises(ValueError, match="valid layouts"):
        env_ids("paperr")


@pytest.mark.parametrize("call, arg, needle", [
    (get_scenario, "Sync", "valid scenarios: nosync, sync, spread"),
    (check_layout, "paperr", "valid layouts: paper, individual"),
    (get_variant, "GridHVAC-Foo-v1", "valid ids: GridHVAC-NoSync-v1"),
])
def test_unknown_names_raise_value_error_listing_valid_ones(call, arg, needle):
    with pytest.raises(ValueError, match=needle):
        call(arg)


def _pv_loads(tables):
    return [tables.load_names[i] for i in tables.pv_load_index]


def test_pv_offsets_are_scenario_rows_nosync_0_3_6_on_s844_and_s890_sync_none():
    """The nosync rule (a load's k-th PV model k x 3 min late) gives the paper's offsets on
    IEEE 34 exactly, and on IEEE 123 those of the brief (S48/S47: _2/_3 by 3/6 min)."""
    tables = load_feeder_tables()
    names = tables.pv_names
    nosync = dict(zip(names, pv_offsets_min(get_scenario("nosync"), _pv_loads(tables)).tolist()))
    assert {k: v for k, v in nosync.items() if v} == {
        "PV_S844_2": 3, "PV_S844_3": 6, "PV_S890_2": 3, "PV_S890_3": 6}
    assert nosync["PV_S844_1"] == nosync["PV_S890_1"] == 0
    for name in ("sync", "spread"):
        assert not pv_offsets_min(get_scenario(name), _pv_loads(tables)).any()
    assert get_scenario("spread").pv_timing == "spread"
    t123 = load_feeder_tables("ieee123")
    row = get_scenario("ieee123_nosync")
    got = dict(zip(t123.pv_names, row.pv_offsets(_pv_loads(t123)).tolist()))
    assert {k: v for k, v in got.items() if v} == {
        "PV_S48_2": 3, "PV_S48_3": 6, "PV_S47_2": 3, "PV_S47_3": 6}
    assert not get_scenario("ieee123_sync").pv_offsets(_pv_loads(t123)).any()
    assert row.feeder == get_scenario("ieee123_sync").feeder == "ieee123"


def test_nosync_pv_systems_of_s890_lag_each_other_by_three_minutes_sync_do_not():
    tables = load_feeder_tables()
    pop = make_population("paper", tables.load_names, tables.n_models, tables.scaling, 0)
    names = list(tables.pv_names)
    j1, j2, j3 = (names.index(f"PV_S890_{i}") for i in (1, 2, 3))
    def pv_kw(name):
        offsets = get_scenario(name).pv_offsets(_pv_loads(tables))
        return TableDaySource(tables, pop, weather_seed=0, home_seed=0,
                              pv_offsets_min=offsets).day_data("07-15").pv_kw
    nosync, sync = pv_kw("nosync"), pv_kw("sync")
    assert np.array_equal(sync[:, j1], sync[:, j2]) and np.array_equal(sync[:, j1], sync[:, j3])
    assert np.array_equal(nosync[3:, j2], nosync[:-3, j1])
    assert np.array_equal(nosync[6:, j3], nosync[:-6, j1])
    assert not np.array_equal(nosync[:, j1], nosync[:, j2])
    assert nosync[:, j1].max() > 0.5 * tables.pv_kw_rated[j1]


def test_make_agent_builds_deadband_and_module_class_specs():
    env = GridHVACEnv(episode_minutes=2)
    agent = make_agent("deadband", env)
    assert isinstance(agent, DeadbandAgent) and agent.agent_ids == tuple(env.possible_agents)
    same = make_agent("gridhvac_env.agents.deadband:DeadbandAgent", gym.make(DEFAULT_ENV_ID, episode_minutes=2))
    assert isinstance(same, DeadbandAgent)
    assert set(BUILTIN_AGENTS) == {"deadband", "dpc", "ppo", "ppo-grid", "mpc", "dithered", "coordinator",
                                   "slotted", "dpc-phase", "dpc-prop", "dpc-stochastic", "dpc-grid",
                                   "ppo-batched", "dpc-feeder", "dpc-coord", "dpc-slotted"}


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
            "assert 'GridHVAC-Spread-Individual-v1' in gymnasium.registry; "
            "heavy = [m for m in ('dss', 'pvlib', 'gridhvac_env.sim.core', 'gridhvac_env.grid.feeder') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def _design_day_peaks(layout: str):
    from gridhvac_env.agents.deadband import DeadbandAgent

    env = GridHVACEnv(layout=layout, load_sizing="table_iv")    # the design day, default seeds
    agent = DeadbandAgent(env.agent_metadata())
    obs, _ = env.reset(seed=0)
    done = False
    while not done:
        obs, _, _, done, info = env.step(agent.act_array(obs))
    core = env.core
    assert info["metrics"]["data_options"]["load_sizing"] == "table_iv"
    return core.record.residential_kw[:core.steps_done].max(axis=0), core.tables.max_load_kw, env


def _check_peaks(layout: str) -> None:
    peak, max_kw, env = _design_day_peaks(layout)
    ratio = peak / max_kw
    assert np.all(np.abs(ratio - 1.0) <= 0.02), dict(zip(env.core.tables.load_names, ratio.round(4)))
    # the homes were re-weighted per load, by the table's factor
    base = GridHVACEnv(layout=layout, episode_minutes=2)
    factors = load_sizing_factors("ieee34", layout, env.core.tables.load_names)
    np.testing.assert_allclose(env.core.weight, base.core.weight * factors[base.core.load_index])
    assert [h.weight for h in env.agent_metadata()] == env.core.weight.tolist()


def test_load_sizing_table_iv_puts_every_peak_at_table_iv_max_load_paper():
    """Design day (07-15), deadband, default seeds: each of the 14 residential loads peaks
    within 2 % of Table IV's Max Load (today's instances give 0.52-5.19 times it)."""
    _check_peaks("paper")


@pytest.mark.slow
def test_load_sizing_table_iv_puts_every_peak_at_table_iv_max_load_individual():
    _check_peaks("individual")


def test_load_sizing_table_errors_name_the_file(tmp_path, monkeypatch):
    import gridhvac_env.paths as paths

    names = load_feeder_tables().load_names
    monkeypatch.setattr(paths, "feeder_dir", lambda name: tmp_path)
    with pytest.raises(ValueError, match="load_sizing_table_iv.csv, which is missing"):
        load_sizing_factors("ieee34", "paper", names)
    (tmp_path / "load_sizing_table_iv.csv").write_text(
        "# x\nlayout,load,factor\npaper,S860,nan\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"load_sizing_table_iv.csv: factor of S860 .*finite"):
        load_sizing_factors("ieee34", "paper", names)
    (tmp_path / "load_sizing_table_iv.csv").write_text(
        "layout,load,factor\npaper,S860,1.0\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"load_sizing_table_iv.csv: no 'paper' factor for loads \['S840'"):
        load_sizing_factors("ieee34", "paper", names)


def test_env_kwargs_are_listed_once_in_env_config_and_shown_as_the_signatures():
    import inspect

    from gridhvac_env.envs.parallel import GridHVACParallelEnv
    from gridhvac_env.scenarios import EnvConfig

    names = EnvConfig.field_names()
    assert names[:2] == ("scenario", "layout") and {"pv_resolution", "load_sizing",
                                                   "regulator_delay_s", "pv_timing",
                                                   "pv_spread_max_min"} <= set(names)
    for cls in (GridHVACEnv, GridHVACParallelEnv):
        params = inspect.signature(cls).parameters
        assert tuple(params) == names
        assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for p in params.values())
        assert params["forecast"].default == "perfect" and params["day"].default is None
    cfg = EnvConfig(day="training", regulator_delay_s={"RG11": 60}, forecast={"rho": 0.5},
                    scenario="spread", pv_spread_max_min=3)
    assert EnvConfig(**cfg.as_kwargs()) == cfg
    assert cfg.data_options().pv_spread_max_min == 3 and cfg.regulator_delay_s == (("RG11", 60.0),)
    assert len(cfg.days) == 40 and cfg.episode_minutes == 1440


@pytest.mark.slow
@pytest.mark.parametrize("feeder", ["ieee34", "ieee123"])
def test_shipped_load_sizing_tables_are_what_the_script_derives(feeder):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "derive_load_sizing.py"
    out = subprocess.run([sys.executable, str(script), "--check", "--feeder", feeder],
                         capture_output=True, text=True)
    assert out.returncode == 0 and "up to date" in out.stdout, out.stdout + out.stderr
