"""DPC blocks: stacked MLPs, the RK4 integrator, the classifier and the closed-loop objective."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gridhvac_env.constants import HORIZON_STEPS, W1_CONTROL, W2_PV_TRACKING, W_COMFORT

from gridhvac_env.agents.dpc.evaluate import classifier_stats
from gridhvac_env.agents.dpc.fit import FitConfig, fit_classifier
from gridhvac_env.agents.dpc.models import (DT_HORIZON_UNITS, POLICY_INPUTS, StackedMLP, TempScale,
                                            make_classifier, make_node_mlp, make_policy, node_rollout, rk4_step)
from gridhvac_env.agents.dpc.objective import HorizonBatch, closed_loop

H = HORIZON_STEPS


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


def test_table_ii_sizes():
    assert make_node_mlp(1).sizes == (3, 100, 100, 1)
    assert make_classifier(1).sizes == (1, 64, 64, 1)
    assert make_policy(1).sizes == (POLICY_INPUTS, 100, 100, 1) and POLICY_INPUTS == 1 + 4 * H


def test_stacked_models_do_not_mix_and_match_their_single_copies():
    stack = make_policy(3, seeds=[5, 6, 7])
    x = torch.rand(3, 8, POLICY_INPUTS)
    y = stack(x)
    for i in range(3):
        single = StackedMLP.from_arrays([stack.arrays(i)], "relu", "sigmoid")
        assert torch.allclose(single(x[i:i + 1]), y[i:i + 1], atol=1e-6)
    x2 = x.clone()
    x2[1] += 1.0  # changing model 1's input must not touch models 0 and 2
    y2 = stack(x2)
    assert torch.equal(y2[0], y[0]) and torch.equal(y2[2], y[2]) and not torch.equal(y2[1], y[1])


def test_initial_weights_depend_only_on_the_models_own_seed():
    a = make_node_mlp(2, seeds=[11, 12])
    b = make_node_mlp(1, seeds=[12])
    for k, v in b.arrays(0).items():
        np.testing.assert_array_equal(a.arrays(1)[k], v)
    with pytest.raises(ValueError, match="one seed per model"):
        make_node_mlp(2, seeds=[1])


def test_rk4_matches_a_fine_euler_integration_of_the_same_network():
    rhs = make_node_mlp(2, seeds=[1, 2]).double()  # float64 so the 2000 Euler steps do not drift
    with torch.no_grad():
        x = torch.full((2, 4, 1), 0.5, dtype=torch.float64)
        exo = torch.rand(2, 4, 1, dtype=torch.float64)
        u = torch.tensor([0.0, 1.0, 0.0, 1.0], dtype=torch.float64).view(1, 4, 1).expand(2, -1, -1)
        rk = rk4_step(rhs, x, exo, u)
        fine = x.clone()
        n = 2000
        for _ in range(n):
            fine = fine + DT_HORIZON_UNITS / n * rhs(torch.cat([fine, exo, u], dim=-1))
    assert torch.allclose(rk, fine, atol=1e-6)  # Euler's own error is O(1/n)
    assert not torch.allclose(rk, x)  # the network does move the state


def test_rollout_is_causal_and_holds_the_ac_mode_over_each_minute():
    rhs = make_node_mlp(1, seeds=[3])
    x0 = torch.full((1, 1), 0.6)
    exo = torch.full((1, 1, H, 1), 0.7)
    u_off = torch.zeros(1, 1, H)
    u_switch = u_off.clone()
    u_switch[..., 10:] = 1.0
    with torch.no_grad():
        a, b = node_rollout(rhs, x0, exo, u_off), node_rollout(rhs, x0, exo, u_switch)
    assert torch.equal(a[..., :10], b[..., :10])  # minutes before the switch are untouched
    assert not torch.equal(a[..., 10], b[..., 10])  # the switch acts from its own minute on


def test_classifier_learns_rounding():
    fit = fit_classifier([1], FitConfig(batch_per_model=512, iters_per_epoch=40, max_epochs=6, patience=6,
                                        lr=3e-3, lr_decay_per_epoch=0.9), progress=False)
    stats = classifier_stats(fit.model)
    assert stats["rounding_accuracy"][0] > 0.97
    assert stats["mean_distance"][0] < 0.1
    with torch.no_grad():
        y = fit.model(torch.tensor([[[0.05], [0.95]]]))[0, :, 0]
    assert y[0] < 0.2 and y[1] > 0.8


class _Const(torch.nn.Module):
    """A 'network' with a constant output (for hand-checkable objective values)."""

    def __init__(self, value: float):
        super().__init__()
        self.value = value

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.full(x.shape[:-1] + (1,), self.value)


def _zero_node() -> StackedMLP:
    node = make_node_mlp(1)
    with torch.no_grad():
        for p in node.parameters():
            p.zero_()
    return node  # dT/dt = 0 everywhere


def test_objective_terms_by_hand():
    """NODE frozen at dx/dt = 0, AC always on, PV switching on once, T_in 1 °C above the band."""
    scale = TempScale(np.array([10.0]), np.array([40.0]))
    low, span = scale.to_torch()
    norm = lambda c: (c - 10.0) / 30.0  # noqa: E731
    pv = torch.zeros(1, 1, 2 * H)
    pv[..., 12:] = 1.0
    batch = HorizonBatch(x0=torch.full((1, 1), norm(26.0)), low=torch.full((1, 1, 2 * H), norm(23.0)),
                         high=torch.full((1, 1, 2 * H), norm(25.0)), pv_signal=pv,
                         t_out=torch.full((1, 1, 2 * H), norm(30.0)), exo=torch.full((1, 1, 2 * H, 1), norm(30.0)))
    ro = closed_loop(_Const(1.0), lambda a: a, _zero_node(), batch, low, span)
    assert torch.allclose(ro.u, torch.ones(1, 1, H))
    assert ro.control.item() == pytest.approx(H)
    assert ro.tracking.item() == pytest.approx(1.0)          # one PV step, u constant
    assert ro.violation.item() == pytest.approx(H * 1.0, rel=1e-4)   # 1 °C above for H minutes, squared
    assert ro.violation_c_min.item() == pytest.approx(H * 1.0, rel=1e-4)
    assert ro.loss().item() == pytest.approx(W1_CONTROL * H + W2_PV_TRACKING * 1.0 + W_COMFORT * H, rel=1e-4)
    with pytest.raises(ValueError, match="2 \\* horizon|minutes"):
        short = HorizonBatch(batch.x0, batch.low[..., :H], batch.high[..., :H], pv[..., :H],
                             batch.t_out[..., :H], batch.exo[..., :H, :])
        closed_loop(_Const(1.0), lambda a: a, _zero_node(), short, low, span)


def test_straight_through_keeps_the_forward_value_and_passes_gradient():
    clf = make_classifier(1, seeds=[0])
    with torch.no_grad():  # make it a steep step, like a trained classifier
        for w in clf.weights:
            w.mul_(30.0)
    node = make_node_mlp(1, seeds=[1])
    policy = make_policy(1, seeds=[2])
    scale = TempScale(np.array([10.0]), np.array([40.0]))
    low, span = scale.to_torch()
    gen = torch.Generator().manual_seed(0)
    batch = HorizonBatch(x0=torch.rand(1, 4, generator=gen), low=torch.full((1, 4, 2 * H), 0.4),
                         high=torch.full((1, 4, 2 * H), 0.5), pv_signal=torch.zeros(1, 4, 2 * H),
                         t_out=torch.full((1, 4, 2 * H), 0.6), exo=torch.full((1, 4, 2 * H, 1), 0.6))
    with torch.no_grad():
        plain = closed_loop(policy, clf, node, batch, low, span, straight_through=False)
    ste = closed_loop(policy, clf, node, batch, low, span, straight_through=True)
    assert torch.equal(plain.u, ste.u.detach())
    ste.loss().sum().backward()
    assert policy.weights[0].grad is not None and policy.weights[0].grad.abs().sum() > 0


def test_temp_scale_rejects_an_empty_range():
    with pytest.raises(ValueError, match="high_c > low_c"):
        TempScale(np.array([20.0]), np.array([20.0]))
