"""`gridhvac helics run`: the feeder and homes federates against the in-process env, faults, the extra.

The federation tests need the ``helics`` extra (skipped with the reason without it) and run a
real broker and two federate processes on 127.0.0.1; the missing-extra and parse-time tests
run everywhere.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gridhvac_env.cosim.run import POLL_S, child_pids_of, compare_metrics

requires_helics = pytest.mark.skipif(
    importlib.util.find_spec("helics") is None,
    reason="needs the 'helics' extra (pip install 'gridhvac-env[helics]')")

# the CLI with the helics command registered (a no-op once cli/__init__.py lists it)
CLI = textwrap.dedent("""
    import sys, gridhvac_env.cli as c
    m = "gridhvac_env.cli.helics_cmd"
    c._COMMAND_MODULES += (m,) * (m not in c._COMMAND_MODULES)
    sys.exit(c.main(sys.argv[1:]))
""")
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
DEATH_TIMEOUT_S = 10.0
"""A killed federate must end the run this soon (the run polls every POLL_S s, then kills the rest)."""


def _cli(*args: str, env: dict[str, str] | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", CLI, *args], capture_output=True, text=True,
                          env=env or ENV, timeout=timeout)


def _start_and_wait_for_exchanges(tmp_path: Path, *args: str, n: int = 5) -> subprocess.Popen:
    """`gridhvac helics run --out TMP/out ARGS` running, past its `n`-th exchange."""
    cli = subprocess.Popen([sys.executable, "-c", CLI, "helics", "run", "--out", str(tmp_path / "out"), *args],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and cli.poll() is None:
        counts = [int(p.read_text() or 0) for p in tmp_path.glob(".out.tmp-*/.logs/exchanges")]
        if counts and counts[0] >= n:
            return cli
        time.sleep(0.2)
    cli.kill()
    raise AssertionError(f"the run never reached exchange {n}: {cli.communicate()}")


def _procs_mentioning(text: str) -> list[int]:
    """Pids of live processes whose command line contains `text` (leftover federates)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != os.getpid():
            try:
                if text.encode() in (d / "cmdline").read_bytes():
                    out.append(int(d.name))
            except OSError:
                pass
    return out


@requires_helics
def test_a_45_minute_federation_equals_the_in_process_env(tmp_path):
    from gridhvac_env.envs.episode import read_timeseries
    from gridhvac_env.evaluation import Cell, run_cell
    from gridhvac_env.evaluation.outputs import json_text

    out = tmp_path / "out"
    r = _cli("helics", "run", "--agent", "deadband", "--out", str(out), "--json",
             "--start-minute", "700", "--episode-minutes", "45")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["metrics_equal_in_process"] is True, report
    assert report["max_abs_diff"] <= 1e-9
    assert {"wall_s", "in_process_wall_s", "overhead_ms_per_minute"} <= set(report)
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "run.json", "timeseries.csv"]
    run = json.loads((out / "run.json").read_text())
    assert run["episode_minutes"] == 45 and run["helics"]["exchanges"] == 46   # reset + 45 minutes

    # independently of the command's own comparison: the in-process run of the same cell
    ref = run_cell("deadband", Cell("GridHVAC-NoSync-v1", "07-15", start_minute=700, episode_minutes=45),
                   keep_timeseries=True)
    mine = json.loads((out / "metrics.json").read_text())
    equal, _, differing = compare_metrics(mine, json.loads(json_text(ref["metrics"])))
    assert equal, differing
    assert mine["tap_changes_total"] == ref["metrics"]["tap_changes_total"]
    assert mine["violations"]["count"] == ref["metrics"]["violations"]["count"]
    ts, ts_ref = read_timeseries(out / "timeseries.csv"), ref["timeseries"]
    assert list(ts.columns) == list(ts_ref.columns)
    pd.testing.assert_frame_equal(ts, ts_ref, check_exact=False, rtol=1e-12, atol=0, check_dtype=False)


@requires_helics
@pytest.mark.parametrize("victim", ["feeder", "homes"])
def test_a_killed_federate_ends_the_run_at_once_naming_it(tmp_path, victim):
    out = tmp_path / "out"
    cli = _start_and_wait_for_exchanges(tmp_path, "--episode-minutes", "1400")
    try:
        pids = child_pids_of(victim, parent=cli.pid)
        assert len(pids) == 1
        os.kill(pids[0], signal.SIGKILL)
        t_kill = time.monotonic()
        _, err = cli.communicate(timeout=60)
        ended_s = time.monotonic() - t_kill
    finally:
        if cli.poll() is None:
            cli.kill()
    assert cli.returncode == 1
    assert ended_s < DEATH_TIMEOUT_S, ended_s
    assert err.count("\n") == 1 and err.startswith("gridhvac: error: ")
    assert f"helics federate '{victim}' was killed by signal 9 (after " in err
    assert " 0 exchanges" not in err                                  # killed in the lockstep
    assert not out.exists()
    assert not list(tmp_path.glob(".out.*")), list(tmp_path.iterdir())   # no partial folder, no lock
    time.sleep(4 * POLL_S)
    assert _procs_mentioning(str(tmp_path)) == []                       # no federate left behind


