"""`gridhvac bench feeder`: per-step time of the Feeder API vs a bare dss-python loop.

Both run the same day (smooth residential load + clear-sky PV, `gridhvac_env.grid.day`) on the same
modified circuit (``--feeder``, default ieee34) in their own OpenDSS contexts and do the same work
per step: set the residential load kW and PV kW in bulk (C-API batch), one time-step solve, read
all node voltages, the taps, substation power and losses. The bare loop (`BareOpenDSSLoop`, public: the env benchmark uses it too) has none of the Feeder's checks, copies or bookkeeping. Each run is
timed as a whole day; the result is the median over `--repeats` runs (interleaved). Both settle
the same way before the day (as `Feeder.reset`), and the JSON says whether they ended on
bit-identical voltages.
"""

from __future__ import annotations

import argparse
import time

from typing import TYPE_CHECKING

import numpy as np

from gridhvac_env.constants import STEPS_PER_DAY

if TYPE_CHECKING:   # dss-python and the feeder load when a benchmark runs, not to parse its arguments
    from gridhvac_env.grid.feeder import Feeder


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from gridhvac_env.paths import feeder_names

    parser.add_argument("--feeder", default="ieee34", choices=feeder_names(), help="feeder (default: ieee34)")
    parser.add_argument("--steps", type=int, default=STEPS_PER_DAY, help="steps per run (default: 1440)")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each loop (default: 5)")


class BareOpenDSSLoop:
    """The reference of the feeder and env benchmarks: the modified circuit of a
    `Feeder` (same commands, its own OpenDSS context) driven directly through dss-python and
    the C-API batch calls, with none of the Feeder's checks, copies or bookkeeping.

    ``settle(res0_kw, pv0_kw)`` does what ``Feeder.reset(res0_kw, pv0_kw)`` does (taps at
    neutral, STATIC daily solve at minute 0, then TIME mode); ``step(res_kw, pv_kw)`` is one
    bare step: batch-set the load kW and PV kW, one time-step ``Solve``, read all node
    voltages (returned), the regulator taps, substation power and losses. ``run`` times a
    whole day, ``step_seconds`` every step.
    """

    def __init__(self, feeder: Feeder):
        from dss import DSS as _DSS_PRIME

        from gridhvac_env.grid.build import circuit_commands
        from gridhvac_env.grid.feeder import _Batch

        self.ctx = _DSS_PRIME.NewContext()
        self.ctx.Text.Commands(circuit_commands(feeder.spec, modified=True))
        self.circuit = self.ctx.ActiveCircuit
        self.sol = self.circuit.Solution
        self.loads = _Batch(self.ctx, "Load", feeder.tables.load_names, "kW")
        self.pvs = _Batch(self.ctx, "Generator", feeder.tables.pv_names, "kW")
        self.regs = _Batch(self.ctx, "RegControl", feeder.regulator_elements, "TapNum")

    def settle(self, res0_kw: np.ndarray, pv0_kw: np.ndarray) -> None:
        """Same settling as ``Feeder.reset(res0_kw, pv0_kw)``; the next step solves minute 0."""
        ctx, c, sol = self.ctx, self.circuit, self.sol
        self.loads.set(res0_kw)
        self.pvs.set(pv0_kw)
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

    def step(self, res_kw: np.ndarray, pv_kw: np.ndarray) -> np.ndarray:
        """One bare step (sets, solve, reads); returns the node voltages (p.u.)."""
        c = self.circuit
        self.loads.set(res_kw)
        self.pvs.set(pv_kw)
        self.sol.Solve()
        v = c.AllBusVmagPu
        _t = self.regs.get_int(self.regs.prop_index)
        _p = c.TotalPower
        _l = c.Losses
        return v

    def run(self, res: np.ndarray, pv: np.ndarray) -> tuple[float, np.ndarray]:
        """Settle on row 0, then the timed day (rows of `res` (T, n_loads), `pv` (T, n_pv));
        (seconds, last node voltages)."""
        self.settle(res[0], pv[0])
        step = self.step
        v = None
        t0 = time.perf_counter()
        for k in range(res.shape[0]):
            v = step(res[k], pv[k])
        return time.perf_counter() - t0, v

    def step_seconds(self, res: np.ndarray, pv: np.ndarray) -> list[float]:
        """Settle on row 0, then the seconds of every step (for per-step medians)."""
        self.settle(res[0], pv[0])
        step, clock = self.step, time.perf_counter
        out = []
        for k in range(res.shape[0]):
            t0 = clock()
            step(res[k], pv[k])
            out.append(clock() - t0)
        return out

    def solve_seconds(self, res: np.ndarray, pv: np.ndarray) -> list[float]:
        """As `step_seconds`, but the seconds of each step's ``Solve`` call alone."""
        self.settle(res[0], pv[0])
        c, clock, solve = self.circuit, time.perf_counter, self.sol.Solve
        out = []
        for k in range(res.shape[0]):
            self.loads.set(res[k])
            self.pvs.set(pv[k])
            t0 = clock()
            solve()
            out.append(clock() - t0)
            _v, _p, _l = c.AllBusVmagPu, c.TotalPower, c.Losses
            _t = self.regs.get_int(self.regs.prop_index)
        return out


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
    from gridhvac_env.grid.day import day_profiles
    from gridhvac_env.grid.feeder import Feeder

    steps, repeats = int(getattr(args, "steps", STEPS_PER_DAY)), int(getattr(args, "repeats", 5))
    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    feeder = Feeder(getattr(args, "feeder", "ieee34"))
    prof = day_profiles(feeder, steps=steps)
    bare = BareOpenDSSLoop(feeder)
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
        "feeder": feeder.name,
        "steps": steps,
        "repeats": repeats,
    }
