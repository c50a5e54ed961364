"""Build a controller from a name: ``make_agent("deadband", env)`` or ``"module:Class"``.

Built-in names map to classes that other areas own; all but ``deadband`` are imported only
when asked for. Each built-in agent also has a kind (:data:`AGENT_KINDS`: ``rule``,
``learned``, ``oracle``), listed by ``gridhvac agents``. ``module:Class`` imports ``module`` the way ``python -m`` would: the current
directory first on ``sys.path`` for that import, so ``my_agent.py`` next to you is found.

The agent contract (README "Writing an agent"; :data:`AGENT_CONTRACT`): the class is built
with the public home list, ``cls(env.agent_metadata())``, or with no argument if its
constructor takes none; the object implements ``act(observations) -> actions`` (PettingZoo
dict form) or subclasses :class:`~gridhvac_env.agents.base.BatchAgent` and implements
``act_array``. A class with a ``from_env(env)`` classmethod is *privileged* (it reads the
simulator, e.g. the MPC oracle) and is built from the environment; only built-in agents may
be privileged on the leaderboard (:func:`is_oracle`).
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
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
    "dpc-phase": "gridhvac_env.agents.dpc.variant_agents:DPCPhaseAgent",
    "dpc-prop": "gridhvac_env.agents.dpc.variant_agents:DPCPropAgent",
    "dpc-stochastic": "gridhvac_env.agents.dpc.variant_agents:DPCStochasticAgent",
    "dpc-grid": "gridhvac_env.agents.dpc.variant_agents:DPCGridAgent",
    "dpc-feeder": "gridhvac_env.agents.dpc.feeder_policy:DPCFeederAgent",
    "dpc-coord": "gridhvac_env.agents.dpc.coord_policy:DPCCoordAgent",
    "dpc-slotted": "gridhvac_env.agents.dpc.feeder_policy:DPCSlottedAgent",
    "ppo-grid": "gridhvac_env.agents.ppo:PPOGridAgent",
    "ppo-batched": "gridhvac_env.agents.ppo_batched:PPOBatchedAgent",
}
"""Built-in agent names -> ``module:Class``."""

RULE, LEARNED, ORACLE_KIND = "rule", "learned", "oracle"
AGENT_KINDS_ALL: tuple[str, ...] = (RULE, LEARNED, ORACLE_KIND)
"""What a built-in agent is: a hand-written ``rule``, a ``learned`` policy (shipped weights),
or an ``oracle`` (privileged: reads the simulator)."""

AGENT_KINDS: dict[str, str] = {
    "deadband": RULE,
    "dpc": LEARNED,
    "ppo": LEARNED,
    "mpc": ORACLE_KIND,
    "dithered": RULE,
    "coordinator": RULE,
    "slotted": RULE,
    "dpc-phase": LEARNED,
    "dpc-prop": LEARNED,
    "dpc-stochastic": LEARNED,
    "dpc-grid": LEARNED,
    "dpc-feeder": LEARNED,
    "dpc-coord": LEARNED,
    "dpc-slotted": LEARNED,
    "ppo-grid": LEARNED,
    "ppo-batched": LEARNED,
}
"""The kind (:data:`AGENT_KINDS_ALL`) of every built-in agent, beside its track (the class's
own ``track`` attribute, :func:`~gridhvac_env.leaderboard.tracks.track_of`)."""


def agent_kind(name: str) -> str:
    """The kind of built-in agent `name`; ValueError for a name that is not built in."""
    if name not in BUILTIN_AGENTS:
        raise ValueError(f"{name!r} is not a built-in agent; built-in agents: {', '.join(BUILTIN_AGENTS)}")
    if name not in AGENT_KINDS:
        raise ValueError(f"built-in agent {name!r} declares no kind in AGENT_KINDS "
                         f"({', '.join(AGENT_KINDS_ALL)})")
    return AGENT_KINDS[name]

AGENT_CONTRACT = (
    "an agent class is built as cls(homes) with homes = env.agent_metadata() (or cls() if it "
    "takes no argument) and implements act(observations) -> {agent: 0|1}, or subclasses "
    "gridhvac_env.agents.base.BatchAgent and implements act_array(obs) -> actions "
    "(README: 'Writing an agent')"
)
"""The contract in one line, quoted by every error about it."""


def env_agent_metadata(env: Any) -> list[HomeInfo]:
    """``agent_metadata()`` of a PettingZoo or (wrapped) Gymnasium GridHVAC env."""
    for candidate in (env, getattr(env, "unwrapped", None)):
        method = getattr(candidate, "agent_metadata", None)
        if callable(method):
            return list(method())
    raise ValueError(f"{type(env).__name__} has no agent_metadata(); pass a GridHVAC environment")


def check_agent_spec(spec: str) -> str:
    """Return `spec` if it is a built-in name or has the form ``module:Class`` (nothing is
    imported); ValueError otherwise."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"agent spec must be a non-empty string, got {spec!r}")
    if spec in BUILTIN_AGENTS:
        return spec
    module_name, sep, class_name = spec.partition(":")
    if not sep or not module_name or not class_name or ":" in class_name:
        raise ValueError(f"unknown agent {spec!r}; built-in agents: {', '.join(BUILTIN_AGENTS)}, "
                         "or give 'module:ClassName' (module importable, or a .py file in the "
                         "current directory)")
    return spec


