"""MPC oracle: every minute, each home's optimal 30-minute on/off plan on its TRUE ETP model.

An *oracle* beyond the paper: it reads the simulator's privileged view
(``env.unwrapped.oracle()``: true thermal model, perfect exogenous forecasts, current state,
lockout) and solves, for every unlocked home, the DPC's own objective
(:func:`gridhvac_env.rewards.dpc_objective`: ``W1·Σu + W2·Σ(Δpv − Δu)² + W_COMFORT·Σv²``, v
the distance in °C of the air temperature outside the comfort band) exactly, then applies
the first action (receding horizon). It is the optimum DPC approximates, so the gap
DPC → MPC says how much the learned policy leaves on the table.

How it is solved exactly and fast. With binary actions and the compressor lockout (minimum
on/off 5 minutes), a 30-minute plan is a sequence of runs of >= 5 minutes: only 7,168 such
plans exist (fewer when the lockout holds the present state). The search evaluates *every*
one of them on the true model, accumulating costs down a prefix tree (29,238 prefixes, each
advanced once with the 2-state exact step), vectorized over homes and prefixes: an
exhaustive, exact search with no solver tolerance, about 20x cheaper than evaluating each
plan separately. A locked home's action is forced and needs no search.
:mod:`gridhvac_env.agents.mpc_milp` holds the same problem as a HiGHS MILP (with a linear
comfort penalty, since HiGHS has no mixed-integer QP); tests check both against brute
force, and ``gridhvac bench dpc`` times the MILP.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.agents.mpc_milp import MPCWeights
from gridhvac_env.constants import HORIZON_STEPS
from gridhvac_env.metrics import comfort_distance_c
from gridhvac_env.rewards import dpc_objective
from gridhvac_env.types import AffineHomes, HomeInfo

@dataclass(frozen=True)
class PlanTree:
    """Every lockout-feasible on/off plan of a horizon, as a prefix tree by minute.

    Level k holds the distinct feasible prefixes of length k + 1: ``parent[k]`` (N_k,) the
    index of each node's prefix at level k - 1 (level 0: the single root, the state now),
    ``u[k]`` (N_k,) its action at minute k, ``du[k]`` (N_k,) the switch u_k - u_{k-1}
    (level 0: relative to the action running now). Leaves (level T - 1) are the plans.
    """

    parent: tuple[np.ndarray, ...]
    u: tuple[np.ndarray, ...]
    du: tuple[np.ndarray, ...]

    @property
    def n_plans(self) -> int:
        return int(self.u[-1].size)

    def plan(self, leaf: np.ndarray) -> np.ndarray:
        """Plans (len(leaf), T) int of the given leaf indices (backtracking)."""
        leaf = np.asarray(leaf, dtype=np.int64)
        T = len(self.u)
        out = np.empty((leaf.size, T), dtype=np.int64)
        node = leaf
        for k in range(T - 1, -1, -1):
            out[:, k] = self.u[k][node]
            node = self.parent[k][node]
        return out


@lru_cache(maxsize=64)
def plan_tree(horizon: int, u_prev: int, forced_steps: int, min_on_min: int, min_off_min: int) -> PlanTree:
    """The :class:`PlanTree` of plans that keep ``u_prev`` for ``forced_steps`` minutes and
    then hold every new state at least ``min_on_min`` / ``min_off_min`` minutes (a run cut by
    the end of the horizon may be shorter)."""
    if horizon < 1 or u_prev not in (0, 1) or forced_steps < 0:
        raise ValueError(f"bad horizon/u_prev/forced_steps: {horizon}, {u_prev}, {forced_steps}")
    need = np.array([max(1, min_off_min), max(1, min_on_min)])
    last = np.array([u_prev])
    run = np.array([need[u_prev] - forced_steps])
    parents, us, dus = [], [], []
    for _ in range(horizon):
        can = run >= need[last]
        idx = np.arange(last.size)
        parent = np.concatenate([idx, idx[can]])
        u = np.concatenate([last, 1 - last[can]])
        run = np.concatenate([run + 1, np.ones(int(can.sum()), dtype=run.dtype)])
        parents.append(parent)
        us.append(u.astype(np.float64))
        dus.append((u - last[parent]).astype(np.float64))
        last = u
    return PlanTree(tuple(parents), tuple(us), tuple(dus))


def solve_horizon_exact(
    a: np.ndarray, c_off: np.ndarray, c_on: np.ndarray, x0: np.ndarray,
    low_c: np.ndarray, high_c: np.ndarray, pv: np.ndarray, u_prev: np.ndarray,
    forced_steps: np.ndarray, min_on_min: int, min_off_min: int,
    weights: MPCWeights = MPCWeights(),
) -> tuple[np.ndarray, np.ndarray]:
    """Exact optimal plans of n homes: every feasible plan is evaluated on the true model.

    Model: x_{k+1} = a x_k + c_off[k] + u_k (c_on[k] - c_off[k]) with x = (t_air_c,
    t_mass_c); shapes a (n,2,2), c_off/c_on (n,T,2), x0 (n,2); low_c, high_c, pv (n,T)
    (bounds index k apply to the air temperature after minute k); u_prev, forced_steps (n,).
    The costs of all plans are accumulated down the :class:`PlanTree` (each prefix once),
    vectorized over homes and prefixes. Returns (plans (n,T) int, costs (n,)), in the units
    of :func:`gridhvac_env.agents.mpc_milp.horizon_cost`.
    """
    w = weights
    n, T, _ = c_off.shape
    u_prev = np.asarray(u_prev).astype(np.int64)
    forced = np.minimum(np.asarray(forced_steps).astype(np.int64), T)
    pv = np.asarray(pv, dtype=np.float64)                            # (n,T)
    delta = c_on - c_off
    plans = np.zeros((n, T), dtype=np.int64)
    costs = np.zeros(n)
    for key in sorted(set(zip(u_prev.tolist(), forced.tolist()))):
        h = np.flatnonzero((u_prev == key[0]) & (forced == key[1]))
        tree = plan_tree(T, key[0], key[1], min_on_min, min_off_min)
        a00, a01 = a[h, 0, 0, None], a[h, 0, 1, None]
        a10, a11 = a[h, 1, 0, None], a[h, 1, 1, None]
        x_air = np.asarray(x0, dtype=np.float64)[h, 0, None]
        x_mass = np.asarray(x0, dtype=np.float64)[h, 1, None]
        cost = np.zeros((h.size, 1))
        for k in range(T):
            par, u = tree.parent[k], tree.u[k]
            pa, pm = x_air[:, par], x_mass[:, par]
            x_air = a00 * pa + a01 * pm + (c_off[h, k, 0, None] + delta[h, k, 0, None] * u)
            x_mass = a10 * pa + a11 * pm + (c_off[h, k, 1, None] + delta[h, k, 1, None] * u)
            v = comfort_distance_c(x_air, low_c[h, k, None], high_c[h, k, None])
            if w.comfort_scale_per_c != 1.0:
                v = w.comfort_scale_per_c * v
            # the minute's objective; its tracking error (Δpv − Δu) with Δu = tree.du (u − du is
            # exactly the previous action for 0/1 plans); minute 0 has no PV change and, unless
            # include_first_switch, no switching charge (u_before := u)
            u_before = u - tree.du[k] if (k > 0 or w.include_first_switch) else u
            pv_now = pv[h, k, None]
            pv_before = pv[h, k - 1, None] if k > 0 else pv_now
            step = dpc_objective(u, u_before, pv_now, pv_before, v, comfort=w.comfort, weights=w.weights)
            cost = cost[:, par] + step
        best = np.argmin(cost, axis=1)
        plans[h] = tree.plan(best)
        costs[h] = cost[np.arange(h.size), best]
    return plans, costs


def horizon_response(a: np.ndarray, c_off: np.ndarray, c_on: np.ndarray,
                     x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The same model as an affine map of the plan, for the MILP form: air temperature after
    minute k = base_c[:, k] + gain_c[:, k] @ u. Shapes as in :func:`solve_horizon_exact`;
    returns base_c (n,T) (AC off throughout) and gain_c (n,T,T) lower-triangular (°C per
    minute of cooling)."""
    n, T, _ = c_off.shape
    delta = c_on - c_off
    base = np.empty((n, T))
    gain = np.zeros((n, T, T))
    x = np.asarray(x0, dtype=np.float64).copy()
    eff = np.zeros((n, T, 2))                  # effect of u_j on the state, j <= k
    for k in range(T):
        x = np.einsum("nij,nj->ni", a, x) + c_off[:, k]
        eff = np.einsum("nij,ntj->nti", a, eff)
        eff[:, k] = delta[:, k]
        base[:, k] = x[:, 0]
        gain[:, k, : k + 1] = eff[:, : k + 1, 0]
    return base, gain