@requires_helics
def test_a_federate_that_stops_answering_ends_the_run_after_the_stall_timeout(tmp_path):
    out = tmp_path / "out"
    cli = _start_and_wait_for_exchanges(tmp_path, "--episode-minutes", "1400", "--stall-timeout-s", "5")
    try:
        pids = child_pids_of("feeder", parent=cli.pid)
        assert len(pids) == 1
        os.kill(pids[0], signal.SIGSTOP)       # alive, but silent
        t_stop = time.monotonic()
        _, err = cli.communicate(timeout=60)
        ended_s = time.monotonic() - t_stop
    finally:
        if cli.poll() is None:
            cli.kill()
    assert cli.returncode == 1
    assert 4.0 < ended_s < 5 + DEATH_TIMEOUT_S, ended_s   # the homes side goes silent as well
    assert "helics federate 'feeder' stopped answering: no exchange for 5 s (after" in err
    assert err.count("\n") == 1
    assert not out.exists()
    assert _procs_mentioning(str(tmp_path)) == []


BLOCK_HELICS = textwrap.dedent("""
    import sys

    class _NoHelicsExtra:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] == "helics":
                raise ModuleNotFoundError(f"No module named {name!r}", name="helics")
            return None

    sys.meta_path.insert(0, _NoHelicsExtra())
""")


def test_the_cli_without_the_helics_extra_is_one_line_naming_it(tmp_path):
    (tmp_path / "sitecustomize.py").write_text(BLOCK_HELICS)
    env = {**ENV, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    out = tmp_path / "out"
    r = _cli("helics", "run", "--out", str(out), "--episode-minutes", "30", env=env, timeout=300)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "install the 'helics' extra, pip install 'gridhvac-env[helics]'" in r.stderr
    assert not out.exists()


def test_parsing_the_helics_command_does_not_import_helics():
    code = textwrap.dedent("""
        import sys, argparse
        from gridhvac_env.cli import helics_cmd
        p = argparse.ArgumentParser(); helics_cmd.register(p.add_subparsers())
        p.parse_args(["helics", "run", "--out", "x", "--episode-minutes", "30"])
        import gridhvac_env.cosim.run, gridhvac_env.cosim.federates
        print("helics" in sys.modules)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def test_compare_metrics_holds_integers_exactly_and_floats_to_1e_9_relative():
    a = {"n": 3, "x": 1.0, "nested": {"v": [0.5, None, "s"]}, "nan": float("nan")}
    assert compare_metrics(a, json.loads(json.dumps(a)))[0]
    assert compare_metrics(a, {**a, "x": 1.0 + 1e-12})[0]
    ok, diff, where = compare_metrics(a, {**a, "x": 1.0 + 1e-6})
    assert not ok and where == ["/x"] and diff == pytest.approx(1e-6)
    assert compare_metrics(a, {**a, "n": 4})[2] == ["/n"]
    assert not compare_metrics(a, {**a, "n": 3.0})[0]                 # an int is not a float
    assert not compare_metrics(a, {**a, "nested": {"v": [0.5, 0.0, "s"]}})[0]
    assert not compare_metrics(a, {k: v for k, v in a.items() if k != "n"})[0]


@requires_helics
@pytest.mark.slow
def test_a_whole_day_federation_equals_the_in_process_env(tmp_path):
    r = _cli("helics", "run", "--agent", "deadband", "--out", str(tmp_path / "out"), "--json", timeout=1800)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["metrics_equal_in_process"] is True, report


@requires_helics
def test_an_external_federate_in_the_homes_place_drives_the_feeder_federate_bit_for_bit(tmp_path):
    """examples/helics_external_homes.py (HELICS and the message names only) against an
    in-process Feeder stepped on the same injections."""
    from gridhvac_env.cosim.run import run_federation
    from gridhvac_env.feeders import feeder_spec
    from gridhvac_env.grid.feeder import Feeder

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    try:
        from helics_external_homes import load_profile_kw
    finally:
        sys.path.pop(0)
    feeder = Feeder(feeder_spec("ieee34"))
    t = feeder.tables
    m0, minutes = 720, 40
    config = {"env_id": "GridHVAC-NoSync-v1", "make_kwargs": {"day": "07-15"}, "start_minute": m0,
              "minutes": minutes, "load_names": list(t.load_names), "pv_names": list(t.pv_names)}
    example = Path(__file__).resolve().parents[1] / "examples" / "helics_external_homes.py"
    fed = run_federation(config, tmp_path, homes_argv=[sys.executable, str(example)])
    assert fed["exchanges"] == minutes + 1
    got = np.load(tmp_path / "node_v_pu.npy")
    report = json.loads((tmp_path / "external.json").read_text())

    pv0 = np.zeros(len(t.pv_names))
    feeder.reset(load_profile_kw(len(t.load_names), m0), pv0, start_minute=m0)
    want, taps = [feeder.voltages_pu()], [feeder.tap_positions()]
    for j in range(1, minutes + 1):
        feeder.step(load_profile_kw(len(t.load_names), m0 + j - 1), pv0)
        want.append(feeder.voltages_pu())
        taps.append(feeder.tap_positions())
    np.testing.assert_array_equal(got, np.asarray(want))
    assert report["tap_changes_total"] == int(np.abs(np.diff(np.asarray(taps), axis=0)).sum())
    assert 0.9 < report["load_v_min_pu"] <= report["load_v_max_pu"] < 1.1
