"""Registration of the GridHVAC-* Gymnasium ids (light: imports no simulator module)."""

from __future__ import annotations

import gymnasium
from gymnasium.envs.registration import WrapperSpec

from gridhvac_env.scenarios import ENV_VARIANTS

ENTRY_POINT = "gridhvac_env.envs.gym:GridHVACEnv"
CHECKER = WrapperSpec(name="ResetSafeEnvChecker",
                      entry_point="gridhvac_env.envs.gym:ResetSafeEnvChecker", kwargs={})
"""Gymnasium's passive checker, surviving a failed first reset (see ``ResetSafeEnvChecker``)."""


def register_envs() -> None:
    """Register every id of :data:`gridhvac_env.scenarios.ENV_VARIANTS` (idempotent).

    Each id is the same class with ``scenario`` and ``layout`` kwargs; any other kwarg given
    to ``gym.make`` (``day``, ``home_seed``, ``reward``, ``episode_minutes``, the data
    options ...) passes through. ``gym.make`` wraps the env in ``ResetSafeEnvChecker`` in
    place of Gymnasium's default ``PassiveEnvChecker``. The v0 ids are not registered:
    ``gym.make("GridHVAC-NoSync-v0")`` raises Gymnasium's ``DeprecatedEnv`` naming the v1 id.
    """
    for variant in ENV_VARIANTS:
        if variant.env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=variant.env_id,
            entry_point=ENTRY_POINT,
            kwargs={"scenario": variant.scenario, "layout": variant.layout},
            disable_env_checker=True,
            additional_wrappers=(CHECKER,),
        )
