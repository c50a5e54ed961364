"""The AC-availability schedule of the training days and the by-day split (pure, seeded).

(The thermostat schedule itself — setpoint 22–28 °C, deadband 1–3 °C, held 2–4 h — is
:func:`gridhvac_env.homes.thermostat.random_setpoint_schedule`.)

* Availability: the AC is off for a whole day on round(20 %) of the days of each archetype.
* Split: 70 / 20 / 10 % of the days into train / validation / test, stratified so that every
  split keeps its share of AC-off days (with 40 days: 28 / 8 / 4 days, 5 / 2 / 1 of the 8 AC-off days).
"""

from __future__ import annotations

import numpy as np

AC_OFF_DAY_FRACTION: float = 0.2
SPLIT_FRACTIONS: tuple[float, float, float] = (0.7, 0.2, 0.1)
SPLIT_NAMES: tuple[str, str, str] = ("train", "val", "test")


def availability_days(rng: np.random.Generator, n_days: int,
                      off_fraction: float = AC_OFF_DAY_FRACTION) -> np.ndarray:
    """(n_days,) bool, True where the AC may run; exactly round(off_fraction·n_days) are False."""
    if not 0.0 <= off_fraction <= 1.0:
        raise ValueError(f"off_fraction must lie in [0, 1], got {off_fraction}")
    available = np.ones(n_days, dtype=bool)
    available[rng.permutation(n_days)[: int(round(off_fraction * n_days))]] = False
    return available


def _split_counts(n: int, fractions: tuple[float, float, float]) -> tuple[int, int, int]:
    n_val = int(round(fractions[1] * n))
    n_test = max(int(round(fractions[2] * n)), 1 if n >= 3 else 0)
    return n - n_val - n_test, n_val, n_test


def split_days(rng: np.random.Generator, available: np.ndarray,
               fractions: tuple[float, float, float] = SPLIT_FRACTIONS) -> np.ndarray:
    """(n_days,) int split label 0 train / 1 val / 2 test, stratified by AC availability.

    Total counts follow `fractions` of all days; AC-off days are spread over the splits in
    the same proportions (at least one in val and test when there are >= 3 of them).
    """
    available = np.asarray(available, dtype=bool)
    n = available.size
    if n < 3:
        raise ValueError(f"need at least 3 days to split into train/val/test, got {n}")
    if abs(sum(fractions) - 1.0) > 1e-9 or min(fractions) < 0:
        raise ValueError(f"split fractions must be >= 0 and sum to 1, got {fractions}")
    total = _split_counts(n, fractions)
    off = np.flatnonzero(~available)
    off_counts = _split_counts(off.size, fractions) if off.size >= 3 else (off.size, 0, 0)
    on_counts = tuple(t - o for t, o in zip(total, off_counts))
    if min(on_counts) < 0:
        raise ValueError("too many AC-off days to stratify the split")
    label = np.empty(n, dtype=np.int8)
    for days, counts in ((off, off_counts), (np.flatnonzero(available), on_counts)):
        order = rng.permutation(days)
        label[order[: counts[0]]] = 0
        label[order[counts[0]: counts[0] + counts[1]]] = 1
        label[order[counts[0] + counts[1]:]] = 2
    return label
