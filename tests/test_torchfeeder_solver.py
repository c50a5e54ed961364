"""The torch power flow's solver paths: a warm start gives the cold start's voltages in fewer
iterations, the convergence check stops at the tolerance, the Woodbury cache returns exactly
``powerflow.woodbury`` through hits, misses and overflows."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gridhvac_env.torchfeeder import BatchedFeeder, PowerFlowError
from gridhvac_env.torchfeeder import powerflow as pf
from gridhvac_env.torchfeeder.batched import WoodburyCache
from gridhvac_env.torchfeeder.loads import pair_currents


@pytest.fixture(scope="module")
def feeder():
    return BatchedFeeder("ieee34", batch_size=4)


def _inputs(feeder: BatchedFeeder, seed: int, scale: float = 1.0):
    rng = np.random.default_rng(seed)
    t = feeder.tables
    res = torch.as_tensor(scale * t.max_load_kw * rng.uniform(0.2, 1.0, (4, len(t.load_names))))
    return res, torch.zeros(4, feeder.network.n_pv, dtype=torch.float64)


def _solve(feeder: BatchedFeeder, y_nom, m, x0, tol_pu: float, max_iter: int = 100, chord=None):
    chord = pf.chord_matrix(feeder.ops, y_nom, x0, m) if chord is None else chord
    return pf.solve(feeder.ops, y_nom, m, x0, tol_pu=tol_pu, max_iter=max_iter, chord=chord)


def test_warm_start_gives_the_cold_start_voltages_in_fewer_iterations(feeder):
    """Warm start: the converged state of the previous minute's loads (5 % lower), with the
    chord preconditioner of the cold start (as `BatchedFeeder.step` keeps one over minutes)."""
    ops = feeder.ops
    taps = torch.tensor([[3, 1, 2, 0, -1, 4]] * 4)
    m = pf.woodbury(ops, taps)
    minute = torch.full((4,), 1000)
    y_prev = feeder.y_nom(*_inputs(feeder, 0, 0.95), minute)
    y_now = feeder.y_nom(*_inputs(feeder, 0), minute)
    cold = pf.no_load_state(ops, m)
    chord = pf.chord_matrix(ops, y_now, cold, m)
    x_prev, _, _ = _solve(feeder, y_prev, m, cold, 1e-9, chord=chord)
    x_cold, c_cold, it_cold = _solve(feeder, y_now, m, cold, 1e-6, chord=chord)
    x_warm, c_warm, it_warm = _solve(feeder, y_now, m, x_prev, 1e-6, chord=chord)
    assert it_warm < it_cold
    dv = (pf.node_voltages(ops, c_warm, m) - pf.node_voltages(ops, c_cold, m)).abs().max()
    assert float(dv) < 1e-6


def test_the_convergence_check_stops_at_the_tolerance(feeder):
    """The returned state's own residual |F(x) - x| is within the tolerance; a looser tolerance
    stops earlier; too few iterations raise PowerFlowError naming every feeder."""
    ops = feeder.ops
    m = pf.woodbury(ops, torch.zeros(4, 6, dtype=torch.int64))
    y = feeder.y_nom(*_inputs(feeder, 1), torch.full((4,), 600))
    x0 = pf.no_load_state(ops, m)
    its = {}
    for tol in (1e-3, 1e-9):
        x, _, its[tol] = _solve(feeder, y, m, x0, tol)
        residual = pf.change_pu(pf.linear_part(ops, pair_currents(ops.branches, y, x, ops.nx), m) - x)
        assert float(residual.max()) <= tol
    assert its[1e-3] < its[1e-9]
    with pytest.raises(PowerFlowError) as err:
        _solve(feeder, y, m, x0, 1e-12, max_iter=1)
    assert err.value.feeders == [0, 1, 2, 3] and err.value.iterations == 1


def test_woodbury_cache_returns_the_matrices_through_hits_misses_and_overflow(feeder):
    ops = feeder.ops
    rng = np.random.default_rng(2)
    cache = WoodburyCache(ops, size=40)
    seen = torch.as_tensor(rng.integers(-3, 4, (30, 6)))
    for k in range(6):                                     # repeats, new vectors, two overflows
        taps = torch.cat([seen[rng.integers(0, 30, 12)], torch.as_tensor(rng.integers(-16, 17, (4 + 4 * k, 6)))])
        assert torch.equal(cache(taps), pf.woodbury(ops, taps))
    assert len(cache._keys) <= cache.size
