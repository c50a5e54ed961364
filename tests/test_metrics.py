"""Metric functions against small hand-computed cases (gridhvac_env.metrics)."""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env import metrics as m

# two nodes, five 1-minute steps
V = np.array([
    [1.00, 0.94],
    [1.06, 0.94],
    [1.07, 1.00],
    [1.00, 0.93],
    [0.94, 1.051],
])


def test_violation_events_split_runs_and_kinds():
    ev = m.violation_events(V)
    # node 0: over at steps 1-2 (worst 1.07), under at step 4; node 1: under 0-1, under 3, over 4
    assert ev["node"].tolist() == [0, 0, 1, 1, 1]
    assert ev["start_step"].tolist() == [1, 4, 0, 3, 4]
    assert ev["duration_min"].tolist() == [2, 1, 2, 1, 1]
    assert ev["kind"].tolist() == [1, -1, -1, -1, 1]
    np.testing.assert_allclose(ev["worst_pu"], [1.07, 0.94, 0.94, 0.93, 1.051])


def test_violation_limits_are_strict():
    v = np.array([[0.95, 1.05], [0.95, 1.05]])
    out = m.voltage_violations(v)
    assert out["count"] == 0 and out["minutes"] == 0.0


def test_violations_per_node_total_and_mask():
    out = m.voltage_violations(V, step_minutes=1)
    assert out["count"] == 5
    assert out["minutes"] == 7.0
    assert out["count_by_node"].tolist() == [2, 3]
    assert out["minutes_by_node"].tolist() == [3.0, 4.0]
    assert out["max_pu"] == 1.07 and out["min_pu"] == 0.93
    only_first = m.voltage_violations(V, node_mask=np.array([True, False]))
    assert only_first["count"] == 2 and only_first["min_pu"] == 0.94
    assert only_first["count_by_node"].tolist() == [2, 0]


def test_violation_minutes_scale_with_step_length():
    assert m.voltage_violations(V, step_minutes=5)["minutes"] == 35.0


def test_vfi_is_mean_absolute_step_change():
    # node 0: |.06|+|.01|+|.07|+|.06| = .20 / 4; node 1: 0+.06+.07+.121 = .251 / 4
    np.testing.assert_allclose(m.vfi_by_node(V), [0.05, 0.06275])
    np.testing.assert_allclose(m.vfi_by_bus(V, np.array([0, 0])), [0.056375])
    np.testing.assert_allclose(m.vfi_by_bus(V, np.array([1, 0])), [0.06275, 0.05])


def test_vfi_needs_two_steps():
    with pytest.raises(ValueError, match="two steps"):
        m.vfi_by_node(V[:1])


def test_tap_changes_count_both_directions_and_multi_step_jumps():
    taps = np.array([[0, 1], [2, 1], [1, 1], [1, -2]])
    # reg 0: 0->2 (2), 2->1 (1) = 3; reg 1: 1->-2 (3)
    assert m.tap_changes(taps).tolist() == [3, 3]
    # with the positions before the first step: reg 1 also moved 0->1
    assert m.tap_changes(taps, initial_taps=np.array([0, 0])).tolist() == [3, 4]


def test_net_energy_and_self_consumption():
    load = np.array([[2.0, 1.0], [1.0, 1.0]])
    pv = np.array([[1.0, 0.0], [3.0, 0.0]])
    # 60-minute steps: load 0 imports 1 kWh then 0; load 1 imports 1 + 1
    np.testing.assert_allclose(m.net_energy_kwh(load, pv, step_minutes=60), [1.0, 2.0])
    sc = m.self_consumption(load, pv)
    assert sc[0] == pytest.approx(2.0 / 4.0) and np.isnan(sc[1])
    assert m.self_consumption(load, pv, axis=None) == pytest.approx(0.5)


def test_pv_by_load_sums_systems_on_the_same_load():
    pv = np.array([[1.0, 2.0, 4.0]])
    np.testing.assert_allclose(m.pv_by_load(pv, np.array([0, 1, 1]), 3), [[1.0, 6.0, 0.0]])


def test_comfort_violation_degree_hours():
    t = np.array([[20.0, 22.0], [26.0, 22.0], [25.5, 27.0]])
    # home 0: 1 + 1 + 0.5 degC over 30-minute steps = 1.25 degC.h ; home 1: 2 * 0.5 = 1.0
    np.testing.assert_allclose(m.comfort_violation_deg_h(t, [21.0, 21.0], [25.0, 25.0], 30), [1.25, 1.0])


