"""The versions a result was made with: recorded in ``run.json``, ``compare.json`` and
leaderboard entries, so that a re-run that does not match can say which differ."""

from __future__ import annotations

import importlib.metadata as md
import platform

from gridhvac_env._version import __version__

LIBRARIES: tuple[str, ...] = (
    "numpy", "scipy", "pandas", "pvlib", "dss-python", "dss-python-backend", "gymnasium",
    "pettingzoo", "highspy", "torch", "stable-baselines3",
)
"""Distributions whose version can change a number (an absent optional one is left out)."""


def library_versions() -> dict[str, str]:
    """``{"python", "platform", "gridhvac-env", <library>: version}`` of this process."""
    out = {"python": platform.python_version(), "platform": f"{platform.system()}-{platform.machine()}",
           "gridhvac-env": __version__}
    for name in LIBRARIES:
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            continue
    return out


def version_differences(recorded: dict[str, str] | None, current: dict[str, str] | None = None) -> dict[str, list]:
    """``{name: [recorded, current]}`` for every entry that differs (None where one side lacks it)."""
    if not recorded:
        return {}
    now = library_versions() if current is None else current
    return {k: [recorded.get(k), now.get(k)] for k in sorted(set(recorded) | set(now))
            if recorded.get(k) != now.get(k)}
