"""DPC training data: the paper's schedules, the split by day, the simulator run, NPZ, windows."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gridhvac_env.constants import HORIZON_STEPS, STEPS_PER_DAY
from gridhvac_env.days import EVALUATION_DAYS, TRAINING_DAYS

from gridhvac_env.agents.dpc.data import check_archetypes, generate_dataset
from gridhvac_env.agents.dpc.dataset import DPCDataset, node_windows, policy_batch, split_tensors
from gridhvac_env.agents.dpc.schedule import availability_days, split_days

H = HORIZON_STEPS
DAYS = TRAINING_DAYS[:3]


@pytest.fixture(scope="module")
def small() -> DPCDataset:
    """Two archetypes x three training days through the real home simulator."""
    return generate_dataset([4, 13], seed=3, days=DAYS, progress=False)


def test_availability_keeps_the_ac_off_on_20_percent_of_days():
    avail = availability_days(np.random.default_rng(0), 40)
    assert avail.sum() == 32
    with pytest.raises(ValueError, match="off_fraction"):
        availability_days(np.random.default_rng(0), 40, off_fraction=1.5)


def test_split_is_70_20_10_by_day_and_stratified_by_availability():
    for seed in range(5):
        rng = np.random.default_rng(seed)
        avail = availability_days(rng, 40)
        label = split_days(rng, avail)
        assert [int((label == s).sum()) for s in range(3)] == [28, 8, 4]
        assert [int(((label == s) & ~avail).sum()) for s in range(3)] == [5, 2, 1]
    a = split_days(np.random.default_rng(9), availability_days(np.random.default_rng(9), 40))
    b = split_days(np.random.default_rng(9), availability_days(np.random.default_rng(9), 40))
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="at least 3 days"):
        split_days(np.random.default_rng(0), np.ones(2, dtype=bool))


def test_generated_days_follow_the_schedules(small):
    a, d, t = small.t_in_c.shape
    assert (a, d, t) == (2, len(DAYS), STEPS_PER_DAY)
    width = small.comfort_high_c - small.comfort_low_c
    assert width.min() >= 1.0 - 1e-5 and width.max() <= 3.0 + 1e-5          # deadband 1-3 °C
    setpoint = (small.comfort_high_c + small.comfort_low_c) / 2
    assert setpoint.min() >= 22.0 - 1e-5 and setpoint.max() <= 28.0 + 1e-5   # setpoint 22-28 °C
    changes = np.abs(np.diff(setpoint, axis=2)) > 0
    assert changes.sum(axis=2).max() <= STEPS_PER_DAY // 120                   # held >= 2 h
    for i in range(a):
        off = ~small.ac_available[i]
        assert small.ac_on[i][off].sum() == 0                                   # AC-off days
        on_days = small.ac_available[i]
        assert small.ac_on[i][on_days].sum() > 0
        # on AC days the deadband thermostat keeps the air near or under the upper bound,
        # except while it pulls the air down after a lower setpoint was drawn
        over = small.t_in_c[i][on_days] - small.comfort_high_c[i][on_days]
        assert (over > 0.5).mean() < 0.1
    assert set(np.unique(small.pv_signal)) <= {0, 1} and small.pv_signal.sum() > 0


def test_same_seed_same_data_other_seed_other_data(small):
    again = generate_dataset([4, 13], seed=3, days=DAYS, progress=False)
    np.testing.assert_array_equal(small.t_in_c, again.t_in_c)
    np.testing.assert_array_equal(small.ac_on, again.ac_on)
    other = generate_dataset([4], seed=4, days=DAYS[:1] + DAYS[1:], progress=False)
    assert not np.array_equal(other.t_in_c[0], small.t_in_c[0])


def test_npz_round_trip(small, tmp_path):
    path = small.save(tmp_path / "d.npz")
    back = DPCDataset.load(path)
    for name in ("t_in_c", "ac_on", "split", "comfort_low_c", "pv_signal"):
        np.testing.assert_array_equal(getattr(back, name), getattr(small, name))
    assert back.seed == 3
    with pytest.raises(ValueError, match="no DPC dataset"):
        DPCDataset.load(tmp_path / "missing.npz")


def test_windows_line_up_with_the_minutes(small):
    scale = small.temp_scale()
    st = split_tensors(small, scale, 0)
    day, start = torch.zeros(2, 1, dtype=torch.long), torch.full((2, 1), 100)
    x0, exo, u, target = node_windows(st, day, start, use_ghi=False)
    assert x0.shape == (2, 1) and exo.shape == (2, 1, H, 1) and u.shape == (2, 1, H) and target.shape == (2, 1, H)
    assert torch.equal(x0[:, 0], st.t_in[:, 0, 100])
    assert torch.equal(target[:, 0], st.t_in[:, 0, 101:101 + H])          # T_in at t+1 ... t+H
    assert torch.equal(u[:, 0], st.ac_on[:, 0, 100:100 + H])
    batch = policy_batch(st, day, start, use_ghi=False)
    assert batch.low.shape == (2, 1, 2 * H)


def test_bad_archetypes_and_days_are_rejected():
    with pytest.raises(ValueError, match="0..17"):
        check_archetypes([18])
    with pytest.raises(ValueError, match="no archetypes"):
        check_archetypes([])
    with pytest.raises(ValueError, match="evaluation days"):
        generate_dataset([0], days=(EVALUATION_DAYS[0],), progress=False)
