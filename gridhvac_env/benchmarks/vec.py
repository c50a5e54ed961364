"""`gridhvac bench vec`: env-steps per second of N envs in parallel processes, their memory, and
the cost of sampling PettingZoo action spaces.

* ``steps_per_s["1"]``: one Gymnasium env in this process (``paper`` layout); ``"2"``, ``"4"``:
  that many envs in an ``AsyncVectorEnv`` (:func:`gridhvac_env.envs.vector.make_vec_env`, one
  worker process each), counting every env's steps. Each is the best of ``--repeats`` runs of
  ``--minutes`` steps after a reset (construction and reset excluded), under the deadband agent
  (its decisions, made here for every env, included); the kinds take turns within a repeat. ``speedup[N]`` = steps_per_s[N] /
  steps_per_s["1"]; ``per_process_steps_per_s[N]`` = steps_per_s[N] / N;
  ``async_1_steps_per_s``: one env behind a worker process (what the pipes cost).
* ``step_us``: where an async step's time goes, from the same runs: ``in_process`` = median
  ``env.step`` of the N = 1 env here; ``in_worker`` = median ``env.step`` inside the worker of
  ``async_1`` (timed there); ``async_1`` = median wall time of one vector step of ``async_1``;
  ``null_round_trip`` = the same for a worker whose env does nothing (GridHVAC's spaces, a
  ready observation and info): what the pipes, pickling and two process wake-ups cost alone.
* ``independent_steps_per_s[N]``: N processes that each step their own env under their own
  deadband agent with no lockstep (what ``--ray`` cells and process pools get): all their
  steps over the wall time from the first start to the last end; ``independent_speedup[N]``
  against N = 1 of the same kind. The gap to ``steps_per_s`` is the lockstep: every vector
  step waits for the slowest worker, and on a shared machine a worker waiting to be scheduled.
* ``rss_mb[layout]``: peak resident memory (VmHWM) of one env worker process, largest over the
  workers, ``paper`` from the N = 2 run and ``individual`` from a one-env run of the same
  length; ``pss_mb``: the same processes' proportional set size at the end (shared pages
  divided among the processes that share them: what each really adds). Linux only (None elsewhere).
* ``pettingzoo_individual_s``: ``--minutes`` of a PettingZoo rollout of the individual layout
  with random actions: ``sampled`` = ``env.action_space(a).sample()`` for every agent,
  ``gymnasium_discrete`` = the same from plain ``gymnasium.spaces.Discrete(2)`` objects (what the
  env handed out before), ``one_draw`` = one ``integers`` call per minute for all agents.
* ``cpus``, ``load_avg_1min``: the machine and how busy it was when the run started.
"""

from __future__ import annotations

import argparse
import os
import time
from functools import partial

import gymnasium
import numpy as np

from gridhvac_env.scenarios import env_id as _env_id

SIZES: tuple[int, ...] = (1, 2, 4)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--minutes", type=int, default=1440, help="steps per env per timed run (default: a day)")
    parser.add_argument("--repeats", type=int, default=2, help="timed runs per N (best is kept)")
    parser.add_argument("--scenario", default="nosync", help="scenario name (nosync, sync, spread)")


def _proc_mb(pid: int, path: str, key: str) -> float | None:
    try:
        with open(f"/proc/{pid}/{path}", encoding="ascii") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return round(int(line.split()[1]) / 1024.0, 1)      # kB -> MiB
    except OSError:
        return None
    return None


def _worker_memory(vec) -> tuple[float | None, float | None]:
    """(largest peak RSS, largest PSS) in MiB over the worker processes of an AsyncVectorEnv."""
    pids = [p.pid for p in getattr(vec, "processes", [])]
    hwm = [_proc_mb(pid, "status", "VmHWM") for pid in pids]
    pss = [_proc_mb(pid, "smaps_rollup", "Pss") for pid in pids]
    pick = (lambda xs: max(xs) if xs and None not in xs else None)
    return pick(hwm), pick(pss)


def _timed_steps(env, agents, minutes: int, seed: int, batched: bool,
                 step_s: list[float] | None = None) -> float:
    """Seconds of `minutes` steps after a reset (the reset is not timed); each
    ``env.step``'s own seconds appended to `step_s` if given."""
    obs, _ = env.reset(seed=seed)
    clock = time.perf_counter
    t0 = clock()
    for _ in range(minutes):
        if batched:
            action = np.stack([a.act_array(o) for a, o in zip(agents, obs)])
        else:
            action = agents[0].act_array(obs)
        if step_s is None:
            obs, *_ = env.step(action)
        else:
            s0 = clock()
            obs, *_ = env.step(action)
            step_s.append(clock() - s0)
    return clock() - t0


