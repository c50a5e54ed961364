"""Which leaderboard track an agent spec belongs to: its declared track, or ``oracle``.

Agents declare ``autonomous`` or ``coordinated`` (:data:`gridhvac_env.agents.base.TRACKS`, a
class attribute read by :func:`~gridhvac_env.agents.base.agent_track`); built-in privileged
agents, which read the simulator (the MPC oracle), are ``oracle``: listed apart, never ranked.
"""

from __future__ import annotations

from gridhvac_env.agents.base import TRACKS, agent_track

ORACLE = "oracle"
ENTRY_TRACKS: tuple[str, ...] = (*TRACKS, ORACLE)
"""Values of an entry's ``track``."""


def track_of(spec: str) -> str:
    """The track of agent `spec` (imports its class): ``oracle`` for a built-in privileged
    agent, else the class's declared track (ValueError for an unknown agent or track)."""
    from gridhvac_env.agents.registry import is_oracle, resolve_agent_class

    if is_oracle(spec):
        return ORACLE
    return agent_track(resolve_agent_class(spec))


def builtin_controllers() -> list[str]:
    """Every built-in agent except the oracles, in registry order: the agents of
    ``gridhvac compare --challenge`` and of ``scripts/refresh_leaderboard.py``."""
    from gridhvac_env.agents.registry import BUILTIN_AGENTS, is_oracle

    return [name for name in BUILTIN_AGENTS if not is_oracle(name)]
