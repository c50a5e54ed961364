"""`gridhvac bench homes`: home-steps per second of the per-step path (thermostat + lockout +
thermal step with AC), for 470 and 5000 homes, on one core (numpy elementwise, no threads)."""

from __future__ import annotations

import argparse
import time

import numpy as np



def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--homes", type=int, nargs="+", default=[470, 5000],
                        help="population sizes (default: 470 5000)")
    parser.add_argument("--steps", type=int, default=1440, help="minutes per run (default 1440)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per size; the best is kept (default 3)")


def _run_once(n: int, steps: int, wx) -> float:
    from gridhvac_env.homes import HomeThermalModel, archetype_params
    from gridhvac_env.homes.thermostat import CompressorLockout, deadband_request

    rng = np.random.default_rng(0)
    model = HomeThermalModel(archetype_params(rng.integers(0, 18, size=n)))
    lock = CompressorLockout()
    setpoint = rng.uniform(22.0, 26.0, n)
    low, high = setpoint - 0.75, setpoint + 0.75
    t_air = setpoint.copy()
    t_mass = setpoint.copy()
    on = np.zeros(n, bool)
    minutes = np.full(n, 100, np.int64)
    gains = rng.uniform(200.0, 800.0, n)
    t_out, ghi = wx.t_out_c, wx.ghi_w_m2
    t0 = time.perf_counter()
    for t in range(steps):
        on, _, minutes = lock.apply(deadband_request(t_air, low, high, on), on, minutes)
        t_air, t_mass, _ = model.step(t_air, t_mass, on, t_out[t], ghi[t], gains)
    return time.perf_counter() - t0


def run(args: argparse.Namespace) -> dict:
    """{"home_steps_per_s": {"470": ..., "5000": ...}, ...}."""
    sizes = list(getattr(args, "homes", [470, 5000]))
    steps = int(getattr(args, "steps", 1440))
    repeats = int(getattr(args, "repeats", 3))
    if steps < 1 or steps > 1440 or repeats < 1 or min(sizes) < 1:
        raise ValueError("need 1 <= steps <= 1440, repeats >= 1 and homes >= 1")
    from gridhvac_env.exogenous.weather import day_weather

    wx = day_weather()
    rates, step_us = {}, {}
    for n in sizes:
        best = min(_run_once(n, steps, wx) for _ in range(repeats))
        rates[str(n)] = round(n * steps / best)
        step_us[str(n)] = round(1e6 * best / steps, 2)
    return {"home_steps_per_s": rates, "step_us": step_us, "steps": steps, "repeats": repeats}
