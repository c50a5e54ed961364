"""The feeders, one package each (``feeders/<name>/``: tables + a ``spec()`` factory).

``feeder_spec(name)`` returns the :class:`~gridhvac_env.types.FeederSpec` of a shipped feeder;
``feeder_names()`` lists them (every sub-package is a feeder: adding a folder adds a feeder).
"""

from __future__ import annotations

import functools
import importlib

from gridhvac_env.paths import feeder_dir, feeder_names
from gridhvac_env.types import FeederSpec

__all__ = ["feeder_names", "feeder_spec"]


@functools.lru_cache(maxsize=None)
def feeder_spec(name: str = "ieee34") -> FeederSpec:
    """The FeederSpec of feeder `name` (ValueError naming the known feeders otherwise)."""
    feeder_dir(name)                       # validates the name
    spec = importlib.import_module(f"{__name__}.{name}").spec()
    if not isinstance(spec, FeederSpec) or spec.name != name:
        raise ValueError(f"feeders/{name}/__init__.py: spec() must return the FeederSpec named {name!r}")
    return spec
