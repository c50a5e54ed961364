"""Vectorized GridHVAC envs: N Gymnasium envs stepped together, each with its own days and seeds.

``gym.make_vec("GridHVAC-NoSync-v1", num_envs=N, vectorization_mode="async", **kwargs)`` works
as it is (one worker process per env, each building its own feeder in its own OpenDSS
context), with the same `kwargs` for every env. :func:`make_vec_env` adds per-env days and
home (population) seeds; :func:`env_fns` gives the same per-env constructors as picklable
callables, for any other vectorizer (SB3's ``SubprocVecEnv``, a process pool).

Seeds (Gymnasium's rule): ``reset(seed=s)`` of a vector env seeds env ``i`` with ``s + i``, so
the initial home states, and the day drawn per reset under ``day="training"`` /
``"evaluation"`` / a list, differ between envs and repeat with the seed; each env's later
resets (auto-reset at the end of its day) draw from its own generator. Env ``i`` of a vector
env is step for step the single env ``gym.make(env_id, **kwargs_i)`` reset with ``s + i``.
docs/scale.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import gymnasium
from gymnasium.vector.async_vector_env import AsyncState

from gridhvac_env.scenarios import DEFAULT_ENV_ID, EnvConfig, get_variant, per_env_kwargs

VECTORIZATION_MODES: tuple[str, ...] = ("async", "sync")
"""``async``: one worker process per env (Gymnasium's AsyncVectorEnv); ``sync``: in turn, here."""


WORKER_JOIN_S: float = 5.0
"""How long ``close()`` waits for each worker to end (after ``terminate``, then ``kill``)."""

_PIPE_ERRORS = (BrokenPipeError, ConnectionResetError, EOFError)


class SubEnvDiedError(RuntimeError):
    """A worker process of an async vector env died; ``indices`` are its sub-envs. The vector
    env cannot go on (its other workers may hold unread replies): close it and make another."""

    def __init__(self, message: str, indices: Sequence[int]):
        super().__init__(message)
        self.indices = tuple(indices)


class GridHVACAsyncVectorEnv(gymnasium.vector.AsyncVectorEnv):
    """Gymnasium's ``AsyncVectorEnv`` (one worker process per sub-env) that names a dead worker:
    a pipe error in ``reset``/``step``/``call``/``set_attr`` becomes :class:`SubEnvDiedError`
    (sub-env index, pid, exit code), later calls raise it again, and ``close()`` ends every
    worker still alive (``terminate``, then ``kill``) and returns."""

    _died: SubEnvDiedError | None = None

    def _dead_workers(self) -> list[int]:
        deadline = time.monotonic() + 1.0         # the pipe can break just before the exit is reaped
        while True:
            dead = [i for i, proc in enumerate(self.processes) if not proc.is_alive()]
            if dead or time.monotonic() > deadline:
                return dead
            time.sleep(0.02)

    def _guard(self, call: str, method: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        if self._died is not None:
            raise self._died
        try:
            return method(*args, **kwargs)
        except _PIPE_ERRORS as exc:
            dead = self._dead_workers()
            parts = [f"sub-env {i} of {self.num_envs} (worker pid {self.processes[i].pid}, exit code "
                     f"{self.processes[i].exitcode})" for i in dead]
            what = " and ".join(parts) if parts else f"a worker of the {self.num_envs} sub-envs"
            self._died = SubEnvDiedError(
                f"{what} died; {call} failed ({type(exc).__name__}). This vector env cannot go on: "
                "close() it (that ends the other workers) and make a new one", dead)
            self._state = AsyncState.DEFAULT
            raise self._died from exc

    def reset_async(self, *args: Any, **kwargs: Any) -> None:
        return self._guard("reset", super().reset_async, *args, **kwargs)

    def reset_wait(self, *args: Any, **kwargs: Any):
        return self._guard("reset", super().reset_wait, *args, **kwargs)

    def step_async(self, actions: Any) -> None:
        return self._guard("step", super().step_async, actions)

    def step_wait(self, *args: Any, **kwargs: Any):
        return self._guard("step", super().step_wait, *args, **kwargs)

    def call_async(self, name: str, *args: Any, **kwargs: Any) -> None:
        return self._guard(f"call {name!r}", super().call_async, name, *args, **kwargs)

    def call_wait(self, *args: Any, **kwargs: Any):
        return self._guard("call", super().call_wait, *args, **kwargs)

    def set_attr(self, name: str, values: Any) -> None:
        return self._guard(f"set_attr {name!r}", super().set_attr, name, values)

    def close_extras(self, timeout: float | None = None, terminate: bool = False) -> None:
        """Close every worker: in order (Gymnasium's) while all are alive and in step, else (a
        worker died, or the orderly close fails) terminate those alive, kill any that stay."""
        if self._died is None and not terminate and all(p.is_alive() for p in self.processes):
            try:
                return super().close_extras(timeout=timeout, terminate=False)
            except _PIPE_ERRORS:
                pass
        for proc in self.processes:
            if proc.is_alive():
                proc.terminate()
        for proc in self.processes:
            proc.join(WORKER_JOIN_S)
            if proc.is_alive():
                proc.kill()
                proc.join(WORKER_JOIN_S)
        for pipe in self.parent_pipes:
            if pipe is not None and not pipe.closed:
                pipe.close()


def _make(env_id: str, kwargs: dict[str, Any]) -> gymnasium.Env:
    import gridhvac_env  # noqa: F401 - registers the ids (also in a spawned worker)

    return gymnasium.make(env_id, **kwargs)


def env_kwargs(env_id: str = DEFAULT_ENV_ID, num_envs: int = 2, *, days: Sequence[Any] | None = None,
               home_seeds: Sequence[int | None] | None = None, **kwargs: Any) -> list[dict[str, Any]]:
    """The ``gym.make`` kwargs of each of `num_envs` envs: `kwargs` for all, plus ``day=days[i]``
    (anything ``day`` accepts: "MM-DD", "training", "evaluation", a list) and
    ``home_seed=home_seeds[i]`` where given. Every env's kwargs are validated here (ValueError
    naming the env index), before any worker starts."""
    variant = get_variant(env_id)
    out = per_env_kwargs(num_envs, kwargs, days, home_seeds)
    for i, kw in enumerate(out):
        try:
            EnvConfig.from_kwargs({"scenario": variant.scenario, "layout": variant.layout, **kw})
        except ValueError as exc:
            raise ValueError(f"env {i} of {num_envs}: {exc}") from None
    return out


def env_fns(env_id: str = DEFAULT_ENV_ID, num_envs: int = 2, **kwargs: Any) -> list[Callable[[], gymnasium.Env]]:
    """Picklable constructors of the envs of :func:`env_kwargs` (same arguments), e.g. for
    ``stable_baselines3.common.vec_env.SubprocVecEnv(env_fns(...))``."""
    return [partial(_make, env_id, kw) for kw in env_kwargs(env_id, num_envs, **kwargs)]


def make_vec_env(env_id: str = DEFAULT_ENV_ID, num_envs: int = 2, *, vectorization_mode: str = "async",
                 days: Sequence[Any] | None = None, home_seeds: Sequence[int | None] | None = None,
                 context: str | None = None, **kwargs: Any) -> gymnasium.vector.VectorEnv:
    """`num_envs` envs of `env_id` as one Gymnasium vector env (module docstring): obs
    ``(num_envs, n_agents, 155)``, actions ``(num_envs, n_agents)`` 0/1, rewards ``(num_envs,)``.
    `days` / `home_seeds`: one per env (:func:`env_kwargs`); `kwargs`: ``gym.make`` kwargs of
    every env; `context`: the multiprocessing start method of ``async`` (None: the platform's);
    ``async`` gives a :class:`GridHVACAsyncVectorEnv` (a dead worker is named)."""
    if vectorization_mode not in VECTORIZATION_MODES:
        raise ValueError(f"unknown vectorization_mode {vectorization_mode!r}; valid: "
                         f"{', '.join(VECTORIZATION_MODES)}")
    fns = env_fns(env_id, num_envs, days=days, home_seeds=home_seeds, **kwargs)
    if vectorization_mode == "sync":
        return gymnasium.vector.SyncVectorEnv(fns)
    return GridHVACAsyncVectorEnv(fns, context=context)
