"""A full disk while `gridhvac simulate` writes: one line `gridhvac: error: no space left ...`,
exit 2, and nothing partial left (no folder, lock or temporary), a previous run untouched.
On a real tiny tmpfs where the tests may mount one, else skipped; and by an injected
OSError(ENOSPC) at each writer."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from matplotlib.figure import Figure

from gridhvac_env.cli import main
from gridhvac_env.envs import episode
from gridhvac_env.evaluation.outputs import OutputClaim, OutputSpaceError

SHORT = ["--start-minute", "600", "--episode-minutes", "20", "--no-progress"]
PAGE = 4096


def _pages(n_bytes: int) -> int:
    return -(-n_bytes // PAGE) * PAGE


@contextlib.contextmanager
def _tmpfs(where: Path, size_bytes: int):
    """A tmpfs of `size_bytes` mounted at `where` (skip if this process may not mount)."""
    where.mkdir()
    run = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_bytes}", "tmpfs", str(where)],
                         capture_output=True, text=True)
    if run.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({run.stderr.strip() or 'mount failed'})")
    try:
        yield where
    finally:
        subprocess.run(["umount", str(where)], check=True)


def _one_line_no_space(err: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gridhvac: error: no space left"), err
    assert "Traceback" not in err


@pytest.mark.parametrize("stage", ["timeseries", "figures"])
def test_a_full_tmpfs_gives_one_line_exit_2_and_leaves_nothing(tmp_path, capsys, stage):
    # the bytes of what comes before the figures, measured on an ordinary disk
    ref = tmp_path / "ref"
    assert main(["simulate", *SHORT, "--timeseries-format", "csv", "--out", str(ref)]) == 0
    capsys.readouterr()
    before_figures = sum(_pages((ref / n).stat().st_size) for n in ("metrics.json", "timeseries.csv"))
    size = 4 * PAGE if stage == "timeseries" else before_figures + 4 * PAGE   # lock, folder, slack
    assert size < before_figures + (ref / "bus_voltages.png").stat().st_size
    with _tmpfs(tmp_path / "disk", size) as disk:
        if stage == "figures":          # the data fits: the figures are what fills the disk
            assert main(["simulate", *SHORT, "--timeseries-format", "csv", "--no-plots",
                         "--out", str(disk / "run")]) == 0
            shutil.rmtree(disk / "run")
        code = main(["simulate", *SHORT, "--timeseries-format", "csv", "--out", str(disk / "run")])
        err = capsys.readouterr().err
        assert code == 2
        _one_line_no_space(err)
        assert os.listdir(disk) == []                      # no run, no lock, no temporary


def _inject_enospc(monkeypatch, target: str) -> None:
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "somewhere")

    if target == "figures":
        monkeypatch.setattr(Figure, "savefig", full)
    else:
        monkeypatch.setattr(episode, "write_timeseries", full)


@pytest.mark.parametrize("target", ["timeseries", "figures"])
def test_injected_enospc_leaves_the_previous_run_whole(tmp_path, capsys, monkeypatch, target):
    out = tmp_path / "run"
    assert main(["simulate", *SHORT, "--no-plots", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    _inject_enospc(monkeypatch, target)
    assert main(["simulate", *SHORT, "--overwrite", "--out", str(out)]) == 2
    _one_line_no_space(capsys.readouterr().err)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(os.listdir(tmp_path)) == ["run"]
    assert json.loads((out / "metrics.json").read_text())["steps"] == 20


def test_a_quota_error_in_an_output_claim_is_an_output_space_error(tmp_path):
    claim = OutputClaim(tmp_path / "x")
    with pytest.raises(OutputSpaceError, match="no space left writing") as info:
        with claim as tmp:
            (tmp / "a").write_text("1")
            raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT))
    assert isinstance(info.value, ValueError) and info.value.__cause__.errno == errno.EDQUOT
    assert os.listdir(tmp_path) == []
    with pytest.raises(OSError) as other:                  # any other OSError stays what it is
        with OutputClaim(tmp_path / "y"):
            raise OSError(errno.EIO, "I/O error")
    assert not isinstance(other.value, OutputSpaceError) and os.listdir(tmp_path) == []
