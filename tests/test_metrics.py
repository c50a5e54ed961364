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
        "net_energy_kwh", "net_energy_kwh_by_bus", "self_consumption", "vfi_mean", "vfi_by_bus",
        "violations", "tap_changes_total", "tap_changes_by_regulator", "comfort_violation_deg_h",
        "hvac_energy_kwh", "steps"}
    assert set(out["violations"]) == {"count", "minutes", "max_pu", "min_pu"}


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
    assert out["hvac_energy_kwh"] == pytest.approx(4 * 6.0 / 60)


def test_episode_metrics_rejects_mismatched_steps():
    with pytest.raises(ValueError, match="steps"):
        _episode(tap_positions=np.zeros((3, 2)))
