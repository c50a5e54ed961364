"""MPC oracle: the exact plan search and the MILP reach the brute-force optimum on toy homes;
the agent respects the lockout in both env forms."""

from __future__ import annotations

import numpy as np
import pytest

from gridhvac_env.agents.mpc import MPCAgent, horizon_response, plan_tree, solve_horizon_exact
from gridhvac_env.agents.mpc_milp import (HorizonMILP, HorizonProblem, MPCWeights, brute_force,
                                          horizon_cost, lockout_feasible)


def toy_homes(n: int, horizon: int, seed: int):
    """A 2-node toy home: air/mass exchange, outdoor gain, AC removes 0.45 °C per minute."""
    rng = np.random.default_rng(seed)
    a = np.broadcast_to(np.array([[0.9, 0.08], [0.01, 0.985]]), (n, 2, 2)).copy()
    t_out = 30.0 + rng.normal(0.0, 1.0, (n, horizon))
    c_off = np.stack([0.02 * t_out + 0.05, 0.005 * t_out], axis=-1)
    c_on = c_off + np.array([-0.45, 0.0])
    x0 = np.stack([rng.uniform(23.5, 25.5, n), rng.uniform(23.0, 25.0, n)], axis=1)
    pv = (rng.random((n, horizon)) < 0.4).astype(float)
    low, high = np.full((n, horizon), 23.5), np.full((n, horizon), 25.5)
    return a, c_off, c_on, x0, low, high, pv


@pytest.mark.parametrize("weights", [MPCWeights(), MPCWeights(comfort="linear", comfort_scale_per_c=0.2)],
                         ids=["squared_comfort", "linear_comfort"])
def test_exact_search_reaches_brute_force_optimum_on_toy_homes(weights):
    for seed in range(12):
        n, T = 4, 10
        a, c_off, c_on, x0, low, high, pv = toy_homes(n, T, seed)
        u_prev, forced = np.array([0, 1, 0, 1]), np.array([0, 0, seed % 4, 2])
        min_on, min_off = 3 + seed % 3, 2 + seed % 4
        plans, costs = solve_horizon_exact(a, c_off, c_on, x0, low, high, pv, u_prev, forced,
                                           min_on, min_off, weights)
        base, gain = horizon_response(a, c_off, c_on, x0)
        for i in range(n):
            p = HorizonProblem(base[i], gain[i], low[i], high[i], pv[i], int(u_prev[i]),
                               int(forced[i]), min_on, min_off)
            _, best = brute_force(p, weights)
            assert costs[i] == pytest.approx(best, abs=1e-9)
            assert horizon_cost(p, plans[i], weights) == pytest.approx(best, abs=1e-9)
            assert lockout_feasible(p, plans[i])


def test_milp_reaches_brute_force_optimum_and_matches_exact_search_at_30_minutes():
    w = MPCWeights(comfort="linear", comfort_scale_per_c=0.2)
    milp = HorizonMILP(w)
    a, c_off, c_on, x0, low, high, pv = toy_homes(6, 10, 3)
    base, gain = horizon_response(a, c_off, c_on, x0)
    for i in range(6):
        p = HorizonProblem(base[i], gain[i], low[i], high[i], pv[i], i % 2, i % 3, 3, 4)
        assert milp.solve(p)[1] == pytest.approx(brute_force(p, w)[1], abs=1e-7)
    a, c_off, c_on, x0, low, high, pv = toy_homes(3, 30, 5)
    u_prev = np.array([0, 1, 0])
    _, costs = solve_horizon_exact(a, c_off, c_on, x0, low, high, pv, u_prev, np.zeros(3, int), 5, 5, w)
    base, gain = horizon_response(a, c_off, c_on, x0)
    for i in range(3):
        u, c = milp.solve(HorizonProblem(base[i], gain[i], low[i], high[i], pv[i], int(u_prev[i]), 0, 5, 5))
        assert c == pytest.approx(costs[i], abs=1e-6)


def test_plan_tree_holds_every_lockout_feasible_plan_once():
    tree = plan_tree(30, 0, 0, 5, 5)
    assert tree.n_plans == 7168
    plans = tree.plan(np.arange(tree.n_plans))
    assert len({p.tobytes() for p in plans}) == tree.n_plans
    p = HorizonProblem(np.zeros(30), np.zeros((30, 30)), np.zeros(30), np.ones(30), np.zeros(30), 0, 0, 5, 5)
    assert all(lockout_feasible(p, u) for u in plans[::97])
    forced = plan_tree(30, 1, 3, 5, 5).plan(np.arange(plan_tree(30, 1, 3, 5, 5).n_plans))
    assert (forced[:, :3] == 1).all()


def test_bad_plan_tree_arguments_raise():
    with pytest.raises(ValueError, match="u_prev"):
        plan_tree(30, 2, 0, 5, 5)
    with pytest.raises(ValueError, match="comfort='linear'"):
        HorizonMILP(MPCWeights(comfort="squared"))
    with pytest.raises(ValueError, match="comfort form"):
        MPCWeights(comfort="cubic")


@pytest.mark.parametrize("form", ["gym", "pettingzoo"])
def test_mpc_agent_short_episode_never_overridden_by_lockout(form):
    from gridhvac_env.envs.gym import GridHVACEnv
    from gridhvac_env.envs.parallel import GridHVACParallelEnv

    kwargs = dict(scenario="nosync", layout="paper", start_minute=720, episode_minutes=4)
    env = GridHVACEnv(**kwargs) if form == "gym" else GridHVACParallelEnv(**kwargs)
    agent = MPCAgent.from_env(env)
    obs, _ = env.reset(seed=0)
    overridden = 0
    for _ in range(4):
        if form == "gym":
            obs, _, _, _, info = env.step(agent.act_array(obs))
            overridden += info["n_overridden"]
        else:
            obs, _, _, _, infos = env.step(agent.act(obs))
            overridden += sum(i["overridden"] for i in infos.values())
    assert overridden == 0
    assert agent.solved_homes_total > 0
    assert np.isfinite(agent.last_plan_cost[~np.isnan(agent.last_plan_cost)]).all()


def test_mpc_agent_needs_an_oracle():
    with pytest.raises(ValueError, match="oracle"):
        MPCAgent.from_env(object())
