"""`gridhvac bench env`: a simulated day per layout, and one env step vs the bare OpenDSS step.

Any scenario row (``--scenario``; its feeder: ``ieee123_nosync`` times the IEEE 123 feeder).

* ``day_seconds.<layout>``: median over ``--repeats`` of the wall time of reset + one whole
  day (1440 steps) of the Gymnasium env under the deadband agent (construction excluded).
* ``env_step_us``: median over all timed steps of one ``env.step`` call (``paper`` layout;
  the agent's decision is outside the timed call).
* ``bare_opendss_step_us``: median over all steps of one step of the same feeder driven by
  ``benchmarks.feeder.BareOpenDSSLoop``, the bare dss-python loop of ``gridhvac bench feeder``
  (C-API batch set of the residential load and
  PV kW (IEEE 34: 14 and 18), one time-step solve, node voltages, taps, substation power and losses read),
  replaying the exact injections the env sent that day, interleaved with the env days.
  Per-step medians are robust to the odd preempted step on a shared machine.
* ``overhead_ratio`` = env_step_us / bare_opendss_step_us (target <= 1.5).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gridhvac_env.benchmarks.feeder import BareOpenDSSLoop
from gridhvac_env.constants import LAYOUTS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from gridhvac_env.scenarios import SCENARIOS

    parser.add_argument("--repeats", type=int, default=3, help="days timed per layout (median)")
    parser.add_argument("--scenario", default="nosync", choices=tuple(SCENARIOS),
                        help="scenario row, hence the feeder (default nosync: IEEE 34; "
                             "ieee123_nosync: IEEE 123, 1,587 homes in the individual layout)")


def _timed_day(env, agent, seed: int) -> tuple[float, list[float]]:
    """(day seconds incl. reset, per-step env.step seconds) of one deadband day."""
    clock = time.perf_counter
    steps = []
    t0 = clock()
    obs, _ = env.reset(seed=seed)
    truncated = False
    while not truncated:
        action = agent.act_array(obs)
        s0 = clock()
        obs, _, _, truncated, _ = env.step(action)
        steps.append(clock() - s0)
    return clock() - t0, steps


def run(args: argparse.Namespace) -> dict:
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.gym import GridHVACEnv

    repeats = int(getattr(args, "repeats", 3))
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    scenario = getattr(args, "scenario", "nosync")
    day_seconds: dict[str, float] = {}
    env_step_s: list[float] = []
    bare_step_s: list[float] = []
    for layout in LAYOUTS:
        env = GridHVACEnv(scenario=scenario, layout=layout)
        agent = DeadbandAgent(env.agent_metadata())
        bare = BareOpenDSSLoop(env.core.feeder) if layout == "paper" else None
        days = []
        for r in range(repeats):
            day_s, step_s = _timed_day(env, agent, seed=r)
            days.append(day_s)
            if bare is not None:
                core = env.core
                res = core.record.residential_kw[: core.steps_done]
                pv = core.data.pv_kw[core.record.minute[: core.steps_done]]
                env_step_s += step_s
                bare_step_s += bare.step_seconds(res, pv)
        day_seconds[layout] = round(float(np.median(days)), 3)
        env.close()
    env_us = float(np.median(env_step_s)) * 1e6
    bare_us = float(np.median(bare_step_s)) * 1e6
    return {
        "day_seconds": day_seconds,
        "env_step_us": round(env_us, 1),
        "bare_opendss_step_us": round(bare_us, 1),
        "overhead_ratio": round(env_us / bare_us, 3),
    }
