"""Versions are promises: v1's defaults are the v0 code's dynamics (integers exactly, floats
within tests/_golden.RTOL); the v0 ids make, with v0's metrics and Gymnasium's out-of-date
warning naming v1; every id comes from the scenario table."""

from __future__ import annotations

import json
import re

import gymnasium as gym
import pytest

import gridhvac_env  # noqa: F401 - registers the ids
from _env_fingerprint import CONFIGS, FIXTURE, fingerprint
from _golden import assert_metrics_close, assert_summary_close
from _golden_ieee34 import fixture_path, run
from gridhvac_env.metrics_v0 import V0_KEYS
from gridhvac_env.scenarios import (BATCHED_ENV_IDS, ENV_IDS, ENV_VERSION, LEGACY_ENV_IDS, SUPERSEDED_BY,
                                    get_variant)

STORED = json.loads(FIXTURE.read_text(encoding="utf-8"))
STORED_V0 = json.loads(fixture_path("v0").read_text(encoding="utf-8"))


@pytest.mark.parametrize("name", list(CONFIGS))
def test_default_dynamics_equal_the_v0_code(name):
    """Whole days (taps, node voltages, temperatures, AC states, loads, observations, rewards)
    against the fixture written from the v0 code before the data options existed."""
    assert STORED["configs"][name] == CONFIGS[name]
    got, want = fingerprint(CONFIGS[name]), STORED["fingerprints"][name]
    assert got["steps"] == want["steps"]
    # per-minute sums first: they say where a difference starts
    assert got["tap_total_per_minute"] == want["tap_total_per_minute"]
    for name_ in ("tap_positions", "ac_on"):                       # integers: exactly
        assert got["sha256"][name_] == want["sha256"][name_], name_
    for name_, summary in want["float_sums"].items():               # floats: within RTOL
        assert_summary_close(got["float_sums"][name_], summary, name_)


def test_the_fixture_covers_a_whole_default_day_with_tap_moves():
    fp = STORED["fingerprints"]["nosync_paper_default_day"]
    taps = fp["tap_total_per_minute"]
    assert fp["steps"] == 1440 and len(set(taps)) > 5        # the regulators moved that day


@pytest.mark.parametrize("old, new", sorted(SUPERSEDED_BY.items()))
def test_v0_ids_make_with_the_out_of_date_warning_naming_v1(old, new):
    assert old in gym.registry and new in gym.registry
    with pytest.warns(DeprecationWarning, match=re.escape(f"{old} is out of date") + ".*`v1`"):
        env = gym.make(old, episode_minutes=2)
    assert env.unwrapped.core.metrics_version == 0
    env.close()
    assert get_variant(old).metrics_version == 0 and get_variant(new).metrics_version == ENV_VERSION


@pytest.mark.filterwarnings("ignore:.*is out of date:DeprecationWarning")
@pytest.mark.parametrize("env_id", LEGACY_ENV_IDS)
def test_a_two_hour_window_of_every_v0_id_equals_the_v0_fixture(env_id):
    want = STORED_V0["results"]["window"][env_id]
    got = run(env_id, "window")
    assert tuple(got["metrics"]) == V0_KEYS
    assert got["tap_total_per_minute"] == want["tap_total_per_minute"]
    assert_metrics_close(got["metrics"], want["metrics"])


@pytest.mark.filterwarnings("ignore:.*is out of date:DeprecationWarning")
def test_the_v0_default_day_gives_the_numbers_published_under_v0():
    """README.md before v1 (commit a5900c5~1): the default `gridhvac simulate` day (no-sync,
    deadband) had 984 tap changes, VFI 0.00236 p.u., 2,084 node-level violation events (max
    1.075, min 0.925 p.u.), net energy 7,374 kWh, self-consumption 0.81, comfort 4.91 °C·h."""
    m = run("GridHVAC-NoSync-v0", "day")["metrics"]
    assert m["tap_changes_total"] == 984 and m["violations"]["count"] == 2084
    assert round(m["vfi_mean"], 5) == 0.00236 and round(m["net_energy_kwh"]) == 7374
    assert (round(m["violations"]["max_pu"], 3), round(m["violations"]["min_pu"], 3)) == (1.075, 0.925)
    assert round(m["self_consumption"], 2) == 0.81 and round(m["comfort_violation_deg_h"], 2) == 4.91
    assert_metrics_close(m, STORED_V0["results"]["day"]["GridHVAC-NoSync-v0"]["metrics"])


def test_the_v1_metrics_differ_from_v0_where_v1_changed_them():
    v0 = STORED_V0["results"]["window"]["GridHVAC-NoSync-v0"]["metrics"]
    v1 = json.loads(fixture_path("ieee34").read_text())["results"]["window"]["GridHVAC-NoSync-v1"]["metrics"]
    assert v0["tap_changes_total"] == v1["tap_changes_total"]           # same dynamics
    assert "800" in v0["vfi_by_bus"] and "800" not in v1["vfi_by_bus"]  # bus 800 is no customer in v1
    assert "over" in v1["violations"] and "over" not in v0["violations"]


def test_every_registered_id_is_of_the_current_version():
    assert all(i.endswith(f"-v{ENV_VERSION}") for i in ENV_IDS + BATCHED_ENV_IDS) and ENV_VERSION == 1
    ours = sorted(i for i in gym.registry if i.startswith("GridHVAC-"))
    assert ours == sorted(ENV_IDS + BATCHED_ENV_IDS + LEGACY_ENV_IDS)
    assert all(i.endswith("-v0") for i in LEGACY_ENV_IDS) and len(LEGACY_ENV_IDS) == 4
    assert {"GridHVAC-Spread-v1", "GridHVAC-Spread-Individual-v1"} <= set(ENV_IDS)
