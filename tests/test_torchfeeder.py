"""The batched torch feeder against OpenDSS: network, voltages, regulators, gradients, errors.

Quick tests use the project's OpenDSS feeder in their own contexts (seconds); the whole base-case
day, float32 over the day, a 90 s regulator delay and the compiled kernels are slow-marked.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest
import torch
from dss import DSS

from gridhvac_env.grid.build import circuit_commands
from gridhvac_env.grid.feeder import Feeder
from gridhvac_env.torchfeeder import BatchedFeeder, PowerFlowError, TorchFeederError, extract_network
from gridhvac_env.torchfeeder.gradients import finite_difference_check
from gridhvac_env.torchfeeder.network import GROUND
from gridhvac_env.torchfeeder.validate import (
    _opendss_context,
    opendss_snapshot,
    random_cases,
    record_opendss_day,
    snapshot_errors,
    tap_change_totals,
    validate,
)


@pytest.fixture(scope="module")
def network():
    return extract_network("ieee34")


@pytest.fixture(scope="module")
def feeder(network):
    return BatchedFeeder(network=network, batch_size=1)


def _day_inputs(tables, steps: int, start: int, seed: int, batch: int = 1):
    """Smooth day loads with per-feeder scale and minute noise (as `bench batched`)."""
    from gridhvac_env.benchmarks.batched import batched_inputs

    class _F:  # batched_inputs only reads .tables
        pass
    f = _F()
    f.tables = tables
    return batched_inputs(f, batch, steps, start, seed)


# --- network ----------------------------------------------------------------------------------
def test_admittance_matrix_equals_opendss_system_y(network):
    """Y0 assembled from the elements' Yprim equals OpenDSS's SystemY without loads and PV."""
    ctx = DSS.NewContext()
    ctx.Text.Commands(circuit_commands("ieee34", modified=True))
    c = ctx.ActiveCircuit
    ctx.Text.Command = "batchedit load..* enabled=false"
    ctx.Text.Command = "batchedit generator..* enabled=false"
    for name in network.regulators.names:
        c.RegControls.Name = name
        c.RegControls.TapNumber = 0
    ctx.Text.Command = "set mode=snapshot controlmode=off"
    c.Solution.Solve()
    order = [n.lower() for n in c.YNodeOrder]
    y = np.asarray(c.SystemY, dtype=float).view(complex).reshape(len(order), len(order))
    perm = [order.index(n) for n in network.node_names]
    y = y[np.ix_(perm, perm)]
    assert np.abs(y - network.y0).max() <= 1e-9 * np.abs(y).max()


def test_branches_cover_every_load_and_pv_phase(network):
    b = network.branches
    names = set(e.split(".", 1)[1] for e in b.element)
    assert {n.lower() for n in network.tables.load_names} <= names
    assert {n.lower() for n in network.tables.pv_names} <= names
    assert len(b.kind) == 90 and (b.node_b == GROUND).sum() > 0
    assert network.n_res == 14 and network.n_pv == 18 and len(network.regulators.names) == 6


# --- voltages vs OpenDSS ------------------------------------------------------------------------
def test_snapshot_voltages_match_opendss_on_random_loads(feeder):
    """Random loads, PV, minutes (half hours included) and taps: the model matches OpenDSS run
    to a 1e-10 tolerance within 1e-6 pu, and OpenDSS at the Feeder's settings within 1e-4 pu."""
    cases = random_cases(feeder, 6, seed=3)
    cases["minute"][:3] = [30, 90, 1439]           # the default shape's half-hour rounding
    assert snapshot_errors(feeder, cases, tolerance=1e-10).max() <= 1e-6
    assert snapshot_errors(feeder, cases).max() <= 1e-4


