"""`gridhvac leaderboard render`: writes only where asked (stdout, --out, --readme), and --html
writes a static site whose tables, parsed back with the standard library (and, where Debian's
chromium is installed, rendered by headless Chromium), list the shipped entries of each track in
rank order."""

from __future__ import annotations

import json
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from gridhvac_env.agents.registry import is_oracle
from gridhvac_env.cli import main
from gridhvac_env.leaderboard.render import entries_dir, render_readme, load_entries, shipped_readme
from gridhvac_env.leaderboard.site import slug
from gridhvac_env.leaderboard.suite import SUITE

TRACKS = ("autonomous", "coordinated")
CHROMIUM = Path("/usr/bin/chromium")


def shipped_ranking() -> dict[str, list[tuple[str, float]]]:
    """{track: [(name, ranking score)]} of the shipped entry files, best first, computed here
    from the JSON files alone: controllers (not oracles) covering every layout of the suite."""
    out: dict[str, list[tuple[str, float]]] = {t: [] for t in TRACKS}
    for path in sorted(entries_dir().glob("*.json")):
        e = json.loads(path.read_text())
        if e["track"] in out and not is_oracle(e["agent"]) and set(e["suite"]["layouts"]) == set(SUITE):
            out[e["track"]].append((e["name"], e["score"]["ranking"]))
    return {t: sorted(rows, key=lambda r: (-r[1], r[0])) for t, rows in out.items()}


class Tables(HTMLParser):
    """Collects every ``<table data-track>``'s rows: (data-entry, [cell texts])."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[tuple[str, list[str]]]] = {}
        self.srcs: list[str] = []
        self.tags: set[str] = set()
        self._track: str | None = None
        self._row: tuple[str, list[str]] | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.add(tag)
        self.srcs += [v for k, v in attrs if k in ("src", "href") and v]
        if tag == "table" and "data-track" in a:
            self._track = a["data-track"]
            self.tables[self._track] = []
        elif tag == "tr" and self._track and "data-entry" in a:
            self._row = (a["data-entry"], [])
        elif tag == "td" and self._row is not None:
            self._cell = []

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            self._row[1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[self._track].append(self._row)
            self._row = None
        elif tag == "table":
            self._track = None


def parse(path: Path) -> Tables:
    p = Tables()
    p.feed(path.read_text(encoding="utf-8"))
    return p


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site") / "leaderboard"
    assert main(["leaderboard", "render", "--html", str(out)]) == 0
    return out


def test_html_tables_list_the_shipped_entries_of_each_track_in_rank_order(site):
    expected = shipped_ranking()
    assert expected["autonomous"] and expected["coordinated"]      # the shipped board has both
    page = parse(site / "index.html")
    for track in TRACKS:
        rows = page.tables[track]
        assert [name for name, _ in rows] == [name for name, _ in expected[track]], track
        for i, ((name, cells), (_, ranking)) in enumerate(zip(rows, expected[track]), 1):
            assert cells[0] == str(i) and cells[1] == name and cells[3] == f"{ranking:+.2f}"
            assert "±" in cells[4]                                  # the score's 95 % CI half-width
    # oracles apart, never in a ranked table
    assert "mpc-oracle" in [n for n, _ in page.tables["oracle"]]
    # every link is a page of the site; nothing is fetched from outside it
    assert page.srcs and all(not s.startswith(("http:", "https:", "//", "/")) for s in page.srcs)
    assert not page.tags & {"script", "link", "iframe"}
    for src in page.srcs:
        assert (site / src).is_file(), src


def test_each_entry_page_lists_its_cells_and_scores(site):
    for path in sorted(entries_dir().glob("*.json")):
        e = json.loads(path.read_text())
        page = site / "entries" / f"{slug(e['name'])}.html"
        text = page.read_text(encoding="utf-8")
        assert f"Entry {e['name']}" in text and e["metrics_hash"] in text
        assert text.count("<tr><td class=\"t\">") >= len(e["results"])   # one row per cell at least
        for r in e["results"]:
            assert r["env_id"] in text and r["day"] in text
        assert f"{e['score']['ranking']:+.2f}" in text
        assert "<script" not in text and "http" not in text.replace("http-equiv", "")


def test_render_writes_only_where_asked(tmp_path, capsys, cli_error):
    before = shipped_readme().read_bytes()
    assert main(["leaderboard", "render"]) == 0                     # no target: stdout
    assert capsys.readouterr().out == render_readme(load_entries())
    assert shipped_readme().read_bytes() == before
    out = tmp_path / "board.md"
    assert main(["leaderboard", "render", "--out", str(out)]) == 0
    assert out.read_text() == render_readme(load_entries()) and shipped_readme().read_bytes() == before
    # the shipped README is what --readme would write (reproducible)
    assert before.decode() == render_readme(load_entries())
    cli_error(["leaderboard", "render", "--out", str(out), "--readme"], "not allowed with")
    # an existing site folder is replaced only with --overwrite
    site = tmp_path / "site"
    assert main(["leaderboard", "render", "--html", str(site)]) == 0
    cli_error(["leaderboard", "render", "--html", str(site)], "exists")
    assert main(["leaderboard", "render", "--html", str(site), "--overwrite"]) == 0
    cli_error(["leaderboard", "render", "--challenge", str(tmp_path)], "--html")
    cli_error(["leaderboard", "render", "--html", str(tmp_path / "s2"), "--challenge", str(tmp_path)],
              "compare.json")


def test_challenge_verdicts_are_shown_on_the_entry_pages(tmp_path):
    """A --challenge compare.json's verdict block appears on the page of its agent."""
    from gridhvac_env.baselines.challenge import verdicts

    paired = {}                       # no group ran: every agent misses every target
    result = {"config": {"challenge": True, "agents": ["deadband", "dithered", "slotted"]}, "paired": paired}
    result["challenge"] = verdicts(paired, result["config"]["agents"],
                                   {"deadband": "autonomous", "dithered": "autonomous", "slotted": "autonomous"})
    run = tmp_path / "challenge"
    run.mkdir()
    (run / "compare.json").write_text(json.dumps(result))
    site = tmp_path / "site"
    assert main(["leaderboard", "render", "--html", str(site), "--challenge", str(run)]) == 0
    slotted = (site / "entries" / "slotted.html").read_text()
    assert 'id="challenge-verdict" data-meets="false"' in slotted and "misses the challenge" in slotted
    assert "challenge-verdict" not in (site / "entries" / "ppo.html").read_text()   # not in the run
    assert (site / "challenge.png").is_file() and 'src="challenge.png"' in (site / "index.html").read_text()


@pytest.mark.skipif(not CHROMIUM.is_file(), reason="Debian's chromium (/usr/bin/chromium) is not installed")
def test_headless_chromium_shows_the_ranked_rows(site, tmp_path):
    """Chromium loads index.html from disk (no server) and its DOM has the ranked rows."""
    run = subprocess.run(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom",
         (site / "index.html").as_uri()], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    dom = Tables()
    dom.feed(run.stdout)
    expected = shipped_ranking()
    for track in TRACKS:
        assert [name for name, _ in dom.tables[track]] == [name for name, _ in expected[track]], track
    shot = tmp_path / "shot.png"
    subprocess.run([str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                    "--no-first-run", f"--user-data-dir={tmp_path / 'profile2'}", "--hide-scrollbars",
                    f"--screenshot={shot}", "--window-size=1400,900", (site / "index.html").as_uri()],
                   capture_output=True, timeout=120, check=True)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
