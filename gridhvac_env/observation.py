"""The per-home observation vector: layout, units and normalization (one place for all of it).

Every agent sees the same float32 vector per home, normalized to [0, 1]. Fields over the
horizon cover the current minute and the next ``HORIZON_STEPS - 1`` minutes
(t, t+1, ..., t+29): a perfect forecast unless the scenario asks for a noisy one.

=====  ===================  ==========================  ==================================
index  field                raw units                   normalization to [0, 1]
=====  ===================  ==========================  ==================================
0      t_in                 indoor air temperature, °C  (x - T_MIN_C) / (T_MAX_C - T_MIN_C)
1-30   comfort_low          lower comfort bound, °C     same as t_in
31-60  comfort_high         upper comfort bound, °C     same as t_in
61-90  t_out                outdoor temperature, °C     same as t_in
91-120 pv_fraction          bus PV / its rated kW       as is (already 0..1)
121-150 pv_signal           1 if PV >= 80 % of peak     as is (0 or 1)
151    time_of_day          minute of day               minute / 1440
152    ac_on                AC state now                0 or 1
153    locked               compressor lockout active   0 or 1
154    v_bus                home's bus voltage, p.u.    (v - V_MIN_PU) / (V_MAX_PU - V_MIN_PU)
=====  ===================  ==========================  ==================================

Values outside a range are clipped, so the vector always lies in the Box [0, 1].
"""

from __future__ import annotations

import numpy as np

from gridhvac_env.constants import HORIZON_STEPS, STEPS_PER_DAY

T_MIN_C: float = 0.0
"""Temperature that maps to 0 (°C)."""
T_MAX_C: float = 50.0
"""Temperature that maps to 1 (°C)."""
V_MIN_PU: float = 0.9
"""Bus voltage that maps to 0 (p.u.)."""
V_MAX_PU: float = 1.1
"""Bus voltage that maps to 1 (p.u.)."""

H = HORIZON_STEPS
T_IN = 0
COMFORT_LOW = slice(1, 1 + H)
COMFORT_HIGH = slice(1 + H, 1 + 2 * H)
T_OUT = slice(1 + 2 * H, 1 + 3 * H)
PV_FRACTION = slice(1 + 3 * H, 1 + 4 * H)
PV_SIGNAL = slice(1 + 4 * H, 1 + 5 * H)
TIME_OF_DAY = 1 + 5 * H
AC_ON = TIME_OF_DAY + 1
LOCKED = AC_ON + 1
V_BUS = LOCKED + 1
OBS_DIM: int = V_BUS + 1
"""Length of one home's observation vector (155 for a 30-minute horizon)."""


def normalize_temperature(t_c: np.ndarray) -> np.ndarray:
    """°C -> [0, 1], clipped."""
    return np.clip((np.asarray(t_c) - T_MIN_C) / (T_MAX_C - T_MIN_C), 0.0, 1.0)


def denormalize_temperature(x: np.ndarray) -> np.ndarray:
    """[0, 1] -> °C (inverse of :func:`normalize_temperature` inside the range)."""
    return T_MIN_C + np.asarray(x) * (T_MAX_C - T_MIN_C)


def normalize_voltage(v_pu: np.ndarray) -> np.ndarray:
    """p.u. -> [0, 1], clipped."""
    return np.clip((np.asarray(v_pu) - V_MIN_PU) / (V_MAX_PU - V_MIN_PU), 0.0, 1.0)


def denormalize_voltage(x: np.ndarray) -> np.ndarray:
    """[0, 1] -> p.u."""
    return V_MIN_PU + np.asarray(x) * (V_MAX_PU - V_MIN_PU)


def normalize_minute(minute: np.ndarray | int) -> np.ndarray:
    """Minute of day (0..1439) -> [0, 1)."""
    return np.asarray(minute, dtype=np.float64) / STEPS_PER_DAY


def build_observations(
    out: np.ndarray,
    *,
    t_in_c: np.ndarray,
    comfort_low_c: np.ndarray,
    comfort_high_c: np.ndarray,
    t_out_c: np.ndarray,
    pv_fraction: np.ndarray,
    pv_signal: np.ndarray,
    minute: int,
    ac_on: np.ndarray,
    locked: np.ndarray,
    v_bus_pu: np.ndarray,
) -> np.ndarray:
    """Fill `out` (n_homes, OBS_DIM) float32 in place and return it.

    Shapes: t_in_c, ac_on, locked, v_bus_pu (n,); comfort_*, t_out_c, pv_fraction,
    pv_signal (n, H) — or (H,) to broadcast the same row to every home.
    """
    out[:, T_IN] = normalize_temperature(t_in_c)
    out[:, COMFORT_LOW] = normalize_temperature(comfort_low_c)
    out[:, COMFORT_HIGH] = normalize_temperature(comfort_high_c)
    out[:, T_OUT] = normalize_temperature(t_out_c)
    out[:, PV_FRACTION] = np.clip(pv_fraction, 0.0, 1.0)
    out[:, PV_SIGNAL] = pv_signal
    out[:, TIME_OF_DAY] = normalize_minute(minute)
    out[:, AC_ON] = ac_on
    out[:, LOCKED] = locked
    out[:, V_BUS] = normalize_voltage(v_bus_pu)
    return out