def test_voltage_model_switches_match_opendss(feeder):
    """Beyond vmaxpu (PV at 1.2, non-residential loads at 1.05) and below vminpu (0.85)."""
    t = feeder.tables
    cases = {"res": np.stack([np.zeros(14), t.max_load_kw * 1.6]), "pv": np.stack([t.pv_kw_rated, np.zeros(18)]),
             "minute": np.array([720, 1080]), "taps": np.array([[16] * 6, [-16] * 6])}
    with torch.no_grad():
        v = feeder.solve_voltages(cases["res"], cases["pv"], cases["minute"], cases["taps"]).abs().numpy()
    assert v[0].max() > 1.2 and v[1][6:].min() < 0.85        # both switches are exercised
    assert snapshot_errors(feeder, cases, tolerance=1e-10).max() <= 1e-6


def test_substation_power_and_losses_match_opendss(network):
    f = Feeder()
    bf = BatchedFeeder(network=network, batch_size=1)
    res, pv = _day_inputs(f.tables, 5, 700, seed=1)
    f.reset(res[0, 0], pv[0, 0], start_minute=700)
    bf.reset(res[0, 0], pv[0, 0], start_minute=700)
    for k in range(5):
        f.step(res[k, 0], pv[k, 0])
        bf.step(res[k, 0], pv[k, 0])
    p, q = f.substation_power()
    assert bf.substation_power()[0].numpy() == pytest.approx([p, q], rel=1e-3, abs=0.5)
    assert float(bf.losses_kw()[0]) == pytest.approx(f.losses_kw(), rel=1e-3, abs=0.5)


# --- regulators ---------------------------------------------------------------------------------
def test_regulators_follow_opendss_minute_by_minute(network):
    """A 40-minute window of noisy loads: taps after reset and after every step equal OpenDSS's
    (RegControl TIME mode at 1-minute steps), for 3 feeders batched with different loads."""
    f = Feeder()
    res, pv = _day_inputs(f.tables, 40, 960, seed=2, batch=3)
    bf = BatchedFeeder(network=network, batch_size=3)
    bf.reset(res[0], pv[0], start_minute=960)
    ref = []
    for b in range(3):
        f.reset(res[0, b], pv[0, b], start_minute=960)
        taps = [f.tap_positions()]
        for k in range(40):
            f.step(res[k, b], pv[k, b])
            taps.append(f.tap_positions())
        ref.append(np.array(taps))
    ref = np.stack(ref, axis=1)                                                     # (41, 3, 6)
    got = [bf.tap_positions().numpy()]
    for k in range(40):
        bf.step(res[k], pv[k])
        got.append(bf.tap_positions().numpy())
    got = np.array(got)
    assert np.abs(np.diff(ref, axis=0)).sum() > 10          # the regulators do move
    assert (got == ref).mean() >= 0.99


def test_reset_settles_like_opendss_static_mode(network):
    f = Feeder()
    cases = random_cases(BatchedFeeder(network=network), 8, seed=5)
    bf = BatchedFeeder(network=network, batch_size=8)
    bf.reset(cases["res"], cases["pv"], start_minute=600)
    ref = []
    for k in range(8):
        f.reset(cases["res"][k], cases["pv"][k], start_minute=600)
        ref.append(f.tap_positions())
    assert (bf.tap_positions().numpy() == np.array(ref)).mean() >= 0.95


def test_regulator_delay_option_checks_its_keys(network):
    with pytest.raises(ValueError, match="RG10"):
        BatchedFeeder(network=network, regulator_delay_s={"RG99": 30.0})
    with pytest.raises(ValueError, match=">= 0"):
        BatchedFeeder(network=network, regulator_delay_s={"RG10": -1.0})
    assert BatchedFeeder(network=network, regulator_delay_s={"RG10": 0.0}).network.regulators.delay_s[0] == 0.0


def test_tap_change_totals_count_the_first_step():
    taps = np.array([[1, 0], [2, 0], [1, 1]])
    assert tap_change_totals(taps, np.array([0, 0])).tolist() == [3, 1]


