"""`gridhvac compare --feeder ieee123` (and with --challenge): IEEE 123's no-sync and sync
scenarios from the scenario table, every agent on the same paired cells; short midday windows
on the real OpenDSS feeder."""

from __future__ import annotations

import json

from gridhvac_env.cli import build_parser, main
from gridhvac_env.cli.compare_cmd import _plan
from gridhvac_env.evaluation import env_id_for
from gridhvac_env.scenarios import SCENARIOS, scenario_names

WINDOW = ["--start-minute", "720", "--minutes", "10", "--no-figures", "--quiet", "--json"]


def ieee123_ids(layout: str) -> list[str]:
    """IEEE 123's env ids of `layout` from the scenario table: no-sync (staggered PV), then sync."""
    rows = sorted((SCENARIOS[n] for n in scenario_names(feeder="ieee123", pv_timing="paper")
                   if SCENARIOS[n].inverter_control == "none"), key=lambda r: -r.pv_stagger_min)
    return [env_id_for(r.name, layout) for r in rows]


def test_the_default_feeder_is_the_papers_ieee34():
    args = build_parser().parse_args(["compare", "--fast", "--agents", "slotted"])
    assert [c.env_id for c in _plan(args)[4]] == [env_id_for("nosync", "paper"), env_id_for("sync", "paper")]


def test_compare_ieee123_runs_its_scenarios_on_the_same_paired_cells(tmp_path, capsys, cli_error):
    assert main(["compare", "--feeder", "ieee123", "--fast", "--agents", "slotted",
                 "--out", str(tmp_path / "cmp"), *WINDOW]) == 0
    result = json.loads(capsys.readouterr().out)
    expected = ieee123_ids("paper")
    assert len(expected) == 2 and result["config"]["env_ids"] == expected
    assert result["config"]["feeder"] == "ieee123" and list(result["per_cell"]) == expected
    for env_id in expected:
        labels = {a: sorted(cells) for a, cells in result["per_cell"][env_id].items()}
        assert list(labels) == ["deadband", "dithered", "slotted"]
        assert len({tuple(v) for v in labels.values()}) == 1                  # the same cells
        assert result["per_cell"][env_id]["deadband"][labels["deadband"][0]]["steps"] == 10
        assert "slotted" in result["paired"]["deadband"][env_id]
    assert "paper_reference" in result and not result["paper_reference"]    # the paper ran IEEE 34 only
    cli_error(["compare", "--feeder", "ieee13", "--fast"], "invalid choice: 'ieee13'")


def test_challenge_on_ieee123_groups_its_scenarios_and_compares_their_taps(tmp_path, capsys):
    assert main(["compare", "--feeder", "ieee123", "--challenge", "--days", "1", "--home-seeds", "0",
                 "--agents", "slotted", "--out", str(tmp_path / "ch"), *WINDOW]) == 0
    result = json.loads(capsys.readouterr().out)
    ch = result["challenge"]
    paper, individual = ieee123_ids("paper"), ieee123_ids("individual")
    assert sorted(ch["groups"].values()) == sorted(paper + individual)
    for layout, (nosync, sync) in (("paper", paper), ("individual", individual)):
        taps = {e: result["paired"]["deadband"][e]["slotted"]["tap_changes_total"]["mean_pct"] for e in (nosync, sync)}
        got = ch["agents"]["slotted"]["sync_taps"][layout]
        assert got["nosync"] == taps[nosync] and got["sync"] == taps[sync], (layout, got, taps)
        assert got["met"] == (taps[sync] <= taps[nosync])
