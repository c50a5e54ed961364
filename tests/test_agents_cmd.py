"""`gridhvac agents [--json]`: every built-in agent's name, track and kind, without torch."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from gridhvac_env.agents.registry import AGENT_KINDS, AGENT_KINDS_ALL, BUILTIN_AGENTS, agent_kind, is_oracle
from gridhvac_env.cli import agents_cmd
from gridhvac_env.leaderboard.tracks import ENTRY_TRACKS, track_of


def _run(argv: list[str]) -> int:
    """The command as `gridhvac` runs it (its own register(), parsed, dispatched)."""
    parser = argparse.ArgumentParser(prog="gridhvac")
    agents_cmd.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_every_built_in_agent_declares_a_kind_and_oracles_are_the_privileged_ones():
    assert list(AGENT_KINDS) == list(BUILTIN_AGENTS)
    assert set(AGENT_KINDS.values()) <= set(AGENT_KINDS_ALL)
    for name in BUILTIN_AGENTS:
        assert (agent_kind(name) == "oracle") == is_oracle(name) == (track_of(name) == "oracle")
    assert agent_kind("slotted") == "rule" and agent_kind("dpc") == "learned"
    with pytest.raises(ValueError, match="not a built-in agent"):
        agent_kind("mod:Class")


def test_agents_json_lists_name_track_and_kind(capsys):
    assert _run(["agents", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == list(BUILTIN_AGENTS)
    assert all(set(r) == {"name", "track", "kind"} for r in rows)
    assert all(r["track"] in ENTRY_TRACKS and r["kind"] in AGENT_KINDS_ALL for r in rows)
    by_name = {r["name"]: r for r in rows}
    assert by_name["coordinator"] == {"name": "coordinator", "track": "coordinated", "kind": "rule"}
    assert by_name["mpc"] == {"name": "mpc", "track": "oracle", "kind": "oracle"}
    assert by_name["ppo"] == {"name": "ppo", "track": "autonomous", "kind": "learned"}


def test_agents_table_has_a_header_and_one_aligned_line_per_agent(capsys):
    assert _run(["agents"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["name", "track", "kind"] and len(lines) == 1 + len(BUILTIN_AGENTS)
    assert lines[1 + list(BUILTIN_AGENTS).index("slotted")].split() == ["slotted", "autonomous", "rule"]
    assert len({line.index(line.split()[1]) for line in lines}) == 1          # the track column aligns


def test_listing_the_agents_imports_no_torch():
    code = ("import sys, io, contextlib, argparse\n"
            "from gridhvac_env.cli import agents_cmd\n"
            "p = argparse.ArgumentParser(); agents_cmd.register(p.add_subparsers())\n"
            "a = p.parse_args(['agents', '--json'])\n"
            "with contextlib.redirect_stdout(io.StringIO()): a.func(a)\n"
            "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
