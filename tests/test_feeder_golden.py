"""IEEE 34 stays as it was through the FeederSpec restructure.

Compares today's code with the fingerprints stored by ``tests/feeder_golden.py`` before the
restructure: a `gridhvac feeder day` (1440 steps), a 120-minute deadband env episode, the
Feeder's names and masks, and the full `gridhvac feeder validate ieee34 --json` output.
Names, masks and taps exactly; floats within ``tests/_golden.RTOL``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from _golden import RTOL, assert_metrics_close
from feeder_golden import GOLDEN_NPZ, GOLDEN_VALIDATE, env_episode, feeder_day, float_sums


@pytest.fixture(scope="module")
def golden() -> dict:
    with np.load(GOLDEN_NPZ) as z:
        out = {k: z[k] for k in z.files}
    out["sha"] = dict(zip(out.pop("sha_keys").tolist(), out.pop("sha_values").tolist()))
    return out


def _check(arrays: dict, golden: dict) -> None:
    for k in ("node_names", "bus_names", "regulator_names", "regulator_elements", "capacitor_names",
              "customer_node_mask", "node_bus_index"):
        if k in arrays:
            np.testing.assert_array_equal(arrays[k], golden[k], err_msg=k)
    for k in ("day_taps", "env_taps"):
        if k in arrays:
            np.testing.assert_array_equal(arrays[k], golden[k], err_msg=k)
    sums = float_sums(arrays)
    assert sums, "no float arrays compared"
    for k, got in sums.items():
        np.testing.assert_allclose(got, golden[k], rtol=RTOL, atol=1e-12, err_msg=k)


def test_feeder_day_equals_the_stored_one(golden):
    _check(feeder_day(), golden)


def test_deadband_env_episode_equals_the_stored_one(golden):
    _check(env_episode(), golden)


def test_validate_ieee34_output_is_unchanged():
    from gridhvac_env.grid.validate import validate

    stored = json.loads(GOLDEN_VALIDATE.read_text())
    assert_metrics_close(json.loads(json.dumps(validate("ieee34"))), stored)
    assert stored["n_nodes"] == 92 and round(stored["max_abs_err_pu"], 7) == 0.0001665
