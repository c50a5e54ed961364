"""`gridhvac bench batched`: feeder-steps/s of the torch feeder at B = 1, 64, 1024 vs OpenDSS.

One feeder-step = one minute of one IEEE 34 feeder: the power flow, OpenDSS's RegControl loop
(re-solves after tap moves) and all node voltages and taps read. The torch `BatchedFeeder`
steps B feeders at once; the reference is the OpenDSS `Feeder.step` (the env's per-step feeder
call) on the same inputs, timed right before every torch timing (each ratio uses its own
neighbour, so that a shared machine's changing load affects both alike).
Inputs: the smooth day of `feeder_day` (residential shape, clear-sky PV) with a seeded
per-feeder, per-load scale and 5 % minute-to-minute noise (the diversity of real homes, which
is what moves the regulators), over `--steps` consecutive minutes from `--start-minute`.
Construction, reset and (with `--compile`) compilation are not timed. Reported: wall-clock
rates (``steps_per_s``, ``ratio_vs_opendss``) and, because shared machines preempt, the same
from process CPU time (``cpu_*``), per torch thread count and dtype.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.feeder import Feeder
from gridhvac_env.feeder_day import clear_sky_pv_per_kw, residential_shape
from gridhvac_env.torchfeeder.batched import BatchedFeeder
from gridhvac_env.torchfeeder.network import extract_network

TARGET_RATIO_1024 = 20.0
_DTYPES = {"float32": torch.float32, "float64": torch.float64}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 64, 1024],
                        help="feeders per batch (default: 1 64 1024)")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2],
                        help="torch.set_num_threads values; the first gives the headline keys (default: 1 2)")
    parser.add_argument("--dtype", nargs="+", choices=sorted(_DTYPES), default=["float32", "float64"],
                        help="torch dtypes; the first gives the headline keys (default: float32 float64)")
    parser.add_argument("--steps", type=int, default=60, help="consecutive minutes timed (default: 60)")
    parser.add_argument("--start-minute", type=int, default=960, help="first minute of the window (default: 960)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the per-feeder load diversity (default: 0)")
    parser.add_argument("--compile", action="store_true", help="also time the torch.compile'd iteration")


def batched_inputs(feeder: Feeder, batch: int, steps: int, start_minute: int, seed: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(steps, batch, n_res) residential kW and (steps, batch, n_pv) PV kW (see the module doc)."""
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


def _time_opendss(feeder: Feeder, res: np.ndarray, pv: np.ndarray, start_minute: int) -> tuple[float, float]:
    feeder.reset(res[0], pv[0], start_minute=start_minute)
    w0, c0 = time.perf_counter(), time.process_time()
    for k in range(res.shape[0]):
        feeder.step(res[k], pv[k])
        feeder.voltages_pu()
        feeder.tap_positions()
    return time.perf_counter() - w0, time.process_time() - c0


def _time_torch(bf: BatchedFeeder, res: torch.Tensor, pv: torch.Tensor, start_minute: int) -> tuple[float, float]:
    bf.reset(res[0], pv[0], start_minute=start_minute)
    w0, c0 = time.perf_counter(), time.process_time()
    for k in range(res.shape[0]):
        bf.step(res[k], pv[k])
        bf.voltages_pu()
        bf.tap_positions()
    return time.perf_counter() - w0, time.process_time() - c0


