"""One place for every fixed number of the benchmark (the paper's spec and the sim clock).

Everything that more than one module uses lives here: change it here and nowhere else.
"""

from __future__ import annotations

# --- simulation clock -------------------------------------------------------------------
STEP_MINUTES: int = 1
"""Length of one environment / feeder step (minutes)."""
STEPS_PER_DAY: int = 24 * 60 // STEP_MINUTES
"""Steps in one episode (one day at 1-minute resolution)."""
HORIZON_STEPS: int = 30
"""Forecast / control horizon of DPC and MPC (steps = minutes)."""

# --- homes ----------------------------------------------------------------------------
LAYOUTS: tuple[str, ...] = ("paper", "individual")
"""How homes are instantiated on the feeder's residential loads: ``paper`` (the feeder table's
building-model instances, each representing ``scaling`` homes) or ``individual`` (every
represented home simulated, weight 1)."""

PV_RESOLUTIONS: dict[str, tuple[int, str] | None] = {
    "1min": None,                  # the calibrated 1-minute clouds (default)
    "5min-hold": (5, "hold"),      # 5-minute block means of the clear-sky index, held
    "5min-linear": (5, "linear"),  # ... linearly interpolated between block centres
}
"""``pv_resolution`` values -> (block minutes, mode) of ``weather.block_mean_weather``."""

# --- grid limits (ANSI C84.1 range A) ---------------------------------------------------
ANSI_LOW_PU: float = 0.95
ANSI_HIGH_PU: float = 1.05

# --- DPC objective (paper, Table III) ---------------------------------------------------
W1_CONTROL: float = 0.5
"""Weight on HVAC control effort sum(u_t)."""
W2_PV_TRACKING: float = 5.0
"""Weight on ((pv_t - pv_{t-1}) - (u_t - u_{t-1}))^2."""
W_COMFORT: float = 10.0
"""Penalty weight on comfort-bound violation."""
PV_THRESHOLD_FRACTION: float = 0.8
"""Binary PV signal is 1 where PV >= this fraction of its peak (paper: 80 %)."""

# --- site: NREL SRRL / Golden, CO (TMY3 724666) -----------------------------------------
SITE_LATITUDE_DEG: float = 39.742
SITE_LONGITUDE_DEG: float = -105.179
SITE_ALTITUDE_M: float = 1829.0
SITE_TZ: str = "Etc/GMT+7"
"""Local standard time (UTC-7), as in TMY3 files; no daylight saving."""

# --- residential electrical ------------------------------------------------------------
RESIDENTIAL_POWER_FACTOR: float = 0.9
"""Constant power factor of all residential loads (paper)."""