class _StepTimer(gymnasium.Wrapper):
    """Records the seconds of every ``step`` of the env it wraps (inside a worker process);
    ``step_seconds()`` returns and clears them."""

    def __init__(self, env: gymnasium.Env):
        super().__init__(env)
        self._seconds: list[float] = []

    def step(self, action):
        t0 = time.perf_counter()
        out = self.env.step(action)
        self._seconds.append(time.perf_counter() - t0)
        return out

    def step_seconds(self) -> list[float]:
        out, self._seconds = self._seconds, []
        return out


def _timed_env(env_fn) -> gymnasium.Env:
    """`env_fn()` (a constructor of ``envs.vector.env_fns``) behind a `_StepTimer`."""
    return _StepTimer(env_fn())


class _NullEnv(gymnasium.Env):
    """GridHVAC's spaces, observation and info with no work behind them (the pipe floor)."""

    def __init__(self, observation_space, action_space, obs: np.ndarray, info: dict):
        self.observation_space, self.action_space = observation_space, action_space
        self._obs, self._info = obs, info

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs.copy(), dict(self._info)

    def step(self, action):
        return self._obs.copy(), 0.0, False, False, dict(self._info)


def _null_round_trip_s(env, minutes: int) -> float:
    """Median seconds of one vector step of a one-worker AsyncVectorEnv over a `_NullEnv`
    copying `env`'s spaces, first observation and info."""
    obs, _ = env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(env.action_space.shape, dtype=np.int8))
    info = {k: v for k, v in info.items() if k != "metrics"}
    vec = gymnasium.vector.AsyncVectorEnv(
        [partial(_NullEnv, env.observation_space, env.action_space, obs, info)])
    try:
        vec.reset(seed=0)
        action = np.zeros((1, *env.action_space.shape), dtype=np.int8)
        clock, out = time.perf_counter, []
        for _ in range(minutes):
            t0 = clock()
            vec.step(action)
            out.append(clock() - t0)
    finally:
        vec.close()
    return float(np.median(out))


def _build(n: int, env_id: str, minutes: int, asynchronous: bool, timed_worker: bool = False):
    """(env, one deadband agent per env): a vector env of `n` workers (with `timed_worker`:
    one worker whose env records its step times, `_StepTimer`), or one env here."""
    import gridhvac_env  # noqa: F401
    from gridhvac_env.agents.deadband import DeadbandAgent
    from gridhvac_env.envs.vector import env_fns, make_vec_env

    if timed_worker:
        env = gymnasium.vector.AsyncVectorEnv(
            [partial(_timed_env, fn) for fn in env_fns(env_id, n, episode_minutes=minutes)])
        metas = env.call("agent_metadata")
    elif asynchronous:
        env = make_vec_env(env_id, n, episode_minutes=minutes)
        metas = env.call("agent_metadata")
    else:
        env = gymnasium.make(env_id, episode_minutes=minutes)
        metas = [env.unwrapped.agent_metadata()]
    return env, [DeadbandAgent(m) for m in metas]


def _independent_worker(env_id: str, minutes: int, seed: int, ready, go, results) -> None:
    """One process of the independent runs: build, reset, wait for the start, step, report."""
    import gridhvac_env  # noqa: F401
    from gridhvac_env.agents.deadband import DeadbandAgent

    env = gymnasium.make(env_id, episode_minutes=minutes)
    agent = DeadbandAgent(env.unwrapped.agent_metadata())
    obs, _ = env.reset(seed=seed)
    ready.put(os.getpid())
    go.wait()
    t0 = time.monotonic()
    for _ in range(minutes):
        obs, *_ = env.step(agent.act_array(obs))
    results.put((t0, time.monotonic()))
    env.close()


def _independent_steps_per_s(n: int, env_id: str, minutes: int, seed: int) -> float:
    """Env-steps/s of `n` independent processes (module docstring), one run."""
    import multiprocessing as mp

    ready, results, go = mp.Queue(), mp.Queue(), mp.Event()
    procs = [mp.Process(target=_independent_worker, args=(env_id, minutes, seed + i, ready, go, results))
             for i in range(n)]
    for p in procs:
        p.start()
    for _ in procs:
        ready.get(timeout=300)
    go.set()
    spans = [results.get(timeout=600) for _ in procs]
    for p in procs:
        p.join()
    return n * minutes / (max(end for _, end in spans) - min(start for start, _ in spans))


