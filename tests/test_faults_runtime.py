"""Faults of running cells: a hanging cell stopped by ``--cell-timeout`` and named (serial and
Ray), an unreachable Ray address refused at once, a ``ray://`` address without Ray Client
named. Ray tests are skipped with a reason without the ``[ray]`` extra."""

from __future__ import annotations

import json
import signal
import time

import pytest

from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.baselines.compare import COMPARE_REWARD, run_compare_cell
from gridhvac_env.evaluation import Cell, CellRunner, CellsFailedError, CellTimeoutError, Job, run_cells
from gridhvac_env.scenarios import env_ids

NOSYNC, SYNC = env_ids("paper")
DAY = "07-08"


class HangsAtFirstDecision(BatchAgent):
    """Never answers: sleeps forever at its first decision."""

    track = "coordinated"

    def act_array(self, observations):
        while True:
            time.sleep(0.05)


class SwallowsErrors(BatchAgent):
    """Never answers and catches every ``Exception`` raised while it waits."""

    track = "coordinated"

    def act_array(self, observations):
        while True:
            try:
                time.sleep(0.05)
            except Exception:  # noqa: BLE001 - the point of this agent
                pass


HANGS = f"{__name__}:HangsAtFirstDecision"
SWALLOWS = f"{__name__}:SwallowsErrors"


def _cell(minutes: int = 4) -> Cell:
    return Cell(NOSYNC, DAY, 0, 0, reward=COMPARE_REWARD, start_minute=600, episode_minutes=minutes)


def _name(agent: str, env_id: str = NOSYNC) -> str:
    return f"agent {agent!r} on {env_id}, day {DAY}, home_seed 0, seed 0"


# -- serial ----------------------------------------------------------------------------------------

def test_a_hanging_cell_fails_by_name_at_its_time_limit_and_the_timer_is_removed(tmp_path):
    log = tmp_path / "events.jsonl"
    before = signal.getsignal(signal.SIGALRM)
    jobs = [Job("deadband", _cell()), Job(SWALLOWS, _cell()), Job("deadband", _cell(3))]
    t0 = time.perf_counter()
    with pytest.raises(CellTimeoutError) as err:
        run_cells(run_compare_cell, jobs, CellRunner(progress=False, cell_timeout_s=10.0, jsonl=str(log)))
    assert time.perf_counter() - t0 < 60.0
    msg = str(err.value)
    assert msg.startswith(_name(SWALLOWS)) and "time limit of 10 s" in msg and "\n" not in msg
    assert isinstance(err.value, ValueError) and err.value.where["agent"] == SWALLOWS
    assert signal.getsignal(signal.SIGALRM) is before and signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
    events = [json.loads(line) for line in log.read_text().splitlines()]
    assert [e["event"] for e in events] == ["run_started", "cell_started", "cell_finished", "cell_started",
                                            "cell_failed", "run_finished"]
    assert events[4]["final"] is True and events[4]["error"].startswith("CellTimeoutError: ")
    # the limit does not touch a cell that finishes in time, and the process is usable after
    out = run_cells(run_compare_cell, jobs[:1], CellRunner(progress=False, cell_timeout_s=60.0))
    assert out[0]["run"]["agent"] == "deadband"


@pytest.mark.parametrize("value", [0, -1.0, float("nan"), float("inf"), True, "20"])
def test_a_bad_cell_timeout_is_a_value_error(value):
    with pytest.raises(ValueError, match="cell_timeout_s must be a number of seconds > 0"):
        CellRunner(cell_timeout_s=value).check()


def test_compare_with_a_hanging_agent_under_cell_timeout_20_fails_by_name(tmp_path, cli_error):
    out = tmp_path / "cmp"
    t0 = time.perf_counter()
    err = cli_error(["compare", "--agents", "deadband", HANGS, "--day", DAY, "--home-seeds", "0",
                     "--minutes", "5", "--out", str(out), "--quiet", "--no-figures", "--cell-timeout", "20"],
                    "time limit of 20 s")
    assert 20.0 <= time.perf_counter() - t0 < 120.0
    assert _name(HANGS) in err and not out.exists()


def test_leaderboard_evaluate_with_a_hanging_agent_under_cell_timeout_20_fails_by_name(tmp_path, cli_error):
    out = tmp_path / "entry.json"
    err = cli_error(["leaderboard", "evaluate", HANGS, "--layout", "paper", "--out", str(out), "--quiet",
                     "--cell-timeout", "20"], "time limit of 20 s")
    assert f"agent {HANGS!r} on GridHVAC-" in err and not out.exists()


def test_cell_timeout_is_checked_before_any_output(tmp_path, cli_error):
    out = tmp_path / "cmp"
    cli_error(["compare", "--days", "1", "--minutes", "5", "--out", str(out), "--quiet", "--cell-timeout", "0"],
              "cell_timeout_s must be a number of seconds > 0")
    assert not out.exists()


# -- Ray ---------------------------------------------------------------------------------------------

