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
* ``overhead_ratio`` = env_step_us / bare_opendss_step_us (target <= 1.3).
* ``solve_us``: where the difference goes, from `--repeats` more days of each after the timed ones:
  ``env`` = median seconds of the OpenDSS ``Solve`` inside the env's step (the feeder's
  ``_solve``, i.e. ``Solve`` and its converged flag, timed in place), ``bare`` = the ``Solve``
  call of the bare loop on the same injections. The same solve is slower inside the env when
  the env's own work between solves has pushed OpenDSS's data and code out of the caches;
  ``env_step_us - solve_us.env`` is about the env's own work.
"""

from __future__ import annotations

import argparse
import time

from typing import TYPE_CHECKING

import numpy as np

from gridhvac_env.constants import LAYOUTS

if TYPE_CHECKING:
    from gridhvac_env.benchmarks.feeder import BareOpenDSSLoop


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


def _solve_seconds(env, agent, bare: BareOpenDSSLoop, seed: int) -> tuple[list[float], list[float]]:
    """(env, bare) seconds of every ``Solve`` call of one more deadband day and of the bare
    loop replaying its injections; the env's feeder solve is timed in place for that day."""
    feeder = env.core.feeder
    solve, clock, env_s = feeder._solve, time.perf_counter, []   # noqa: SLF001 - instrumented

    def timed_solve(*args, **kwargs):
        t0 = clock()
        solve(*args, **kwargs)
        env_s.append(clock() - t0)

    feeder._solve = timed_solve                                  # noqa: SLF001
    try:
        obs, _ = env.reset(seed=seed)
        env_s.clear()                                            # the reset's settling solve
        truncated = False
        while not truncated:
            obs, _, _, truncated, _ = env.step(agent.act_array(obs))
    finally:
        del feeder._solve                                        # noqa: SLF001 - the method again
    core = env.core
    res = core.record.residential_kw[: core.steps_done]
    pv = core.data.pv_kw[core.record.minute[: core.steps_done]]
    return env_s, bare.solve_seconds(res, pv)


def run(args: argparse.Namespace) -> dict:
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.benchmarks.feeder import BareOpenDSSLoop
    from gridhvac_env.envs.gym import GridHVACEnv

    repeats = int(getattr(args, "repeats", 3))
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    scenario = getattr(args, "scenario", "nosync")
    day_seconds: dict[str, float] = {}
    env_step_s: list[float] = []
    bare_step_s: list[float] = []
    solve_s: dict[str, list[float]] = {}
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
        for r in range(repeats if bare is not None else 0):
            env_solve, bare_solve = _solve_seconds(env, agent, bare, seed=r)
            solve_s.setdefault("env", []).extend(env_solve)
            solve_s.setdefault("bare", []).extend(bare_solve)
        day_seconds[layout] = round(float(np.median(days)), 3)
        env.close()
    env_us = float(np.median(env_step_s)) * 1e6
    bare_us = float(np.median(bare_step_s)) * 1e6
    return {
        "day_seconds": day_seconds,
        "env_step_us": round(env_us, 1),
        "bare_opendss_step_us": round(bare_us, 1),
        "overhead_ratio": round(env_us / bare_us, 3),
        "solve_us": {k: round(float(np.median(v)) * 1e6, 1) for k, v in solve_s.items()},
    }
