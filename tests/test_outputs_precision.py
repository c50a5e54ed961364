"""Written time series reproduce their metrics: `gridhvac simulate`'s timeseries.csv and
timeseries.parquet hold every float64 exactly, and metrics.json recomputes from each of them
(gridhvac_env.envs.episode.read_timeseries + metrics_of_timeseries)."""

from __future__ import annotations

import io
import json

import numpy as np
import pandas as pd
import pytest

from gridhvac_env.cli import main
from gridhvac_env.envs.episode import (
    metrics_of_timeseries, parquet_available, read_timeseries, write_timeseries)
from gridhvac_env.evaluation.outputs import to_jsonable

# 10:00-11:00 on the paper day: voltages sit on the ANSI limits, so rounding them moves counts
WINDOW = ["--start-minute", "600", "--episode-minutes", "60"]
NEEDS_PYARROW = pytest.mark.skipif(
    not parquet_available(),
    reason="pyarrow is not installed: timeseries.parquet is not written (pip install pyarrow)")


@pytest.fixture(scope="module")
def run_all_homes(tmp_path_factory):
    """A simulate run with every home's columns, its folder and metrics.json."""
    out = tmp_path_factory.mktemp("precision") / "run"
    assert main(["simulate", *WINDOW, "--all-homes", "--no-plots", "--no-progress",
                 "--out", str(out)]) == 0
    return out, json.loads((out / "metrics.json").read_text())


def _recomputed(path) -> dict:
    return to_jsonable(metrics_of_timeseries(read_timeseries(path)))


def test_metrics_json_recomputes_exactly_from_timeseries_csv(run_all_homes, capsys):
    out, metrics = run_all_homes
    capsys.readouterr()
    assert _recomputed(out / "timeseries.csv") == metrics        # every key, bit for bit
    # the text written before (6 significant digits) does not reproduce this window's counts
    ts = read_timeseries(out / "timeseries.csv")
    buf = io.StringIO()
    ts.to_csv(buf, float_format="%.6g")
    buf.seek(0)
    rounded = pd.read_csv(buf, index_col="minute")
    rounded.attrs = ts.attrs
    again = to_jsonable(metrics_of_timeseries(rounded))
    assert (again["violations"]["count"], again["vfi_mean"]) != \
        (metrics["violations"]["count"], metrics["vfi_mean"])


@NEEDS_PYARROW
def test_metrics_json_recomputes_exactly_from_timeseries_parquet(run_all_homes):
    out, metrics = run_all_homes
    assert _recomputed(out / "timeseries.parquet") == metrics
    csv, parquet = read_timeseries(out / "timeseries.csv"), read_timeseries(out / "timeseries.parquet")
    assert list(csv.columns) == list(parquet.columns)
    assert np.array_equal(csv.to_numpy(float), parquet.to_numpy(float))   # the same bits
    assert parquet.attrs == json.loads((out / "run.json").read_text())["timeseries_attrs"]


def test_sampled_homes_reproduce_grid_and_synchrony_exactly_and_comfort_to_rounding(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", *WINDOW, "--timeseries-format", "csv", "--no-plots", "--no-progress",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    metrics = json.loads((out / "metrics.json").read_text())
    again = _recomputed(out / "timeseries.csv")
    comfort = {"comfort_hot_deg_h", "comfort_cold_deg_h", "comfort_violation_deg_h", "hvac_energy_kwh"}
    assert {k: again[k] for k in set(metrics) - comfort} == {k: metrics[k] for k in set(metrics) - comfort}
    for key in comfort:             # the same sums in another order
        assert again[key] == pytest.approx(metrics[key], rel=1e-12, abs=1e-15)
    assert not (out / "timeseries.parquet").exists()            # only the format asked for


def test_write_timeseries_round_trips_awkward_float64_values(tmp_path):
    values = np.array([0.1, 1 / 3, 1.0499999999999998, 0.95 + 2 ** -52, -0.0, 5e-324, 1e300, 2 ** 53 + 1.0])
    frame = pd.DataFrame({"v_pu:x.1": values}, index=pd.Index(range(len(values)), name="minute"))
    frame.attrs = {"day": "07-15"}
    back = read_timeseries(write_timeseries(frame, tmp_path / "t.csv"), attrs={})
    assert back["v_pu:x.1"].to_numpy().tobytes() == values.tobytes()
    if parquet_available():
        back = read_timeseries(write_timeseries(frame, tmp_path / "t.parquet"))
        assert back["v_pu:x.1"].to_numpy().tobytes() == values.tobytes() and back.attrs == frame.attrs
    with pytest.raises(ValueError, match=r"\.csv, \.parquet"):
        write_timeseries(frame, tmp_path / "t.txt")


@pytest.mark.parametrize("env_id", ["GridHVAC-IEEE123-NoSync-v1", "GridHVAC-Sync-Individual-v1",
                                    "GridHVAC-Batched-NoSync-v1"])
def test_every_kind_of_env_writes_a_series_that_reproduces_its_metrics(env_id, tmp_path):
    import gymnasium as gym

    if "Batched" in env_id:
        pytest.importorskip("torch", reason="the batched env needs torch")
    env = gym.make(env_id, start_minute=960, episode_minutes=6)
    env.reset(seed=2)
    rng = np.random.default_rng(1)
    n = env.unwrapped.agent_metadata().__len__()
    for _ in range(6):
        env.step(rng.integers(0, 2, size=n))
    metrics = to_jsonable(env.unwrapped.metrics())
    ts = env.unwrapped.timeseries(homes="all")
    env.close()
    assert to_jsonable(metrics_of_timeseries(ts)) == metrics
    back = read_timeseries(write_timeseries(ts, tmp_path / "t.csv"), attrs=to_jsonable(ts.attrs))
    assert to_jsonable(metrics_of_timeseries(back)) == metrics
