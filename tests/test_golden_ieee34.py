"""Every IEEE 34 and IEEE 123 id gives the stored results bit for bit (metrics dict, taps, voltages,
temperatures, observations, rewards). The IEEE 34 fixture was written before the composition-root
restructure; the IEEE 123 one from the commit that added those ids (aacd142, the merge of
`root`), so the later per-step work (perf, the load-step reward, the batched env) is shown to
change none of their numbers."""

from __future__ import annotations

import json
import math

import pytest

from _golden_ieee34 import FIXTURE, RUNS, feeder_ids, fixture_path, ieee34_ids, run

STORED = json.loads(FIXTURE.read_text(encoding="utf-8"))
STORED_123 = json.loads(fixture_path("ieee123").read_text(encoding="utf-8"))


def _flat(tree, prefix=""):
    """{dotted key: leaf} of nested dicts/lists (to name the first differing metric)."""
    if isinstance(tree, dict):
        out = {}
        for k, v in tree.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    if isinstance(tree, list):
        out = {}
        for i, v in enumerate(tree):
            out.update(_flat(v, f"{prefix}{i}."))
        return out
    return {prefix.rstrip("."): tree}


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def check(env_id: str, run_name: str, stored: dict = STORED) -> None:
    want = stored["results"][run_name][env_id]
    got = run(env_id, run_name)
    assert got["steps"] == want["steps"]
    assert got["tap_total_per_minute"] == want["tap_total_per_minute"]   # where taps first differ
    g, w = _flat(got["metrics"]), _flat(want["metrics"])
    assert sorted(g) == sorted(w)
    differ = [k for k in w if not _same(g[k], w[k])]
    assert not differ, f"metrics differ: {[(k, g[k], w[k]) for k in differ[:5]]}"
    assert got["sha256"] == want["sha256"]


def test_the_fixture_covers_every_ieee34_id_and_both_runs():
    assert STORED["runs"] == RUNS and STORED["seed"] == 0
    assert len(STORED["env_ids"]) == 6
    assert set(ieee34_ids()) == set(STORED["env_ids"])
    day = STORED["results"]["day"]
    assert all(r["steps"] == 1440 for r in day.values())
    assert all(len(set(r["tap_total_per_minute"])) > 3 for r in day.values())   # taps moved


@pytest.mark.parametrize("env_id", STORED["env_ids"])
def test_a_two_hour_window_of_every_ieee34_id_is_bit_identical(env_id):
    check(env_id, "window")


@pytest.mark.slow
@pytest.mark.parametrize("env_id", STORED["env_ids"])
def test_a_whole_day_of_every_ieee34_id_is_bit_identical(env_id):
    check(env_id, "day")


def test_the_ieee123_fixture_covers_every_ieee123_id():
    assert STORED_123["runs"] == RUNS and STORED_123["seed"] == 0
    assert set(feeder_ids("ieee123")) == set(STORED_123["env_ids"]) and len(STORED_123["env_ids"]) == 4


@pytest.mark.parametrize("env_id", STORED_123["env_ids"])
def test_a_two_hour_window_of_every_ieee123_id_is_bit_identical(env_id):
    check(env_id, "window", STORED_123)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", STORED_123["env_ids"])
def test_a_whole_day_of_every_ieee123_id_is_bit_identical(env_id):
    check(env_id, "day", STORED_123)
