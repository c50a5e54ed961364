"""Non-HVAC electrical load and internal heat gains of every home, for one day (seeded).

Model (stochastic, per home):

* plug loads, television, interior lighting and refrigerator: daily energy from the
  ANSI/RESNET/ICC 301 reference-home equations (misc. plug loads 0.91 kWh/yr per ft²,
  TV 413 + 69 N_br kWh/yr, interior lighting 455 + 0.8 CFA kWh/yr, refrigerator 434 kWh/yr),
  spread over the day by the hourly fractions of ANSI/RESNET/ICC 301-2022 Addendum C
  Table C.3 (as used by NREL OpenStudio-HPXML's default schedules), with a log-normal
  per-home usage multiplier, a random per-home time shift of up to ±45 min and 15-minute
  log-normal fluctuation;
* heat-pump water heater (the paper's homes have one): hot-water use follows the
  Table C.3(5) general-water-use fractions; the compressor (0.45 kW, COP 2.8) starts when
  the tank's energy deficit passes 1.2 kWh and runs until it is made up. While it runs it
  takes (COP - 1) x power of heat from the living space;
* occupants: 2 (single-wide) or 3 (double-wide) people, 64 W sensible each (ANSI/RESNET 301),
  present in proportion to the Table C.3(5) occupancy fractions.

Output is time-major, (n_minutes, n_homes), so a step reads one contiguous row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gridhvac_env.constants import HORIZON_STEPS, STEPS_PER_DAY
from gridhvac_env.seeding import Stream, stream_rng

M2_TO_FT2 = 10.7639
# Hourly fractions of daily use, hours 0..23 (ANSI/RESNET/ICC 301-2022 Addendum C, Table C.3).
PLUG_OTHER_FRACTIONS = np.array([
    0.036, 0.036, 0.036, 0.036, 0.036, 0.036, 0.038, 0.041, 0.042, 0.042, 0.042, 0.042,
    0.042, 0.042, 0.042, 0.044, 0.047, 0.050, 0.051, 0.050, 0.048, 0.044, 0.040, 0.037])
TV_FRACTIONS = np.array([
    0.014, 0.007, 0.004, 0.003, 0.004, 0.006, 0.010, 0.015, 0.020, 0.025, 0.028, 0.031,
    0.033, 0.038, 0.042, 0.046, 0.054, 0.062, 0.080, 0.110, 0.132, 0.125, 0.077, 0.034])
LIGHTING_FRACTIONS = np.array([
    0.012, 0.010, 0.010, 0.010, 0.011, 0.018, 0.030, 0.038, 0.041, 0.041, 0.039, 0.037,
    0.036, 0.035, 0.037, 0.041, 0.050, 0.065, 0.086, 0.106, 0.110, 0.079, 0.040, 0.018])
REFRIGERATOR_FRACTIONS = np.array([  # 2010 Building America House Simulation Protocols, Fig. 16
    0.040, 0.039, 0.038, 0.037, 0.036, 0.036, 0.038, 0.040, 0.041, 0.041, 0.040, 0.040,
    0.042, 0.042, 0.042, 0.041, 0.044, 0.048, 0.050, 0.048, 0.047, 0.046, 0.044, 0.041])
HOT_WATER_FRACTIONS = np.array([
    0.023, 0.021, 0.021, 0.025, 0.027, 0.038, 0.044, 0.039, 0.037, 0.037, 0.034, 0.035,
    0.035, 0.035, 0.039, 0.043, 0.051, 0.064, 0.065, 0.072, 0.073, 0.063, 0.045, 0.034])
OCCUPANCY_FRACTIONS = np.array([
    0.035, 0.035, 0.035, 0.035, 0.035, 0.059, 0.082, 0.055, 0.027, 0.014, 0.014, 0.014,
    0.014, 0.014, 0.019, 0.027, 0.041, 0.055, 0.068, 0.082, 0.082, 0.070, 0.053, 0.035])
PLUG_SENSIBLE_FRACTION = 0.855
"""OpenStudio-HPXML default sensible fraction of miscellaneous plug loads."""
OCCUPANT_SENSIBLE_W = 64.0
HPWH_POWER_KW = 0.45
HPWH_COP = 2.8
HPWH_DEFICIT_ON_KWH = 1.2
HOT_WATER_KWH_TH_PER_DAY = 5.5
"""Thermal energy of a 2-3 person household's daily hot water (~40 gal/day, 35 K rise)."""
HPWH_STANDBY_KW_TH = 0.04
USAGE_SPREAD_SD = 0.3
FLUCTUATION_SD = 0.25


