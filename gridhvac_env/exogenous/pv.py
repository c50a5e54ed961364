"""Rooftop PV power with pvlib, per feeder PV system and per home rooftop (arrays in/out).

Chain (pvlib, PVWatts-style): 1-minute GHI/DNI/DHI from :mod:`gridhvac_env.exogenous.weather` ->
plane-of-array irradiance (Hay-Davies transposition, fixed tilt and azimuth per system) ->
cell temperature (SAPM, close-roof-mount glass/glass) -> ``pvsystem.pvwatts_dc`` ->
PVWatts system losses (14 %) -> ``inverter.pvwatts`` (AC clipped at the rating).

A PV system's rating (kW AC) is its load's ``pv_kw`` divided by the number of PV systems on
that load (the feeder tables pass them in). Timing (the scenario decides, see
:mod:`gridhvac_env.scenarios`):

* :func:`pv_systems_kw` — each feeder PV system sees the irradiance delayed by its own
  offset (``nosync``: 0 / 3 / 6 minutes for the three PV models of a load that carries
  three; ``sync``: none);
* :func:`spread_rooftops` — each home's rooftop sees its load's irradiance delayed by the
  home's own offset; the load's PV is the sum of its rooftops.
"""

from __future__ import annotations

import numpy as np
import pvlib

from gridhvac_env.constants import HORIZON_STEPS, PV_THRESHOLD_FRACTION, STEPS_PER_DAY
from gridhvac_env.days import DEFAULT_DAY
from gridhvac_env.exogenous.weather import DayWeather, day_weather

PV_TILT_DEG = 18.0
"""Default module tilt: a 4/12 manufactured-home roof pitch (18.4°)."""
PV_AZIMUTH_DEG = 180.0
"""Default module azimuth (south)."""
DC_AC_RATIO = 1.2
"""DC nameplate / inverter AC rating (typical residential)."""
GAMMA_PDC_PER_C = -0.0037
"""PVWatts v5 'standard' module temperature coefficient (1/°C)."""
INVERTER_NOMINAL_EFFICIENCY = 0.96
"""PVWatts nominal inverter efficiency."""
ALBEDO = 0.2


def pv_signal(pv_fraction: np.ndarray, peak: np.ndarray | None = None) -> np.ndarray:
    """The paper's binary PV signal (the one rule): 1 where PV >= 80 % of the day's peak
    (and the peak > 0). `pv_fraction` (T + H, n) per load or rooftop group; `peak` defaults
    to its maximum over the day's minutes 0 .. T - 1 (pass it, broadcastable, for windows)."""
    if peak is None:
        peak = pv_fraction[:STEPS_PER_DAY].max(axis=0)
    return ((pv_fraction >= PV_THRESHOLD_FRACTION * peak) & (peak > 0)).astype(np.float64)


def system_losses_fraction() -> float:
    """PVWatts default system losses (soiling, mismatch, wiring, ...), as a fraction (~0.14)."""
    return float(pvlib.pvsystem.pvwatts_losses()) / 100.0


def pv_ac_per_kw(
    weather: DayWeather, tilt_deg: float = PV_TILT_DEG, azimuth_deg: float = PV_AZIMUTH_DEG,
    dc_ac_ratio: float = DC_AC_RATIO,
) -> np.ndarray:
    """AC output per kW of inverter rating (kW/kW, in [0, 1]) for every minute of `weather`."""
    if not 0.0 <= tilt_deg <= 90.0:
        raise ValueError(f"tilt_deg must be in [0, 90], got {tilt_deg}")
    if dc_ac_ratio <= 0:
        raise ValueError(f"dc_ac_ratio must be > 0, got {dc_ac_ratio}")
    dni_extra = pvlib.irradiance.get_extra_radiation(weather.times).to_numpy(float)
    poa = pvlib.irradiance.get_total_irradiance(
        tilt_deg, azimuth_deg, weather.solar_zenith_deg, weather.solar_azimuth_deg,
        weather.dni_w_m2, weather.ghi_w_m2, weather.dhi_w_m2, dni_extra=dni_extra,
        albedo=ALBEDO, model="haydavies",
    )
    poa_global = np.nan_to_num(np.asarray(poa["poa_global"], float)).clip(min=0.0)
    sapm = pvlib.temperature.TEMPERATURE_MODEL_PARAMETERS["sapm"]["close_mount_glass_glass"]
    t_cell = pvlib.temperature.sapm_cell(poa_global, weather.t_out_c, weather.wind_speed_m_s, **sapm)
    pdc0 = dc_ac_ratio  # kW DC per kW AC
    pdc = pvlib.pvsystem.pvwatts_dc(poa_global, t_cell, pdc0, GAMMA_PDC_PER_C)
    pdc = np.asarray(pdc, float) * (1.0 - system_losses_fraction())
    pac = pvlib.inverter.pvwatts(pdc, pdc0=1.0 / INVERTER_NOMINAL_EFFICIENCY,
                                 eta_inv_nom=INVERTER_NOMINAL_EFFICIENCY)
    return np.clip(np.nan_to_num(np.asarray(pac, float)), 0.0, 1.0)


