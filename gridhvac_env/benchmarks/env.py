"""`gridhvac bench env`: a simulated day per layout, and one env step vs the bare OpenDSS step.

* ``day_seconds.<layout>``: median wall time of reset + one whole day (1440 steps) of the
  Gymnasium env under the deadband agent (construction excluded).
* ``env_step_us``: median wall time of one ``env.step`` (``paper`` layout, deadband actions
  computed outside the timed call), over the steps of the timed days.
* ``bare_opendss_step_us``: median wall time of the same feeder stepped by a bare dss-python
  loop in its own context: the residential and PV kW the env sent at each minute are set
  through the public element API (``Loads.idx``/``kW``, ``Generators.idx``/``kW``), then
  ``Solution.Solve()`` and ``AllBusVmagPu`` (what any co-simulation must do per minute).
* ``overhead_ratio`` = env_step_us / bare_opendss_step_us (target <= 1.5).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from dss import DSS

from gridhvac_env.constants import STEP_MINUTES
from gridhvac_env.feeder_build import circuit_commands
from gridhvac_env.scenarios import LAYOUTS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=3, help="days timed per layout (median)")
    parser.add_argument("--scenario", default="nosync", help="scenario name (nosync, sync)")
    parser.add_argument("--layouts", nargs="+", default=list(LAYOUTS), choices=LAYOUTS,
                        help="layouts to time a day of")


def _time_days(scenario: str, layout: str, repeats: int) -> tuple[list[float], list[float], object]:
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.gym import GridHVACEnv

    env = GridHVACEnv(scenario=scenario, layout=layout)
    agent = DeadbandAgent(env.agent_metadata())
    days, steps_us = [], []
    clock = time.perf_counter
    for r in range(repeats):
        t0 = clock()
        obs, _ = env.reset(seed=r)
        truncated = False
        while not truncated:
            action = agent.act_array(obs)
            s0 = clock()
            obs, _, _, truncated, _ = env.step(action)
            steps_us.append((clock() - s0) * 1e6)
        days.append(clock() - t0)
    return days, steps_us, env


def _bare_step_us(env, repeats: int) -> list[float]:
    """Bare dss-python loop replaying the injections of the env's last episode."""
    core = env.core
    rec, data = core.record, core.data
    res_kw = rec.residential_kw[: core.steps_done]
    pv_kw = data.pv_kw[rec.minute[: core.steps_done]]
    names_load, names_pv = core.tables.load_names, core.tables.pv_names
    ctx = DSS.NewContext()
    ctx.AllowForms = False
    ctx.Text.Commands(circuit_commands(core.scenario.feeder, modified=True))
    circuit = ctx.ActiveCircuit
    loads, gens, sol = circuit.Loads, circuit.Generators, circuit.Solution
    load_idx = [_index_of(loads, n) for n in names_load]
    gen_idx = [_index_of(gens, n) for n in names_pv]
    out: list[float] = []
    clock = time.perf_counter
    for _ in range(repeats):
        ctx.Text.Command = "set mode=snapshot controlmode=static"
        sol.Solve()
        ctx.Text.Command = f"set mode=daily stepsize={STEP_MINUTES}m number=1 controlmode=time"
        sol.Hour, sol.Seconds = 0, 0.0
        for k in range(len(res_kw)):
            t0 = clock()
            for i, x in zip(load_idx, res_kw[k]):
                loads.idx = i
                loads.kW = x
            for j, x in zip(gen_idx, pv_kw[k]):
                gens.idx = j
                gens.kW = x
            sol.Solve()
            circuit.AllBusVmagPu
            out.append((clock() - t0) * 1e6)
    return out


def _index_of(collection, name: str) -> int:
    collection.Name = name
    if collection.Name.lower() != name.lower():
        raise ValueError(f"element {name!r} not in the circuit")
    return collection.idx


def run(args: argparse.Namespace) -> dict:
    repeats = max(1, int(getattr(args, "repeats", 3)))
    scenario = getattr(args, "scenario", "nosync")
    layouts = list(getattr(args, "layouts", LAYOUTS))
    day_seconds: dict[str, float] = {}
    step_us: list[float] = []
    paper_env = None
    for layout in layouts:
        days, steps, env = _time_days(scenario, layout, repeats)
        day_seconds[layout] = round(float(np.median(days)), 4)
        if layout == "paper":
            step_us, paper_env = steps, env
        else:
            env.close()
    if paper_env is None:
        _, step_us, paper_env = _time_days(scenario, "paper", 1)
    bare = _bare_step_us(paper_env, repeats)
    env_step = float(np.median(step_us))
    bare_step = float(np.median(bare))
    return {
        "day_seconds": day_seconds,
        "env_step_us": round(env_step, 1),
        "bare_opendss_step_us": round(bare_step, 1),
        "overhead_ratio": round(env_step / bare_step, 3),
    }