def _import_like_python_m(module_name: str):
    """``importlib.import_module`` with the current directory first on ``sys.path``."""
    cwd = os.getcwd()
    sys.path.insert(0, cwd)
    importlib.invalidate_caches()  # a module written after start-up must be found
    try:
        return importlib.import_module(module_name)
    finally:
        if sys.path and sys.path[0] == cwd:
            del sys.path[0]


def resolve_agent_class(spec: str) -> type:
    """The class named by a built-in name or ``"module:Class"``; ValueError if missing."""
    target = BUILTIN_AGENTS.get(check_agent_spec(spec), spec)
    module_name, _, class_name = target.partition(":")
    try:
        module = _import_like_python_m(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and (module_name == exc.name or module_name.startswith(exc.name + ".")):
            raise ValueError(f"agent {spec!r}: cannot import module {module_name!r}: no such module "
                             f"in the current directory ({os.getcwd()}) or on sys.path") from exc
        raise ValueError(f"agent {spec!r}: module {module_name!r} needs {exc.name!r}, which is "
                         "not installed") from exc
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ValueError(f"agent {spec!r}: module {module_name!r} has no class {class_name!r}")
    if not isinstance(cls, type):
        raise ValueError(f"agent {spec!r}: {class_name!r} is a {type(cls).__name__}, not a class; "
                         + AGENT_CONTRACT)
    return cls


def is_privileged(cls: type) -> bool:
    """Whether agents of `cls` are built from the environment (``from_env``): they may read
    the simulator, so they are oracles, not deployable controllers."""
    return callable(getattr(cls, "from_env", None))


def is_oracle(spec: str) -> bool:
    """Whether `spec` names a built-in privileged agent (the MPC oracle). Imports only
    built-in code; ``module:Class`` specs are never listed as oracles."""
    return spec in BUILTIN_AGENTS and is_privileged(resolve_agent_class(spec))


def _construct(cls: type, homes: list[HomeInfo], spec: str) -> Any:
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):  # no introspectable signature: try the contract
        return cls(homes)
    try:
        sig.bind(homes)
    except TypeError:
        try:
            sig.bind()
        except TypeError:
            raise ValueError(f"agent {spec!r}: {cls.__name__}{sig} cannot be called with the "
                             f"homes; {AGENT_CONTRACT}") from None
        return cls()
    return cls(homes)


def _check_agent(agent: Any, spec: str) -> None:
    if not callable(getattr(agent, "act", None)) and not callable(getattr(agent, "act_array", None)):
        raise ValueError(f"agent {spec!r}: {type(agent).__name__} has neither act() nor act_array(); "
                         + AGENT_CONTRACT)


def make_agent(spec: str, env: Any) -> Agent:
    """Build the agent `spec` for the homes of `env` (PettingZoo or Gymnasium form)."""
    cls = resolve_agent_class(spec)
    if is_privileged(cls):
        agent = cls.from_env(env)
    else:
        agent = _construct(cls, env_agent_metadata(env), spec)
    _check_agent(agent, spec)
    return agent
