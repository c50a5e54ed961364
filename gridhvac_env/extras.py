"""The optional extras and the one error for a missing one.

The core install (``pip install gridhvac-env``) runs the envs, the rule agents, the metrics,
``simulate``, ``compare``, the leaderboard's ``evaluate`` / ``verify`` of rule agents and the
shipped DPC policy's inference (numpy). What needs more names its extra here; importing it
without the extra raises :class:`MissingExtra` (a ``ModuleNotFoundError``), which the CLI
prints as one line with exit code 2.
"""

from __future__ import annotations

import importlib.util

EXTRA_OF_MODULE: dict[str, str] = {
    "torch": "learn",
    "stable_baselines3": "learn",
    "ray": "ray",
    "ochre": "ochre",
    "pyarrow": "parquet",
    "helics": "helics",
}
"""Top-level module -> the extra of pyproject.toml that installs it."""


class MissingExtra(ModuleNotFoundError):
    """A feature's module is not installed; the message names the extra to install."""


def missing_extra_message(module: str, what: str | None = None) -> str:
    """One line: what needs `module` and the pip command that brings it."""
    extra = EXTRA_OF_MODULE.get(module.split(".")[0], None)
    need = f"{what} needs {module}" if what else f"this needs {module}"
    if extra is None:
        return f"{need}, which is not installed"
    hint = " (torch's CPU-only build: see README.md, Install)" if extra == "learn" else ""
    return f"{need}: install the '{extra}' extra, pip install 'gridhvac-env[{extra}]'{hint}"


def require(module: str, what: str) -> None:
    """Raise :class:`MissingExtra` naming the extra unless `module` can be imported."""
    if importlib.util.find_spec(module) is None:
        raise MissingExtra(missing_extra_message(module, what), name=module)
