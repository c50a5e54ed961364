"""Smart inverters in the batched torch feeder (gridhvac_env.torchfeeder.inverters) against
OpenDSS's PVSystem + InvControl: the curves on a one-bus circuit, the IEEE 34 feeder minute by
minute under each mode, a short validation window (the whole day: slow), and the OpenDSS env's
written (V, Q) minutes on the curve."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import gridhvac_env  # noqa: F401 - registers the ids
from gridhvac_env.envs.episode import columns, timeseries_of
from gridhvac_env.grid.feeder import Feeder
from gridhvac_env.grid.inverters import CATEGORY_B_VOLT_VAR, CATEGORY_B_VOLT_WATT, PV_KVA_PER_KW
from gridhvac_env.torchfeeder import BatchedFeeder, extract_network
from gridhvac_env.torchfeeder.inverters import curve_values
from gridhvac_env.torchfeeder.network import GROUND
from gridhvac_env.torchfeeder.validate import record_opendss_day, validate
from test_inverter_control import KVA, PMPP_KW, Q_TOL_PU, _one_bus, _solve_at

CURVE_POINTS = (0.92, 0.98, 1.02, 1.08)
BETWEEN = (0.90, 0.95, 1.00, 1.05, 1.10)


@pytest.fixture(scope="module")
def network():
    return extract_network("ieee34")


def _torch_feeder(network, mode: str) -> BatchedFeeder:
    return BatchedFeeder(network=network, batch_size=1, inverter_control=mode)


@pytest.mark.parametrize("v", CURVE_POINTS + BETWEEN)
def test_torch_volt_var_equals_opendss_on_the_one_bus_circuit(v):
    """Q of the torch curve at V equals the kvar OpenDSS's InvControl settles to at that bus V."""
    ctx = _one_bus("volt-var")
    v_dss, _, q = _solve_at(ctx, v)
    q_torch = KVA * float(curve_values(CATEGORY_B_VOLT_VAR, torch.tensor([v_dss], dtype=torch.float64)))
    assert q_torch == pytest.approx(KVA * CATEGORY_B_VOLT_VAR(v_dss), abs=1e-12)
    assert abs(q_torch - q) <= Q_TOL_PU * KVA, (v, q_torch, q)


def test_torch_delivered_kw_equals_opendss_kva_limit_and_volt_watt_one_bus(network):
    """Var priority at full sun (P cut to sqrt(kVA² - Q²)) and the volt-watt limit, as OpenDSS."""
    model = _torch_feeder(network, "volt-var+volt-watt").inverters
    scale = PMPP_KW / float(model.pmpp_kw[0])         # inverter 0 rescaled to the 100 kW one
    for irradiance, v in ((1.0, 0.92), (1.0, 1.08), (0.8, 1.07), (1.0, 1.09), (0.5, 1.00)):
        ctx = _one_bus("volt-var+volt-watt", irradiance=irradiance)
        v_dss, p, q = _solve_at(ctx, v)
        q_t, lim = model.targets(torch.full((1, len(model.kva)), v_dss, dtype=torch.float64))
        p_t = model.delivered_kw(model.pmpp_kw * irradiance, q_t, lim)
        assert float(q_t[0, 0]) * scale == pytest.approx(q, abs=2 * Q_TOL_PU * KVA), (irradiance, v)
        assert float(p_t[0, 0]) * scale == pytest.approx(p, abs=5e-4 * PMPP_KW), (irradiance, v)
    assert float(curve_values(CATEGORY_B_VOLT_WATT, torch.tensor(1.08, dtype=torch.float64))) == pytest.approx(0.6)


def _noon_inputs(tables, k: int) -> tuple[np.ndarray, np.ndarray]:
    res = tables.max_load_kw * (0.2 + 0.05 * k)
    return res, tables.pv_kw_rated * (1.0 - 0.04 * k)


@pytest.mark.parametrize("mode", ["volt-var", "volt-watt", "volt-var+volt-watt"])
def test_torch_feeder_steps_as_opendss_under_each_inverter_control(network, mode):
    """Reset and five noon minutes: voltages, taps, the inverters' kvar and kW, and the losses."""
    f, bf = Feeder("ieee34", inverter_control=mode), _torch_feeder(network, mode)
    t = f.tables
    res, pv = _noon_inputs(t, 0)
    f.reset(res, pv, start_minute=720)
    bf.reset(res, pv, start_minute=720)
    assert np.array_equal(bf.tap_positions()[0].numpy(), f.tap_positions())
    kva = PV_KVA_PER_KW * t.pv_kw_rated
    for k in range(5):
        res, pv = _noon_inputs(t, k)
        f.step(res, pv)
        bf.step(res, pv)
        assert np.abs(bf.voltages_pu()[0].numpy() - f.voltages_pu()).max() <= 1e-5, k
        assert np.array_equal(bf.tap_positions()[0].numpy(), f.tap_positions()), k
        assert np.abs(bf.pv_kvar()[0].numpy() - f.pv_kvar()).max() <= 2e-3 * kva.max(), k
        assert np.abs(bf.pv_output_kw()[0].numpy() - f.pv_output_kw()).max() <= 2e-3 * t.pv_kw_rated.max(), k
        assert float(bf.losses_kw()[0]) == pytest.approx(f.step_history()[0][-1], rel=1e-4)
    if "volt-var" in mode:
        assert np.abs(f.pv_kvar()).max() > 1.0          # the inverters are exchanging vars
    else:
        assert np.abs(bf.pv_kvar().numpy()).max() == 0.0


