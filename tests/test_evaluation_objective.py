"""The DPC objective written once (gridhvac_env.rewards.dpc_objective) and every user of it:
env rewards, DPC's closed-loop loss, the DPC closed-loop report, the MPC oracle's costs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gridhvac_env.constants import W1_CONTROL, W2_PV_TRACKING, W_COMFORT
from gridhvac_env.rewards import (REWARDS, ObjectiveWeights, RewardInputs, dpc_objective, resolve_reward,
                                  weighted_sum)

U = np.array([1.0, 0.0, 1.0, 1.0])
U_PREV = np.array([0.0, 0.0, 1.0, 0.0])
PV = np.array([1.0, 0.0, 0.5, 0.0])
PV_PREV = np.array([0.0, 1.0, 0.5, 0.0])
V = np.array([0.0, 0.5, 2.0, 0.1])


def _by_hand(comfort_power: int) -> np.ndarray:
    e = (PV - PV_PREV) - (U - U_PREV)
    return W1_CONTROL * U + W2_PV_TRACKING * e**2 + W_COMFORT * V**comfort_power


def test_objective_has_the_explicit_comfort_form():
    np.testing.assert_allclose(dpc_objective(U, U_PREV, PV, PV_PREV, V), _by_hand(2))
    np.testing.assert_allclose(dpc_objective(U, U_PREV, PV, PV_PREV, V, comfort="linear"), _by_hand(1))
    # home 0 tracks the PV step exactly: only the control cost remains
    assert dpc_objective(U, U_PREV, PV, PV_PREV, V)[0] == W1_CONTROL
    with pytest.raises(ValueError, match="comfort form"):
        dpc_objective(U, U_PREV, PV, PV_PREV, V, comfort="cubic")
    heavy = dpc_objective(U, U_PREV, PV, PV_PREV, V, weights=ObjectiveWeights(comfort=100.0))
    assert heavy[2] == pytest.approx(W1_CONTROL + 100.0 * 4.0)


def test_objective_is_the_same_arithmetic_on_torch_tensors():
    t = [torch.tensor(x, dtype=torch.float64, requires_grad=True) for x in (U, U_PREV, PV, PV_PREV, V)]
    out = dpc_objective(*t)
    assert np.array_equal(out.detach().numpy(), dpc_objective(U, U_PREV, PV, PV_PREV, V))
    out.sum().backward()
    assert t[4].grad is not None and float(t[4].grad[2]) == pytest.approx(2 * W_COMFORT * 2.0)


def test_weighted_sum_of_summed_terms_equals_the_sum_of_minutes():
    e = (PV - PV_PREV) - (U - U_PREV)
    total = weighted_sum(U.sum(), (e * e).sum(), (V * V).sum())
    assert total == pytest.approx(dpc_objective(U, U_PREV, PV, PV_PREV, V).sum(), rel=1e-14)


def _inputs() -> RewardInputs:
    return RewardInputs(ac_on=U, ac_on_prev=U_PREV, pv_fraction=PV * 0.7, pv_fraction_prev=PV_PREV * 0.9,
                        pv_signal=PV.round(), pv_signal_prev=PV_PREV.round(), comfort_violation_c=V,
                        v_bus_pu=np.full(4, 1.02))


def test_rewards_are_named_for_what_they_are():
    ri = _inputs()
    sig_e = (ri.pv_signal - ri.pv_signal_prev) - (U - U_PREV)
    frac_e = (ri.pv_fraction - ri.pv_fraction_prev) - (U - U_PREV)
    np.testing.assert_allclose(REWARDS["dpc_objective"](ri),
                               -(W1_CONTROL * U + W2_PV_TRACKING * sig_e**2 + W_COMFORT * V**2))
    # the default keeps the v0 'dpc' arithmetic bit for bit (in-place order of the old code)
    old = frac_e * frac_e
    old *= W2_PV_TRACKING
    old += W1_CONTROL * U
    old += W_COMFORT * V
    assert np.array_equal(REWARDS["linear_comfort"](ri), -old)
    np.testing.assert_allclose(REWARDS["linear_comfort_pv_signal"](ri),
                               -(W1_CONTROL * U + W2_PV_TRACKING * sig_e**2 + W_COMFORT * V))
    np.testing.assert_allclose(REWARDS["grid"](ri), -old - 0.02 / 0.05)


@pytest.mark.parametrize("old, new", [("dpc", "linear_comfort"), ("dpc_binary", "linear_comfort_pv_signal")])
def test_v0_reward_names_say_what_they_became(old, new):
    with pytest.raises(ValueError, match=f"'{new}'.*'dpc_objective'"):
        resolve_reward(old)


def test_env_dpc_objective_reward_is_minus_the_objective_of_the_minute():
    from gridhvac_env.envs.gym import GridHVACEnv

    env = GridHVACEnv(start_minute=700, episode_minutes=4, reward="dpc_objective")
    env.reset(seed=1)
    core = env.core
    rng = np.random.default_rng(1)
    prev = core.ac_on.astype(float)
    for _ in range(4):
        m = core.minute
        env.step(rng.integers(0, 2, env.n_agents))
        sig = core.data.pv_signal_home_major
        u = core.ac_on.astype(float)
        e = (sig[:, m] - sig[:, m - 1]) - (u - prev)
        v = core.comfort_violation_c
        np.testing.assert_allclose(core.rewards, -(W1_CONTROL * u + W2_PV_TRACKING * e * e + W_COMFORT * v * v),
                                   rtol=0, atol=1e-12)
        prev = u


def test_dpc_loss_is_the_objective_over_the_horizon():
    from gridhvac_env.agents.dpc.objective import Rollout

    r = Rollout(u=torch.zeros(1), action=torch.zeros(1), x=torch.zeros(1), control=torch.tensor([3.0]),
                tracking=torch.tensor([2.0]), violation=torch.tensor([0.5]), violation_c_min=torch.tensor([1.0]))
    assert float(r.loss()) == W1_CONTROL * 3.0 + W2_PV_TRACKING * 2.0 + W_COMFORT * 0.5


def test_mpc_horizon_cost_is_the_sum_of_minute_objectives():
    from gridhvac_env.agents.mpc_milp import HorizonProblem, MPCWeights, horizon_cost

    T = 6
    u = np.array([0, 1, 1, 0, 0, 1])
    pv = np.array([0.0, 1.0, 1.0, 1.0, 0.0, 0.0])
    base = np.array([25.0, 25.6, 26.0, 25.2, 25.9, 26.3])
    p = HorizonProblem(base, np.zeros((T, T)), np.full(T, 21.0), np.full(T, 25.5), pv, 0, 0)
    dist = np.maximum(base - 25.5, 0.0)
    want = dpc_objective(u[1:].astype(float), u[:-1], pv[1:], pv[:-1], dist[1:]).sum() + \
        dpc_objective(float(u[0]), float(u[0]), pv[0], pv[0], dist[0])
    assert horizon_cost(p, u) == pytest.approx(want, rel=1e-14)
    first = MPCWeights(include_first_switch=True)
    assert horizon_cost(p, u, first) == pytest.approx(want, rel=1e-14)       # u_0 = u_prev = 0
    assert horizon_cost(p, 1 - u, first) - horizon_cost(p, 1 - u) == pytest.approx(W2_PV_TRACKING)
