"""`gridhvac bench batched`: env-steps/s of the batched env at B = 1, 64, 1024 vs the OpenDSS env.

One env-step = one minute of one GridHVAC env: the homes, the feeder (power flow and RegControl
loop), rewards, the observation of every home and the record the metrics need. The batched env
(``gym.make_vec("GridHVAC-Batched-NoSync-v1", num_envs=B)``: B sub-envs on B torch feeders) is
timed over ``--steps`` minutes from ``--start-minute`` (16:00 by default: PV ramping down, homes
cooling, the regulators moving), reset with ``--seed``; the reference is the OpenDSS env
(``GridHVAC-NoSync-v1``) on the same window, timed right before every batched timing (each ratio
uses its neighbour, so that a shared machine's changing load affects both alike). Both are
driven by the deadband agent, whose decision is computed outside the timed ``step`` calls;
construction and reset are not timed (nor, with ``--compile``, the compilation: one untimed
warm-up episode). Reported: wall-clock rates (``steps_per_s``, ``ratio_vs_opendss``) and,
because shared machines preempt, the same from process CPU time (``cpu_*``), per torch thread
count and dtype; ``--feeder`` adds the feeders alone (``BatchedFeeder.step`` vs ``Feeder.step``).
"""

from __future__ import annotations

import argparse
import os
import time

from typing import TYPE_CHECKING

import numpy as np

from gridhvac_env.constants import STEPS_PER_DAY

if TYPE_CHECKING:
    from gridhvac_env.grid.feeder import Feeder

