"""GridHVAC: grid-interactive residential HVAC control on the IEEE 34-bus (and IEEE 123) feeder (OpenDSS).

``import gridhvac_env`` registers the Gymnasium ids (``GridHVAC-NoSync-v1``,
``GridHVAC-Sync-v1``, ``GridHVAC-Spread-v1``, ``GridHVAC-IEEE123-NoSync-v1``,
``GridHVAC-IEEE123-Sync-v1`` and their ``-Individual-v1`` forms, generated from the scenario
table of :mod:`gridhvac_env.scenarios`, which also lists them as ``ENV_IDS``) and exposes
:func:`parallel_env` for the PettingZoo form. :func:`gridhvac_env.compose.compose` builds the
co-simulation from a scenario row (docs/extending.md).
"""

from __future__ import annotations

from typing import Any

from gridhvac_env._version import __version__


def parallel_env(**kwargs: Any):
    """The PettingZoo ``ParallelEnv`` (one agent per home); keyword arguments are the fields
    of :class:`gridhvac_env.scenarios.EnvConfig` (``scenario``, ``layout``, ``day``,
    ``home_seed``, ``reward``, ``start_minute``, ``episode_minutes``, ``render_mode``,
    ``forecast`` and the data options); unknown names raise ValueError listing them."""
    from gridhvac_env.envs.parallel import GridHVACParallelEnv

    return GridHVACParallelEnv(**kwargs)


def _register() -> None:
    from gridhvac_env.envs.registration import register_envs

    register_envs()


_register()

__all__ = ["__version__", "parallel_env"]
