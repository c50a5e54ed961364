"""Registration of the GridHVAC-* Gymnasium ids (light: imports no simulator module)."""

from __future__ import annotations

import gymnasium

from gridhvac_env.scenarios import ENV_VARIANTS

ENTRY_POINT = "gridhvac_env.envs.gym:GridHVACEnv"


def register_envs() -> None:
    """Register every id of :data:`gridhvac_env.scenarios.ENV_VARIANTS` (idempotent).

    Each id is the same class with ``scenario`` and ``layout`` kwargs; any other kwarg given
    to ``gym.make`` (``day``, ``home_seed``, ``reward``, ``episode_minutes`` ...) passes through.
    """
    for variant in ENV_VARIANTS:
        if variant.env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=variant.env_id,
            entry_point=ENTRY_POINT,
            kwargs={"scenario": variant.scenario, "layout": variant.layout},
        )
