"""examples/tutorial.py runs as docs/tutorial.md shows it: a one-hour window in the quick suite;
with no arguments (the whole day, slow) it prints what the page quotes."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "examples" / "tutorial.py"


def test_tutorial_runs_both_agents_prints_their_metrics_and_writes_the_figure(tmp_path):
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, str(TUTORIAL), "--start-minute", "720", "--minutes", "60",
                          "--out", str(out)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"deadband", "slotted"}
    assert all(m["steps"] == 60 for m in metrics.values())
    assert metrics["deadband"]["tap_changes_total"] != metrics["slotted"]["tap_changes_total"]
    lines = run.stdout.splitlines()
    assert lines[0] == "GridHVAC-NoSync-v1, 60 minutes from minute 720, seed 0:"
    vfi = next(line for line in lines if line.startswith("VFI")).split()
    assert vfi[-4:-2] == [f"{metrics['deadband']['vfi_mean']:.6f}", f"{metrics['slotted']['vfi_mean']:.6f}"]
    taps = next(line for line in lines if line.startswith("tap changes")).split()
    assert taps[2:4] == [f"{metrics[a]['tap_changes_total']:.0f}" for a in ("deadband", "slotted")]
    figure = out / "tutorial.png"
    assert figure.stat().st_size > 20_000 and f"wrote {figure}" in run.stdout


def test_tutorial_docs_page_shows_the_script_and_its_commands():
    page = (ROOT / "docs" / "tutorial.md").read_text(encoding="utf-8")
    assert "../examples/tutorial.py" in page and "literalinclude" in page
    assert "python examples/tutorial.py --start-minute 720 --minutes 60" in page


@pytest.mark.slow
def test_tutorial_with_no_arguments_prints_what_the_page_quotes(tmp_path):
    run = subprocess.run([sys.executable, str(TUTORIAL)], cwd=tmp_path, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    page = (ROOT / "docs" / "tutorial.md").read_text(encoding="utf-8")
    quoted = re.search(r"```text\n(GridHVAC-NoSync-v1, 1440 minutes.*?)```", page, re.S)
    assert quoted and run.stdout == quoted.group(1)
    assert (tmp_path / "runs" / "tutorial" / "tutorial.png").is_file()
