"""GridHVAC: grid-interactive residential HVAC control on the IEEE 34-bus feeder (OpenDSS).

``import gridhvac_env`` registers the Gymnasium ids (``GridHVAC-NoSync-v0``,
``GridHVAC-Sync-v0``, ``GridHVAC-NoSync-Individual-v0``, ``GridHVAC-Sync-Individual-v0``;
see :mod:`gridhvac_env.scenarios`) and exposes :func:`parallel_env` for the PettingZoo form.
"""

from __future__ import annotations

from typing import Any

from gridhvac_env._version import __version__


def parallel_env(scenario: str = "nosync", layout: str = "paper", **kwargs: Any):
    """The PettingZoo ``ParallelEnv`` (one agent per home); kwargs as ``GridHVACEnv``'s
    (``day``, ``home_seed``, ``reward``, ``start_minute``, ``episode_minutes``, ``render_mode``)."""
    from gridhvac_env.envs.parallel import GridHVACParallelEnv

    return GridHVACParallelEnv(scenario=scenario, layout=layout, **kwargs)


def _register() -> None:
    from gridhvac_env.envs.registration import register_envs

    register_envs()


_register()

__all__ = ["__version__", "parallel_env"]