def _pettingzoo_seconds(scenario: str, minutes: int) -> dict[str, float]:
    from gymnasium import spaces

    from gridhvac_env.envs.parallel import GridHVACParallelEnv

    env = GridHVACParallelEnv(scenario=scenario, layout="individual", episode_minutes=minutes)
    plain = {a: spaces.Discrete(2, seed=k) for k, a in enumerate(env.possible_agents)}
    rng = np.random.default_rng(0)
    draws = {
        "sampled": lambda agents: {a: env.action_space(a).sample() for a in agents},
        "gymnasium_discrete": lambda agents: {a: plain[a].sample() for a in agents},
        "one_draw": lambda agents: dict(zip(agents, rng.integers(0, 2, len(agents)).tolist())),
    }
    out = {}
    for name, draw in draws.items():
        env.reset(seed=0)
        t0 = time.perf_counter()
        while env.agents:
            env.step(draw(env.agents))
        out[name] = round(time.perf_counter() - t0, 3)
    env.close()
    return out


def _median_us(seconds: list[float]) -> float:
    return round(float(np.median(seconds)) * 1e6, 1)


def run(args: argparse.Namespace) -> dict:
    minutes = int(getattr(args, "minutes", 1440))
    repeats = int(getattr(args, "repeats", 2))
    scenario = getattr(args, "scenario", "nosync")
    if not 2 <= minutes <= 1440:
        raise ValueError(f"minutes must be in [2, 1440], got {minutes}")
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    paper, individual = _env_id(scenario, "paper"), _env_id(scenario, "individual")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    # every kind is timed once per repeat, in turn, so that they share the machine's moods
    kinds = {"1": (1, False), "async_1": (1, True), **{str(n): (n, True) for n in SIZES[1:]}}
    built = {k: _build(n, paper, minutes, a, timed_worker=(k == "async_1")) for k, (n, a) in kinds.items()}
    best = dict.fromkeys(kinds, 0.0)
    independent = {str(n): 0.0 for n in SIZES}
    in_process_s: list[float] = []
    async_1_s: list[float] = []
    in_worker_s: list[float] = []
    try:
        for r in range(repeats):
            for k, (env, agents) in built.items():
                n, batched = kinds[k]
                step_s = {"1": in_process_s, "async_1": async_1_s}.get(k)
                best[k] = max(best[k], n * minutes / _timed_steps(env, agents, minutes, r, batched, step_s))
                if k == "async_1":
                    in_worker_s += env.call("step_seconds")[0]
            for n in SIZES:
                independent[str(n)] = max(independent[str(n)], _independent_steps_per_s(n, paper, minutes, 10 * r))
        null_s = _null_round_trip_s(built["1"][0], minutes)
        rss = {"paper": None, "individual": None}
        pss = dict(rss)
        rss["paper"], pss["paper"] = _worker_memory(built["2"][0])
    finally:
        for env, _ in built.values():
            env.close()
    env, agents = _build(1, individual, minutes, True)
    try:
        _timed_steps(env, agents, minutes, 0, True)
        rss["individual"], pss["individual"] = _worker_memory(env)
    finally:
        env.close()
    steps = {k: best[k] for k in ("1", *map(str, SIZES[1:]))}
    async_1 = best["async_1"]
    return {
        "steps_per_s": {k: round(v, 1) for k, v in steps.items()},
        "speedup": {str(n): round(steps[str(n)] / steps["1"], 3) for n in SIZES[1:]},
        "per_process_steps_per_s": {str(n): round(steps[str(n)] / n, 1) for n in SIZES},
        "async_1_steps_per_s": round(async_1, 1),
        "step_us": {"in_process": _median_us(in_process_s), "in_worker": _median_us(in_worker_s),
                    "async_1": _median_us(async_1_s), "null_round_trip": round(null_s * 1e6, 1)},
        "independent_steps_per_s": {k: round(v, 1) for k, v in independent.items()},
        "independent_speedup": {str(n): round(independent[str(n)] / independent["1"], 3) for n in SIZES[1:]},
        "rss_mb": rss,
        "pss_mb": pss,
        "pettingzoo_individual_s": {"minutes": minutes, **_pettingzoo_seconds(scenario, minutes)},
        "minutes": minutes,
        "repeats": repeats,
        "cpus": os.cpu_count(),
        "load_avg_1min": None if load is None else round(load, 2),
    }