def shift_minutes(profile: np.ndarray, offset_min: int) -> np.ndarray:
    """`profile` delayed by `offset_min` minutes (the first minutes, before dawn, become 0)."""
    if offset_min < 0 or offset_min >= len(profile):
        raise ValueError(f"offset_min must be in [0, {len(profile)}), got {offset_min}")
    out = np.zeros_like(profile)
    out[offset_min:] = profile[: len(profile) - offset_min]
    return out


def pv_systems_kw(
    ratings_kw: np.ndarray,
    offsets_min: np.ndarray,
    *,
    day: str = DEFAULT_DAY,
    seed: int = 0,
    horizon: int = HORIZON_STEPS,
    weather: DayWeather | None = None,
    tilt_deg: np.ndarray | float = PV_TILT_DEG,
    azimuth_deg: np.ndarray | float = PV_AZIMUTH_DEG,
) -> np.ndarray:
    """PV AC power (kW) of every PV system: (STEPS_PER_DAY + horizon, n_pv).

    `ratings_kw` (n_pv,) kW AC (``FeederTables.pv_kw_rated``); `offsets_min` (n_pv,) int
    minutes each system's irradiance is delayed (``Scenario.pv_offsets``). `weather`
    defaults to ``day_weather(day, seed=seed, pad_minutes=horizon)``.
    """
    ratings = np.asarray(ratings_kw, dtype=float)
    offsets = np.asarray(offsets_min)
    if ratings.ndim != 1 or offsets.shape != ratings.shape:
        raise ValueError("ratings_kw and offsets_min must be 1-D arrays of the same length")
    if offsets.dtype.kind not in "iu":
        raise ValueError(f"offsets_min must be integer minutes, got dtype {offsets.dtype}")
    if np.any(ratings < 0) or not np.all(np.isfinite(ratings)):
        raise ValueError("ratings_kw must be finite and >= 0")
    n_minutes = STEPS_PER_DAY + horizon
    wx = weather if weather is not None else day_weather(day, seed=seed, pad_minutes=horizon)
    if wx.n_minutes < n_minutes:
        raise ValueError(f"weather covers {wx.n_minutes} minutes, need {n_minutes}")
    tilts = np.broadcast_to(np.asarray(tilt_deg, float), ratings.shape)
    azims = np.broadcast_to(np.asarray(azimuth_deg, float), ratings.shape)
    cache: dict[tuple[float, float], np.ndarray] = {}
    out = np.empty((n_minutes, len(ratings)))
    for j in range(len(ratings)):  # 18 systems, once per day
        key = (float(tilts[j]), float(azims[j]))
        if key not in cache:
            cache[key] = pv_ac_per_kw(wx, *key)[:n_minutes]
        out[:, j] = ratings[j] * shift_minutes(cache[key], int(offsets[j]))
    return out


def spread_rooftops(
    load_per_kw: np.ndarray, home_load: np.ndarray, home_share: np.ndarray, offsets_min: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rooftops that see their load's irradiance delayed by their own offset.

    `load_per_kw` (T, n_loads): PV per kW of each load's rating without offsets; per home
    (n,): `home_load` (index into the loads), `home_share` (the home's share of its load's
    PV rating, summing to 1 over each load's homes) and `offsets_min` (int minutes).

    Homes with the same (load profile, offset) share one PV curve, a *group*. Returns
    ``(group_per_kw (T, n_groups), home_group (n,), load_fraction (T, n_loads))``: each
    group's PV per kW of rating, each home's group, and each load's PV (the sum of its
    rooftops) over its rating.
    """
    load_per_kw = np.asarray(load_per_kw, dtype=float)
    home_load = np.asarray(home_load, dtype=np.int64)
    share = np.asarray(home_share, dtype=float)
    offsets = np.asarray(offsets_min, dtype=np.int64)
    n_loads = load_per_kw.shape[1]
    # loads with identical per-kW curves (the same orientation and sky) are one profile
    _, profile_of_load = np.unique(load_per_kw.T, axis=0, return_inverse=True)
    profile_of_load = profile_of_load.reshape(-1)
    keys = np.stack([profile_of_load[home_load], offsets], axis=1)              # (n, 2)
    group_keys, home_group = np.unique(keys, axis=0, return_inverse=True)
    home_group = home_group.reshape(-1)
    first_load = np.array([np.flatnonzero(profile_of_load == p)[0] for p in group_keys[:, 0]])
    group_per_kw = np.stack([shift_minutes(load_per_kw[:, li], int(off))
                             for li, off in zip(first_load, group_keys[:, 1])], axis=1)
    share_matrix = np.zeros((len(group_keys), n_loads))                       # (G, n_loads)
    np.add.at(share_matrix, (home_group, home_load), share)
    return group_per_kw, home_group, group_per_kw @ share_matrix
