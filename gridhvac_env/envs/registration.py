"""Registration of the GridHVAC-* Gymnasium ids (light: imports no simulator module)."""

from __future__ import annotations

import gymnasium
from gymnasium.envs.registration import WrapperSpec

from gridhvac_env.scenarios import BATCHED_ENV_VARIANTS, ENV_VARIANTS, LEGACY_ENV_VARIANTS

ENTRY_POINT = "gridhvac_env.envs.gym:GridHVACEnv"
CHECKER = WrapperSpec(name="ResetSafeEnvChecker",
                      entry_point="gridhvac_env.envs.gym:ResetSafeEnvChecker", kwargs={})
"""Gymnasium's passive checker, surviving a failed first reset (see ``ResetSafeEnvChecker``)."""


def register_envs() -> None:
    """Register every id of :data:`gridhvac_env.scenarios.ENV_VARIANTS` and the v0 ids of
    :data:`~gridhvac_env.scenarios.LEGACY_ENV_VARIANTS` (idempotent).

    Each id is the same class with ``scenario`` and ``layout`` kwargs; any other kwarg given
    to ``gym.make`` (``day``, ``home_seed``, ``reward``, ``episode_minutes``, the data
    options ...) passes through. ``gym.make`` wraps the env in ``ResetSafeEnvChecker`` in
    place of Gymnasium's default ``PassiveEnvChecker``. ``gym.make("GridHVAC-NoSync-v0")``
    gives the v0 env (v0's metrics) with Gymnasium's warning that a v1 exists.
    """
    for variant in ENV_VARIANTS + LEGACY_ENV_VARIANTS:
        if variant.env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=variant.env_id,
            entry_point=ENTRY_POINT,
            kwargs=variant.kwargs,
            disable_env_checker=True,
            additional_wrappers=(CHECKER,),
        )
    register_batched_envs()


# --- batched ids ------------------------------------------------------------------------------
BATCHED_ENTRY_POINT = "gridhvac_env.envs.batched.env:BatchedGridHVACEnv"
BATCHED_VECTOR_ENTRY_POINT = "gridhvac_env.envs.batched.env:BatchedGridHVACVectorEnv"


def register_batched_envs() -> None:
    """Register every id of :data:`gridhvac_env.scenarios.BATCHED_ENV_VARIANTS` (idempotent):
    ``gym.make(id)`` gives one env on the torch feeder, ``gym.make_vec(id, num_envs=B)`` the
    Gymnasium ``VectorEnv`` of B (its vector entry point). No wrapper is added (``make_vec``
    refuses additional wrappers on a vector entry point); the tests run Gymnasium's checks."""
    for variant in BATCHED_ENV_VARIANTS:
        if variant.env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=variant.env_id,
            entry_point=BATCHED_ENTRY_POINT,
            vector_entry_point=BATCHED_VECTOR_ENTRY_POINT,
            kwargs={"scenario": variant.scenario, "layout": variant.layout},
            disable_env_checker=True,
        )