@dataclass(frozen=True)
class BaseloadDay:
    """One day of non-HVAC load, time-major arrays (n_minutes, n_homes)."""

    electric_kw: np.ndarray        # total non-HVAC electrical demand
    internal_gain_w: np.ndarray    # sensible heat into the living space (may be < 0 when the HPWH runs)
    hpwh_on: np.ndarray            # bool, heat-pump water heater compressor running


def _minute_profile(hourly: np.ndarray, n_minutes: int, shift_min: np.ndarray) -> np.ndarray:
    """Per-minute fraction-of-day (n_minutes, n) from hourly fractions, shifted per home."""
    minute = (np.arange(n_minutes)[:, None] - shift_min[None, :]) % STEPS_PER_DAY
    return hourly[minute // 60] / 60.0


def daily_baseload(
    floor_area_m2: np.ndarray,
    double_wide: np.ndarray,
    seed: int = 0,
    n_minutes: int = STEPS_PER_DAY + HORIZON_STEPS,
) -> BaseloadDay:
    """Non-HVAC load of n homes for one day (seeded). `floor_area_m2`, `double_wide` are (n,)."""
    area_ft2 = np.asarray(floor_area_m2, float) * M2_TO_FT2
    double = np.asarray(double_wide, bool)
    n = len(area_ft2)
    if double.shape != (n,):
        raise ValueError("floor_area_m2 and double_wide must have the same shape (n,)")
    rng = stream_rng(seed, Stream.BASELOAD)
    bedrooms = np.where(double, 3, 2)
    occupants = np.where(double, 3, 2)
    usage = np.exp(USAGE_SPREAD_SD * rng.standard_normal(n))
    shift = rng.integers(-45, 46, size=n)
    daily_kwh = {
        "plug": 0.91 * area_ft2 / 365.0,
        "tv": (413.0 + 69.0 * bedrooms) / 365.0,
        "light": (455.0 + 0.8 * area_ft2) / 365.0,
        "fridge": np.full(n, 434.0 / 365.0),
    }
    blocks = -(-n_minutes // 15)
    fluct = np.exp(FLUCTUATION_SD * rng.standard_normal((blocks, n)) - FLUCTUATION_SD**2 / 2)
    fluct = np.repeat(fluct, 15, axis=0)[:n_minutes]
    kw = {}
    for key, frac in (("plug", PLUG_OTHER_FRACTIONS), ("tv", TV_FRACTIONS),
                      ("light", LIGHTING_FRACTIONS), ("fridge", REFRIGERATOR_FRACTIONS)):
        kw[key] = daily_kwh[key] * usage * _minute_profile(frac, n_minutes, shift) * 60.0
    kw["plug"] = kw["plug"] * fluct
    kw["tv"] = kw["tv"] * fluct
    presence = _minute_profile(OCCUPANCY_FRACTIONS, n_minutes, shift) * 60.0 / OCCUPANCY_FRACTIONS.max()
    occupant_w = presence * occupants * OCCUPANT_SENSIBLE_W

    # heat-pump water heater: tank energy deficit driven by stochastic hot-water use
    draw_kw_th = (HOT_WATER_KWH_TH_PER_DAY * usage * _minute_profile(HOT_WATER_FRACTIONS, n_minutes, shift)
                  * 60.0 * rng.exponential(1.0, size=(n_minutes, n)) + HPWH_STANDBY_KW_TH)
    deficit = rng.uniform(0.0, HPWH_DEFICIT_ON_KWH, size=n)
    running = np.zeros(n, dtype=bool)
    hpwh_on = np.empty((n_minutes, n), dtype=bool)
    heat_per_min = HPWH_POWER_KW * HPWH_COP / 60.0
    for t in range(n_minutes):  # vectorized over homes; once per day
        deficit += draw_kw_th[t] / 60.0
        running = np.where(running, deficit > 0.0, deficit >= HPWH_DEFICIT_ON_KWH)
        deficit -= running * heat_per_min
        hpwh_on[t] = running
    hpwh_kw = hpwh_on * HPWH_POWER_KW
    electric = kw["plug"] + kw["tv"] + kw["light"] + kw["fridge"] + hpwh_kw
    gains = (1000.0 * (PLUG_SENSIBLE_FRACTION * kw["plug"] + kw["tv"] + kw["light"] + kw["fridge"])
             + occupant_w - 1000.0 * (HPWH_COP - 1.0) * hpwh_kw)
    return BaseloadDay(electric_kw=electric, internal_gain_w=gains, hpwh_on=hpwh_on)
