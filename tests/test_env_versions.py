"""Versions are promises: v1's defaults are the v0 code's dynamics bit for bit; v0 ids are gone
with an error naming the v1 id; every id comes from the scenario table."""

from __future__ import annotations

import json
import re

import gymnasium as gym
import pytest

import gridhvac_env  # noqa: F401 - registers the ids
from _env_fingerprint import CONFIGS, FIXTURE, fingerprint
from gridhvac_env.scenarios import BATCHED_ENV_IDS, ENV_IDS, ENV_VERSION, REMOVED_ENV_IDS, get_variant

STORED = json.loads(FIXTURE.read_text(encoding="utf-8"))


@pytest.mark.parametrize("name", list(CONFIGS))
def test_default_dynamics_equal_the_v0_code_bit_for_bit(name):
    """Whole days (taps, node voltages, temperatures, AC states, loads, observations, rewards)
    against the fixture written from the v0 code before the data options existed."""
    assert STORED["configs"][name] == CONFIGS[name]
    got, want = fingerprint(CONFIGS[name]), STORED["fingerprints"][name]
    assert got["steps"] == want["steps"]
    # per-minute sums first: they say where a difference starts
    assert got["tap_total_per_minute"] == want["tap_total_per_minute"]
    assert got["v_sum_per_minute"] == want["v_sum_per_minute"]
    assert got["t_air_sum_per_minute"] == want["t_air_sum_per_minute"]
    assert got["sha256"] == want["sha256"]


def test_the_fixture_covers_a_whole_default_day_with_tap_moves():
    fp = STORED["fingerprints"]["nosync_paper_default_day"]
    taps = fp["tap_total_per_minute"]
    assert fp["steps"] == 1440 and len(set(taps)) > 5        # the regulators moved that day


@pytest.mark.parametrize("old, new", sorted(REMOVED_ENV_IDS.items()))
def test_v0_ids_are_removed_with_an_error_naming_the_v1_id(old, new):
    assert old not in gym.registry and new in gym.registry
    with pytest.warns(DeprecationWarning), pytest.raises(gym.error.DeprecatedEnv,
                                                         match=re.escape(f"Please use `{new}`")):
        gym.make(old)
    with pytest.raises(ValueError, match=f"{re.escape(old)!s}.*removed.*{re.escape(new)}"):
        get_variant(old)


def test_every_registered_id_is_of_the_current_version():
    assert all(i.endswith(f"-v{ENV_VERSION}") for i in ENV_IDS + BATCHED_ENV_IDS) and ENV_VERSION == 1
    ours = sorted(i for i in gym.registry if i.startswith("GridHVAC-"))
    assert ours == sorted(ENV_IDS + BATCHED_ENV_IDS)
    assert {"GridHVAC-Spread-v1", "GridHVAC-Spread-Individual-v1"} <= set(ENV_IDS)
