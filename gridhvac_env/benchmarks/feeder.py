"""`gridhvac bench feeder`: per-step time of the Feeder API vs a bare dss-python loop.

Both run the same day (smooth residential load + clear-sky PV, `gridhvac_env.feeder_day`) on the same
modified circuit in their own OpenDSS contexts and do the same work per step: set 14 load kW and
18 PV kW in bulk (C-API batch), one time-step solve, read all node voltages, the 6 taps, substation
power and losses. The bare loop has none of the Feeder's checks, copies or bookkeeping. Each run is
timed as a whole day; the result is the median over `--repeats` runs (interleaved). Both settle
the same way before the day (as `Feeder.reset`), and the JSON says whether they ended on
bit-identical voltages.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from dss import DSS as _DSS_PRIME

from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.feeder import Feeder, _Batch
from gridhvac_env.feeder_build import circuit_commands
from gridhvac_env.feeder_day import day_profiles


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=STEPS_PER_DAY, help="steps per run (default: 1440)")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each loop (default: 5)")


class _BareLoop:
    """The same circuit driven directly through dss-python and the C-API batch calls."""

    def __init__(self, feeder: Feeder):
        self.ctx = _DSS_PRIME.NewContext()
        self.ctx.Text.Commands(circuit_commands(feeder.name, modified=True))
        self.circuit = self.ctx.ActiveCircuit
        self.sol = self.circuit.Solution
        self.loads = _Batch(self.ctx, "Load", feeder.tables.load_names, "kW")
        self.pvs = _Batch(self.ctx, "Generator", feeder.tables.pv_names, "kW")
        self.regs = _Batch(self.ctx, "RegControl", feeder._regulator_elements, "TapNum")  # noqa: SLF001

    def run(self, res: np.ndarray, pv: np.ndarray) -> tuple[float, np.ndarray]:
        """Same settling as Feeder.reset, then the timed day; (seconds, last node voltages)."""
        ctx, c, sol = self.ctx, self.circuit, self.sol
        self.loads.set(res[0])
        self.pvs.set(pv[0])
        for i in range(self.regs.n):
            c.RegControls.idx = i + 1
            c.RegControls.TapNumber = 0
        ctx.Text.Command = "set mode=daily stepsize=1m number=1 controlmode=static"
        c.CtrlQueue.ClearQueue()
        sol.MaxControlIterations = 100
        sol.Hour, sol.Seconds = -1, 3540.0
        sol.Solve()
        ctx.Text.Command = "set mode=daily stepsize=1m number=1 controlmode=time"
        c.CtrlQueue.ClearQueue()
        sol.Hour, sol.Seconds = -1, 3540.0
        tap_prop = self.regs.prop_index
        t0 = time.perf_counter()
        for k in range(res.shape[0]):
            self.loads.set(res[k])
            self.pvs.set(pv[k])
            sol.Solve()
            v = c.AllBusVmagPu
            _t = self.regs.get_int(tap_prop)
            _p = c.TotalPower
            _l = c.Losses
        return time.perf_counter() - t0, v


def _feeder_run(feeder: Feeder, res: np.ndarray, pv: np.ndarray) -> tuple[float, np.ndarray]:
    feeder.reset(res[0], pv[0])
    t0 = time.perf_counter()
    for k in range(res.shape[0]):
        feeder.step(res[k], pv[k])
        v = feeder.voltages_pu()
        _t = feeder.tap_positions()
        _p = feeder.substation_power()
        _l = feeder.losses_kw()
    return time.perf_counter() - t0, v


def run(args: argparse.Namespace) -> dict:
    """Median per-step microseconds of both loops and their ratio."""
    steps, repeats = int(getattr(args, "steps", STEPS_PER_DAY)), int(getattr(args, "repeats", 5))
    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    feeder = Feeder()
    prof = day_profiles(feeder, steps=steps)
    bare = _BareLoop(feeder)
    t_feeder, t_bare, same = [], [], True
    for _ in range(repeats):
        tb, vb = bare.run(prof.residential_kw, prof.pv_kw)
        tf, vf = _feeder_run(feeder, prof.residential_kw, prof.pv_kw)
        t_bare.append(tb / steps)
        t_feeder.append(tf / steps)
        same = same and bool(np.array_equal(vb, vf))
    f_us, b_us = float(np.median(t_feeder)) * 1e6, float(np.median(t_bare)) * 1e6
    return {
        "feeder_step_us": round(f_us, 2),
        "bare_opendss_step_us": round(b_us, 2),
        "overhead_ratio": round(f_us / b_us, 4),
        "same_voltages": same,     # both loops ended on bit-identical node voltages
        "steps": steps,
        "repeats": repeats,
    }