def test_hvac_energy_weights_homes():
    p = np.array([[1.0, 2.0], [1.0, 0.0]])
    assert m.hvac_energy_kwh(p, np.array([3.0, 1.0]), step_minutes=30) == pytest.approx((2 * 3 + 2) * 0.5)


def test_bad_input_raises_value_error():
    with pytest.raises(ValueError, match="2-D"):
        m.vfi_by_node(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        m.voltage_violations(np.array([[1.0], [np.nan]]))
    with pytest.raises(ValueError, match="same shape"):
        m.net_energy_kwh(np.zeros((2, 2)), np.zeros((2, 3)))


def _episode(**over):
    kw = dict(
        voltages_pu=np.array([[1.05, 1.0, 0.94], [1.05, 1.02, 0.96]]),
        node_bus_index=np.array([0, 1, 1]), bus_names=("sourcebus", "b1"),
        customer_node_mask=np.array([False, True, True]),
        tap_positions=np.array([[0, 1], [1, 1]]), regulator_names=("R.A", "R.B"),
        residential_kw=np.array([[2.0], [2.0]]), pv_kw=np.array([[1.0, 0.5], [3.0, 0.0]]),
        pv_load_index=np.array([0, 0]), load_names=("L1",), initial_taps=np.array([0, 0]),
    )
    kw.update(over)
    return m.episode_metrics(**kw)


def test_episode_metrics_has_exactly_the_contract_keys():
    out = _episode()
    assert set(out) == {
        "net_energy_kwh", "net_energy_kwh_by_bus", "pv_exported_kwh", "self_consumption",
        "vfi_mean", "vfi_by_bus", "vfi_tap_minutes_share", "violations", "tap_changes_total",
        "tap_changes_by_regulator", "comfort_hot_deg_h", "comfort_cold_deg_h",
        "comfort_violation_deg_h", "hvac_energy_kwh", "synchrony", "steps"}
    assert set(out["violations"]) == {"count", "minutes", "max_pu", "min_pu", "over", "under", "bus_level"}
    assert set(out["violations"]["over"]) == {"count", "minutes", "max_pu"}
    assert set(out["violations"]["under"]) == {"count", "minutes", "min_pu"}
    assert set(out["violations"]["bus_level"]) == {"over_count", "under_count", "over_minutes", "under_minutes"}
    assert set(out["synchrony"]) == {"max_homes_switching_same_minute", "max_fraction_switching",
                                     "minutes_with_25pct_switching", "residential_step_kw_total"}


def test_episode_metrics_values():
    out = _episode(t_air_c=np.array([[26.0], [25.0]]), comfort_low_c=np.array([20.0]),
                   comfort_high_c=np.array([25.0]), home_weight=np.array([4.0]),
                   hvac_kw=np.array([[3.0], [3.0]]))
    assert out["steps"] == 2
    assert out["violations"]["count"] == 1 and out["violations"]["min_pu"] == 0.94   # source bus excluded
    assert out["violations"]["max_pu"] == 1.02
    assert out["vfi_by_bus"] == pytest.approx({"b1": 0.02})
    assert out["vfi_mean"] == pytest.approx(0.02)
    assert out["tap_changes_total"] == 2 and out["tap_changes_by_regulator"] == {"R.A": 1, "R.B": 1}
    # load 2 kW, PV 1.5 then 3 kW: imports 0.5 kW for one minute
    assert out["net_energy_kwh"] == pytest.approx(0.5 / 60)
    assert out["self_consumption"] == pytest.approx((1.5 + 2.0) / 4.5)
    assert out["comfort_violation_deg_h"] == pytest.approx(1.0 / 60)
    assert (out["comfort_hot_deg_h"], out["comfort_cold_deg_h"]) == (pytest.approx(1.0 / 60), 0.0)
    assert out["hvac_energy_kwh"] == pytest.approx(4 * 6.0 / 60)
    assert out["violations"]["under"]["count"] == 1 and out["violations"]["over"]["count"] == 0
    assert out["violations"]["bus_level"] == {"over_count": 0, "under_count": 1, "over_minutes": 0.0,
                                              "under_minutes": 1.0}
    assert out["pv_exported_kwh"] == pytest.approx(1.0 / 60)     # 3 kW PV on 2 kW load, 1 min
    assert out["vfi_tap_minutes_share"] == 1.0                       # the taps moved at step 1
    assert np.isnan(out["synchrony"]["max_fraction_switching"])     # no AC states given
    with_ac = _episode(t_air_c=np.array([[26.0], [25.0]]), comfort_low_c=np.array([20.0]),
                       comfort_high_c=np.array([25.0]), home_weight=np.array([4.0]),
                       ac_on=np.array([[True], [False]]), initial_ac_on=np.array([False]),
                       home_load_index=np.array([0]))
    assert with_ac["synchrony"]["max_homes_switching_same_minute"] == {"L1": 4.0}
    assert with_ac["synchrony"]["minutes_with_25pct_switching"] == 2


def test_episode_metrics_rejects_mismatched_steps():
    with pytest.raises(ValueError, match="steps"):
        _episode(tap_positions=np.zeros((3, 2)))


# --- over / under, bus level, causes ----------------------------------------------------------

def test_over_and_under_split_the_node_events():
    out = m.voltage_violations(V)
    assert out["over"] == {"count": 2, "minutes": 3.0, "max_pu": 1.07}
    assert out["under"] == {"count": 3, "minutes": 4.0, "min_pu": 0.93}
    assert out["over"]["count"] + out["under"]["count"] == out["count"]
    assert out["over"]["minutes"] + out["under"]["minutes"] == out["minutes"]


def test_bus_events_merge_phases_of_one_bus_per_direction():
    # both nodes on one bus: over at steps 1-2 (node 0) and 4 (node 1) -> 2 runs, 3 minutes;
    # under at 0-1 (node 1), 3 (node 1), 4 (node 0) -> runs 0-1 and 3-4: 2 runs, 4 minutes
    out = m.bus_violations(V, np.array([0, 0]))
    assert (out["over_count"], out["over_minutes"]) == (2, 3.0)
    assert (out["under_count"], out["under_minutes"]) == (2, 4.0)
    # on two buses the bus events are the node events
    split = m.bus_violations(V, np.array([0, 1]))
    assert split["over_count"] + split["under_count"] == m.voltage_violations(V)["count"]
    # a masked node does not count
    only_1 = m.bus_violations(V, np.array([0, 0]), node_mask=np.array([False, True]))
    assert (only_1["over_count"], only_1["under_count"], only_1["under_minutes"]) == (1, 2, 3.0)


def test_run_count_counts_maximal_runs():
    s = np.array([[1, 0], [1, 1], [0, 1], [1, 1]], dtype=bool)
    assert m.run_count(s).tolist() == [2, 1]
    assert m.run_count(np.zeros((0, 3), bool)).tolist() == [0, 0, 0]


def test_vfi_tap_minutes_share_is_the_part_of_voltage_change_when_a_tap_moved():
    v = np.array([[1.00, 1.00], [1.01, 1.00], [1.01, 1.03], [1.00, 1.03]])
    taps = np.array([[0, 0], [0, 0], [1, 0], [1, 0]])       # tap moved at step 2 only
    # |dV|: step 1 0.01, step 2 0.03, step 3 0.01 -> 0.03 / 0.05
    assert m.vfi_tap_minutes_share(v, taps) == pytest.approx(0.6)
    assert np.isnan(m.vfi_tap_minutes_share(np.ones((3, 2)), np.zeros((3, 1))))


def test_pv_export_is_the_complement_of_net_energy():
    load = np.array([[2.0, 1.0], [1.0, 1.0]])
    pv = np.array([[1.0, 0.0], [3.0, 0.0]])
    np.testing.assert_allclose(m.pv_exported_kwh(load, pv, step_minutes=60), [2.0, 0.0])
    net = m.net_energy_kwh(load, pv, 60) - m.pv_exported_kwh(load, pv, 60)
    np.testing.assert_allclose(net, (load - pv).sum(axis=0))


def test_comfort_hot_and_cold_sides_sum_to_the_violation():
    t = np.array([[20.0, 22.0], [26.0, 22.0], [25.5, 27.0]])
    hot, cold = m.comfort_hot_cold_deg_h(t, [21.0, 21.0], [25.0, 25.0], 30)
    np.testing.assert_allclose(hot, [0.75, 1.0])
    np.testing.assert_allclose(cold, [0.5, 0.0])
    np.testing.assert_array_equal(hot + cold, m.comfort_violation_deg_h(t, [21.0, 21.0], [25.0, 25.0], 30))


def test_switches_compare_the_first_step_with_the_reset_state():
    on = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=bool)
    sw = m.switches(on, np.array([0, 0, 1], dtype=bool))
    assert sw.astype(int).tolist() == [[1, 0, 1], [0, 1, 0], [1, 0, 0]]
    with pytest.raises(ValueError, match="initial_ac_on"):
        m.switches(on, np.zeros(2, bool))