class MPCAgent(BatchAgent):
    """The MPC oracle over the homes of one environment (see the module docstring).

    Parameters: homes (``env.agent_metadata()`` order); ``oracle`` a zero-argument callable
    returning the env's :class:`~gridhvac_env.envs.oracle.OracleView` now; weights of the
    objective (default: the DPC's training objective); horizon in minutes.
    """

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], oracle: Callable[[], object],
                 weights: MPCWeights = MPCWeights(), horizon: int = HORIZON_STEPS):
        super().__init__(homes)
        if not callable(oracle):
            raise ValueError("MPCAgent needs the env's oracle() accessor (use MPCAgent.from_env(env))")
        self._oracle = oracle
        self.weights = weights
        self.horizon = int(horizon)
        self.last_plan_cost: np.ndarray | None = None   # (n,) objective of the plans chosen
        self.solved_homes_total = 0                      # homes searched (not locked)

    @classmethod
    def from_env(cls, env, weights: MPCWeights = MPCWeights()) -> "MPCAgent":
        """Bind to a Gymnasium or PettingZoo GridHVAC env (reads its privileged oracle view)."""
        base = getattr(env, "unwrapped", env)
        if not hasattr(base, "oracle") or not hasattr(base, "agent_metadata"):
            raise ValueError("MPCAgent needs a GridHVAC env exposing oracle() and agent_metadata()")
        return cls(base.agent_metadata(), base.oracle, weights)

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """Actions (n,) from the oracle's state; `observations` only fixes the batch size."""
        view = self._oracle()
        n = len(self.agent_ids)
        if tuple(view.population.names) != self.agent_ids:
            raise ValueError("MPCAgent homes do not match the env's homes (order or ids)")
        if np.asarray(observations).shape[0] != n:
            raise ValueError(f"expected {n} observation rows, got {np.asarray(observations).shape[0]}")
        ac_on = np.asarray(view.ac_on).astype(np.int64)
        actions = ac_on.copy()                      # locked homes keep their state
        free = np.flatnonzero(~np.asarray(view.locked))
        self.last_plan_cost = np.full(n, np.nan)
        if free.size == 0:
            return actions
        T = self.horizon
        minutes = view.minute + np.arange(T)
        model = view.thermal_model
        if not isinstance(model, AffineHomes):
            raise ValueError("MPCAgent plans on an affine home model (x' = A x + c(u), the ETP homes); "
                             "this env's home model has no affine_step")
        c_off = np.empty((n, T, 2))
        c_on = np.empty((n, T, 2))
        a = np.empty((n, 2, 2))
        ghi = view.ghi_w_m2
        for k, m in enumerate(minutes):  # affine_step is vectorized over all homes
            a, c_off[:, k] = model.affine_step(0.0, view.t_out_c[m], ghi[m], view.internal_w[m])
            _, c_on[:, k] = model.affine_step(1.0, view.t_out_c[m], ghi[m], view.internal_w[m])
        a, c_off, c_on = a[free], c_off[free], c_on[free]
        x0 = np.stack([view.t_air_c[free], view.t_mass_c[free]], axis=1)
        low = np.broadcast_to(view.comfort_low_c[free, None], (free.size, T))
        high = np.broadcast_to(view.comfort_high_c[free, None], (free.size, T))
        pv = np.asarray(view.pv_signal[minutes][:, free].T, dtype=np.float64)
        plans, costs = solve_horizon_exact(
            a, c_off, c_on, x0, low, high, pv, ac_on[free], np.zeros(free.size, dtype=np.int64),
            view.lockout.min_on_min, view.lockout.min_off_min, self.weights)
        actions[free] = plans[:, 0]
        self.last_plan_cost[free] = costs
        self.solved_homes_total += int(free.size)
        return actions
