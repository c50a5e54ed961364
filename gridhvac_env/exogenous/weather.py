"""Weather for Golden, CO: TMY3 July/August days at 1 minute, with variable-cloud irradiance.

Owns:

* the shipped NREL TMY3 extract (``data/tmy3_golden_summer.csv``, made by
  ``scripts/extract_tmy3_july.py`` from ``USA_CO_Golden-NREL.724666_TMY3.epw``, public domain);
* outdoor temperature and humidity at 1 minute (linear interpolation of the hourly values);
* 1-minute irradiance: pvlib solar position and Ineichen clear sky (pvlib's Linke turbidity
  climatology) for the site in :mod:`gridhvac_env.constants`, times a stochastic clear-sky
  index whose hourly means follow the TMY3 hour and whose minute-scale variability is a
  two-state (sun / cloud shade) Markov model calibrated by ``scripts/calibrate_clouds.py`` to
  the measured NREL SRRL 1-minute day (parameters in ``data/cloud_model.json``);
* readers for irradiance a user brings (NSRDB PSM CSV, NREL MIDC, TMY3-style CSV) through
  :mod:`pvlib.iotools`.

Arrays span ``STEPS_PER_DAY + pad_minutes`` minutes from local midnight (standard time,
UTC-7) so that a 30-minute forecast exists at the last minute of the day. Minute ``m`` is the
interval [m, m+1); solar geometry is taken at its centre.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
import pvlib

from gridhvac_env.constants import (
    HORIZON_STEPS,
    SITE_ALTITUDE_M,
    SITE_LATITUDE_DEG,
    SITE_LONGITUDE_DEG,
    SITE_TZ,
    STEPS_PER_DAY,
)
from gridhvac_env.days import DEFAULT_DAY, parse_day
from gridhvac_env.paths import package_data_dir

TMY3_FILE = "tmy3_golden_summer.csv"
CLOUD_MODEL_FILE = "cloud_model.json"
NOMINAL_YEAR = 2023
"""Calendar year used for solar geometry of the (multi-year) TMY3 days (the paper's year)."""
MIN_CLEAR_SKY_W_M2 = 20.0
"""Below this clear-sky GHI (W/m²) the clear-sky index is not defined (sunrise/sunset)."""


@dataclass(frozen=True)
class CloudModelParams:
    """Two-state clear-sky-index model (see :func:`clear_sky_index_1min`); from the JSON file."""

    kc_sun: float                 # mean clear-sky index while the sun is not shaded
    kc_sun_sd: float              # its minute-to-minute spread (stationary s.d.)
    kc_shade: float               # mean clear-sky index under a cloud
    kc_shade_sd: float
    noise_ar1_sun: float          # lag-1 autocorrelation of the fluctuation in sun
    noise_ar1_shade: float        # ... and under a cloud
    switch_timescale_min: float   # tau: P(sun->shade) = (1-p)/tau, P(shade->sun) = p/tau
    edge_smoothing: float         # fraction of the gap to a new level closed per minute (0..1]


@lru_cache(maxsize=1)
def load_cloud_model(path: str | None = None) -> CloudModelParams:
    """Cloud-model parameters from ``data/cloud_model.json`` (or `path`); ValueError naming the
    file if it is not JSON, lacks a parameter, or holds a value outside its range."""
    file = Path(path) if path else package_data_dir() / CLOUD_MODEL_FILE
    try:
        raw = json.loads(file.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{file}: not a readable cloud-model JSON file ({exc})") from None
    names = [f.name for f in fields(CloudModelParams)]
    params = raw.get("params") if isinstance(raw, dict) else None
    if not isinstance(params, dict):
        raise ValueError(f"{file}: expected an object with a 'params' object of {names}")
    missing = [n for n in names if n not in params]
    unknown = sorted(set(params) - set(names))
    if missing or unknown:
        raise ValueError(f"{file}: params missing {missing}, unknown {unknown}")
    values: dict[str, float] = {}
    for name in names:
        v = params[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ValueError(f"{file}: params.{name} must be a finite number, got {v!r}")
        values[name] = float(v)
    out = CloudModelParams(**values)
    ranges = {"kc_sun": out.kc_sun > 0, "kc_shade": out.kc_shade > 0,
              "kc_sun_sd": out.kc_sun_sd >= 0, "kc_shade_sd": out.kc_shade_sd >= 0,
              "noise_ar1_sun": 0 <= out.noise_ar1_sun < 1, "noise_ar1_shade": 0 <= out.noise_ar1_shade < 1,
              "switch_timescale_min": out.switch_timescale_min >= 1,
              "edge_smoothing": 0 < out.edge_smoothing <= 1}
    bad = [n for n, ok in ranges.items() if not ok]
    if bad:
        raise ValueError(f"{file}: params out of range: {', '.join(f'{n}={values[n]}' for n in bad)} "
                         "(kc > 0, sd >= 0, 0 <= ar1 < 1, switch_timescale_min >= 1, 0 < edge_smoothing <= 1)")
    return out


TMY3_COLUMNS: tuple[str, ...] = ("month", "day", "hour", "temp_air_c", "relative_humidity_pct",
                                 "wind_speed_m_s", "ghi_w_m2")
"""Columns of the shipped TMY3 extract this module reads (all finite)."""


def _tmy3_calendar() -> np.ndarray:
    """(month, day, hour) of every row the extract must hold: 30 Jun hour 1 .. 1 Sep hour 24."""
    days = [(6, 30)] + [(m, d) for m in (7, 8) for d in range(1, 32)] + [(9, 1)]
    return np.array([(m, d, h) for m, d in days for h in range(1, 25)])


@lru_cache(maxsize=1)
def load_tmy3_summer() -> pd.DataFrame:
    """The shipped hourly TMY3 rows (30 Jun .. 1 Sep) with columns month, day, hour, ...

    Row ``k`` is the value at the end of hour ``k + 1`` counted from 30 June 00:00 (LST);
    irradiance columns are hour totals (Wh/m²) over the hour ending there. ValueError naming
    the file if a column is missing, a value is not finite, or an hour is missing.
    """
    path = package_data_dir() / TMY3_FILE
    try:
        table = pd.read_csv(path, comment="#")
    except (UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise ValueError(f"{path}: not a readable CSV ({exc})") from None
    missing = [c for c in TMY3_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}")
    values = table[list(TMY3_COLUMNS)].apply(pd.to_numeric, errors="coerce").to_numpy(float)
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(f"{path}: non-numeric or non-finite {TMY3_COLUMNS[col]} in data row "
                         f"{row + 1} ({int(bad.sum())} such values)")
    want = _tmy3_calendar()
    have = values[:, :3].astype(int)
    n = min(len(have), len(want))
    wrong = np.flatnonzero((have[:n] != want[:n]).any(axis=1))
    if wrong.size:
        i = int(wrong[0])
        raise ValueError(f"{path}: data row {i + 1} is (month, day, hour) {tuple(have[i])}, expected "
                         f"{tuple(want[i])} (hourly rows from 30 Jun hour 1 to 1 Sep hour 24)")
    if len(have) != len(want):
        last = f"ends at {tuple(have[-1])}" if len(have) else "is empty"
        raise ValueError(f"{path}: {len(have)} hourly rows, expected {len(want)} from 30 Jun hour 1 "
                         f"to 1 Sep hour 24; the file {last} (cut or corrupt: reinstall the package)")
    return table


def _day_offset_hours(day: str) -> int:
    """Hours from 30 June 00:00 to the start of `day`."""
    month, dom = parse_day(day)
    return 24 * (1 + (dom - 1) + (31 if month == 8 else 0))


@dataclass(frozen=True)
class DayWeather:
    """One day of weather at 1-minute resolution (arrays (n_minutes,))."""

    day: str
    times: pd.DatetimeIndex          # centres of the minutes, tz SITE_TZ
    t_out_c: np.ndarray              # outdoor dry-bulb temperature (°C)
    relative_humidity_pct: np.ndarray
    wind_speed_m_s: np.ndarray
    ghi_w_m2: np.ndarray             # global horizontal irradiance with clouds
    dni_w_m2: np.ndarray             # direct normal (Erbs decomposition of ghi)
    dhi_w_m2: np.ndarray             # diffuse horizontal
    ghi_clear_w_m2: np.ndarray       # Ineichen clear-sky GHI
    clear_sky_index: np.ndarray      # ghi / ghi_clear (1 at night)
    solar_zenith_deg: np.ndarray
    solar_azimuth_deg: np.ndarray
    hourly_clear_sky_index: np.ndarray  # (n_hours,) TMY3 hour GHI / clear-sky hour GHI

    @property
    def n_minutes(self) -> int:
        """Number of minutes covered (STEPS_PER_DAY + pad)."""
        return len(self.t_out_c)


def minute_times(day: str, n_minutes: int) -> pd.DatetimeIndex:
    """Centres of the minutes of `day` (local standard time, tz ``SITE_TZ``)."""
    month, dom = parse_day(day)
    start = pd.Timestamp(year=NOMINAL_YEAR, month=month, day=dom, tz=SITE_TZ) + pd.Timedelta(seconds=30)
    return pd.date_range(start, periods=n_minutes, freq="1min")


def outdoor_temperature_c(day: str = DEFAULT_DAY, n_minutes: int = STEPS_PER_DAY + HORIZON_STEPS) -> np.ndarray:
    """Outdoor temperature (°C) at 1 minute for `day`, linear between the TMY3 hourly values."""
    return _interp_hourly(load_tmy3_summer()["temp_air_c"].to_numpy(float), day, n_minutes)


def _interp_hourly(values: np.ndarray, day: str, n_minutes: int) -> np.ndarray:
    t_hours_end_min = 60.0 * (np.arange(len(values)) + 1)          # value k at end of hour k+1
    minute = 60.0 * _day_offset_hours(day) + np.arange(n_minutes) + 0.5
    return np.interp(minute, t_hours_end_min, values)


@lru_cache(maxsize=64)
def _clear_sky(day: str, n_minutes: int) -> tuple[pd.DatetimeIndex, np.ndarray, np.ndarray, np.ndarray]:
    times = minute_times(day, n_minutes)
    site = pvlib.location.Location(SITE_LATITUDE_DEG, SITE_LONGITUDE_DEG, SITE_TZ, SITE_ALTITUDE_M)
    cs = site.get_clearsky(times, model="ineichen")
    sp = site.get_solarposition(times)
    return (times, cs["ghi"].to_numpy(float), sp["apparent_zenith"].to_numpy(float),
            sp["azimuth"].to_numpy(float))


def hourly_clear_sky_index(hour_ghi_wh_m2: np.ndarray, ghi_clear_1min: np.ndarray) -> np.ndarray:
    """Clear-sky index of each hour: measured hour GHI / mean clear-sky GHI over that hour.

    Hours whose clear sky is below ``MIN_CLEAR_SKY_W_M2`` take the mean index of the sunny
    hours (the index is meaningless there). Clipped to [0, 1.3].
    """
    n_hours = len(ghi_clear_1min) // 60
    clear_hour = ghi_clear_1min[: 60 * n_hours].reshape(n_hours, 60).mean(axis=1)
    meas = np.asarray(hour_ghi_wh_m2, float)[:n_hours]
    sunny = clear_hour >= 4 * MIN_CLEAR_SKY_W_M2
    kc = np.full(n_hours, 1.0)
    kc[sunny] = meas[sunny] / clear_hour[sunny]
    fill = kc[sunny].mean() if sunny.any() else 1.0
    kc[~sunny] = fill
    return np.clip(kc, 0.0, 1.3)


def clear_sky_index_1min(
    hourly_kc: np.ndarray,
    rng: np.random.Generator,
    params: CloudModelParams | None = None,
) -> np.ndarray:
    """1-minute clear-sky index whose hourly means follow `hourly_kc` (n_hours,) -> (60 n_hours,).

    Model: a two-state Markov chain (sun / shade). In each hour the share of sun ``p`` is
    set so that ``p kc_sun + (1 - p) kc_shade`` equals the hour's index (an hour darker than
    ``kc_shade`` is all shade at its own level); the chain switches sun->shade with probability (1-p)/tau and shade->sun with p/tau
    (stationary share p, mean cycle set by tau). Each state adds an AR(1) fluctuation, and a
    first-order filter (``edge_smoothing``) spreads a cloud edge over a few minutes.
    """
    pr = params or load_cloud_model()
    n = 60 * len(hourly_kc)
    target = np.repeat(np.asarray(hourly_kc, dtype=np.float64), 60)
    # overcast hours darker than a typical cloud (or brighter than clear sun) move that level
    shade_level = np.minimum(pr.kc_shade, target)
    shade_sd = pr.kc_shade_sd * shade_level / pr.kc_shade
    sun_level = np.maximum(pr.kc_sun, target)
    p_sun = np.clip((target - shade_level) / (sun_level - shade_level), 0.0, 1.0)
    u_switch = rng.random(n)
    z_sun = rng.standard_normal(n)
    z_shade = rng.standard_normal(n)
    innov_sun = np.sqrt(1.0 - pr.noise_ar1_sun**2)
    innov_shade = np.sqrt(1.0 - pr.noise_ar1_shade**2)
    kc = np.empty(n)
    sun = rng.random() < p_sun[0]
    e_sun = e_shade = 0.0
    level = pr.kc_sun if sun else pr.kc_shade
    tau = pr.switch_timescale_min
    for t in range(n):  # one scalar recursion per minute (1,470 steps a day)
        p = p_sun[t]
        if sun:
            sun = not (u_switch[t] < (1.0 - p) / tau or p == 0.0)
        else:
            sun = u_switch[t] < p / tau or p == 1.0
        e_sun = pr.noise_ar1_sun * e_sun + innov_sun * z_sun[t]
        e_shade = pr.noise_ar1_shade * e_shade + innov_shade * z_shade[t]
        goal = sun_level[t] + pr.kc_sun_sd * e_sun if sun else shade_level[t] + shade_sd[t] * e_shade
        level += pr.edge_smoothing * (goal - level)
        kc[t] = level
    return np.clip(kc, 0.0, 1.5)


def day_weather(
    day: str = DEFAULT_DAY,
    *,
    seed: int = 0,
    pad_minutes: int = HORIZON_STEPS,
    clouds: bool = True,
) -> DayWeather:
    """Weather of TMY3 `day` at 1 minute: STEPS_PER_DAY + `pad_minutes` minutes from midnight.

    ``clouds=False`` gives the smooth TMY3-hour-scaled irradiance (no minute variability).
    Same `day` and `seed` give the same numbers bit for bit.
    """
    if pad_minutes < 0 or pad_minutes > 24 * 60:
        raise ValueError(f"pad_minutes must be in [0, 1440], got {pad_minutes}")
    n_minutes = STEPS_PER_DAY + pad_minutes
    n_hours = -(-n_minutes // 60)
    tmy = load_tmy3_summer()
    start_h = _day_offset_hours(day)
    times, ghi_clear, zenith, azimuth = _clear_sky(day, 60 * n_hours)
    ghi_clear, zenith, azimuth = ghi_clear.copy(), zenith.copy(), azimuth.copy()  # cache stays intact
    hour_ghi = tmy["ghi_w_m2"].to_numpy(float)[start_h:start_h + n_hours]
    kc_hour = hourly_clear_sky_index(hour_ghi, ghi_clear)
    if clouds:
        rng = np.random.default_rng(np.random.SeedSequence([seed, *parse_day(day)]))
        kc = clear_sky_index_1min(kc_hour, rng)
    else:
        kc = np.repeat(kc_hour, 60)
    ghi = ghi_clear * kc
    doy = times.day_of_year.to_numpy()
    erbs = pvlib.irradiance.erbs(ghi, zenith, doy)
    dni = np.nan_to_num(np.asarray(erbs["dni"], float))
    dhi = np.nan_to_num(np.asarray(erbs["dhi"], float))
    kc_out = np.where(ghi_clear >= MIN_CLEAR_SKY_W_M2, kc, 1.0)
    sl = slice(0, n_minutes)
    return DayWeather(
        day=day,
        times=times[sl],
        t_out_c=_interp_hourly(tmy["temp_air_c"].to_numpy(float), day, n_minutes),
        relative_humidity_pct=_interp_hourly(tmy["relative_humidity_pct"].to_numpy(float), day, n_minutes),
        wind_speed_m_s=_interp_hourly(tmy["wind_speed_m_s"].to_numpy(float), day, n_minutes),
        ghi_w_m2=ghi[sl],
        dni_w_m2=dni[sl],
        dhi_w_m2=dhi[sl],
        ghi_clear_w_m2=ghi_clear[sl],
        clear_sky_index=kc_out[sl],
        solar_zenith_deg=zenith[sl],
        solar_azimuth_deg=azimuth[sl],
        hourly_clear_sky_index=kc_hour,
    )


def block_mean_weather(weather: DayWeather, block_minutes: int, mode: str) -> DayWeather:
    """`weather` at a coarser irradiance resolution (the paper's 5-minute NSRDB data).

    The clear-sky index (GHI / clear-sky GHI, over the minutes whose clear sky is > 0) is
    averaged over blocks of `block_minutes` from midnight, then either held over each block
    (``mode="hold"``) or linearly interpolated between block centres (``"linear"``, the end
    blocks held); GHI = clear-sky GHI × that index, DNI and DHI by the Erbs decomposition
    again. Temperature, wind and geometry are unchanged. Every use of the day's irradiance
    (PV and the homes' solar gains) sees the coarser series.
    """
    if isinstance(block_minutes, bool) or not isinstance(block_minutes, int) or block_minutes < 1:
        raise ValueError(f"block_minutes must be an int >= 1, got {block_minutes!r}")
    if mode not in ("hold", "linear"):
        raise ValueError(f"mode must be 'hold' or 'linear', got {mode!r}")
    n = weather.n_minutes
    n_blocks = -(-n // block_minutes)
    clear = weather.ghi_clear_w_m2
    lit = clear > 0.0
    kc = np.zeros(n_blocks * block_minutes)
    kc[:n] = np.where(lit, weather.ghi_w_m2 / np.where(lit, clear, 1.0), 0.0)
    count = np.zeros(n_blocks * block_minutes)
    count[:n] = lit
    sums = kc.reshape(n_blocks, block_minutes).sum(axis=1)
    counts = count.reshape(n_blocks, block_minutes).sum(axis=1)
    block_kc = np.where(counts > 0, sums / np.maximum(counts, 1.0), 1.0)      # (n_blocks,)
    if mode == "hold":
        kc_new = np.repeat(block_kc, block_minutes)[:n]
    else:
        centres = block_minutes * np.arange(n_blocks) + (block_minutes - 1) / 2.0
        kc_new = np.interp(np.arange(n, dtype=np.float64), centres, block_kc)
    ghi = clear * kc_new
    erbs = pvlib.irradiance.erbs(ghi, weather.solar_zenith_deg, weather.times.day_of_year.to_numpy())
    return DayWeather(
        day=weather.day, times=weather.times, t_out_c=weather.t_out_c,
        relative_humidity_pct=weather.relative_humidity_pct, wind_speed_m_s=weather.wind_speed_m_s,
        ghi_w_m2=ghi, dni_w_m2=np.nan_to_num(np.asarray(erbs["dni"], float)),
        dhi_w_m2=np.nan_to_num(np.asarray(erbs["dhi"], float)), ghi_clear_w_m2=clear,
        clear_sky_index=np.where(clear >= MIN_CLEAR_SKY_W_M2, kc_new, 1.0),
        solar_zenith_deg=weather.solar_zenith_deg, solar_azimuth_deg=weather.solar_azimuth_deg,
        hourly_clear_sky_index=weather.hourly_clear_sky_index,
    )


def day_weather_from_measured(
    ghi_w_m2: np.ndarray,
    day: str = DEFAULT_DAY,
    *,
    t_out_c: np.ndarray | None = None,
) -> DayWeather:
    """DayWeather for `day` driven by measured 1-minute GHI (W/m², one value per minute from
    local midnight, e.g. from :func:`measured_to_minutes`) instead of the cloud model.

    Outdoor temperature defaults to the TMY3 day's; the solar geometry is the site's.
    """
    ghi = np.asarray(ghi_w_m2, dtype=np.float64)
    if ghi.ndim != 1 or len(ghi) < STEPS_PER_DAY or not np.all(np.isfinite(ghi)):
        raise ValueError(f"ghi_w_m2 must be a finite 1-D array of at least {STEPS_PER_DAY} minutes")
    ghi = np.clip(ghi, 0.0, None)
    n_minutes = len(ghi)
    base = day_weather(day, pad_minutes=n_minutes - STEPS_PER_DAY, clouds=False)
    if t_out_c is not None:
        t_out = np.asarray(t_out_c, dtype=np.float64)
        if t_out.shape != ghi.shape:
            raise ValueError("t_out_c must have the same shape as ghi_w_m2")
    else:
        t_out = base.t_out_c
    erbs = pvlib.irradiance.erbs(ghi, base.solar_zenith_deg, base.times.day_of_year.to_numpy())
    clear = base.ghi_clear_w_m2
    return DayWeather(
        day=day, times=base.times, t_out_c=t_out,
        relative_humidity_pct=base.relative_humidity_pct, wind_speed_m_s=base.wind_speed_m_s,
        ghi_w_m2=ghi, dni_w_m2=np.nan_to_num(np.asarray(erbs["dni"], float)),
        dhi_w_m2=np.nan_to_num(np.asarray(erbs["dhi"], float)), ghi_clear_w_m2=clear,
        clear_sky_index=np.where(clear >= MIN_CLEAR_SKY_W_M2, ghi / np.maximum(clear, 1e-9), 1.0),
        solar_zenith_deg=base.solar_zenith_deg, solar_azimuth_deg=base.solar_azimuth_deg,
        hourly_clear_sky_index=base.hourly_clear_sky_index,
    )


def daily_clearness(ghi_w_m2: np.ndarray, ghi_clear_w_m2: np.ndarray) -> float:
    """Daily clearness: Σ GHI / Σ clear-sky GHI over the day (dimensionless)."""
    total = float(np.sum(ghi_clear_w_m2))
    if total <= 0:
        raise ValueError("clear-sky GHI sums to zero: no daylight in the series")
    return float(np.sum(ghi_w_m2)) / total


def clear_sky_index_ramps(kc: np.ndarray, ghi_clear_w_m2: np.ndarray) -> np.ndarray:
    """1-minute ramps of the clear-sky index where the sun is well up (clear sky > 200 W/m²).

    A ramp of 0.1 is a GHI step of 10 % of clear sky.
    """
    day = (ghi_clear_w_m2[1:] > 200.0) & (ghi_clear_w_m2[:-1] > 200.0)
    return np.diff(kc)[day]


# --- readers for measured data a user brings (through pvlib.iotools) ---------------------

def read_nsrdb_psm(path: str | Path) -> tuple[pd.DataFrame, dict]:
    """NSRDB PSM (v3/v4) CSV -> (data with pvlib column names ghi, dni, dhi, temp_air, ..., metadata)."""
    return pvlib.iotools.read_nsrdb_psm4(str(path))


def read_midc(path: str | Path) -> pd.DataFrame:
    """NREL MIDC raw/CSV file -> data frame (pvlib.iotools.read_midc, variables mapped)."""
    return pvlib.iotools.read_midc(str(path))


def read_tmy3_style(path: str | Path, year: int | None = None) -> tuple[pd.DataFrame, dict]:
    """TMY3-layout CSV (e.g. the SRRL BMS 1-minute export) -> (data, metadata) via pvlib."""
    return pvlib.iotools.read_tmy3(str(path), coerce_year=year, map_variables=True)


def measured_to_minutes(series: pd.Series, day_start: pd.Timestamp, n_minutes: int) -> np.ndarray:
    """Resample a measured, tz-aware series (any step <= 1 h) to the centres of `n_minutes`
    minutes from `day_start` by linear interpolation in time; ValueError if it does not cover them."""
    if series.index.tz is None:
        raise ValueError("measured series needs a tz-aware DatetimeIndex")
    target = day_start + pd.to_timedelta(np.arange(n_minutes) + 0.5, unit="min")
    src = series.index.as_unit("ns").asi8.astype(float)
    dst = target.as_unit("ns").asi8.astype(float)
    if dst[0] < src[0] - 3.6e12 or dst[-1] > src[-1] + 3.6e12:
        raise ValueError("measured series does not cover the requested minutes")
    return np.interp(dst, src, series.to_numpy(float))
