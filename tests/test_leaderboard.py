"""Leaderboard: evaluate -> verify round trip; tampered, stale and malformed entries rejected;
render ranks the entries. Runs the real suite code on shortened episodes (EPISODE_MINUTES)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.cli import main
from gridhvac_env.leaderboard import suite
from gridhvac_env.leaderboard.evaluate import evaluate, write_entry
from gridhvac_env.leaderboard.render import render
from gridhvac_env.leaderboard.schema import EntryError, metrics_hash, validate_entry
from gridhvac_env.leaderboard.score import cell_score
from gridhvac_env.leaderboard.verify import static_check, verify_entry


class AlwaysOffAgent(BatchAgent):
    """A trivial submission: AC always off."""

    def act_array(self, observations):
        return np.zeros(len(observations), dtype=np.int64)


OFF = f"{__name__}:AlwaysOffAgent"


@pytest.fixture()
def short_suite(monkeypatch):
    """One env id, one day and one home seed per track, 20-minute episodes."""
    monkeypatch.setattr(suite, "EPISODE_MINUTES", 20)
    monkeypatch.setattr(suite, "HOME_SEEDS", (0,))
    monkeypatch.setitem(suite.SUITE, "paper", suite.Track("paper", ("GridHVAC-NoSync-v1",), ("07-15",)))


@pytest.fixture()
def entry_file(short_suite, tmp_path):
    entry = evaluate(OFF, name="always-off", tracks=("paper",), progress=False)
    return write_entry(entry, tmp_path / "always-off.json"), entry


def test_evaluate_then_verify_round_trip_passes(entry_file):
    path, entry = entry_file
    validate_entry(entry)
    assert entry["score"]["paper"] == pytest.approx(
        cell_score(entry["results"][0]["metrics"], entry["results"][0]["baseline_metrics"]))
    assert entry["metrics_hash"] == metrics_hash(entry["results"])
    report = verify_entry(path, progress=False)
    assert report.ok, report.problems
    assert report.cells_checked == 1


def test_deadband_scores_zero_against_itself(short_suite):
    entry = evaluate("deadband", tracks=("paper",), progress=False)
    assert entry["score"]["paper"] == 0.0


def test_tampered_entry_is_rejected_naming_the_metric(entry_file, tmp_path):
    path, entry = entry_file
    bad = copy.deepcopy(entry)
    bad["results"][0]["metrics"]["tap_changes_total"] += 1
    bad["metrics_hash"] = metrics_hash(bad["results"])  # a careful forger rehashes
    tampered = write_entry(bad, tmp_path / "tampered.json")
    report = verify_entry(tampered, progress=False)
    assert not report.ok
    assert any("metrics.tap_changes_total" in p for p in report.problems)
    assert main(["leaderboard", "verify", str(tampered), "--quiet"]) == 1


def test_edited_metrics_without_rehash_fail_the_hash():
    entry = {"results": [{"track": "paper", "env_id": "x", "day": "07-15", "seed": 0,
                          "metrics": {"a": 1.0}, "baseline_metrics": {"a": 1.0}}]}
    h = metrics_hash(entry["results"])
    entry["results"][0]["metrics"]["a"] = np.nextafter(1.0, 2.0)
    assert metrics_hash(entry["results"]) != h


def test_stale_entry_from_another_suite_is_rejected(entry_file):
    _, entry = entry_file
    stale = copy.deepcopy(entry)
    stale["suite"]["id"] = "gridhvac-suite-v0"
    assert any(p.startswith("suite.id") for p in static_check(stale))
    shorter = copy.deepcopy(entry)
    shorter["suite"]["episode_minutes"] = 10
    assert any(p.startswith("suite.episode_minutes") for p in static_check(shorter))


@pytest.mark.parametrize("edit, field", [
    (lambda e: e.pop("metrics_hash"), "metrics_hash"),
    (lambda e: e.update(schema_version=99), "schema_version"),
    (lambda e: e["results"][0]["metrics"].pop("vfi_mean"), "results[0].metrics.vfi_mean"),
    (lambda e: e["results"][0]["baseline_metrics"].update(vfi_mean="low"), "results[0].baseline_metrics.vfi_mean"),
    (lambda e: e["results"][0].update(track="moon"), "results[0].track"),
    (lambda e: e["score"].pop("paper"), "score.paper"),
])
def test_malformed_entry_is_rejected_with_the_field_named(entry_file, tmp_path, edit, field, capsys):
    _, entry = entry_file
    bad = copy.deepcopy(entry)
    edit(bad)
    with pytest.raises(EntryError) as err:
        validate_entry(bad)
    assert err.value.field == field
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    assert main(["leaderboard", "verify", str(path), "--quiet"]) == 1
    assert field in capsys.readouterr().err


def test_render_ranks_entries_and_explains_how_to_submit(entry_file, tmp_path):
    path, entry = entry_file
    other = copy.deepcopy(entry)
    other["name"], other["score"]["paper"] = "better", entry["score"]["paper"] + 1.0
    folder = tmp_path / "entries"
    folder.mkdir()
    write_entry(entry, folder / "a.json")
    # a hand-edited score must not pass render's static checks
    write_entry(other, folder / "b.json")
    with pytest.raises(ValueError, match="score.paper"):
        render(out=tmp_path / "README.md", folder=folder)
    (folder / "b.json").unlink()
    text = render(out=tmp_path / "README.md", folder=folder).read_text()
    assert "| 1 | always-off |" in text and "How to submit" in text and "verify" in text