# --- gradient, determinism, errors --------------------------------------------------------------
def test_gradient_of_voltage_variation_matches_finite_differences(network):
    bf = BatchedFeeder(network=network, tol_pu=1e-11)
    res, pv = _day_inputs(bf.tables, 6, 1000, seed=4)
    taps = np.tile([[4, 2, 2, 8, 7, 7]], (6, 1))
    out = finite_difference_check(bf, res[:, 0], pv[:, 0], np.arange(1000, 1006), taps,
                                  entries=[(0, 4), (2, 0), (5, 13)], h_kw=1e-3)
    assert all(abs(g) > 1e-6 for g in out["autograd"])
    assert out["max_rel_err"] <= 1e-5


def test_same_inputs_same_result_bit_for_bit(network):
    res, pv = _day_inputs(network.tables, 8, 960, seed=6, batch=4)
    runs = []
    for _ in range(2):
        bf = BatchedFeeder(network=network, batch_size=4, dtype=torch.float32)
        bf.reset(res[0], pv[0], start_minute=960)
        for k in range(8):
            bf.step(res[k], pv[k])
        runs.append((bf.voltages_pu().clone(), bf.tap_positions().clone()))
    assert torch.equal(runs[0][0], runs[1][0]) and torch.equal(runs[0][1], runs[1][1])


def test_batched_feeder_equals_the_same_feeder_alone(network):
    res, pv = _day_inputs(network.tables, 10, 960, seed=7, batch=16)
    big = BatchedFeeder(network=network, batch_size=16)
    one = BatchedFeeder(network=network, batch_size=1)
    big.reset(res[0], pv[0], start_minute=960)
    one.reset(res[0, 5], pv[0, 5], start_minute=960)
    for k in range(10):
        big.step(res[k], pv[k])
        one.step(res[k, 5], pv[k, 5])
    assert torch.equal(big.tap_positions()[5], one.tap_positions()[0])
    assert (big.voltages_pu()[5] - one.voltages_pu()[0]).abs().max() <= 1e-6


def test_bad_inputs_raise_value_error_and_change_nothing(feeder):
    feeder.reset()
    before = feeder.voltages_pu().clone()
    with pytest.raises(ValueError, match="residential_kw"):
        feeder.step(np.zeros(13), np.zeros(18))
    with pytest.raises(ValueError, match="pv_kw"):
        feeder.step(np.zeros(14), -np.ones(18))
    with pytest.raises(ValueError, match="finite"):
        feeder.step(np.full(14, np.nan), np.zeros(18))
    with pytest.raises(ValueError, match="start_minute"):
        feeder.reset(start_minute=1440)
    with pytest.raises(ValueError, match="batch_size"):
        BatchedFeeder(network=feeder.network, batch_size=0)
    assert torch.equal(feeder.voltages_pu(), before) and feeder.step_count == 0


def test_non_convergence_raises_torch_feeder_error_and_keeps_the_state(network):
    """A jump that needs more iterations than allowed fails the step; the feeder stays as it
    was and can carry on. Absurd loads (10^4 x) make the iteration diverge: an error, not NaN."""
    feeder = BatchedFeeder(network=network)
    t = feeder.tables
    feeder.reset(t.max_load_kw * 0.5, t.pv_kw_rated * 0.5, start_minute=600)
    feeder.step(t.max_load_kw * 0.5, t.pv_kw_rated * 0.5)
    v, taps, n = feeder.voltages_pu().clone(), feeder.tap_positions(), feeder.step_count
    feeder.max_iterations = 3
    with pytest.raises(TorchFeederError, match="did not converge") as info:
        feeder.step(t.max_load_kw * 3, t.pv_kw_rated * 0)
    feeder.max_iterations = 100
    assert info.value.step == n
    assert torch.equal(feeder.voltages_pu(), v) and torch.equal(feeder.tap_positions(), taps)
    assert feeder.step_count == n
    feeder.step(t.max_load_kw * 0.5, t.pv_kw_rated * 0.5)                  # and it carries on
    assert feeder.step_count == n + 1
    with pytest.raises(PowerFlowError, match="feeders \\[0\\]"):      # a collapse never passes as converged
        feeder.solve_voltages(t.max_load_kw[None] * 1e4, t.pv_kw_rated[None] * 0, 600, feeder.tap_positions())


