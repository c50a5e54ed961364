"""`gridhvac agents [--json]`: every built-in agent with its leaderboard track and its kind.

The track is the agent class's own declaration (``autonomous``, ``coordinated``; ``oracle`` for
the privileged MPC), the kind the registry's (``rule``, ``learned``, ``oracle``:
:data:`gridhvac_env.agents.registry.AGENT_KINDS`). Listing imports the agent classes, never
their weights or torch.
"""

from __future__ import annotations

import argparse
from typing import Any


def agent_rows() -> list[dict[str, str]]:
    """``[{"name", "track", "kind"}]`` of every built-in agent, in registry order."""
    from gridhvac_env.agents.registry import BUILTIN_AGENTS, agent_kind
    from gridhvac_env.leaderboard.tracks import track_of

    return [{"name": name, "track": track_of(name), "kind": agent_kind(name)} for name in BUILTIN_AGENTS]


def table_text(rows: list[dict[str, Any]]) -> str:
    """`rows` as a plain aligned table (a header, one line per agent)."""
    cols = ("name", "track", "kind")
    widths = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in cols}
    lines = ["  ".join(c.ljust(widths[c]) for c in cols).rstrip()]
    lines += ["  ".join(str(r[c]).ljust(widths[c]) for c in cols).rstrip() for r in rows]
    return "\n".join(lines) + "\n"


def _agents(args: argparse.Namespace) -> int:
    import json
    import sys

    rows = agent_rows()
    sys.stdout.write(json.dumps(rows, indent=2) + "\n" if args.json else table_text(rows))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("agents", help="list the built-in agents with their track and kind",
                       description="List every built-in agent: its leaderboard track (autonomous, "
                                   "coordinated, oracle; the class's own declaration) and its kind "
                                   "(rule, learned, oracle).")
    p.add_argument("--json", action="store_true",
                   help='print [{"name", "track", "kind"}, ...] as JSON instead of a table')
    p.set_defaults(func=_agents)