def run(args: argparse.Namespace) -> dict:
    """Feeder-steps/s of the torch feeder per batch size, thread count and dtype vs OpenDSS."""
    sizes = [int(b) for b in getattr(args, "batch_sizes", [1, 64, 1024])]
    threads = [int(t) for t in getattr(args, "threads", [1, 2])]
    dtypes = list(getattr(args, "dtype", ["float32", "float64"]))
    steps, start = int(getattr(args, "steps", 60)), int(getattr(args, "start_minute", 960))
    seed, compile_too = int(getattr(args, "seed", 0)), bool(getattr(args, "compile", False))
    if not sizes or min(sizes) < 1 or not threads or min(threads) < 1:
        raise ValueError("batch sizes and thread counts must be >= 1")
    if steps < 1 or not 0 <= start < STEPS_PER_DAY:
        raise ValueError(f"need steps >= 1 and 0 <= start-minute < {STEPS_PER_DAY}")
    unknown = [d for d in dtypes if d not in _DTYPES]
    if unknown:
        raise ValueError(f"unknown dtype {unknown}; choose from {sorted(_DTYPES)}")
    feeder = Feeder()
    network = extract_network(feeder)
    res_all, pv_all = batched_inputs(feeder, max(sizes), steps, start, seed)
    dss: list[tuple[float, float]] = []
    threads_before = torch.get_num_threads()
    variants = [(d, False) for d in dtypes] + ([(dtypes[0], True)] if compile_too else [])
    results: dict[str, dict] = {}
    try:
        for n_threads in threads:
            torch.set_num_threads(n_threads)
            for dname, compiled in variants:
                key = f"{dname}{'+compile' if compiled else ''}/threads={n_threads}"
                row: dict[str, dict] = {"wall_s": {}, "cpu_s": {}, "dss_wall_s": {}, "dss_cpu_s": {}}
                for b in sizes:
                    bf = BatchedFeeder(network=network, batch_size=b, dtype=_DTYPES[dname], compile=compiled)
                    res = torch.as_tensor(res_all[:, :b], dtype=bf.dtype)
                    pv = torch.as_tensor(pv_all[:, :b], dtype=bf.dtype)
                    if compiled:                                   # compile and warm up, untimed
                        _time_torch(bf, res, pv, start)
                    d_wall, d_cpu = _time_opendss(feeder, res_all[:, 0], pv_all[:, 0], start)
                    wall, cpu = _time_torch(bf, res, pv, start)
                    row["wall_s"][str(b)], row["cpu_s"][str(b)] = wall, cpu
                    row["dss_wall_s"][str(b)], row["dss_cpu_s"][str(b)] = d_wall, d_cpu
                    dss.append((d_wall, d_cpu))
                results[key] = row
    finally:
        torch.set_num_threads(threads_before)
    dss_wall = float(np.median([w for w, _ in dss]))
    dss_cpu = float(np.median([c for _, c in dss]))
    dss_rate, dss_cpu_rate = steps / dss_wall, steps / dss_cpu

    def rates(row: dict, which: str) -> dict[str, float]:
        return {b: round(int(b) * steps / s, 1) for b, s in row[which].items()}

    def ratios(row: dict, which: str, ref: str) -> dict[str, float]:   # torch rate / adjacent OpenDSS rate
        return {b: round(int(b) * row[ref][b] / row[which][b], 2) for b in row[which]}

    table = {}
    for key, row in results.items():
        table[key] = {"steps_per_s": rates(row, "wall_s"), "ratio_vs_opendss": ratios(row, "wall_s", "dss_wall_s"),
                      "opendss_steps_per_s": {b: round(steps / s, 1) for b, s in row["dss_wall_s"].items()},
                      "cpu_steps_per_s": rates(row, "cpu_s"), "cpu_ratio_vs_opendss": ratios(row, "cpu_s", "dss_cpu_s")}
    head = table[f"{dtypes[0]}/threads={threads[0]}"]
    big = str(max(sizes))
    best = max(table, key=lambda k: table[k]["ratio_vs_opendss"][big])
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {
        "what": "feeder-steps/s (one minute of one IEEE 34 feeder: power flow, RegControl loop, all node "
                "voltages and taps); the torch BatchedFeeder vs the OpenDSS Feeder.step, same inputs, same run",
        "dtype": dtypes[0],
        "threads": threads[0],
        "steps_per_s": head["steps_per_s"],
        "opendss_feeder_steps_per_s": round(dss_rate, 1),          # median of the adjacent timings
        "ratio_vs_opendss": head["ratio_vs_opendss"],
        "cpu_steps_per_s": head["cpu_steps_per_s"],
        "opendss_cpu_steps_per_s": round(dss_cpu_rate, 1),
        "cpu_ratio_vs_opendss": head["cpu_ratio_vs_opendss"],
        "target_ratio": {big: TARGET_RATIO_1024} if big == "1024" else {},
        "meets_target": bool(big == "1024" and head["ratio_vs_opendss"][big] >= TARGET_RATIO_1024),
        "best": {"variant": best, "batch": int(big), "ratio_vs_opendss": table[best]["ratio_vs_opendss"][big],
                 "cpu_ratio_vs_opendss": table[best]["cpu_ratio_vs_opendss"][big]},
        "by_variant": table,
        "steps": steps,
        "start_minute": start,
        "seed": seed,
        "machine": {"cpu_count": os.cpu_count(), "loadavg_1_5_15": [round(x, 2) for x in load] if load else None,
                    "torch": torch.__version__},
    }