def test_bench_batched_reports_ratio_keys():
    import argparse

    from gridhvac_env.benchmarks import batched

    args = argparse.Namespace(batch_sizes=[1, 2], threads=[1], dtype=["float32"], steps=2, start_minute=960,
                              seed=0, scenario="nosync", compile=False, feeder=True)
    out = batched.run(args)
    assert set(out["steps_per_s"]) == {"1", "2"} and out["opendss_env_steps_per_s"] > 0
    assert set(out["ratio_vs_opendss"]) == {"1", "2"} and "float32/threads=1" in out["by_variant"]
    assert out["feeder"]["opendss_feeder_steps_per_s"] > 0 and out["device"] == "cpu"


# --- slow: the base-case day, float32, delays, compile ------------------------------------------
@pytest.fixture(scope="module")
def base_day():
    return record_opendss_day(seed=0)


@pytest.mark.slow
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_validation_over_the_deadband_base_case_day(base_day, dtype):
    out = validate(day=base_day, n_snapshots=10, dtype=dtype)
    assert out["max_abs_err_pu_vs_opendss"] <= 1e-4
    assert out["tap_agreement_fraction"] >= 0.99
    assert all(e <= 2.0 for e in out["tap_changes_total_err_pct"].values())
    assert out["meets_bounds"]


@pytest.mark.slow
def test_a_90_s_regulator_delay_matches_opendss(network):
    """Delays above one step add a minute of lag; the queue logic follows OpenDSS there too."""
    bf = BatchedFeeder(network=network, regulator_delay_s={"RG10": 90.0, "RG11": 90.0})
    assert np.array_equal(bf.network.regulators.delay_s, np.full(6, 90.0))
    if "regulator_delay_s" in inspect.signature(Feeder).parameters:          # the scenario option
        f = Feeder(regulator_delay_s={"RG10": 90.0, "RG11": 90.0})
    else:
        f = Feeder()
        for name in f.regulator_elements:
            f._dss.Text.Command = f"regcontrol.{name}.delay=90"      # noqa: SLF001 - until the option lands
    res, pv = _day_inputs(f.tables, 60, 960, seed=8)
    f.reset(res[0, 0], pv[0, 0], start_minute=960)
    bf.reset(res[0, 0], pv[0, 0], start_minute=960)
    ref, got = [], []
    for k in range(60):
        f.step(res[k, 0], pv[k, 0])
        bf.step(res[k, 0], pv[k, 0])
        ref.append(f.tap_positions())
        got.append(bf.tap_positions()[0].numpy())
    assert np.abs(np.diff(np.array(ref), axis=0)).sum() > 5
    assert (np.array(got) == np.array(ref)).mean() >= 0.99


@pytest.mark.slow
def test_compiled_kernels_agree_with_eager(network):
    res, pv = _day_inputs(network.tables, 5, 960, seed=9, batch=8)
    out = []
    for compiled in (False, True):
        bf = BatchedFeeder(network=network, batch_size=8, dtype=torch.float32, compile=compiled)
        bf.reset(res[0], pv[0], start_minute=960)
        for k in range(5):
            bf.step(res[k], pv[k])
        out.append(bf.voltages_pu())
    assert (out[0] - out[1]).abs().max() <= 1e-5


def test_opendss_snapshot_helper_uses_the_feeder_settings(feeder):
    ctx = _opendss_context(feeder, None)
    v = opendss_snapshot(ctx, feeder, np.zeros(14), np.zeros(18), 0, np.zeros(6, dtype=int))
    assert v.shape == (len(feeder.node_names),) and 0.9 < v[6:].min() and v.max() < 1.1