@pytest.fixture
def local_ray():
    """A 2-CPU local Ray for one test (shut down after it: the address tests need none)."""
    ray = pytest.importorskip("ray", reason="the [ray] extra is not installed (pip install 'gridhvac-env[ray]')")
    started = not ray.is_initialized()
    if started:
        import logging

        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    yield ray
    if started:
        ray.shutdown()


def test_on_ray_a_hanging_cell_is_killed_retried_then_named_and_the_others_finish(local_ray, tmp_path):
    log = tmp_path / "events.jsonl"
    jobs = [Job(HANGS, _cell()), Job("deadband", _cell())]
    done = []
    t0 = time.perf_counter()
    with pytest.raises(CellsFailedError) as err:
        run_cells(run_compare_cell, jobs, CellRunner(ray="local", retries=1, cell_timeout_s=15.0, progress=False,
                                                     jsonl=str(log)), on_result=lambda i, job, r: done.append(i))
    assert time.perf_counter() - t0 < 90.0
    assert done == [1]
    [failure] = err.value.failures
    assert failure["agent"] == HANGS and failure["attempts"] == 2
    msg = str(err.value)
    assert "1 cell(s) failed on all 2 attempt(s)" in msg and _name(HANGS) in msg and "time limit of 15 s" in msg
    events = [json.loads(line) for line in log.read_text().splitlines()]
    fails = [e for e in events if e["event"] == "cell_failed"]
    assert [(e["index"], e["attempt"], e["final"]) for e in fails] == [(0, 1, False), (0, 2, True)]
    assert all(e["error"].startswith("CellTimeoutError: ") for e in fails)


class _TookTooLong(BaseException):
    pass


def test_an_unreachable_ray_address_fails_at_once_in_one_line(tmp_path, monkeypatch, capfd):
    ray = pytest.importorskip("ray", reason="the [ray] extra is not installed")
    from gridhvac_env.cli import main

    if ray.is_initialized():
        pytest.skip("this process is connected to Ray already: --ray ADDRESS would reuse it")
    # token authentication off, as on a cluster started without it: ray.init then retries the
    # closed port for many minutes (with log lines on fd 2) instead of refusing at once
    monkeypatch.setenv("RAY_AUTH_MODE", "disabled")
    out = tmp_path / "cmp"
    argv = ["compare", "--agents", "deadband", "--days", "1", "--minutes", "5", "--out", str(out), "--quiet",
            "--no-figures", "--ray", "127.0.0.1:1"]

    def give_up(signum, frame):
        raise _TookTooLong()

    previous = signal.signal(signal.SIGALRM, give_up)
    signal.alarm(60)                    # a hang fails the test in a minute, not after ray's 14
    capfd.readouterr()
    t0 = time.perf_counter()
    try:
        code = main(argv)
    except _TookTooLong:
        code = None
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    wall_s = time.perf_counter() - t0
    lines = capfd.readouterr().err.strip().splitlines()
    assert code == 2 and wall_s < 15.0, (code, wall_s, lines[:5])
    assert 1 <= len(lines) <= 3, lines
    assert lines[-1].startswith("gridhvac: error: could not connect to the Ray cluster at '127.0.0.1:1'")
    assert not out.exists() and not ray.is_initialized()


def test_a_ray_client_address_without_ray_client_is_named_before_any_output(tmp_path, cli_error):
    pytest.importorskip("ray", reason="the [ray] extra is not installed")
    import importlib.util

    if importlib.util.find_spec("grpc") is not None:
        pytest.skip("Ray Client (grpcio) is installed here")
    out = tmp_path / "cmp"
    cli_error(["compare", "--days", "1", "--minutes", "5", "--out", str(out), "--quiet", "--ray",
               "ray://127.0.0.1:1"], r"needs Ray Client.*pip install 'ray\[client\]==")
    assert not out.exists()


def test_cluster_endpoint_parses_the_addresses_it_can_probe():
    from gridhvac_env.evaluation.distributed import cluster_endpoint

    assert cluster_endpoint("127.0.0.1:1") == ("127.0.0.1", 1)
    assert cluster_endpoint("ray://head:10001") == ("head", 10001)
    assert cluster_endpoint("[::1]:6379") == ("::1", 6379)
    assert cluster_endpoint("auto") is None and cluster_endpoint("local") is None


@pytest.mark.slow
def test_compare_on_ray_with_a_hanging_agent_under_cell_timeout_20_fails_by_name(tmp_path):
    pytest.importorskip("ray", reason="the [ray] extra is not installed")
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).parent
    out = tmp_path / "cmp"
    cmd = [sys.executable, "-m", "gridhvac_env.cli", "compare", "--agents", "deadband", HANGS, "--day", DAY,
           "--home-seeds", "0", "--minutes", "5", "--out", str(out), "--quiet", "--no-figures", "--ray",
           "--ray-cpus", "2", "--retries", "0", "--cell-timeout", "20"]
    proc = subprocess.run(cmd, cwd=here, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    err = proc.stderr.strip().splitlines()[-1]
    assert err.startswith("gridhvac: error: 2 cell(s) failed on all 1 attempt(s)")    # one per scenario
    assert _name(HANGS, NOSYNC) in err and _name(HANGS, SYNC) in err and "'deadband'" not in err
    assert "time limit of 20 s" in err and not out.exists()
