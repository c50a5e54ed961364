"""Cells on Ray (`gridhvac_env.evaluation.distributed`, `evaluation.run_cells`): the same results as the
serial run bit for bit, failed cells retried then named, the JSON-lines event log, the
``--ray`` options without the extra. Quick tests use a 2-CPU local Ray started once for the
module (skipped with a reason without the ``[ray]`` extra); slow ones run the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gridhvac_env.agents.base import BatchAgent
from gridhvac_env.baselines.compare import COMPARE_REWARD, run_compare_cell
from gridhvac_env.cli import main
from gridhvac_env.evaluation import (AgentError, Cell, CellRunner, CellsFailedError, Job, run_cell,
                                     run_cells)
from gridhvac_env.scenarios import env_ids

NOSYNC, SYNC = env_ids("paper")
HOT_DAY = "07-15"      # its first outdoor temperature (19.0 °C) trips FailsOnHotMorning
COOL_DAY = "07-08"     # 16.0 °C


class RandomAgent(BatchAgent):
    """Seeded random on/off: a cheap agent whose actions differ from minute to minute (one
    stream for all homes, so a home's draw depends on the others: not autonomous)."""

    track = "coordinated"

    def reset(self, seed=None):
        self.rng = np.random.default_rng(seed)

    def act_array(self, observations):
        return self.rng.integers(0, 2, len(observations))


class FailsOnHotMorning(BatchAgent):
    """Raises at its first decision when the outdoor temperature then is above 18.5 °C:
    an agent that fails on one day (07-15) and works on another (07-08)."""

    def act_array(self, observations):
        if float(observations[0, 61]) * 50.0 > 18.5:
            raise RuntimeError("this agent cannot handle a warm morning")
        return np.zeros(len(observations), dtype=np.int64)


class DiesOnce(BatchAgent):
    """Kills its worker process at its first decision, once per marker folder (the folder is
    given to the Ray workers in $GRIDHVAC_TEST_MARKS): a lost worker, then a good retry."""

    def act_array(self, observations):
        mark = Path(os.environ["GRIDHVAC_TEST_MARKS"]) / "died"
        if not mark.exists():
            mark.write_text("once")
            os._exit(3)
        return np.zeros(len(observations), dtype=np.int64)


RANDOM = f"{__name__}:RandomAgent"
FAILS = f"{__name__}:FailsOnHotMorning"
DIES = f"{__name__}:DiesOnce"


def _same(a, b) -> bool:
    """Bit for bit: the JSON of both (NaN included) is the same text."""
    return json.dumps(a, sort_keys=True, default=repr) == json.dumps(b, sort_keys=True, default=repr)


def _metrics_only(result: dict) -> dict:
    return {k: v for k, v in result.items() if k != "wall_time_s"}


@pytest.fixture(scope="module")
def marks(tmp_path_factory):
    """A folder for DiesOnce's marker, named to this process and (at ray.init) to the workers."""
    folder = tmp_path_factory.mktemp("marks")
    os.environ["GRIDHVAC_TEST_MARKS"] = str(folder)
    yield folder
    os.environ.pop("GRIDHVAC_TEST_MARKS", None)


@pytest.fixture(scope="module")
def local_ray(marks):
    ray = pytest.importorskip("ray", reason="the [ray] extra is not installed (pip install 'gridhvac-env[ray]')")
    started = not ray.is_initialized()
    if started:
        import logging

        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING,
                 runtime_env={"env_vars": {"GRIDHVAC_TEST_MARKS": str(marks)}})
    yield SimpleNamespace(ray=ray, started_here=started)
    if started:
        ray.shutdown()


def _jobs(agents, days=(COOL_DAY,), minutes=8, start_minute=600):
    cells = [Cell(e, d, 0, 0, reward=COMPARE_REWARD, start_minute=start_minute, episode_minutes=minutes)
             for e in (NOSYNC, SYNC) for d in days]
    return [Job(a, c) for c in cells for a in agents]