def test_synchrony_counts_represented_homes_per_load():
    on = np.array([[1, 1, 0], [1, 1, 1], [0, 1, 1]], dtype=bool)
    first = np.zeros(3, bool)
    load_of = np.array([0, 0, 1])
    weight = np.array([3.0, 1.0, 2.0])                 # load 0: 4 homes, load 1: 2 homes
    sw = m.switching_homes_by_load(on, first, load_of, weight, 2)
    assert sw.tolist() == [[4.0, 0.0], [0.0, 2.0], [3.0, 0.0]]
    res = np.array([[1.0, 0.0], [3.0, 1.0], [2.0, 1.0]])
    out = m.synchrony(sw, np.array([4.0, 2.0]), res, ("A", "B"))
    assert out["max_homes_switching_same_minute"] == {"A": 4.0, "B": 2.0}
    assert out["max_fraction_switching"] == 1.0
    # shares: A 1, 0, 0.75; B 0, 1, 0 -> three load-minutes at >= 25 %
    assert out["minutes_with_25pct_switching"] == 3
    assert out["residential_step_kw_total"] == pytest.approx(2.0 + 1.0 + 1.0 + 0.0)
    assert m.synchrony(sw * 0.2, np.array([4.0, 2.0]), res, ("A", "B"))["minutes_with_25pct_switching"] == 0


