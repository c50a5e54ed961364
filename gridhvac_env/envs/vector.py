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

from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import gymnasium

from gridhvac_env.scenarios import DEFAULT_ENV_ID, EnvConfig, get_variant

VECTORIZATION_MODES: tuple[str, ...] = ("async", "sync")
"""``async``: one worker process per env (Gymnasium's AsyncVectorEnv); ``sync``: in turn, here."""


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
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
    out = [dict(kwargs) for _ in range(num_envs)]
    for name, values in (("day", days), ("home_seed", home_seeds)):
        if values is None:
            continue
        if isinstance(values, str) or not isinstance(values, Sequence) or len(values) != num_envs:
            raise ValueError(f"{name}s must be a list of one {name} per env ({num_envs}), got {values!r}")
        if name in kwargs:
            raise ValueError(f"give {name} either for all envs ({name}=...) or per env ({name}s=[...]), not both")
        for kw, value in zip(out, values):
            kw[name] = value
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
    every env; `context`: the multiprocessing start method of ``async`` (None: the platform's)."""
    if vectorization_mode not in VECTORIZATION_MODES:
        raise ValueError(f"unknown vectorization_mode {vectorization_mode!r}; valid: "
                         f"{', '.join(VECTORIZATION_MODES)}")
    fns = env_fns(env_id, num_envs, days=days, home_seeds=home_seeds, **kwargs)
    if vectorization_mode == "sync":
        return gymnasium.vector.SyncVectorEnv(fns)
    return gymnasium.vector.AsyncVectorEnv(fns, context=context)
