"""Docs that run: every ```python block of README.md, docs/*.md and leaderboard/README.md runs
as written, and the SB3 example runs (quick mode here; the full run, slow, must print what
docs/usage.md quotes).

The convention, for whoever writes docs (also in docs/install.md, "Tests and CI"):

* A block fenced ```python (or ```py) is a program. The blocks of one Markdown file run in
  order, each in a fresh interpreter, in one temporary working directory per file (so a
  later block sees the files an earlier one wrote), with no access to the repository.
* A block whose first line is ``# file: NAME.py`` is saved under that name there (and run,
  like the others), so that a later block or command can import it.
* ``<!-- docs-test: slow -->`` on the line just before the opening fence runs that block only
  under ``pytest -m slow`` (the quick blocks of its file still run in the default suite).
* Anything that is not a program (a signature listing, a sketch) is fenced as ```text, never
  ```python.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from _extras import skip_if_an_extra_is_missing

ROOT = Path(__file__).resolve().parents[1]
RUNNABLE = {"python", "py", "python3"}
SLOW_MARK = "<!-- docs-test: slow -->"
FILE_LINE = re.compile(r"#\s*file:\s*([A-Za-z0-9_]+\.py)\s*$")
BLOCK_TIMEOUT_S = 900


@dataclass(frozen=True)
class Block:
    path: Path
    line: int          # 1-based line of the opening fence
    code: str
    slow: bool
    filename: str | None

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def markdown_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "leaderboard" / "README.md"]


def python_blocks(path: Path) -> list[Block]:
    """The ```python blocks of a Markdown file, in order (fences of 3+ backticks or tildes)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = re.match(r"^(\s*)(`{3,}|~{3,})\s*([\w+-]*)", lines[i])
        if not m:
            i += 1
            continue
        indent, fence, lang = m.groups()
        start, body = i, []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i][len(indent):] if lines[i].startswith(indent) else lines[i])
            i += 1
        i += 1
        if lang.lower() in RUNNABLE:
            slow = start > 0 and lines[start - 1].strip() == SLOW_MARK
            first = FILE_LINE.match(body[0]) if body else None
            blocks.append(Block(path, start + 1, "\n".join(body) + "\n", slow, first.group(1) if first else None))
    return blocks


def run_blocks(blocks: list[Block], workdir: Path) -> None:
    for k, block in enumerate(blocks):
        name = block.filename or f"docs_block_{k:02d}_line{block.line}.py"
        (workdir / name).write_text(block.code, encoding="utf-8")
        run = subprocess.run([sys.executable, name], cwd=workdir, capture_output=True, text=True,
                             timeout=BLOCK_TIMEOUT_S)
        if run.returncode != 0:
            skip_if_an_extra_is_missing(run.stderr)
        assert run.returncode == 0, (f"{block.where}: the ```python block fails as written "
                                     f"(exit {run.returncode}):\n{run.stderr[-3000:]}")


FILES = [p for p in markdown_files() if p.is_file()]


@pytest.mark.parametrize("path", FILES, ids=[str(p.relative_to(ROOT)) for p in FILES])
def test_quick_python_blocks_run_as_written(path, tmp_path):
    blocks = [b for b in python_blocks(path) if not b.slow]
    if not blocks:
        pytest.skip(f"{path.name}: no quick ```python blocks")
    run_blocks(blocks, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("path", FILES, ids=[str(p.relative_to(ROOT)) for p in FILES])
def test_every_python_block_runs_as_written(path, tmp_path):
    blocks = python_blocks(path)
    if not any(b.slow for b in blocks):
        pytest.skip(f"{path.name}: no slow blocks (its quick ones run in the default suite)")
    run_blocks(blocks, tmp_path)


def test_the_readme_has_the_blocks_a_new_user_runs():
    blocks = python_blocks(ROOT / "README.md")
    assert len(blocks) >= 2 and any(b.filename for b in blocks)
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "## Writing an agent" in text and "agent_metadata()" in text and "act_array" in text


def test_the_readme_gives_the_install_and_test_commands_ci_runs():
    """.ci/run installs and tests with the README's commands: the same pip line, then `pytest`."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    install = next(line for line in ci if "pip install" in line).removeprefix("python -m ").replace(" -q", "")
    assert f"{install} && pytest" in readme and "pytest" in ci


def test_block_parser_follows_the_convention(tmp_path):
    md = tmp_path / "x.md"
    md.write_text("text\n```python\nprint(1)\n```\n\n<!-- docs-test: slow -->\n```py\n# file: mod.py\n"
                  "x = 2\n```\n```text\nnot run\n```\n  ```python\n  print(3)\n  ```\n")
    blocks = python_blocks(md)
    assert [(b.line, b.slow, b.filename, b.code) for b in blocks] == [
        (2, False, None, "print(1)\n"), (7, True, "mod.py", "# file: mod.py\nx = 2\n"),
        (14, False, None, "print(3)\n")]


# --- the SB3 example ------------------------------------------------------------------------

EXAMPLE = ROOT / "examples" / "sb3_ppo.py"


def test_sb3_example_quick_mode_runs_and_writes_its_curve(tmp_path):
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, str(EXAMPLE), "--quick", "--out", str(out)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S)
    if run.returncode != 0:
        skip_if_an_extra_is_missing(run.stderr)
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads((out / "result.json").read_text())
    assert (out / "learning_curve.png").stat().st_size > 10_000
    assert result["quick"] and len(result["curve"]) == 3 and result["home_steps"] == 66 * 16 * 2
    assert result["random_return"] < result["deadband_return"] < 0
    assert f"random policy {result['random_return']:,.0f}" in run.stdout


def _without_times(text: str) -> list[str]:
    text = re.sub(r"[\d.]+ s of training", "T s of training", text)
    text = re.sub(r"\([\d.]+ s with evaluations\)", "(T s with evaluations)", text)
    return [" ".join(line.split()) for line in text.strip().splitlines()]  # padding varies with the times


@pytest.mark.slow
def test_sb3_example_prints_what_the_docs_quote(tmp_path):
    page = (ROOT / "docs" / "usage.md").read_text(encoding="utf-8")
    quoted = re.search(r"<!-- sb3_ppo output -->\n```text\n(.*?)```", page, re.S)
    assert quoted, "docs/usage.md: the output of `python examples/sb3_ppo.py` is not quoted"
    run = subprocess.run([sys.executable, str(EXAMPLE), "--out", "runs/sb3_ppo"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=3000)
    assert run.returncode == 0, run.stderr[-3000:]
    assert _without_times(run.stdout) == _without_times(quoted.group(1).replace("$ python examples/sb3_ppo.py\n", ""))