# -- quick: Ray against the serial run -----------------------------------------------------------

def test_ray_gives_the_serial_results_bit_for_bit_in_job_order(local_ray, tmp_path):
    jobs = _jobs(["deadband", RANDOM])
    serial = run_cells(run_compare_cell, jobs, CellRunner(progress=False))
    log = tmp_path / "events.jsonl"
    on_ray = run_cells(run_compare_cell, jobs, CellRunner(ray="local", progress=False, jsonl=str(log)))
    assert len(on_ray) == len(serial) == 4
    for job, s, r in zip(jobs, serial, on_ray):
        assert r["run"]["agent"] == job.agent and r["run"]["env_id"] == job.cell.env_id
        assert _same(s["metrics"], r["metrics"]) and s["return"] == r["return"]
    assert not _same(serial[0]["metrics"], serial[1]["metrics"])     # the agents did differ
    events = [json.loads(line) for line in log.read_text().splitlines()]
    kinds = [e["event"] for e in events]
    assert kinds[0] == "run_started" and kinds[-1] == "run_finished" and events[-1]["ok"] is True
    assert events[0]["runner"] == "ray" and events[0]["n_cells"] == 4
    assert sorted(e["index"] for e in events if e["event"] == "cell_started") == [0, 1, 2, 3]
    finished = [e for e in events if e["event"] == "cell_finished"]
    assert sorted(e["index"] for e in finished) == [0, 1, 2, 3]
    assert all(e["wall_s"] > 0 and e["attempt"] == 1 and e["pid"] > 0 for e in finished)
    assert len({e["run"] for e in events}) == 1


def test_a_failed_cell_is_retried_then_named_and_the_others_finish(local_ray, tmp_path):
    jobs = _jobs(["deadband", FAILS], days=(COOL_DAY, HOT_DAY), minutes=4, start_minute=0)
    log = tmp_path / "events.jsonl"
    done = []
    with pytest.raises(CellsFailedError) as err:
        run_cells(run_compare_cell, jobs, CellRunner(ray="local", retries=1, progress=False, jsonl=str(log)),
                  on_result=lambda i, job, out: done.append(i))
    failed = [i for i, j in enumerate(jobs) if j.agent == FAILS and j.cell.day == HOT_DAY]
    assert sorted(done) == [i for i in range(len(jobs)) if i not in failed]      # nothing dropped
    assert [f["env_id"] for f in err.value.failures] == [NOSYNC, SYNC]
    assert all(f["attempts"] == 2 and f["agent"] == FAILS and f["day"] == HOT_DAY for f in err.value.failures)
    msg = str(err.value)
    for part in ("2 cell(s) failed on all 2 attempt(s)", f"agent {FAILS!r} on {NOSYNC}, day {HOT_DAY}, "
                 "home_seed 0, seed 0", SYNC, "cannot handle a warm morning"):
        assert part in msg
    assert "\n" not in msg and isinstance(err.value, ValueError)
    events = [json.loads(line) for line in log.read_text().splitlines()]
    fails = [e for e in events if e["event"] == "cell_failed"]
    assert sorted((e["index"], e["attempt"], e["final"]) for e in fails) == sorted(
        (i, a, a == 2) for i in failed for a in (1, 2))
    assert all("AgentError" in e["error"] for e in fails)
    assert all("Traceback" in e["traceback"] for e in fails if e["final"])
    assert events[-1]["event"] == "run_finished" and events[-1]["ok"] is False and events[-1]["n_failed"] == 2
    assert events[-1]["error"].startswith("CellsFailedError: 2 cell(s) failed")


