"""`gridhvac leaderboard evaluate` prints a short summary (headline metrics with CIs and the rank
the entry would take among the shipped entries of its track); --json prints the full block."""

from __future__ import annotations

import json

import pytest

from gridhvac_env.cli import main
from gridhvac_env.leaderboard import probe, suite
from gridhvac_env.leaderboard.render import entries_dir
from gridhvac_env.scenarios import env_id


@pytest.fixture()
def tiny_suite(monkeypatch):
    """One env id, one day, one home seed, 10-minute episodes (the probe's too)."""
    monkeypatch.setattr(suite, "EPISODE_MINUTES", 10)
    monkeypatch.setattr(probe, "PROBE_EPISODE_MINUTES", 10)
    monkeypatch.setattr(suite, "HOME_SEEDS", (0,))
    monkeypatch.setitem(suite.SUITE, "paper", suite.Layout("paper", (env_id("nosync"),), ("07-15",)))


def shipped_autonomous() -> list[tuple[str, float]]:
    """(name, ranking score) of the shipped complete autonomous controllers, from the files."""
    rows = []
    for path in entries_dir().glob("*.json"):
        e = json.loads(path.read_text())
        if e["track"] == "autonomous" and set(e["suite"]["layouts"]) == {"paper", "individual"}:
            rows.append((e["name"], e["score"]["ranking"]))
    return rows


def test_evaluate_prints_a_short_summary_with_the_rank_and_json_on_request(tiny_suite, tmp_path, capsys):
    out = tmp_path / "always-slotted.json"
    assert main(["leaderboard", "evaluate", "slotted", "--name", "my-slotted", "--layout", "paper",
                 "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    entry = json.loads(out.read_text())
    lines = text.splitlines()
    assert len(lines) <= 8 and not text.lstrip().startswith("{")
    assert lines[0].startswith(f"wrote {out}: entry 'my-slotted', agent 'slotted', track 'autonomous'")
    assert f"ranking score {entry['score']['ranking']:+.2f}" in lines[1]
    h = entry["headline"]["paper"]["deadband"]
    def fmt(x):
        return "n/a" if x is None else f"{x:+.1f}"

    assert f"VFI {fmt(h['vfi_pct'])}" in text and f"taps {fmt(h['taps_pct'])}" in text
    # the rank, computed here from the shipped files: 1 + the shipped entries that score higher
    shipped = shipped_autonomous()
    rank = 1 + sum(s > entry["score"]["ranking"] or (s == entry["score"]["ranking"] and n < "my-slotted")
                   for n, s in shipped)
    rank_line = next(line for line in lines if line.startswith("rank: "))
    assert rank_line.startswith(f"rank: {rank} of {len(shipped) + 1} in track 'autonomous'"), rank_line
    assert "not ranked: it covers layout(s) paper" in rank_line            # one layout: partial
    assert lines[-1] == f"next: gridhvac leaderboard verify {out}"
    # --json: the full block, as before
    assert main(["leaderboard", "evaluate", "slotted", "--name", "my-slotted", "--layout", "paper",
                 "--out", str(out), "--overwrite", "--quiet", "--json"]) == 0
    block = json.loads(capsys.readouterr().out)
    assert set(block) == {"written", "name", "track", "score", "headline", "wall_time_s", "metrics_hash"}
    assert block["headline"]["paper"]["deadband"]["vfi_pct"] == pytest.approx(h["vfi_pct"], rel=1e-12)
