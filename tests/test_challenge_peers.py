"""The challenge's peer comparison: each agent against its track's rule controller, paired per cell."""

from __future__ import annotations

import pytest

from gridhvac_env.baselines.challenge import (PEERS, challenge_markdown, format_challenge, group_env_ids,
                                              peer_checks, verdicts)
from gridhvac_env.evaluation import paired_stats

GROUPS = group_env_ids()
CELLS = [f"07-{d:02d}/h{h}/s0" for d in (8, 15, 19) for h in (0, 1)]


def _runs(vfi: list[float], taps: list[float]) -> dict:
    return {c: {"vfi_mean": v, "tap_changes_total": t, "wall_time_s": 1.0} for c, v, t in zip(CELLS, vfi, taps)}


def _per_cell(learned_taps_shift: dict[str, float]) -> dict:
    """coordinator and 'learned' (coordinated) and 'auto' (autonomous) in every group; the learned
    agent's VFI is 0.001 lower in every cell, its taps `shift[group]` higher, with cell noise."""
    base_vfi = [0.010, 0.012, 0.009, 0.011, 0.010, 0.013]
    base_taps = [100.0, 120.0, 90.0, 110.0, 105.0, 95.0]
    noise = [1.0, -2.0, 0.5, 1.5, -1.0, 0.0]
    out = {}
    for group, env_id in GROUPS.items():
        shift = learned_taps_shift[group]
        out[env_id] = {
            "coordinator": _runs(base_vfi, base_taps),
            "slotted": _runs([v * 1.1 for v in base_vfi], base_taps),
            "learned": _runs([v - 0.001 for v in base_vfi], [t + shift + e for t, e in zip(base_taps, noise)]),
            "auto": _runs([v * 1.2 for v in base_vfi], base_taps),
        }
    return out


SHIFTS = {"nosync/paper": -10.0, "sync/paper": -10.0, "nosync/individual": -0.5, "sync/individual": 10.0}


def test_peers_are_the_rule_controllers_of_each_track():
    assert PEERS == {"autonomous": "slotted", "coordinated": "coordinator"}


def test_peer_checks_beat_only_where_the_paired_difference_and_its_ci_are_below_zero():
    per_cell = _per_cell(SHIFTS)
    vs = peer_checks(per_cell, "learned", "coordinator", GROUPS)
    assert vs["peer"] == "coordinator"
    for group, env_id in GROUPS.items():
        runs = per_cell[env_id]
        want = paired_stats([runs["learned"][c] for c in sorted(CELLS)],
                            [runs["coordinator"][c] for c in sorted(CELLS)], ["tap_changes_total"])["tap_changes_total"]
        got = vs["groups"][group]["taps"]
        assert got["mean_diff"] == pytest.approx(want["mean_diff"]) and got["n"] == 6
        assert vs["groups"][group]["vfi"]["beats"]                      # -0.001 in every cell: CI = 0
    g = vs["groups"]
    assert g["nosync/paper"]["taps"]["beats"] and g["sync/paper"]["taps"]["beats"]
    crossing = g["nosync/individual"]["taps"]                                   # mean < 0, CI crosses 0
    assert crossing["mean_diff"] < 0 and crossing["mean_diff"] + crossing["ci95_diff"] > 0 and not crossing["beats"]
    assert not g["sync/individual"]["taps"]["beats"]
    assert vs["beats"] == {"vfi": True, "taps": False}


def test_a_group_without_the_peer_or_with_other_cells_beats_nothing():
    per_cell = _per_cell({g: -10.0 for g in GROUPS})
    del per_cell[GROUPS["sync/individual"]]["coordinator"]
    first = next(iter(per_cell[GROUPS["nosync/individual"]]["learned"]))
    del per_cell[GROUPS["nosync/individual"]]["learned"][first]
    vs = peer_checks(per_cell, "learned", "coordinator", GROUPS)
    assert vs["groups"]["sync/individual"] is None and vs["groups"]["nosync/individual"] is None
    assert vs["beats"] == {"vfi": False, "taps": False}


def test_verdicts_set_every_agent_against_its_tracks_peer_and_print_it():
    per_cell = _per_cell(SHIFTS)
    agents = ["deadband", "dithered", "slotted", "coordinator", "learned", "auto"]
    tracks = {a: "autonomous" for a in agents} | {"coordinator": "coordinated", "learned": "coordinated"}
    ch = verdicts({}, agents, tracks, per_cell=per_cell)
    v = ch["agents"]
    assert v["learned"]["vs_peer"] == peer_checks(per_cell, "learned", "coordinator", GROUPS)
    assert v["auto"]["vs_peer"]["peer"] == "slotted" and v["auto"]["vs_peer"]["beats"] == {"vfi": False, "taps": False}
    assert v["coordinator"]["vs_peer"] is None and v["slotted"]["vs_peer"] is None    # the peers themselves
    assert v["dithered"]["vs_peer"] is None                                           # a reference
    assert verdicts({}, agents, tracks)["agents"]["learned"]["vs_peer"] is None        # no per_cell given
    assert verdicts({}, [a for a in agents if a != "coordinator"], tracks,
                    per_cell=per_cell)["agents"]["learned"]["vs_peer"] is None         # peer did not run
    result = {"challenge": ch, "paired": {}, "config": {"agents": agents, "cells_per_env": 6, "days": ["a"] * 3,
                                                        "home_seeds": [0, 1]}}
    text = format_challenge(result)
    assert "learned (coordinated): misses" in text and "does not beat coordinator" in text
    assert "vfi beaten in 4/4 groups, taps beaten in 2/4 groups" in text
    assert "learned vs coordinator in sync/individual: vfi" in text and "taps" in text
    md = challenge_markdown(result)
    rows = [r for r in md.splitlines() if r.startswith("| learned | coordinator |")]
    assert len(rows) == 4 and rows[0].endswith("| yes |") and rows[-1].endswith("| no |")