TARGET_RATIO_1024 = 20.0
_DTYPES = ("float32", "float64")
"""Feeder dtypes by name (torch's; torch is imported when a benchmark runs, not to parse its arguments)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 64, 1024],
                        help="sub-envs per batch (default: 1 64 1024)")
    parser.add_argument("--threads", type=int, nargs="+", default=[1],
                        help="torch.set_num_threads values; the first gives the headline keys (default: 1)")
    parser.add_argument("--dtype", nargs="+", choices=sorted(_DTYPES), default=["float32"],
                        help="feeder dtypes; the first gives the headline keys (default: float32)")
    parser.add_argument("--steps", type=int, default=60, help="consecutive minutes timed (default: 60)")
    parser.add_argument("--start-minute", type=int, default=960, help="first minute of the window (default: 960)")
    parser.add_argument("--seed", type=int, default=0, help="reset seed of both envs (default: 0)")
    parser.add_argument("--scenario", default="nosync", help="scenario row (default: nosync)")
    parser.add_argument("--compile", action="store_true", help="also time the torch.compile'd power flow")
    parser.add_argument("--feeder", action="store_true",
                        help="also time the feeders alone (BatchedFeeder.step vs the OpenDSS Feeder.step)")


# --- the envs ---------------------------------------------------------------------------------
def _episode(env, act, steps: int, seed: int) -> tuple[float, float]:
    """(wall s, CPU s) of `steps` env.step calls after a reset (the agent's decision untimed)."""
    from gridhvac_env.envs.batched import BatchedGridHVACVectorEnv

    obs, _ = env.reset(seed=seed)
    batched = isinstance(env, BatchedGridHVACVectorEnv)
    wall = cpu = 0.0
    for _ in range(steps):
        action = act(obs.reshape(-1, obs.shape[-1])).reshape(obs.shape[:-1]) if batched else act(obs)
        w0, c0 = time.perf_counter(), time.process_time()
        obs, *_ = env.step(action)
        wall, cpu = wall + time.perf_counter() - w0, cpu + time.process_time() - c0
    return wall, cpu


def env_rates(args: argparse.Namespace, sizes: list[int], threads: list[int], dtypes: list[str],
              compile_too: bool) -> tuple[dict, list[tuple[float, float]]]:
    """Per variant: the batched env's wall and CPU seconds per batch size, each next to an
    OpenDSS env episode on the same window; and every OpenDSS timing."""
    import torch

    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.batched import BatchedGridHVACVectorEnv
    from gridhvac_env.envs.gym import GridHVACEnv

    steps, start, seed = args.steps, args.start_minute, args.seed
    window = {"scenario": args.scenario, "start_minute": start, "episode_minutes": steps}
    ref = GridHVACEnv(**window)
    act = DeadbandAgent(ref.agent_metadata()).act_array
    dss: list[tuple[float, float]] = []
    results: dict[str, dict] = {}
    try:
        for n_threads in threads:
            torch.set_num_threads(n_threads)
            for dname, compiled in [(d, False) for d in dtypes] + ([(dtypes[0], True)] if compile_too else []):
                key = f"{dname}{'+compile' if compiled else ''}/threads={n_threads}"
                row: dict[str, dict] = {"wall_s": {}, "cpu_s": {}, "dss_wall_s": {}, "dss_cpu_s": {}}
                for b in sizes:
                    env = BatchedGridHVACVectorEnv(b, dtype=dname, compile=compiled, **window)
                    if compiled:                                     # compile and warm up, untimed
                        _episode(env, act, steps, seed)
                    d_wall, d_cpu = _episode(ref, act, steps, seed)
                    wall, cpu = _episode(env, act, steps, seed)
                    env.close()
                    row["wall_s"][str(b)], row["cpu_s"][str(b)] = wall, cpu
                    row["dss_wall_s"][str(b)], row["dss_cpu_s"][str(b)] = d_wall, d_cpu
                    dss.append((d_wall, d_cpu))
                results[key] = row
    finally:
        ref.close()
    return results, dss


# --- the feeders alone (phase 1) ----------------------------------------------------------------
def batched_inputs(feeder: Feeder, batch: int, steps: int, start_minute: int, seed: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(steps, batch, n_res) residential kW and (steps, batch, n_pv) PV kW: the smooth day of
    `feeder_day` (residential shape, clear-sky PV) with a seeded per-feeder, per-load scale and
    5 % minute-to-minute noise (the diversity of real homes, which moves the regulators)."""
    from gridhvac_env.grid.day import clear_sky_pv_per_kw, residential_shape

    rng = np.random.default_rng(seed)
    t = feeder.tables
    minutes = start_minute + np.arange(steps)
    shape = residential_shape(minutes)                                             # (T,)
    pv_unit = clear_sky_pv_per_kw(steps=STEPS_PER_DAY)[minutes % STEPS_PER_DAY]   # (T,)
    scale = rng.uniform(0.7, 1.1, (batch, len(t.load_names)))
    noise = 1.0 + 0.05 * rng.standard_normal((steps, batch, len(t.load_names)))
    res = np.clip(shape[:, None, None] * t.max_load_kw * scale * noise, 0.0, None)
    pv = pv_unit[:, None, None] * t.pv_kw_rated * rng.uniform(0.8, 1.0, (batch, len(t.pv_names)))
    return res, pv


def _time_feeder(feeder, res, pv, start_minute: int) -> tuple[float, float]:
    feeder.reset(res[0], pv[0], start_minute=start_minute)
    w0, c0 = time.perf_counter(), time.process_time()
    for k in range(res.shape[0]):
        feeder.step(res[k], pv[k])
        feeder.voltages_pu()
        feeder.tap_positions()
    return time.perf_counter() - w0, time.process_time() - c0


def feeder_rates(args: argparse.Namespace, sizes: list[int], threads: list[int], dtypes: list[str],
                 compile_too: bool) -> tuple[dict, list[tuple[float, float]]]:
    """As :func:`env_rates` for the feeders alone on `batched_inputs`."""
    import torch

    from gridhvac_env.grid.feeder import Feeder
    from gridhvac_env.torchfeeder.batched import BatchedFeeder
    from gridhvac_env.torchfeeder.network import extract_network

    steps, start = args.steps, args.start_minute
    feeder = Feeder()
    network = extract_network(feeder)
    res_all, pv_all = batched_inputs(feeder, max(sizes), steps, start, args.seed)
    dss: list[tuple[float, float]] = []
    results: dict[str, dict] = {}
    for n_threads in threads:
        torch.set_num_threads(n_threads)
        for dname, compiled in [(d, False) for d in dtypes] + ([(dtypes[0], True)] if compile_too else []):
            key = f"{dname}{'+compile' if compiled else ''}/threads={n_threads}"
            row: dict[str, dict] = {"wall_s": {}, "cpu_s": {}, "dss_wall_s": {}, "dss_cpu_s": {}}
            for b in sizes:
                bf = BatchedFeeder(network=network, batch_size=b, dtype=getattr(torch, dname), compile=compiled)
                res = torch.as_tensor(res_all[:, :b], dtype=bf.dtype)
                pv = torch.as_tensor(pv_all[:, :b], dtype=bf.dtype)
                if compiled:
                    _time_feeder(bf, res, pv, start)
                d_wall, d_cpu = _time_feeder(feeder, res_all[:, 0], pv_all[:, 0], start)
                wall, cpu = _time_feeder(bf, res, pv, start)
                row["wall_s"][str(b)], row["cpu_s"][str(b)] = wall, cpu
                row["dss_wall_s"][str(b)], row["dss_cpu_s"][str(b)] = d_wall, d_cpu
                dss.append((d_wall, d_cpu))
            results[key] = row
    return results, dss


def _table(results: dict, steps: int) -> dict:
    def rates(row: dict, which: str) -> dict[str, float]:
        return {b: round(int(b) * steps / s, 1) for b, s in row[which].items()}

    def ratios(row: dict, which: str, ref: str) -> dict[str, float]:   # rate / the adjacent OpenDSS rate
        return {b: round(int(b) * row[ref][b] / row[which][b], 2) for b in row[which]}

    return {key: {"steps_per_s": rates(row, "wall_s"), "ratio_vs_opendss": ratios(row, "wall_s", "dss_wall_s"),
                  "opendss_steps_per_s": {b: round(steps / s, 1) for b, s in row["dss_wall_s"].items()},
                  "cpu_steps_per_s": rates(row, "cpu_s"), "cpu_ratio_vs_opendss": ratios(row, "cpu_s", "dss_cpu_s")}
            for key, row in results.items()}


def run(args: argparse.Namespace) -> dict:
    """Env-steps/s of the batched env per batch size, thread count and dtype vs the OpenDSS env."""
    import torch

    sizes = [int(b) for b in getattr(args, "batch_sizes", [1, 64, 1024])]
    threads = [int(t) for t in getattr(args, "threads", [1])]
    dtypes = list(getattr(args, "dtype", ["float32"]))
    args.steps, args.start_minute = int(getattr(args, "steps", 60)), int(getattr(args, "start_minute", 960))
    args.seed, args.scenario = int(getattr(args, "seed", 0)), getattr(args, "scenario", "nosync")
    compile_too = bool(getattr(args, "compile", False))
    if not sizes or min(sizes) < 1 or not threads or min(threads) < 1:
        raise ValueError("batch sizes and thread counts must be >= 1")
    if args.steps < 2 or not 0 <= args.start_minute <= STEPS_PER_DAY - args.steps:
        raise ValueError(f"need steps >= 2 and a window start-minute .. start-minute + steps within the day "
                         f"(0 .. {STEPS_PER_DAY})")
    unknown = [d for d in dtypes if d not in _DTYPES]
    if unknown:
        raise ValueError(f"unknown dtype {unknown}; choose from {sorted(_DTYPES)}")
    threads_before = torch.get_num_threads()
    try:
        results, dss = env_rates(args, sizes, threads, dtypes, compile_too)
        feeders = feeder_rates(args, sizes, threads, dtypes, compile_too) if getattr(args, "feeder", False) else None
    finally:
        torch.set_num_threads(threads_before)
    steps = args.steps
    table = _table(results, steps)
    head = table[f"{dtypes[0]}/threads={threads[0]}"]
    big = str(max(sizes))
    best = max(table, key=lambda k: table[k]["ratio_vs_opendss"][big])
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    out = {
        "what": "env-steps/s (one minute of one GridHVAC env: homes, feeder power flow and RegControl, rewards, "
                "observations, record); the batched env (B sub-envs on B torch feeders) vs the OpenDSS env "
                "GridHVAC-NoSync-v1, same window, same seed, same run",
        "dtype": dtypes[0],
        "threads": threads[0],
        "steps_per_s": head["steps_per_s"],
        "opendss_env_steps_per_s": round(steps / float(np.median([w for w, _ in dss])), 1),
        "ratio_vs_opendss": head["ratio_vs_opendss"],
        "cpu_steps_per_s": head["cpu_steps_per_s"],
        "opendss_env_cpu_steps_per_s": round(steps / float(np.median([c for _, c in dss])), 1),
        "cpu_ratio_vs_opendss": head["cpu_ratio_vs_opendss"],
        "target_ratio": {big: TARGET_RATIO_1024} if big == "1024" else {},
        "meets_target": bool(big == "1024" and head["ratio_vs_opendss"][big] >= TARGET_RATIO_1024),
        "best": {"variant": best, "batch": int(big), "ratio_vs_opendss": table[best]["ratio_vs_opendss"][big],
                 "cpu_ratio_vs_opendss": table[best]["cpu_ratio_vs_opendss"][big]},
        "by_variant": table,
        "steps": steps, "start_minute": args.start_minute, "seed": args.seed, "scenario": args.scenario,
        "device": "cpu",
        "machine": {"cpu_count": os.cpu_count(), "loadavg_1_5_15": [round(x, 2) for x in load] if load else None,
                    "torch": torch.__version__, "cuda_available": torch.cuda.is_available()},
    }
    if feeders is not None:
        f_table = _table(feeders[0], steps)
        out["feeder"] = {"what": "feeder-steps/s: BatchedFeeder.step vs the OpenDSS Feeder.step on batched_inputs",
                         "opendss_feeder_steps_per_s": round(steps / float(np.median([w for w, _ in feeders[1]])), 1),
                         "by_variant": f_table}
    return out