def test_a_lost_worker_is_retried_and_the_run_completes_with_the_serial_results(local_ray, marks, tmp_path):
    if not local_ray.started_here:
        pytest.skip("Ray was started elsewhere: its workers do not know the test's marker folder")
    jobs = [Job(DIES, c) for c in (j.cell for j in _jobs(["deadband"], minutes=3))]
    log = tmp_path / "events.jsonl"
    on_ray = run_cells(run_compare_cell, jobs, CellRunner(ray="local", retries=1, progress=False, jsonl=str(log)))
    serial = run_cells(run_compare_cell, jobs, CellRunner(progress=False))     # the mark exists by now
    assert all(_same(r["metrics"], s["metrics"]) for r, s in zip(on_ray, serial))
    events = [json.loads(line) for line in log.read_text().splitlines()]
    lost = [e for e in events if e["event"] == "cell_failed"]
    assert len(lost) == 1 and lost[0]["final"] is False and lost[0]["attempt"] == 1
    assert "Worker" in lost[0]["error"] or "died" in lost[0]["error"].lower()
    retried = [e for e in events if e["event"] == "cell_finished" and e["index"] == lost[0]["index"]]
    assert len(retried) == 1 and retried[0]["attempt"] == 2


# -- quick: the serial runner and the options ----------------------------------------------------

def test_serial_runner_logs_events_and_stops_at_the_first_failure_with_its_own_error(tmp_path):
    log = tmp_path / "sub" / "events.jsonl"
    jobs = _jobs(["deadband"], minutes=3)
    out = run_cells(run_compare_cell, jobs, CellRunner(progress=False, jsonl=str(log)))
    assert [r["run"]["env_id"] for r in out] == [NOSYNC, SYNC]
    assert _same(out[0]["metrics"], run_compare_cell("deadband", jobs[0].cell)["metrics"])
    bad = [Job(FAILS, Cell(NOSYNC, HOT_DAY, 0, 0, episode_minutes=3)), jobs[0]]
    with pytest.raises(AgentError, match="cannot handle a warm morning"):
        run_cells(run_cell, bad, CellRunner(progress=False, jsonl=str(log)))
    events = [json.loads(line) for line in log.read_text().splitlines()]
    assert [e["event"] for e in events] == [
        "run_started", "cell_started", "cell_finished", "cell_started", "cell_finished", "run_finished",
        "run_started", "cell_started", "cell_failed", "run_finished"]
    assert events[8]["final"] is True and events[8]["agent"] == FAILS and "Traceback" in events[8]["traceback"]
    assert events[9]["ok"] is False and events[9]["n_failed"] == 1 and "AgentError" in events[9]["error"]
    assert events[0]["run"] != events[6]["run"]


@pytest.mark.parametrize("kwargs, match", [
    ({"retries": -1}, "retries must be an int >= 0"),
    ({"ray_cpus": 2}, "ray_cpus sizes a local Ray cluster only"),
    ({"ray": "local", "ray_cpus": 0}, "ray_cpus must be an int >= 1"),
    ({"ray": ""}, "ray must be 'local' or a cluster address"),
])
def test_bad_runner_options_are_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CellRunner(**kwargs).check()


def test_ray_without_the_extra_fails_in_one_line_naming_it_before_any_output(tmp_path, monkeypatch,
                                                                           cli_error):
    monkeypatch.setitem(sys.modules, "ray", None)       # as if ray were not installed
    with pytest.raises(ValueError, match=r"optional extra \[ray\].*pip install 'gridhvac-env\[ray\]'"):
        CellRunner(ray="local").check()
    out = tmp_path / "cmp"
    for argv in (["compare", "--days", "1", "--minutes", "5", "--out", str(out), "--quiet", "--ray"],
                 ["leaderboard", "evaluate", "deadband", "--out", str(out / "e.json"), "--ray", "auto"],
                 ["leaderboard", "verify", "--ray"]):
        cli_error(argv, r"extra \[ray\]")
    assert not list(tmp_path.iterdir())
    cli_error(["compare", "--days", "1", "--minutes", "5", "--out", str(out), "--quiet", "--jsonl", str(tmp_path)],
              "is a folder")
    assert not list(tmp_path.iterdir())


