"""ETP thermal model + AC: exact discretization, consistency, batching, energy balance."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from gridhvac_env.homes import (
    HomeParams,
    HomeThermalModel,
    archetype_params,
    capacity_multiplier,
    eir_multiplier,
)


def _params(n: int = 18) -> HomeParams:
    return archetype_params(np.arange(n) % 18)


def test_closed_form_matrix_exponential_matches_scipy_expm():
    model = HomeThermalModel(_params(), step_minutes=1)
    for i in range(model.n):
        ref = scipy.linalg.expm(model.continuous_matrix[i] * 60.0)
        np.testing.assert_allclose(model.a[i], ref, rtol=1e-12, atol=1e-14)


def test_free_response_matches_analytic_two_node_solution():
    """No gains, AC off, constant outdoor temperature: x(t) = T_out + V e^{Λt} V^-1 (x0 - T_out)."""
    params = _params()
    model = HomeThermalModel(params)
    t_out = 30.0
    x0 = np.array([22.0, 20.0])
    t_air = np.full(model.n, x0[0])
    t_mass = np.full(model.n, x0[1])
    for minute in range(1, 721):
        t_air, t_mass, kw = model.step(t_air, t_mass, np.zeros(model.n), t_out, 0.0, 0.0)
        if minute % 60:
            continue
        for i in range(model.n):
            lam, vec = np.linalg.eig(model.continuous_matrix[i])
            x = t_out + vec @ (np.exp(lam * 60.0 * minute) * np.linalg.solve(vec, x0 - t_out))
            np.testing.assert_allclose([t_air[i], t_mass[i]], x, rtol=0, atol=1e-9)
    assert np.all(kw == 0.0)
    # it really warmed toward the outdoor temperature (a test that could fail)
    assert np.all(t_air > 25.0) and np.all(t_air < t_out)


def test_affine_step_equals_step():
    rng = np.random.default_rng(3)
    model = HomeThermalModel(_params())
    n = model.n
    for _ in range(20):
        x = rng.uniform(18, 32, size=(n, 2))
        on = rng.random(n) < 0.5
        t_out, ghi = rng.uniform(15, 38), rng.uniform(0, 1000)
        gains = rng.uniform(-500, 1500, size=n)
        a, c = model.affine_step(on, t_out, ghi, gains)
        assert a.shape == (n, 2, 2) and c.shape == (n, 2)
        ta, tm, _ = model.step(x[:, 0], x[:, 1], on, t_out, ghi, gains)
        pred = np.einsum("nij,nj->ni", a, x) + c
        np.testing.assert_allclose(pred[:, 0], ta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(pred[:, 1], tm, rtol=0, atol=1e-12)


def test_batch_of_homes_equals_single_homes():
    rng = np.random.default_rng(5)
    params = _params().scaled({"ua_w_k": rng.uniform(0.8, 1.2, 18)})
    batch = HomeThermalModel(params)
    singles = [HomeThermalModel(params.take(np.array([i]))) for i in range(params.n)]
    ta = rng.uniform(20, 28, 18)
    tm = ta.copy()
    for _ in range(60):
        on = rng.random(18) < 0.5
        t_out, ghi, gains = rng.uniform(15, 35), rng.uniform(0, 900), rng.uniform(0, 900, 18)
        new = batch.step(ta, tm, on, t_out, ghi, gains)
        for i, m in enumerate(singles):
            one = m.step(ta[i:i + 1], tm[i:i + 1], on[i:i + 1], t_out, ghi, gains[i:i + 1])
            for got, exp in zip(one, new):
                assert got[0] == exp[i]  # bit for bit
        ta, tm = new[0], new[1]


def test_ac_curves_are_one_at_rated_95F_and_follow_gridlabd():
    assert capacity_multiplier(35.0) == pytest.approx(1.0, abs=1e-6)
    assert eir_multiplier(35.0) == pytest.approx(1.0, abs=1e-6)
    # hotter outdoors: less capacity, more power per unit of capacity
    assert capacity_multiplier(40.0) < 1.0 < capacity_multiplier(25.0)
    assert eir_multiplier(40.0) > 1.0 > eir_multiplier(25.0)
    model = HomeThermalModel(_params())
    kw = model.hvac_power_kw(np.ones(model.n), 35.0)
    np.testing.assert_allclose(kw, model.params.ac_rated_kw, rtol=1e-6)


def test_energy_balance_over_a_day_heat_removed_matches_capacity_curve():
    """Integrate the envelope flow on 5-second sub-steps: the AC heat the balance implies equals
    the sensible capacity the curve gives (minus blower heat), and 1-minute states agree."""
    params = archetype_params(np.array([4]))
    coarse = HomeThermalModel(params, step_minutes=1)
    fine = HomeThermalModel(params, step_minutes=5 / 60)
    minutes = np.arange(1440)
    t_out = 24.0 + 8.0 * np.sin(2 * np.pi * (minutes - 540) / 1440)
    ghi = np.clip(900 * np.sin(np.pi * (minutes - 360) / 720), 0, None)
    gains = np.full(1440, 400.0)
    ta, tm = np.array([24.0]), np.array([24.0])
    fa, fm = ta.copy(), tm.copy()
    on = np.array([False])
    ua = params.ua_w_k[0]
    envelope_j = 0.0
    curve_heat_j = 0.0
    u0 = params.air_capacitance_j_k[0] * ta[0] + params.mass_capacitance_j_k[0] * tm[0]
    for m in minutes:
        on = np.array([ta[0] > 24.5 or (on[0] and ta[0] > 23.5)])
        for _ in range(12):
            prev = fa[0]
            fa, fm, _ = fine.step(fa, fm, on, t_out[m], ghi[m], gains[m])
            envelope_j += ua * (t_out[m] - 0.5 * (prev + fa[0])) * 5.0
        curve_heat_j += float(on[0]) * (params.ac_capacity_w[0] * params.ac_sensible_fraction[0]
                                        * capacity_multiplier(t_out[m]) - params.fan_w[0]) * 60.0
        ta, tm, _ = coarse.step(ta, tm, on, t_out[m], ghi[m], gains[m])
        np.testing.assert_allclose([fa[0], fm[0]], [ta[0], tm[0]], atol=1e-9)
    u1 = params.air_capacitance_j_k[0] * ta[0] + params.mass_capacitance_j_k[0] * tm[0]
    gains_j = float(np.sum(gains + params.solar_aperture_m2[0] * ghi) * 60.0)
    removed_by_balance = envelope_j + gains_j - (u1 - u0)
    assert curve_heat_j > 1e7  # the AC really ran
    assert removed_by_balance == pytest.approx(curve_heat_j, rel=2e-4)


def test_bad_parameters_raise_value_error():
    p = _params(2)
    with pytest.raises(ValueError, match="ua_w_k"):
        p.scaled({"ua_w_k": np.array([1.0, -1.0])})
    with pytest.raises(ValueError, match="step_minutes"):
        HomeThermalModel(p, step_minutes=0)
    with pytest.raises(ValueError, match="archetype"):
        archetype_params(np.array([18]))
