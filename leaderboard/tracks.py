"""Which leaderboard track an agent spec belongs to: its declared track, or ``oracle``.

Agents declare ``autonomous`` or ``coordinated`` (:data:`gridhvac_env.agents.base.TRACKS`, a
class attribute read by :func:`~gridhvac_env.agents.base.agent_track`); built-in privileged
agents, which read the simulator (the MPC oracle), are ``oracle``: listed apart, never ranked.
:func:`check_track` holds an agent to its declaration: an ``autonomous`` one must pass the
autonomy probe (:mod:`gridhvac_env.leaderboard.probe`), in ``evaluate`` and in ``verify``.
"""

from __future__ import annotations

from typing import Any

from gridhvac_env.agents.base import AUTONOMOUS, TRACKS, agent_track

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


def check_track(spec: str, track: str, recorded_seed: int | None = None,
                probe_seed: int | None = None) -> dict[str, Any] | None:
    """EntryError unless an ``autonomous`` agent passes the autonomy probe
    (:mod:`gridhvac_env.leaderboard.probe`) of `recorded_seed` (an entry's, when given) and of
    `probe_seed` (None: a fresh one); returns the ``autonomy_probe`` record of the latter (None
    for the other tracks, which have nothing to probe). The agent's own errors inside the probe
    become an EntryError too, with the harness's one line (agent, env, day, minute)."""
    from gridhvac_env.evaluation import AgentError
    from gridhvac_env.leaderboard.probe import check_probe_seed, draw_probe, fresh_probe_seed, run_probe
    from gridhvac_env.leaderboard.schema import EntryError

    if track != AUTONOMOUS:
        return None
    fresh = draw_probe(fresh_probe_seed() if probe_seed is None else check_probe_seed(probe_seed))
    draws = ([] if recorded_seed is None else [draw_probe(recorded_seed)]) + [fresh]
    for draw in draws:
        try:
            result = run_probe(spec, draw)
        except AgentError as exc:
            raise EntryError("track", f"the autonomy probe (seed {draw.seed}) could not run the agent: "
                                      f"{exc}") from None
        if not result.ok:
            raise EntryError("track", f"declared {AUTONOMOUS!r}, but {result.differences} decision(s) "
                                      f"of the autonomy probe (seed {draw.seed}) change when a home is "
                                      f"seen in another population (first: {result.lines[0]}); declare "
                                      "track = 'coordinated' if the homes of a load decide together")
    return fresh.record()


def autonomy_probe(spec: str, seed: int | None = None) -> list[str]:
    """The autonomy probe's differences for `spec` (:func:`gridhvac_env.leaderboard.probe.autonomy_probe`)."""
    from gridhvac_env.leaderboard.probe import autonomy_probe as probe

    return probe(spec, seed)
