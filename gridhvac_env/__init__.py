"""GridHVAC: grid-interactive residential HVAC control on the IEEE 34-bus (and IEEE 123) feeder (OpenDSS).

``import gridhvac_env`` registers the Gymnasium ids (``GridHVAC-NoSync-v1``,
``GridHVAC-Sync-v1``, ``GridHVAC-Spread-v1``, ``GridHVAC-IEEE123-NoSync-v1``,
``GridHVAC-IEEE123-Sync-v1`` and their ``-Individual-v1`` forms, generated from the scenario
table of :mod:`gridhvac_env.scenarios`, which also lists them as ``ENV_IDS``) and exposes
:func:`parallel_env` for the PettingZoo form. :func:`gridhvac_env.compose.compose` builds the
co-simulation from a scenario row (docs/extending.md).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

from gridhvac_env._version import __version__

# The design's top-level folders (feeders, agents, baselines, leaderboard) are installed as
# gridhvac_env.<folder> (pyproject's package-dir). In a source checkout that mapping is not
# there, so Python started in the clone's root, which finds this folder before the installed
# package, would not see them: a finder maps those four names to the checkout's folders.
_FOLDERS: tuple[str, ...] = ("feeders", "agents", "baselines", "leaderboard")
_CHECKOUT = Path(__file__).resolve().parent.parent


class _CheckoutFolders:
    """``gridhvac_env.<folder>`` -> ``<checkout>/<folder>`` for the four folders above."""

    def find_spec(self, name: str, path: Any = None, target: Any = None):
        head, _, tail = name.partition(".")
        if head != __name__ or tail not in _FOLDERS:
            return None
        init = _CHECKOUT / tail / "__init__.py"
        return importlib.util.spec_from_file_location(name, init, submodule_search_locations=[str(init.parent)])


if (not (Path(__file__).parent / "feeders").is_dir() and (_CHECKOUT / "pyproject.toml").is_file()
        and all((_CHECKOUT / f / "__init__.py").is_file() for f in _FOLDERS)):
    sys.meta_path.append(_CheckoutFolders())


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
