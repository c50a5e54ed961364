"""The 30-minute on/off problem of one home (the paper's DPC objective) as an exact MILP.

Owns the problem's linear form and its HiGHS model; :mod:`gridhvac_env.agents.mpc` feeds it
from the environment's true ETP model.

Problem (paper eq. 1-3, weights from :mod:`gridhvac_env.constants`), for actions
``u_0 .. u_{T-1}`` in {0, 1} and air temperatures ``y_1 .. y_T`` after each action::

    min  W1 * sum_k u_k
       + W2 * sum_{k>=1} ((pv_k - pv_{k-1}) - (u_k - u_{k-1}))^2
       + W_COMFORT * sum_k c(comfort_scale_per_c * dist(y_{k+1}, [low_k, high_k]))
    s.t. y = base_c + gain_c @ u                (true ETP model, affine in u)
         compressor lockout (minimum on / off minutes, including the current run)

Because ``u`` is binary, ``du = u_k - u_{k-1}`` lies in {-1, 0, 1} and the quadratic term is
exact in linear form: ``(a - du)^2 = a^2 - 2 a du + |du|`` with ``du = on_k - off_k`` and
``|du| = on_k + off_k`` for switch-on / switch-off variables ``on_k, off_k >= 0`` with
``on_k + off_k <= 1``.  The comfort distance is one slack per minute.  So the MILP solves
the paper's objective exactly (no linearization error) with the linear comfort form c(v) = v;
:func:`horizon_cost` evaluates either form through :func:`gridhvac_env.rewards.dpc_objective`'s
terms (the one definition of the objective).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import highspy
import numpy as np
import scipy.sparse as sp

from gridhvac_env.rewards import (PAPER_WEIGHTS, ObjectiveWeights, check_comfort_form, comfort_penalty,
                                   pv_tracking_error, weighted_sum)


@dataclass(frozen=True)
class MPCWeights:
    """The objective the MPC minimizes. Defaults: what DPC is trained on
    (:func:`gridhvac_env.rewards.dpc_objective`, paper weights, comfort distance in °C, squared)."""

    weights: ObjectiveWeights = PAPER_WEIGHTS
    comfort: str = "squared"
    """Comfort form of :data:`gridhvac_env.rewards.COMFORT_FORMS` (the MILP needs ``"linear"``)."""
    comfort_scale_per_c: float = 1.0
    """The comfort distance is multiplied by this before the comfort form is applied."""
    include_first_switch: bool = False
    """Also charge the switch from the action now running to u_0 (the paper sums t = 2..T)."""

    def __post_init__(self) -> None:
        check_comfort_form(self.comfort)


@dataclass(frozen=True)
class HorizonProblem:
    """One home's horizon problem in linear form (T = horizon length in minutes)."""

    base_c: np.ndarray      # (T,) air temperature after minute k with the AC off throughout, °C
    gain_c: np.ndarray      # (T, T) lower-triangular: effect of u_j on air temperature after minute k, °C
    low_c: np.ndarray       # (T,) lower comfort bound for the temperature after minute k, °C
    high_c: np.ndarray      # (T,) upper comfort bound, °C
    pv: np.ndarray          # (T,) PV signal during minute k (the paper's binary pv, 0..1)
    u_prev: int             # action running now (0 off, 1 on)
    forced_steps: int       # leading minutes whose action the lockout forces to u_prev
    min_on_min: int = 1     # minimum on time, minutes (1 = no constraint)
    min_off_min: int = 1    # minimum off time, minutes

    @property
    def horizon(self) -> int:
        return int(self.base_c.shape[0])


def horizon_cost(problem: HorizonProblem, u: np.ndarray, weights: MPCWeights = MPCWeights()) -> float:
    """Objective value of action sequence `u` (T,) in {0, 1} (no feasibility check)."""
    u = np.asarray(u, dtype=np.float64)
    y = problem.base_c + problem.gain_c @ u
    dist = np.maximum(y - problem.high_c, 0.0) + np.maximum(problem.low_c - y, 0.0)
    pv = np.asarray(problem.pv, dtype=np.float64)
    e = pv_tracking_error(u[1:], u[:-1], pv[1:], pv[:-1])
    tracking = np.sum(e * e)
    if weights.include_first_switch:    # no PV change before u_0
        e0 = pv_tracking_error(u[0], float(problem.u_prev), pv[0], pv[0])
        tracking += e0 * e0
    comfort = np.sum(comfort_penalty(weights.comfort_scale_per_c * dist, weights.comfort))
    return float(weighted_sum(u.sum(), tracking, comfort, weights.weights))


