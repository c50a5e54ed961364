"""Atomic, locked outputs (gridhvac_env.evaluation.outputs) and `gridhvac simulate` writing through them:
validation before any folder, killed and concurrent runs never leave a metrics.json that
disagrees with its run.json and time series."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.cli import main
from gridhvac_env.evaluation.outputs import OutputClaim, to_jsonable, write_json

TESTS = Path(__file__).resolve().parent


class KillSelfAgent(BatchAgent):
    """Deadband-free test agent that SIGKILLs its own process at minute GRIDHVAC_KILL_AT of the
    episode (the run dies mid-write of nothing: before any output is renamed)."""

    def reset(self, seed=None):
        self.n = 0

    def act_array(self, observations):
        self.n += 1
        if self.n == int(os.environ.get("GRIDHVAC_KILL_AT", "3")):
            os.kill(os.getpid(), signal.SIGKILL)
        return np.zeros(len(observations), dtype=np.int64)


class SlowAgent(BatchAgent):
    """AC off, 50 ms per decision: keeps a run inside its output claim long enough to overlap."""

    def act_array(self, observations):
        import time

        time.sleep(0.05)
        return np.zeros(len(observations), dtype=np.int64)


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# -- OutputClaim --------------------------------------------------------------------------------------

def test_a_claim_writes_into_a_hidden_sibling_and_renames_it_into_place(tmp_path):
    target = tmp_path / "run"
    with OutputClaim(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".run.tmp-")
        assert (tmp_path / ".run.lock").read_text().strip() == str(os.getpid())
        (tmp / "a.txt").write_text("1")
        assert not target.exists()
    assert _listing(tmp_path) == ["run"] and (target / "a.txt").read_text() == "1"
    assert oct(target.stat().st_mode & 0o777) != oct(0o700)     # not mkdtemp's private mode


def test_an_existing_target_needs_overwrite_and_is_replaced_whole(tmp_path):
    target = tmp_path / "run"
    with OutputClaim(target) as tmp:
        (tmp / "old.txt").write_text("old")
    with pytest.raises(ValueError, match="already exists; pass --overwrite"):
        OutputClaim(target).claim()
    assert _listing(tmp_path) == ["run"]                        # refused: lock released
    with OutputClaim(target, overwrite=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert _listing(target) == ["new.txt"] and _listing(tmp_path) == ["run"]
    empty = tmp_path / "empty"
    empty.mkdir()
    with OutputClaim(empty) as tmp:                               # an empty folder is free
        (tmp / "a.txt").write_text("1")
    assert _listing(empty) == ["a.txt"]


def test_an_error_while_writing_leaves_the_target_untouched(tmp_path):
    target = tmp_path / "run"
    with OutputClaim(target) as tmp:
        (tmp / "a.txt").write_text("good")
    with pytest.raises(RuntimeError, match="boom"):
        with OutputClaim(target, overwrite=True) as tmp:
            (tmp / "a.txt").write_text("half")
            raise RuntimeError("boom")
    assert (target / "a.txt").read_text() == "good" and _listing(tmp_path) == ["run"]


def test_a_target_held_by_a_live_run_is_refused_and_a_dead_runs_lock_is_taken_over(tmp_path):
    target = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / ".run.lock").write_text(f"{holder.pid}\n")
        with pytest.raises(ValueError, match=f"another run \\(pid {holder.pid}"):
            OutputClaim(target).claim()
        same_process = OutputClaim(tmp_path / "x").claim()
        with pytest.raises(ValueError, match="another run"):
            OutputClaim(tmp_path / "x").claim()                   # two claims in one process too
        same_process.release()
    finally:
        holder.kill()
        holder.wait()
    (tmp_path / ".run.tmp-{}-abc".format(holder.pid)).mkdir()    # what the dead run left
    with OutputClaim(target) as tmp:
        (tmp / "a.txt").write_text("1")
    assert _listing(tmp_path) == ["run"]                         # stale lock and temp removed


def test_file_claims_replace_atomically(tmp_path):
    path = tmp_path / "sub" / "entry.json"
    write_json(path, {"x": np.float64(1.5), "nan": float("nan"), "a": np.arange(2)})
    assert json.loads(path.read_text()) == {"x": 1.5, "nan": None, "a": [0, 1]}
    with pytest.raises(ValueError, match="already exists"):
        write_json(path, {"x": 2})
    write_json(path, {"x": 2}, overwrite=True)
    assert json.loads(path.read_text()) == {"x": 2} and _listing(path.parent) == ["entry.json"]
    with pytest.raises(ValueError, match="is not a file"):
        write_json(tmp_path / "sub", {})
    assert to_jsonable({1: (np.int64(3),)}) == {"1": [3]}


# -- simulate --------------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, match", [
    (["--agent", "dcp"], "unknown agent 'dcp'"),
    (["--day", "13-45"], "unknown day"),
    (["--day", "7-15"], "unknown day"),
    (["--reward", "foo"], "unknown reward 'foo'"),
    (["--reward", "dpc"], "renamed"),
    (["--episode-minutes", "1"], "episode_minutes"),
    (["--start-minute", "1439"], "start_minute"),
])
def test_simulate_validates_everything_before_creating_a_folder(tmp_path, argv, match, cli_error):
    cli_error(["simulate", "--out", str(tmp_path / "run"), "--no-progress", *argv], match)
    assert not list(tmp_path.iterdir())


def _simulate(out: Path, *extra: str, env: dict | None = None) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "gridhvac_env.cli", "simulate", "--start-minute", "600",
           "--out", str(out), "--no-progress", "--no-plots", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(TESTS), **(env or {})})


def _consistent(out: Path) -> int:
    """Assert metrics.json, run.json and timeseries.csv describe one run; its minutes."""
    metrics = json.loads((out / "metrics.json").read_text())
    run = json.loads((out / "run.json").read_text())
    ts = pd.read_csv(out / "timeseries.csv", index_col="minute")
    assert metrics["steps"] == run["episode_minutes"] == len(ts)
    assert ts.index[0] == run["start_minute"] == 600
    return metrics["steps"]


def test_a_killed_simulate_leaves_the_previous_run_whole(tmp_path):
    out = tmp_path / "run"
    first = _simulate(out, "--episode-minutes", "6")
    assert first.wait(timeout=300) == 0, first.stderr.read()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    killed = _simulate(out, "--episode-minutes", "12", "--overwrite", "--agent",
                       "test_evaluation_outputs:KillSelfAgent", env={"GRIDHVAC_KILL_AT": "5"})
    assert killed.wait(timeout=300) == -signal.SIGKILL
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert _consistent(out) == 6
    # the next run takes over the dead run's lock and cleans its temporary folder
    again = _simulate(out, "--episode-minutes", "8", "--overwrite")
    assert again.wait(timeout=300) == 0, again.stderr.read()
    assert _consistent(out) == 8 and _listing(tmp_path) == ["run"]


def test_two_concurrent_simulates_never_mix_their_files(tmp_path):
    out = tmp_path / "run"
    runs = [_simulate(out, "--episode-minutes", str(m), "--overwrite", "--agent",
                      "test_evaluation_outputs:SlowAgent") for m in (40, 45)]
    codes = [p.wait(timeout=300) for p in runs]
    errors = [p.stderr.read() for p in runs]
    assert 0 in codes, errors
    for code, err in zip(codes, errors):
        if code != 0:       # refused because the other one held the folder
            assert "another run" in err, err
    assert _consistent(out) in {40, 45} and _listing(tmp_path) == ["run"]