def test_unity_power_factor_is_untouched_by_the_inverter_hooks(network):
    bf = _torch_feeder(network, "none")
    assert bf.inverters is None and bf.max_control_iter == 100
    res, pv = _noon_inputs(bf.tables, 0)
    bf.reset(res, pv, start_minute=720)
    bf.step(res, pv)
    assert torch.equal(bf.pv_kvar(), torch.zeros(1, len(bf.tables.pv_names), dtype=bf.dtype))
    assert torch.equal(bf.pv_output_kw(), torch.as_tensor(pv, dtype=bf.dtype).expand(1, -1))


def test_settled_voltages_are_differentiable_in_the_kw_inputs(network):
    """solve_voltages under volt-var: autograd through the fixed point agrees with finite differences."""
    bf = _torch_feeder(network, "volt-var")
    t = bf.tables
    res = torch.tensor(0.4 * t.max_load_kw, dtype=torch.float64, requires_grad=True)
    pv = torch.tensor(0.9 * t.pv_kw_rated, dtype=torch.float64)
    taps = torch.zeros(len(bf.regulator_names), dtype=torch.long)
    node = bf.node_names.index("890.1")
    out = bf.solve_voltages(res[None], pv[None], 720, taps).abs()[0, node]
    (grad,) = torch.autograd.grad(out, res)
    h, i = 1.0, int(np.argmax(t.max_load_kw))
    with torch.no_grad():
        bump = res.detach().clone()
        bump[i] += h
        fd = (bf.solve_voltages(bump[None], pv[None], 720, taps).abs()[0, node] - out) / h
    assert float(grad[i]) < 0 and float(grad[i]) == pytest.approx(float(fd), rel=2e-2)


def test_a_short_volt_var_validation_window_meets_the_bounds():
    day = record_opendss_day(seed=0, episode_minutes=30, start_minute=720, inverter_control="volt-var")
    out = validate("ieee34", day=day, n_snapshots=3, inverter_control="volt-var")
    assert out["inverter_control"] == "volt-var" and out["day"]["minutes"] == 30
    assert out["max_abs_err_pu_vs_opendss"] <= 1e-4
    assert out["tap_agreement_fraction"] >= 0.99
    assert out["meets_bounds"]


@pytest.mark.slow
def test_the_whole_day_volt_var_validation_meets_the_bounds():
    out = validate("ieee34", n_snapshots=10, inverter_control="volt-var")
    assert out["day"]["minutes"] == 1440
    assert out["max_abs_err_pu_vs_opendss"] <= 1e-4
    assert out["tap_agreement_fraction"] >= 0.99
    assert all(e <= 2.0 for e in out["tap_changes_total_err_pct"].values())


def test_opendss_env_timeseries_minutes_lie_on_the_volt_var_curve(network):
    """Every minute the OpenDSS env wrote: each PV system's kvar at the mean of its nodes'
    written voltages is on the curve (the single-phase delta ones read line-to-line voltages,
    which the series does not hold: the one-bus delta test covers them)."""
    env = gym.make("GridHVAC-NoSync-VoltVar-v1", start_minute=660, episode_minutes=20)
    env.reset(seed=0)
    n = env.unwrapped.n_agents
    for k in range(20):
        env.step(np.full(n, k % 3 == 0, dtype=np.int64))
    frame = timeseries_of(env.unwrapped.core, homes="all")
    env.close()
    v, q = columns(frame, "v_pu"), columns(frame, "inverter_kvar")
    b, tables = network.branches, network.tables
    checked = 0
    for j, name in enumerate(tables.pv_names):
        rows = np.nonzero(b.pv_index == j)[0]
        if len(rows) == 1 and b.node_b[rows[0]] != GROUND:     # single-phase delta
            continue
        nodes = [network.node_names[a] for a in b.node_a[rows]]
        v_nodes = v[nodes].to_numpy(float)
        v_mon = v_nodes.mean(axis=1)
        power = v_nodes.min(axis=1) >= b.vmin_pu[rows].max()   # a phase below vminpu: constant Z
        on_curve = np.array([CATEGORY_B_VOLT_VAR(x) for x in v_mon[power]])
        kva = PV_KVA_PER_KW * tables.pv_kw_rated[j]
        assert np.abs(q[name].to_numpy(float)[power] / kva - on_curve).max() <= 2e-3, name
        checked += int(power.sum())
    assert checked >= 0.8 * 15 * 20               # the far end falls below vminpu when every AC runs


def test_validate_takes_an_inverter_control_only_with_the_torch_backend(cli_error):
    cli_error(["feeder", "validate", "ieee34", "--inverter-control", "volt-var"], "applies to --backend torch")
