"""The env's weather for one day, handed to OCHRE (Golden, CO; NREL TMY3 724666).

OCHRE reads weather from a file. :func:`write_weather_file` writes the same 1-minute day that
the ETP homes see (:func:`gridhvac_env.exogenous.weather.day_weather`: TMY3 temperature, humidity and wind,
generated 1-minute cloud irradiance, Erbs DNI/DHI) in OCHRE's own weather-file layout, plus:

* pressure: the TMY3 hourly station pressure, interpolated like the temperature;
* sky temperature (OCHRE's long-wave exchange of roofs and walls): from the TMY3 dew point and
  opaque sky cover by the Clark & Allen sky emissivity that EnergyPlus uses when a weather file
  has no infrared, ``eps = (0.787 + 0.764 ln(T_dp / 273)) (1 + 0.0224 N - 0.0035 N² + 0.00028 N³)``
  and ``T_sky = eps^0.25 T_db`` (kelvin, N in tenths);
* water-mains and ground temperatures (water heater, foundation): OCHRE needs a year of weather
  to derive them, so :func:`mains_and_ground_c` takes them from OCHRE's own correlations on the
  Denver Intl. AP TMY3 file that ships with OCHRE (annual statistics; 25 km from Golden).
"""

from __future__ import annotations

import datetime as dt
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from gridhvac_env.constants import SITE_LATITUDE_DEG, SITE_LONGITUDE_DEG
from gridhvac_env.days import parse_day
from gridhvac_env.exogenous.weather import NOMINAL_YEAR, DayWeather, _interp_hourly, load_tmy3_summer
from gridhvac_env.ochre._compat import require_ochre

SITE_UTC_OFFSET_H = -7
"""Local standard time of the TMY3 file (the env's SITE_TZ, Etc/GMT+7)."""
OCHRE_ANNUAL_EPW = "USA_CO_Denver.Intl.AP.725650_TMY3.epw"
"""The year of weather shipped with OCHRE that the mains and ground temperatures come from."""


def day_start(day: str) -> dt.datetime:
    """Local-standard-time midnight starting `day` (naive, as OCHRE's clock)."""
    month, dom = parse_day(day)
    return dt.datetime(NOMINAL_YEAR, month, dom)


def sky_temperature_c(t_db_c: np.ndarray, t_dew_c: np.ndarray, opaque_cover_tenths: np.ndarray) -> np.ndarray:
    """Sky temperature (°C) from dry bulb, dew point (°C) and opaque sky cover (tenths), Clark & Allen."""
    n = np.asarray(opaque_cover_tenths, dtype=np.float64)
    eps = ((0.787 + 0.764 * np.log((np.asarray(t_dew_c) + 273.15) / 273.0))
           * (1.0 + 0.0224 * n - 0.0035 * n**2 + 0.00028 * n**3))
    return np.clip(eps, 0.0, 1.0) ** 0.25 * (np.asarray(t_db_c) + 273.15) - 273.15


def weather_frame(wx: DayWeather) -> pd.DataFrame:
    """OCHRE weather columns (pvlib names; RH as a fraction, pressure in kPa) at the minute starts of `wx`."""
    tmy = load_tmy3_summer()
    n = wx.n_minutes
    interp = {c: _interp_hourly(tmy[c].to_numpy(float), wx.day, n)
              for c in ("temp_dew_c", "pressure_pa", "opaque_sky_cover_tenths")}
    index = pd.date_range(day_start(wx.day), periods=n, freq="1min", name="Time")
    return pd.DataFrame({
        "temp_air": wx.t_out_c,
        "relative_humidity": wx.relative_humidity_pct / 100.0,
        "pressure": interp["pressure_pa"] / 1000.0,
        "ghi": wx.ghi_w_m2, "dni": wx.dni_w_m2, "dhi": wx.dhi_w_m2,
        "wind_speed": wx.wind_speed_m_s,
        "sky_temperature": sky_temperature_c(wx.t_out_c, interp["temp_dew_c"], interp["opaque_sky_cover_tenths"]),
    }, index=index)


def write_weather_file(wx: DayWeather, path: str | Path) -> Path:
    """Write `wx` as an OCHRE weather CSV at `path` and return the path."""
    path = Path(path)
    weather_frame(wx).to_csv(path)
    return path


def weather_metadata() -> dict:
    """OCHRE's ``weather_metadata`` for the env's site (SRRL, Golden) in local standard time."""
    return {"latitude": SITE_LATITUDE_DEG, "longitude": SITE_LONGITUDE_DEG, "timezone": SITE_UTC_OFFSET_H}


@lru_cache(maxsize=64)
def mains_and_ground_c(day: str) -> tuple[float, float]:
    """(water mains, ground) temperature (°C) of `day`: OCHRE's correlations on its shipped TMY3 year."""
    require_ochre()
    from ochre.utils.schedule import import_weather  # noqa: PLC0415 - optional extra

    df, _ = import_weather(weather_file=OCHRE_ANNUAL_EPW, start_time=day_start(day))
    start = pd.Timestamp(day_start(day))
    sel = df.loc[(df.index.tz_localize(None) >= start) & (df.index.tz_localize(None) < start + pd.Timedelta(days=1))]
    return float(sel["Mains Temperature (C)"].mean()), float(sel["Ground Temperature (C)"].mean())
