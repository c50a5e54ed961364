"""`gridhvac compare --challenge`: the targets as data, the verdicts, both references in the
paired block, the agent list from the registry, a tiny real run (short midday episodes)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.agents.registry import BUILTIN_AGENTS
from gridhvac_env.baselines.challenge import (MOONSHOT, SYNC_TAPS, TARGETS, challenge_markdown, group_env_ids,
                                              verdicts)
from gridhvac_env.cli import main
from gridhvac_env.evaluation import REFERENCE_AGENTS, paired_stats
from gridhvac_env.leaderboard.tracks import builtin_controllers

GROUPS = group_env_ids()


class AlwaysOn(BatchAgent):
    def act_array(self, observations):
        return np.ones(len(observations), dtype=np.int64)


def _s(mean, ci=1.0, n=10):
    return {"mean_pct": mean, "ci95_pct": ci, "n": n, "mean_diff": mean, "ci95_diff": ci}


def _agent(vfi=(-25.0, 3.0), taps=(-20.0, 5.0), vs_dith=(-10.0, -8.0), hot=0.1, net=0.5, sync_taps=None):
    """Paired stats of one agent in every group: {ref: {env_id: {metric: stats}}}."""
    out = {"deadband": {}, "dithered": {}}
    for group, env_id in GROUPS.items():
        t = taps if not (sync_taps is not None and group.startswith("sync/")) else (sync_taps, taps[1])
        out["deadband"][env_id] = {"vfi_mean": _s(*vfi), "tap_changes_total": _s(*t),
                                   "comfort_hot_deg_h": _s(hot, 0.02), "net_energy_kwh": _s(net, 0.2)}
        out["dithered"][env_id] = {"vfi_mean": _s(vs_dith[0]), "tap_changes_total": _s(vs_dith[1]),
                                   "comfort_hot_deg_h": _s(hot - 0.03, 0.02), "net_energy_kwh": _s(net - 0.3)}
    return out


def _paired(agents):
    paired = {"deadband": {e: {} for e in GROUPS.values()}, "dithered": {e: {} for e in GROUPS.values()}}
    for name, stats in agents.items():
        for ref in paired:
            if name == ref:
                continue
            for env_id in GROUPS.values():
                paired[ref][env_id][name] = stats[ref][env_id]
    return paired


def test_targets_are_the_issues_numbers():
    by = {t.name: t for t in TARGETS}
    assert (by["vfi"].bound, by["vfi"].ci_below_zero, by["vfi"].reference) == (-20.0, True, "deadband")
    assert (by["taps"].bound, by["taps"].ci_below_zero) == (-14.0, True)
    assert by["hot"].metric == "comfort_hot_deg_h" and by["hot"].stat == "diff" and by["hot"].bound == 0.25
    assert by["net"].bound == 1.0 and by["net"].stat == "pct"
    assert by["vfi_vs_dithered"].reference == by["taps_vs_dithered"].reference == "dithered"
    assert by["vfi_vs_dithered"].strict and by["vfi_vs_dithered"].bound == 0.0
    assert MOONSHOT[0].bound == -40.0 and MOONSHOT[1] is by["hot"]
    assert SYNC_TAPS.metric == "tap_changes_total"
    assert set(GROUPS) == {"nosync/paper", "sync/paper", "nosync/individual", "sync/individual"}


def test_verdicts_apply_every_target_in_every_group():
    agents = {
        "good": _agent(sync_taps=-22.0),
        "moon": _agent(vfi=(-45.0, 3.0), sync_taps=-21.0),
        "wide": _agent(vfi=(-25.0, 30.0)),                       # CI crosses 0
        "syncbad": _agent(sync_taps=-18.0),                      # sync reduction < no-sync's
        "hot": _agent(hot=0.3),
        "edge": _agent(vfi=(-20.0, 1.0), taps=(-14.0, 1.0), vs_dith=(0.0, -1.0)),   # <= holds, < does not
        "dithered": _agent(vfi=(-9.0, 2.0), taps=(-3.0, 7.0)),
        "coord": _agent(vfi=(-60.0, 5.0), taps=(-66.0, 8.0)),
    }
    tracks = {a: "autonomous" for a in agents} | {"coord": "coordinated"}
    out = verdicts(_paired(agents), ["deadband", *agents], tracks)
    v = out["agents"]
    assert "deadband" not in v                                    # the yardstick gets no verdict
    assert v["good"]["meets"] and not v["good"]["moonshot"] and v["good"]["missed"] == []
    assert v["moon"]["meets"] and v["moon"]["moonshot"]
    assert v["coord"]["meets"] and v["coord"]["moonshot"]
    assert not v["wide"]["meets"] and all(f"vfi ({g})" in v["wide"]["missed"] for g in GROUPS)
    assert v["syncbad"]["missed"] == ["sync_taps (paper)", "sync_taps (individual)"]
    assert v["syncbad"]["sync_taps"]["paper"] == {"sync": -18.0, "nosync": -20.0, "met": False}
    assert not v["hot"]["meets"] and "hot (sync/individual)" in v["hot"]["missed"]
    edge = v["edge"]["groups"]["nosync/paper"]
    assert edge["vfi"]["met"] and edge["taps"]["met"] and not edge["vfi_vs_dithered"]["met"]
    assert edge["taps_vs_dithered"]["met"]
    # a reference is not judged against itself, and never meets the challenge
    d = v["dithered"]
    assert d["groups"]["nosync/paper"]["vfi_vs_dithered"]["met"] is None and not d["meets"]
    assert not any("vs_dithered" in m for m in d["missed"])
    assert out["met_by_track"] == {"autonomous": ["good", "moon"], "coordinated": ["coord"]}
    # a group that did not run meets nothing
    partial = verdicts({"deadband": {}, "dithered": {}}, ["good"], tracks)
    assert not partial["agents"]["good"]["meets"]
    assert partial["agents"]["good"]["groups"]["nosync/paper"]["vfi"] == {"value": None, "ci95": None, "n": 0,
                                                                          "met": False}


def test_challenge_agents_come_from_the_registry(monkeypatch):
    agents = builtin_controllers()
    assert "mpc" not in agents
    assert {"deadband", "dithered", "dpc", "ppo", "slotted", "coordinator"} <= set(agents)
    monkeypatch.setitem(BUILTIN_AGENTS, "always-on", f"{__name__}:AlwaysOn")
    assert builtin_controllers()[-1] == "always-on"                 # an agent that lands later joins


@pytest.mark.parametrize("argv, match", [
    (["--layout", "individual"], "--challenge runs both layouts"),
    (["--fast"], "--challenge runs both layouts"),
    (["--agents", "nosuch"], "unknown agent 'nosuch'"),
])
def test_challenge_argument_errors_come_before_any_output(tmp_path, argv, match, cli_error):
    cli_error(["compare", "--challenge", "--out", str(tmp_path / "x"), "--quiet", *argv], match)
    assert not list(tmp_path.iterdir())


def test_challenge_on_a_tiny_grid_writes_both_references_and_the_verdicts(tmp_path, capsys):
    out = tmp_path / "ch"
    assert main(["compare", "--challenge", "--agents", "coordinator", "--days", "1", "--home-seeds", "0", "1",
                 "--start-minute", "720", "--minutes", "20", "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "compare.json").read_text())
    assert result["config"]["agents"] == ["deadband", "dithered", "coordinator"]
    assert result["config"]["challenge"] and result["config"]["layouts"] == ["paper", "individual"]
    assert list(result["paired"]) == list(REFERENCE_AGENTS)
    for env_id in GROUPS.values():
        cells = result["per_cell"][env_id]
        assert sorted(cells["coordinator"]) == ["07-08/h0/s0", "07-08/h1/s0"]
        for ref in REFERENCE_AGENTS:
            want = paired_stats([cells["coordinator"][c] for c in sorted(cells[ref])],
                                [cells[ref][c] for c in sorted(cells[ref])], ["vfi_mean"])["vfi_mean"]
            got = result["paired"][ref][env_id]["coordinator"]["vfi_mean"]
            assert got["n"] == 2 and got["mean_pct"] == pytest.approx(want["mean_pct"], rel=1e-12)
    ch = result["challenge"]
    assert ch["tracks"] == {"deadband": "autonomous", "dithered": "autonomous", "coordinator": "coordinated"}
    assert set(ch["agents"]) == {"dithered", "coordinator"}
    for group, env_id in ch["groups"].items():          # each verdict is the target applied to the stats
        for t in TARGETS:
            if t.reference == "coordinator":
                continue
            stats = result["paired"][t.reference][env_id]["coordinator"][t.metric]
            assert ch["agents"]["coordinator"]["groups"][group][t.name] == t.check(stats)
    printed = capsys.readouterr().out
    assert "-- sync/individual (GridHVAC-Sync-Individual-v1) --" in printed
    assert "coordinator (coordinated):" in printed and "track coordinated:" in printed
    assert "paper's DPC" in printed
    assert (out / "challenge.txt").read_text().strip() == printed.split("\nwrote ")[0].strip()
    md = (out / "challenge.md").read_text()
    assert md == challenge_markdown(result)
    rows = [line for line in md.splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert len(rows) == 4 * 3 + 2                      # groups x agents, the paper's rows (paper layout)
    assert (out / "figures" / "challenge.png").stat().st_size > 10_000
    assert (out / "table.txt").is_file()
