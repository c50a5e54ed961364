"""The IEEE 123 feeder as an env: its ids come from two scenario rows, its homes from its tables,
and a deadband day reports the full metrics (the API suites run on its ids in test_env_api.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.agents.deadband import DeadbandAgent
from gridhvac_env.scenarios import ENV_IDS, env_id, get_variant

IDS = tuple(i for i in ENV_IDS if "IEEE123" in i and "-VoltVar" not in i)   # unity-pf PV rows


def test_two_rows_give_four_ieee123_ids_on_the_ieee123_feeder():
    assert IDS == ("GridHVAC-IEEE123-NoSync-v1", "GridHVAC-IEEE123-Sync-v1",
                   "GridHVAC-IEEE123-NoSync-Individual-v1", "GridHVAC-IEEE123-Sync-Individual-v1")
    assert env_id("ieee123_sync", "individual") == IDS[3]
    sizes = {}
    for i in IDS:
        env = gym.make(i, start_minute=700, episode_minutes=2).unwrapped
        assert env.core.feeder.name == "ieee123" and env.core.scenario.name == get_variant(i).scenario
        sizes[get_variant(i).layout] = env.n_agents
        loads = {h.load for h in env.agent_metadata()}
        assert loads == set(env.core.tables.load_names) and len(loads) == 91
    assert sizes == {"paper": 297, "individual": 1587}


def test_nosync_staggers_the_three_pv_models_of_s48_and_s47_only():
    env = gym.make(IDS[0], start_minute=700, episode_minutes=2).unwrapped
    env.reset(seed=0)
    t, pv = env.core.tables, env.core.data.pv_kw
    names = list(t.pv_names)
    for load in ("S48", "S47"):
        j1, j2, j3 = (names.index(f"PV_{load}_{k}") for k in (1, 2, 3))
        assert np.array_equal(pv[3:, j2], pv[:-3, j1]) and np.array_equal(pv[6:, j3], pv[:-6, j1])
        assert not np.array_equal(pv[:, j1], pv[:, j2])
    env.step(np.zeros(env.n_agents, dtype=np.int64))
    attrs = env.timeseries().attrs                      # what the panel figure needs to pick its load
    assert (attrs["feeder"], attrs["panel_load"]) == ("ieee123", "S48")
    sync = gym.make(IDS[1], start_minute=700, episode_minutes=2).unwrapped
    sync.reset(seed=0)
    j1, j2 = names.index("PV_S48_1"), names.index("PV_S48_2")
    assert np.array_equal(sync.core.data.pv_kw[:, j1], sync.core.data.pv_kw[:, j2])


def _deadband_day(eid: str, **kwargs):
    env = gym.make(eid, **kwargs)
    agent = DeadbandAgent(env.unwrapped.agent_metadata())
    obs, _ = env.reset(seed=0)
    truncated = False
    while not truncated:
        obs, _, _, truncated, info = env.step(agent.act_array(obs))
    return env.unwrapped, info["metrics"]


@pytest.mark.slow
def test_a_deadband_day_on_ieee123_reports_the_full_metrics():
    _, ref = _deadband_day("GridHVAC-NoSync-v1", start_minute=700, episode_minutes=2)
    env, m = _deadband_day(IDS[0])
    assert set(m) == set(ref) and m["steps"] == 1440
    assert set(m["tap_changes_by_regulator"]) == set(env.core.feeder.regulator_names)
    assert len(m["tap_changes_by_regulator"]) == 7 and m["tap_changes_total"] > 0
    assert set(m["net_energy_kwh_by_bus"]) == set(env.core.tables.load_names)
    assert m["hvac_energy_kwh"] > 0 and 0 < m["self_consumption"] <= 1
    assert np.isfinite(m["vfi_mean"]) and m["comfort_violation_deg_h"] >= 0


@pytest.mark.slow
def test_load_sizing_table_iv_puts_every_ieee123_peak_at_its_max_load_paper():
    env, _ = _deadband_day(IDS[0], load_sizing="table_iv")
    core = env.core
    ratio = core.record.residential_kw[:core.steps_done].max(axis=0) / core.tables.max_load_kw
    assert np.all(np.abs(ratio - 1.0) <= 0.02), dict(zip(core.tables.load_names, ratio.round(4)))