# -- slow: the CLI on a local 2-CPU Ray ------------------------------------------------------------

def _without_wall_times(obj):
    if isinstance(obj, dict):
        return {k: _without_wall_times(v) for k, v in obj.items() if "wall_time" not in k and k != "runner"}
    return obj


@pytest.mark.slow
def test_compare_fast_on_ray_writes_the_serial_compare_json(local_ray, tmp_path):
    a, b = tmp_path / "A", tmp_path / "B"
    assert main(["compare", "--fast", "--ray", "--out", str(a), "--quiet", "--no-figures",
                 "--jsonl", str(tmp_path / "a.jsonl")]) == 0
    assert main(["compare", "--fast", "--out", str(b), "--quiet", "--no-figures"]) == 0
    ja, jb = (json.loads((p / "compare.json").read_text()) for p in (a, b))
    assert ja["config"]["runner"] == {"mode": "ray", "address": "local"}
    assert _same(_without_wall_times(ja), _without_wall_times(jb))
    assert set(ja[NOSYNC]) == {"deadband", "dithered", "dpc", "ppo"} and ja[NOSYNC]["dpc"]["steps"] == 1440
    events = [json.loads(line) for line in (tmp_path / "a.jsonl").read_text().splitlines()]
    assert sum(e["event"] == "cell_finished" for e in events) == 8      # 4 agents x 2 scenarios


@pytest.mark.slow
def test_compare_on_ray_names_the_failed_cell_and_exits_non_zero(tmp_path):
    pytest.importorskip("ray", reason="the [ray] extra is not installed")
    mod = tmp_path / "warm_morning_agent.py"
    mod.write_text("import numpy as np\nfrom gridhvac_env.agents.base import BatchAgent\n\n\n"
                   "class Agent(BatchAgent):\n    def act_array(self, obs):\n"
                   "        if float(obs[0, 61]) * 50.0 > 18.5:\n"
                   "            raise RuntimeError('warm morning')\n"
                   "        return np.zeros(len(obs), dtype=np.int64)\n")
    cmd = [sys.executable, "-m", "gridhvac_env.cli", "compare", "--agents", "deadband",
           "warm_morning_agent:Agent", "--day", COOL_DAY, HOT_DAY, "--home-seeds", "0", "--minutes", "5",
           "--out", str(tmp_path / "out"), "--quiet", "--no-figures", "--ray", "--ray-cpus", "2"]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode != 0
    for env_id in (NOSYNC, SYNC):
        assert (f"agent 'warm_morning_agent:Agent' on {env_id}, day {HOT_DAY}, home_seed 0, seed 0"
                in proc.stderr)
    assert "2 cell(s) failed on all 2 attempt(s)" in proc.stderr and "warm morning" in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_leaderboard_evaluate_on_ray_matches_the_serial_entry(local_ray, tmp_path, monkeypatch):
    from gridhvac_env.leaderboard import suite

    monkeypatch.setattr(suite, "EPISODE_MINUTES", 6)
    entries = {}
    for name, extra in (("ray", ["--ray"]), ("serial", [])):
        out = tmp_path / f"{name}.json"
        assert main(["leaderboard", "evaluate", RANDOM, "--name", "random", "--layout", "paper",
                     "--out", str(out), "--quiet", *extra]) == 0
        entries[name] = json.loads(out.read_text())
    rows = {k: [{f: r[f] for f in ("layout", "env_id", "day", "home_seed", "seed", "metrics",
                                   "reference_metrics")} for r in e["results"]] for k, e in entries.items()}
    assert len(rows["ray"]) == 20 and _same(rows["ray"], rows["serial"])
    assert entries["ray"]["metrics_hash"] == entries["serial"]["metrics_hash"]
    assert _same(entries["ray"]["score"], entries["serial"]["score"])
