"""Every IEEE 34 and IEEE 123 id gives the stored results (metrics dict, taps, voltages,
temperatures, observations, rewards): integers exactly, floats within ``tests/_golden.RTOL``.
The IEEE 34 fixture's numbers were written before the composition-root restructure; the IEEE 123 one from the commit that added those ids (aacd142, the merge of
`root`), so the later per-step work (perf, the load-step reward, the batched env) is shown to
change none of their numbers."""

from __future__ import annotations

import json

import pytest

from _golden import assert_metrics_close, assert_summary_close
from _golden_ieee34 import FIXTURE, RUNS, feeder_ids, fixture_path, ieee34_ids, run

STORED = json.loads(FIXTURE.read_text(encoding="utf-8"))
STORED_123 = json.loads(fixture_path("ieee123").read_text(encoding="utf-8"))


INT_ARRAYS = ("tap_positions", "ac_on")
"""Digests compared exactly; the float arrays are compared by their sums (tests/_golden.py)."""


def check(env_id: str, run_name: str, stored: dict = STORED) -> None:
    want = stored["results"][run_name][env_id]
    got = run(env_id, run_name)
    assert got["steps"] == want["steps"]
    assert got["tap_total_per_minute"] == want["tap_total_per_minute"]   # where taps first differ
    for name in INT_ARRAYS:
        assert got["sha256"][name] == want["sha256"][name], f"{name} differ"
    for name, summary in want["float_sums"].items():
        assert_summary_close(got["float_sums"][name], summary, name)
    assert_metrics_close(got["metrics"], want["metrics"])


def test_the_fixture_covers_every_ieee34_id_and_both_runs():
    assert STORED["runs"] == RUNS and STORED["seed"] == 0
    assert len(STORED["env_ids"]) == 6
    assert set(ieee34_ids()) == set(STORED["env_ids"])
    day = STORED["results"]["day"]
    assert all(r["steps"] == 1440 for r in day.values())
    assert all(len(set(r["tap_total_per_minute"])) > 3 for r in day.values())   # taps moved


@pytest.mark.parametrize("env_id", STORED["env_ids"])
def test_a_two_hour_window_of_every_ieee34_id_equals_the_stored_one(env_id):
    check(env_id, "window")


@pytest.mark.slow
@pytest.mark.parametrize("env_id", STORED["env_ids"])
def test_a_whole_day_of_every_ieee34_id_equals_the_stored_one(env_id):
    check(env_id, "day")


def test_the_ieee123_fixture_covers_every_ieee123_id():
    assert STORED_123["runs"] == RUNS and STORED_123["seed"] == 0
    assert set(feeder_ids("ieee123")) == set(STORED_123["env_ids"]) and len(STORED_123["env_ids"]) == 4


@pytest.mark.parametrize("env_id", STORED_123["env_ids"])
def test_a_two_hour_window_of_every_ieee123_id_equals_the_stored_one(env_id):
    check(env_id, "window", STORED_123)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", STORED_123["env_ids"])
def test_a_whole_day_of_every_ieee123_id_equals_the_stored_one(env_id):
    check(env_id, "day", STORED_123)
