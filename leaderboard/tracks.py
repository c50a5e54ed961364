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


PROBE_MINUTES: int = 30
PROBE_START_MINUTE: int = 700
"""The autonomy probe's window: 11:40-12:10, when the ACs switch and the PV varies most."""
PROBE_HOMES: int = 8


def autonomy_probe(spec: str, env_id: str | None = None, day: str | None = None, *, seed: int = 0,
                   start_minute: int = PROBE_START_MINUTE, minutes: int = PROBE_MINUTES,
                   n_homes: int = PROBE_HOMES) -> list[str]:
    """Test an ``autonomous`` declaration: run `spec` over all homes of a short midday episode
    (default: the suite's first ``paper`` env id and its second day, reset seed `seed`) and,
    beside it, one copy of the agent per probed home (`n_homes` spread over the feeder) that
    sees only that home's observation row and ``HomeInfo``; an autonomous agent acts the same
    in both. Returns one line per (minute, home) where they differ (empty: consistent).

    A coordinated agent fails it (its choice for a home depends on the load's other homes), so
    does one whose randomness is drawn in home order rather than per home. Needs the agent
    class to be constructible from any list of homes (``cls(homes)``, or ``cls()``)."""
    import numpy as np

    from gridhvac_env.agents.base import as_array_policy
    from gridhvac_env.agents.registry import _construct, env_agent_metadata, make_agent, resolve_agent_class
    from gridhvac_env.evaluation import make_env
    from gridhvac_env.leaderboard.suite import SUITE

    env_id = env_id or SUITE["paper"].env_ids[0]
    day = day or SUITE["paper"].days[min(1, len(SUITE["paper"].days) - 1)]
    env = make_env(env_id, day=day, start_minute=start_minute, episode_minutes=minutes)
    try:
        full = make_agent(spec, env)
        homes = env_agent_metadata(env)
        probed = sorted(set(np.linspace(0, len(homes) - 1, min(n_homes, len(homes))).round().astype(int).tolist()))
        cls = resolve_agent_class(spec)
        alone = [_construct(cls, [homes[i]], spec) for i in probed]     # as make_agent builds it

        def policy(agent, ids):
            return agent.act_array if hasattr(agent, "act_array") else as_array_policy(agent, ids)

        act_full = policy(full, tuple(h.agent for h in homes))
        act_alone = [policy(a, (homes[i].agent,)) for a, i in zip(alone, probed)]
        for agent in (full, *alone):
            if hasattr(agent, "reset"):
                agent.reset(seed=seed)
        obs, _ = env.reset(seed=seed)
        problems = []
        for minute in range(start_minute, start_minute + minutes):
            action = np.asarray(act_full(obs))
            for i, act in zip(probed, act_alone):
                own = int(np.asarray(act(obs[i:i + 1]))[0])
                if own != int(action[i]):
                    problems.append(f"minute {minute}, home {homes[i].agent}: {int(action[i])} among all "
                                    f"homes, {own} alone")
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        return problems
    finally:
        env.close()
