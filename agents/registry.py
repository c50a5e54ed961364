"""Build a controller from a name: ``make_agent("deadband", env)`` or ``"module:Class"``.

Built-in names map to classes that other areas own; all but ``deadband`` are imported only
when asked for. A class with a ``from_env(env)`` classmethod (privileged, e.g. the MPC
oracle) is built from the environment; any other class gets the public home list,
``cls(env.agent_metadata())``.
"""

from __future__ import annotations

import importlib
from typing import Any

from gridhvac_env.agents.base import Agent, HomeInfo

BUILTIN_AGENTS: dict[str, str] = {
    "deadband": "gridhvac_env.agents.deadband:DeadbandAgent",
    "dpc": "gridhvac_env.agents.dpc.agent:DPCAgent",
    "ppo": "gridhvac_env.agents.ppo:PPOAgent",
    "mpc": "gridhvac_env.agents.mpc:MPCAgent",
    "dithered": "gridhvac_env.agents.dithered:DitheredAgent",
    "coordinator": "gridhvac_env.agents.coordinator:CoordinatorAgent",
    "slotted": "gridhvac_env.agents.slotted:SlottedAgent",
}
"""Built-in agent names -> ``module:Class``."""


def env_agent_metadata(env: Any) -> list[HomeInfo]:
    """``agent_metadata()`` of a PettingZoo or (wrapped) Gymnasium GridHVAC env."""
    for candidate in (env, getattr(env, "unwrapped", None)):
        method = getattr(candidate, "agent_metadata", None)
        if callable(method):
            return list(method())
    raise ValueError(f"{type(env).__name__} has no agent_metadata(); pass a GridHVAC environment")


def resolve_agent_class(spec: str) -> type:
    """The class named by a built-in name or ``"module:Class"``; ValueError if missing."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"agent spec must be a non-empty string, got {spec!r}")
    target = BUILTIN_AGENTS.get(spec, spec)
    if ":" not in target:
        raise ValueError(
            f"unknown agent {spec!r}; built-in agents: {', '.join(BUILTIN_AGENTS)}, "
            "or give 'package.module:ClassName'"
        )
    module_name, _, class_name = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise ValueError(f"agent {spec!r}: cannot import module {module_name!r} ({exc})") from exc
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ValueError(f"agent {spec!r}: module {module_name!r} has no class {class_name!r}")
    return cls


def make_agent(spec: str, env: Any) -> Agent:
    """Build the agent `spec` for the homes of `env` (PettingZoo or Gymnasium form)."""
    cls = resolve_agent_class(spec)
    from_env = getattr(cls, "from_env", None)
    if callable(from_env):
        return from_env(env)
    return cls(env_agent_metadata(env))
