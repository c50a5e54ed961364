"""`gridhvac bench dpc`: one batched DPC decision for 470 homes vs one home's MPC decision.

The MPC decision is the 30-minute on/off problem of one unlocked home as a HiGHS MILP
(:class:`gridhvac_env.agents.mpc_milp.HorizonMILP`, linear comfort penalty); also timed is
the exact search the MPC oracle actually uses (:func:`gridhvac_env.agents.mpc.solve_horizon_exact`)
for all the homes at once. Inputs are real: the individual layout's observations and oracle
view at `--minute` of the default day, after a deadband warm-up.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--homes", type=int, default=470, help="homes in the DPC batch")
    p.add_argument("--minute", type=int, default=720, help="minute of day of the decision")
    p.add_argument("--repeats", type=int, default=50, help="timed repetitions (median reported)")
    p.add_argument("--milp-homes", type=int, default=10, help="unlocked homes whose MILP is timed")


def _median_us(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e6)


def _state(minute: int):
    """Observations and oracle view of the individual layout at `minute` (deadband warm-up)."""
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.gym import GridHVACEnv

    warm = 10
    env = GridHVACEnv(scenario="nosync", layout="individual", start_minute=minute - warm,
                      episode_minutes=warm + 5)
    obs, _ = env.reset(seed=0)
    agent = DeadbandAgent(env.agent_metadata())
    for _ in range(warm):
        obs, *_ = env.step(agent.act_array(obs))
    return env, obs


def run(args: argparse.Namespace) -> dict:
    from gridhvac_env.agents.dpc.agent import DPCAgent
    from gridhvac_env.agents.mpc import MPCAgent
    from gridhvac_env.agents.mpc_milp import HorizonMILP, HorizonProblem
    from gridhvac_env.agents.mpc import horizon_response

    env, obs = _state(args.minute)
    homes = env.agent_metadata()
    n = min(args.homes, len(homes))
    dpc = DPCAgent(homes[:n])
    batch = np.ascontiguousarray(obs[:n])
    dpc.act_array(batch)  # warm-up
    dpc_us = _median_us(lambda: dpc.act_array(batch), args.repeats)

    # One unlocked home's MILP, on the same state.
    view = env.oracle()
    mpc = MPCAgent.from_env(env)
    free = np.flatnonzero(~np.asarray(view.locked))[: args.milp_homes]
    T = mpc.horizon
    minutes = view.minute + np.arange(T)
    model = view.thermal_model
    c_off = np.empty((model.n, T, 2))
    c_on = np.empty((model.n, T, 2))
    for k, m in enumerate(minutes):
        a, c_off[:, k] = model.affine_step(0.0, view.t_out_c[m], view.ghi_w_m2[m], view.internal_w[m])
        _, c_on[:, k] = model.affine_step(1.0, view.t_out_c[m], view.ghi_w_m2[m], view.internal_w[m])
    x0 = np.stack([view.t_air_c, view.t_mass_c], axis=1)
    base, gain = horizon_response(a[free], c_off[free], c_on[free], x0[free])
    milp = HorizonMILP()
    problems = [HorizonProblem(base[i], gain[i], np.full(T, view.comfort_low_c[h]),
                               np.full(T, view.comfort_high_c[h]),
                               np.asarray(view.pv_signal[minutes, h], dtype=float),
                               int(view.ac_on[h]), 0, view.lockout.min_on_min, view.lockout.min_off_min)
                for i, h in enumerate(free)]
    milp_us = float(np.median([_median_us(lambda p=p: milp.solve(p), max(3, args.repeats // 10))
                               for p in problems]))
    mpc_obs = np.asarray(obs)
    mpc_us = _median_us(lambda: mpc.act_array(mpc_obs), max(3, args.repeats // 10))
    n_free_all = int((~np.asarray(view.locked)).sum())
    return {
        "dpc_decision_us": round(dpc_us, 1),
        "n_homes": n,
        "dpc_decision_us_per_home": round(dpc_us / n, 3),
        "mpc_milp_decision_us_one_home": round(milp_us, 1),
        "speedup_per_home": round(milp_us / (dpc_us / n), 1),
        "mpc_exact_search_us_all_homes": round(mpc_us, 1),
        "mpc_exact_search_homes_searched": n_free_all,
        "mpc_exact_search_us_per_searched_home": round(mpc_us / max(1, n_free_all), 1),
        "milp_homes_timed": int(free.size),
        "minute": args.minute,
    }