# --- on the real environment --------------------------------------------------------------------

def _env_id(layout: str) -> str:
    from gridhvac_env.scenarios import ENV_VARIANTS

    return next(v.env_id for v in ENV_VARIANTS if v.scenario == "nosync" and v.layout == layout)


def _recompute(env, ts, *, from_columns: bool):
    """episode_metrics from the time series alone (plus the feeder's static facts)."""
    from gridhvac_env.envs.episode import columns

    f, t = env.core.feeder, env.core.tables
    homes = list(columns(ts, "t_in_c").columns)
    kw = dict(
        voltages_pu=columns(ts, "v_pu").to_numpy(), node_bus_index=f.node_bus_index,
        bus_names=f.bus_names, customer_node_mask=f.customer_node_mask,
        tap_positions=columns(ts, "tap").to_numpy(), regulator_names=f.regulator_names,
        residential_kw=columns(ts, "res_kw").to_numpy(), pv_kw=columns(ts, "pv_kw").to_numpy(),
        pv_load_index=t.pv_load_index, load_names=t.load_names,
        initial_taps=np.array(list(ts.attrs["initial_taps"].values())),
        t_air_c=columns(ts, "t_in_c").to_numpy(),
        comfort_low_c=np.array([ts.attrs["comfort_low_c"][h] for h in homes]),
        comfort_high_c=np.array([ts.attrs["comfort_high_c"][h] for h in homes]),
        home_weight=np.array([ts.attrs["home_weight"][h] for h in homes]),
        hvac_kw=columns(ts, "hvac_kw").to_numpy(),
        ac_on=columns(ts, "ac_on").to_numpy().astype(bool),
        initial_ac_on=np.array([ts.attrs["initial_ac_on"][h] for h in homes], dtype=bool),
        home_load_index=np.array([list(t.load_names).index(ts.attrs["home_load"][h]) for h in homes]),
    )
    out = m.episode_metrics(**kw)
    if from_columns:   # the per-load switching columns alone give the same synchrony block
        sw = columns(ts, "switching_homes").to_numpy()
        load_homes = np.array([ts.attrs["load_homes"][n] for n in t.load_names])
        assert m.synchrony(sw, load_homes, kw["residential_kw"], t.load_names) == out["synchrony"]
    return out


