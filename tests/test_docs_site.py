"""The docs site builds from docs/ with every Sphinx warning an error (extra ``docs``).

The build is the one docs/install.md gives (``sphinx-build -W --keep-going -b html docs OUT``),
into a temporary folder; every ``docs/*.md`` is a page of it, and a link to a repository file
outside docs/ points at that file in the checkout (docs/conf.py).
"""

from __future__ import annotations

import re
import subprocess
import sys
from html import unescape
from pathlib import Path
from urllib.parse import unquote

import pytest

from _extras import requires_docs

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

pytestmark = requires_docs


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site") / "html"
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                          str(DOCS), str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"the docs site does not build cleanly:\n{run.stderr[-4000:]}"
    return out


def _text(html: Path) -> str:
    return unescape(re.sub(r"<[^>]+>", "", html.read_text(encoding="utf-8")))


def test_every_docs_page_is_a_page_of_the_site(site):
    for page in DOCS.glob("*.md"):
        assert (site / f"{page.stem}.html").is_file(), f"docs/{page.name} is not in the site"
    index = (site / "index.html").read_text(encoding="utf-8")
    assert 'href="tutorial.html"' in index and 'href="results.html"' in index


def test_a_page_holds_its_headings_and_its_included_code(site):
    tutorial = _text(site / "tutorial.html")
    assert "Tutorial: two controllers on one feeder" in tutorial
    assert 'gym.make("GridHVAC-NoSync-v1"' in tutorial.replace("&quot;", '"')   # the included script
    assert "The headline challenge" in _text(site / "results.html")


def test_links_to_repository_files_outside_docs_reach_those_files(site):
    hrefs = re.findall(r'href="([^"#]+)"', (site / "install.html").read_text(encoding="utf-8")
                       + (site / "tutorial.html").read_text(encoding="utf-8"))
    outside = {h for h in hrefs if not h.startswith(("http", "_", "#")) and not h.endswith(".html")}
    assert any(h.endswith("README.md") for h in outside) and any(h.endswith("tutorial.py") for h in outside)
    for href in outside:
        assert (site / unquote(href)).resolve().exists(), f"a link of the site leads nowhere: {href}"
