"""GridHVAC: grid-interactive residential HVAC control on the IEEE 34-bus (and IEEE 123) feeder (OpenDSS).

``import gridhvac_env`` registers the Gymnasium ids (``GridHVAC-NoSync-v1``,
``GridHVAC-Sync-v1``, ``GridHVAC-Spread-v1``, ``GridHVAC-IEEE123-NoSync-v1``,
``GridHVAC-IEEE123-Sync-v1`` and their ``-Individual-v1`` forms, generated from the scenario
table of :mod:`gridhvac_env.scenarios`, which also lists them as ``ENV_IDS``) and exposes
:func:`parallel_env` for the PettingZoo form. :func:`gridhvac_env.sim.compose.compose` builds the
co-simulation from a scenario row (docs/extending.md).
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
import warnings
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


# Modules that moved into the subpackages (CHANGELOG.md has the table). The old name imports
# the new module itself (the same object in sys.modules, so isinstance and monkeypatch agree on
# either path) with a DeprecationWarning naming the new one; the old names go in the next release.
MOVED_MODULES: dict[str, str] = {f"{__name__}.{old}": f"{__name__}.{new}" for old, new in {
    "feeder": "grid.feeder", "feeder_build": "grid.build", "feeder_day": "grid.day",
    "feeder_validate": "grid.validate", "inverters": "grid.inverters",
    "homes_day": "homes.day", "homes_validate": "homes.validate", "thermostat": "homes.thermostat",
    "weather": "exogenous.weather", "pv": "exogenous.pv", "baseload": "exogenous.baseload",
    "forecast": "exogenous.forecast", "daysource": "exogenous.daysource",
    "core": "sim.core", "compose": "sim.compose",
    "outputs": "evaluation.outputs", "plots": "evaluation.plots", "distributed": "evaluation.distributed",
}.items()}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """``gridhvac_env.<old>`` -> the module of :data:`MOVED_MODULES` (with a DeprecationWarning)."""

    def find_spec(self, name: str, path: Any = None, target: Any = None):
        if name not in MOVED_MODULES:
            return None
        return importlib.util.spec_from_loader(name, self)

    def create_module(self, spec):
        new = MOVED_MODULES[spec.name]
        # stacklevel 2: the import statement (warnings skips importlib's own frames)
        warnings.warn(f"{spec.name} moved to {new}: import it from there ({spec.name} will be removed "
                      "in the next release)", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(new)
        spec.loader_state = module.__spec__
        return module

    def exec_module(self, module) -> None:
        module.__spec__ = module.__spec__.loader_state   # the import system set the old name's spec


sys.meta_path.insert(0, _MovedModules())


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