@pytest.mark.parametrize("layout", ["paper", "individual"])
def test_metrics_equal_their_recomputation_from_the_timeseries(layout):
    import gymnasium as gym

    import gridhvac_env  # noqa: F401

    steps = 12
    env = gym.make(_env_id(layout), start_minute=690, episode_minutes=steps).unwrapped
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    for _ in range(steps):
        *_, truncated, info = env.step(rng.integers(0, 2, env.n_agents))
    assert truncated
    ts = env.timeseries(homes="all")
    recomputed = _recompute(env, ts, from_columns=True)
    assert info["metrics"] == env.metrics()
    got = {k: v for k, v in env.metrics().items() if k != "data_options"}
    assert got == recomputed
    v = recomputed["violations"]
    assert v["over"]["count"] + v["under"]["count"] == v["count"]
    assert v["over"]["minutes"] + v["under"]["minutes"] == v["minutes"]
    assert v["bus_level"]["over_count"] <= v["over"]["count"]
    assert recomputed["comfort_hot_deg_h"] + recomputed["comfort_cold_deg_h"] == recomputed["comfort_violation_deg_h"]
    # random actions switch many homes at once: the synchrony block sees it
    sync = recomputed["synchrony"]
    assert sync["max_fraction_switching"] > 0.25 and sync["minutes_with_25pct_switching"] > 0
    if layout == "individual":   # homes are counted one by one
        assert all(float(x).is_integer() for x in sync["max_homes_switching_same_minute"].values())
    # the sampled-homes frame carries the same per-load switching counts
    sample = env.timeseries()
    np.testing.assert_array_equal(sample.filter(like="switching_homes:").to_numpy(),
                                  ts.filter(like="switching_homes:").to_numpy())


def test_the_source_held_substation_bus_never_counts_as_a_violation():
    """At night the source holds bus 800 just above 1.05 p.u.: counted on all nodes, it is an
    over-voltage; the metrics (customer nodes) never see it, nor ``sourcebus``."""
    import gymnasium as gym

    import gridhvac_env  # noqa: F401
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.episode import columns

    env = gym.make(_env_id("paper"), start_minute=120, episode_minutes=20).unwrapped
    agent = DeadbandAgent(env.agent_metadata())
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        obs, *_ = env.step(agent.act_array(obs))
    ts = env.timeseries()
    f = env.core.feeder
    assert set(f.source_held_buses) == {"sourcebus", "800"}
    v = columns(ts, "v_pu").to_numpy()
    held = np.isin(np.asarray(f.bus_names)[f.node_bus_index], f.source_held_buses)
    everywhere = m.voltage_violations(v)
    assert everywhere["over"]["count"] > 0
    assert set(np.asarray(f.bus_names)[f.node_bus_index[everywhere["events"]["node"]]]) >= {"800"}
    customer = m.voltage_violations(v, f.customer_node_mask)
    assert not held[customer["events"]["node"]].any()
    got = env.metrics()["violations"]
    assert got["count"] == customer["count"] and got["max_pu"] == customer["max_pu"]
    assert got["over"]["count"] + got["under"]["count"] == got["count"]


@pytest.mark.slow
def test_deadband_day_has_no_violation_at_the_source_held_buses_and_consistent_keys():
    """The issue's 'must show': a whole deadband day of the no-sync env, recomputed from its
    time series: bus 800 reads above 1.05 p.u. (raw events exist there), the metrics never count
    it or sourcebus, and the new keys add up."""
    from gridhvac_env.evaluation import Cell, run_cell

    import gymnasium as gym

    import gridhvac_env  # noqa: F401

    env = gym.make(_env_id("paper")).unwrapped
    from gridhvac_env.agents.deadband import DeadbandAgent

    agent = DeadbandAgent(env.agent_metadata())
    obs, _ = env.reset(seed=0)
    done = False
    while not done:
        obs, _, _, done, info = env.step(agent.act_array(obs))
    ts = env.timeseries(homes="all")
    f = env.core.feeder
    buses = np.asarray(f.bus_names)[f.node_bus_index]
    v = ts.filter(like="v_pu:").to_numpy()
    raw = m.voltage_violations(v)
    assert "800" in set(buses[raw["events"]["node"]])
    got = info["metrics"]
    assert {k: x for k, x in got.items() if k != "data_options"} == _recompute(env, ts, from_columns=True)
    customer = m.voltage_violations(v, f.customer_node_mask)
    assert not np.isin(buses[customer["events"]["node"]], f.source_held_buses).any()
    vi = got["violations"]
    assert vi["count"] == customer["count"] and vi["over"]["count"] + vi["under"]["count"] == vi["count"]
    assert vi["over"]["count"] > vi["under"]["count"] > 0
    assert got["comfort_hot_deg_h"] + got["comfort_cold_deg_h"] == got["comfort_violation_deg_h"]
    assert got["steps"] == 1440
    # the harness gives the same metrics for the same cell
    cell = run_cell("deadband", Cell(_env_id("paper"), "07-15", None, 0))
    assert cell["metrics"] == got
