"""Small helpers shared by the CLI modules (JSON output, output folders, argument types)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from gridhvac_env.evaluation.outputs import to_jsonable  # noqa: F401 - the one definition, re-exported


def print_json(obj: Any) -> None:
    """Print `obj` as indented JSON on stdout."""
    print(json.dumps(to_jsonable(obj), indent=2))


def ensure_dir(path: str | Path) -> Path:
    """Create folder `path` (and parents) if needed and return it."""
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)
    return out


# --- argparse ``type=`` functions: bad values fail at parse time, before any work ---------

def day_arg(text: str) -> str:
    """A shipped day ``'MM-DD'`` (argparse type); suggests the zero-padded form."""
    from gridhvac_env.days import parse_day

    try:
        parse_day(text)
    except ValueError as exc:
        hint = ""
        parts = text.split("-")
        if len(parts) == 2 and all(p.isdigit() for p in parts):
            padded = f"{int(parts[0]):02d}-{int(parts[1]):02d}"
            try:
                parse_day(padded)
                hint = f" (did you mean {padded!r}?)"
            except ValueError:
                pass
        raise argparse.ArgumentTypeError(f"{exc}{hint}") from None
    return text


def positive_int(text: str) -> int:
    """An integer > 0 (argparse type)."""
    value = _int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def nonnegative_int(text: str) -> int:
    """An integer >= 0 (argparse type)."""
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def agent_arg(text: str) -> str:
    """A built-in agent name or ``module:Class`` (argparse type; nothing is imported)."""
    from gridhvac_env.agents.registry import check_agent_spec

    try:
        return check_agent_spec(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def reward_arg(text: str) -> str:
    """A reward name of :data:`gridhvac_env.rewards.REWARDS` (argparse type)."""
    from gridhvac_env.rewards import resolve_reward

    try:
        resolve_reward(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text
