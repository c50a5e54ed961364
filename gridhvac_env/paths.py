"""Where the package's shipped data lives at run time (works for `pip install .` and `-e`)."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def package_data_dir() -> Path:
    """Folder of small data files shipped with the package (weather, cloud parameters, ...)."""
    return Path(str(files("gridhvac_env.data")))


def feeder_names() -> tuple[str, ...]:
    """Names of the shipped feeders: the sub-packages of ``gridhvac_env.feeders`` (sorted)."""
    root = files("gridhvac_env.feeders")
    return tuple(sorted(p.name for p in root.iterdir()
                        if p.is_dir() and p.joinpath("__init__.py").is_file() and not p.name.startswith("_")))


def feeder_dir(name: str) -> Path:
    """Folder of the tables that describe feeder `name` (e.g. ``"ieee34"``)."""
    known = feeder_names()
    if name not in known:
        raise ValueError(f"unknown feeder {name!r}; known feeders: {', '.join(known)}")
    return Path(str(files("gridhvac_env.feeders").joinpath(name)))


def agents_dir() -> Path:
    """Folder of the agents subpackage (shipped DPC weights and PPO model live below it)."""
    return Path(str(files("gridhvac_env.agents")))


def leaderboard_dir() -> Path:
    """Folder of the leaderboard subpackage (schema, shipped entries)."""
    return Path(str(files("gridhvac_env.leaderboard")))
