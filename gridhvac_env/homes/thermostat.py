"""Deadband thermostat, compressor lockout and random thermostat schedules (vectorized over homes).

* :func:`deadband_request` — the base-case controller: cooling starts when the air reaches the
  upper comfort bound and stops at the lower bound (hysteresis between them).
* :class:`CompressorLockout` — minimum compressor on and off times. We use 5 minutes each
  (``MIN_ON_MIN``, ``MIN_OFF_MIN``): the usual anti-short-cycle delay of residential
  thermostats; any controller's request passes through it.
* :func:`random_setpoint_schedule` — the paper's training schedules: a random cooling
  setpoint (22-28 °C) and deadband (1-3 °C) held for a random 2-4 hours.
"""

from __future__ import annotations

import numpy as np

MIN_ON_MIN: int = 5
"""Minimum compressor on time (minutes)."""
MIN_OFF_MIN: int = 5
"""Minimum compressor off time (minutes)."""
NO_LOCKOUT_MIN: int = 10**6
"""minutes_in_state at the start of a day: long since the last switch, so no lockout is pending."""
TRAINING_SETPOINT_RANGE_C = (22.0, 28.0)
TRAINING_DEADBAND_RANGE_C = (1.0, 3.0)
TRAINING_HOLD_RANGE_MIN = (120, 240)
"""Paper, NODE training data: setpoint 22-28 °C, deadband 1-3 °C, each held 2-4 hours."""


def deadband_request(
    t_air_c: np.ndarray, low_c: np.ndarray, high_c: np.ndarray, ac_on: np.ndarray
) -> np.ndarray:
    """Cooling request (n,) bool: on at/above `high_c`, off at/below `low_c`, else unchanged."""
    return np.where(t_air_c >= high_c, True, np.where(t_air_c <= low_c, False, np.asarray(ac_on, dtype=bool)))


class CompressorLockout:
    """Minimum on / off times for n compressors.

    ``minutes_in_state`` counts the minutes the AC has held its present state. A request to
    switch is overridden until that count reaches the minimum for the present state.
    """

    def __init__(self, min_on_min: int = MIN_ON_MIN, min_off_min: int = MIN_OFF_MIN, step_minutes: int = 1):
        if min_on_min < 0 or min_off_min < 0 or step_minutes <= 0:
            raise ValueError("minimum on/off times must be >= 0 and step_minutes > 0")
        self.min_on_min = int(min_on_min)
        self.min_off_min = int(min_off_min)
        self.step_minutes = int(step_minutes)

    @property
    def free_after_min(self) -> int:
        """Minutes in state after which neither switch direction is locked (max of the two)."""
        return max(self.min_on_min, self.min_off_min)

    def locked(self, ac_on: np.ndarray, minutes_in_state: np.ndarray) -> np.ndarray:
        """(n,) bool: the AC may not change state this step."""
        need = np.where(ac_on, self.min_on_min, self.min_off_min)
        return minutes_in_state < need

    def apply(
        self, requested: np.ndarray, ac_on: np.ndarray, minutes_in_state: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply the lockout to `requested` (n,) bool.

        Returns (applied (n,) bool, overridden (n,) bool, minutes_in_state (n,) int after this
        step: 1 step for a home that switched, +1 step otherwise).
        """
        requested = np.asarray(requested, dtype=bool)
        ac_on = np.asarray(ac_on, dtype=bool)
        overridden = (requested != ac_on) & self.locked(ac_on, minutes_in_state)
        applied = np.where(overridden, ac_on, requested)
        minutes = np.where(applied != ac_on, self.step_minutes, np.asarray(minutes_in_state) + self.step_minutes)
        return applied, overridden, minutes


def random_setpoint_schedule(
    n_homes: int, n_minutes: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Random training schedules: (setpoint_c, deadband_c), each (n_minutes, n_homes).

    Every home draws a setpoint in 22-28 °C and a deadband in 1-3 °C, holds them for a
    random 120-240 minutes, then draws again (the paper's NODE training protocol).
    """
    if n_homes < 0 or n_minutes < 0:
        raise ValueError("n_homes and n_minutes must be >= 0")
    lo, hi = TRAINING_HOLD_RANGE_MIN
    max_blocks = n_minutes // lo + 2
    holds = rng.integers(lo, hi + 1, size=(max_blocks, n_homes))
    setpoints = rng.uniform(*TRAINING_SETPOINT_RANGE_C, size=(max_blocks, n_homes))
    deadbands = rng.uniform(*TRAINING_DEADBAND_RANGE_C, size=(max_blocks, n_homes))
    starts = np.cumsum(holds, axis=0) - holds                      # (blocks, n)
    minute = np.arange(n_minutes)
    block = np.empty((n_minutes, n_homes), dtype=int)
    for h in range(n_homes):  # once per schedule, not on the per-step path
        block[:, h] = np.searchsorted(starts[:, h], minute, side="right") - 1
    cols = np.arange(n_homes)
    return setpoints[block, cols], deadbands[block, cols]