def lockout_feasible(problem: HorizonProblem, u: np.ndarray) -> bool:
    """True if `u` respects the forced leading steps and the minimum on/off times."""
    u = np.asarray(u).astype(int)
    if np.any(u[: problem.forced_steps] != problem.u_prev):
        return False
    seq = np.concatenate([[problem.u_prev], u])
    for k in range(1, seq.size):
        if seq[k] != seq[k - 1]:
            need = problem.min_on_min if seq[k] == 1 else problem.min_off_min
            run = seq[k : k + need]
            if np.any(run != seq[k]):
                return False
    return True


def _quiet_highs() -> highspy.Highs:
    """A HiGHS instance with its start-up banner kept off stdout (it would corrupt the JSON
    that ``gridhvac bench`` prints); the banner is written by C++ before any option is set."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            h = highspy.Highs()
            h.setOptionValue("output_flag", False)
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return h


class HorizonMILP:
    """HiGHS model of :class:`HorizonProblem` (one reusable solver instance).

    Columns: u (T, binary), on (T), off (T), e (T, comfort distance); index k = minute.
    """

    def __init__(self, weights: MPCWeights = MPCWeights(comfort="linear")):
        if weights.comfort != "linear":
            raise ValueError("the MILP takes the linear comfort penalty (comfort='linear'); the "
                             "squared penalty is solved exactly by mpc.solve_horizon_exact")
        self.weights = weights
        self._highs = _quiet_highs()
        self._highs.setOptionValue("output_flag", False)
        self._highs.setOptionValue("mip_rel_gap", 0.0)
        self._highs.setOptionValue("mip_abs_gap", 1e-9)
        self._highs.setOptionValue("threads", 1)
        self._structure: dict[tuple[int, int, int], tuple] = {}

    # -- structure that depends only on (T, min_on, min_off) --------------------------------
    def _static_rows(self, T: int, min_on: int, min_off: int):
        key = (T, min_on, min_off)
        if key in self._structure:
            return self._structure[key]
        U, ON, OFF = 0, T, 2 * T
        rows, cols, vals, lo, hi = [], [], [], [], []
        r = 0
        for k in range(T):  # on_k - off_k - u_k + u_{k-1} = 0  (u_{-1} = u_prev in the bound)
            rows += [r, r, r]
            cols += [ON + k, OFF + k, U + k]
            vals += [1.0, -1.0, -1.0]
            if k > 0:
                rows.append(r); cols.append(U + k - 1); vals.append(1.0)
            lo.append(0.0); hi.append(0.0)  # k = 0 row bound set per problem
            r += 1
        for k in range(T):  # on_k + off_k <= 1
            rows += [r, r]; cols += [ON + k, OFF + k]; vals += [1.0, 1.0]
            lo.append(-np.inf); hi.append(1.0); r += 1
        # minimum on / off times, the tight (convex hull) form of Rajan & Takriti (2005):
        #   sum_{tau = k-min_on+1 .. k} on_tau <= u_k ;  sum_{tau = k-min_off+1 .. k} off_tau <= 1 - u_k
        for k in range(T):
            if min_on > 1:
                taus = list(range(max(0, k - min_on + 1), k + 1))
                rows += [r] * (len(taus) + 1); cols += [ON + t for t in taus] + [U + k]
                vals += [1.0] * len(taus) + [-1.0]
                lo.append(-np.inf); hi.append(0.0); r += 1
            if min_off > 1:
                taus = list(range(max(0, k - min_off + 1), k + 1))
                rows += [r] * (len(taus) + 1); cols += [OFF + t for t in taus] + [U + k]
                vals += [1.0] * len(taus) + [1.0]
                lo.append(-np.inf); hi.append(1.0); r += 1
        static = (np.array(rows), np.array(cols), np.array(vals), np.array(lo), np.array(hi), r)
        self._structure[key] = static
        return static

    def solve(self, problem: HorizonProblem) -> tuple[np.ndarray, float]:
        """Optimal actions (T,) int and the objective value (same units as :func:`horizon_cost`)."""
        w = self.weights
        ow = w.weights
        T = problem.horizon
        if problem.gain_c.shape != (T, T):
            raise ValueError(f"gain_c must be ({T}, {T}), got {problem.gain_c.shape}")
        U, ON, OFF, E = 0, T, 2 * T, 3 * T
        n_col = 4 * T
        s_rows, s_cols, s_vals, s_lo, s_hi, n_static = self._static_rows(
            T, int(problem.min_on_min), int(problem.min_off_min))
        s_lo = s_lo.copy(); s_hi = s_hi.copy()
        s_lo[0] = s_hi[0] = -float(problem.u_prev)
        # comfort rows: e_k - gain_k @ u >= base_k - high_k ; e_k + gain_k @ u >= low_k - base_k
        g = np.tril(np.asarray(problem.gain_c, dtype=np.float64))
        gk, gj = np.nonzero(g)
        gv = g[gk, gj]
        r_up = n_static + np.arange(T)
        r_dn = n_static + T + np.arange(T)
        rows = np.concatenate([s_rows, r_up, gk + n_static, r_dn, gk + n_static + T])
        cols = np.concatenate([s_cols, E + np.arange(T), U + gj, E + np.arange(T), U + gj])
        vals = np.concatenate([s_vals, np.ones(T), -gv, np.ones(T), gv])
        row_lo = np.concatenate([s_lo, problem.base_c - problem.high_c, problem.low_c - problem.base_c])
        row_hi = np.concatenate([s_hi, np.full(2 * T, np.inf)])
        n_row = n_static + 2 * T
        a = sp.csr_matrix((vals, (rows, cols)), shape=(n_row, n_col))

        # costs: W1 u ; W2 (-2 a (on - off) + (on + off)) for k >= 1 (+ k = 0 if asked) ; Wc e
        dpv = np.zeros(T)
        dpv[1:] = np.diff(np.asarray(problem.pv, dtype=np.float64))
        switch_w = np.full(T, ow.pv_tracking)
        if not w.include_first_switch:
            switch_w[0] = 0.0
        cost = np.concatenate([
            np.full(T, ow.control),
            switch_w * (1.0 - 2.0 * dpv),
            switch_w * (1.0 + 2.0 * dpv),
            np.full(T, ow.comfort * w.comfort_scale_per_c),
        ])
        offset = float(np.sum(switch_w * dpv**2))
        col_lo = np.zeros(n_col)
        col_hi = np.concatenate([np.ones(3 * T), np.full(T, np.inf)])
        forced = int(min(problem.forced_steps, T))
        col_lo[U : U + forced] = col_hi[U : U + forced] = float(problem.u_prev)

        lp = highspy.HighsLp()
        lp.num_col_ = n_col
        lp.num_row_ = n_row
        lp.col_cost_ = cost
        lp.offset_ = offset
        lp.col_lower_ = col_lo
        lp.col_upper_ = col_hi
        lp.row_lower_ = row_lo
        lp.row_upper_ = row_hi
        lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
        lp.a_matrix_.start_ = a.indptr.astype(np.int32)
        lp.a_matrix_.index_ = a.indices.astype(np.int32)
        lp.a_matrix_.value_ = a.data
        lp.a_matrix_.num_col_ = n_col
        lp.a_matrix_.num_row_ = n_row
        lp.integrality_ = [highspy.HighsVarType.kInteger] * T + [highspy.HighsVarType.kContinuous] * (3 * T)
        h = self._highs
        h.clearModel()
        h.passModel(lp)
        h.run()
        status = h.getModelStatus()
        if status != highspy.HighsModelStatus.kOptimal:
            raise RuntimeError(f"HiGHS did not solve the horizon MILP: {h.modelStatusToString(status)}")
        x = np.asarray(h.getSolution().col_value)
        return np.rint(x[U : U + T]).astype(np.int64), float(h.getInfo().objective_function_value)


def brute_force(problem: HorizonProblem, weights: MPCWeights = MPCWeights()) -> tuple[np.ndarray, float]:
    """Exhaustive optimum over all 2^T lockout-feasible sequences (for tests; T <= 16)."""
    T = problem.horizon
    if T > 16:
        raise ValueError(f"brute force is for short horizons (T <= 16), got T = {T}")
    best_u, best = None, np.inf
    for code in range(2**T):
        u = (code >> np.arange(T)) & 1
        if not lockout_feasible(problem, u):
            continue
        c = horizon_cost(problem, u, weights)
        if c < best - 1e-12:
            best_u, best = u.astype(np.int64), c
    return best_u, float(best)
