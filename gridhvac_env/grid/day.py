"""A simulated day of the modified feeder with simple documented profiles (feeder area).

Used by ``gridhvac feeder day``, ``gridhvac bench feeder`` and the feeder tests; no homes model is
involved. Profiles (1-minute, `STEPS_PER_DAY` steps):

- residential load: a smooth summer-day shape (two cosine harmonics: night trough, afternoon/evening
  peak at about 17:30 from air-conditioning), scaled so its peak equals each load's
  ``max_load_kw`` (IEEE 34: Table IV);
- PV: a pvlib clear-sky day (Ineichen model at the project site, `constants.SITE_*`) turned into power
  by pvlib's PVWatts DC model for a horizontal array at 25 °C cell temperature, scaled to each PV
  system's rating (kW at 1000 W/m²).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gridhvac_env.constants import (
    SITE_ALTITUDE_M,
    SITE_LATITUDE_DEG,
    SITE_LONGITUDE_DEG,
    SITE_TZ,
    STEP_MINUTES,
    STEPS_PER_DAY,
)
from gridhvac_env.grid.feeder import INJECTION_LIMIT_FACTOR, Feeder
from gridhvac_env.metrics import episode_metrics

DEFAULT_DAY = "2023-07-15"
PV_TEMP_COEFF_PER_C = -0.004      # PVWatts power temperature coefficient (1/°C)


def residential_shape(minutes: np.ndarray) -> np.ndarray:
    """Smooth daily residential load shape in [0, 1] (peak 1) at minutes since midnight."""
    h = np.asarray(minutes, dtype=np.float64) / 60.0
    raw = 0.6 + 0.3 * np.cos(2 * np.pi * (h - 17.5) / 24.0) + 0.1 * np.cos(4 * np.pi * (h - 19.0) / 24.0)
    grid = np.arange(0, 24 * 60) / 60.0
    peak = (0.6 + 0.3 * np.cos(2 * np.pi * (grid - 17.5) / 24.0) + 0.1 * np.cos(4 * np.pi * (grid - 19.0) / 24.0)).max()
    return raw / peak


def clear_sky_pv_per_kw(day: str = DEFAULT_DAY, steps: int = STEPS_PER_DAY) -> np.ndarray:
    """(steps,) PV output per kW of rating (kW/kW) on a pvlib clear-sky `day` at the site."""
    import pvlib

    times = pd.date_range(f"{day} 00:00", periods=steps, freq=f"{STEP_MINUTES}min", tz=SITE_TZ)
    site = pvlib.location.Location(SITE_LATITUDE_DEG, SITE_LONGITUDE_DEG, SITE_TZ, SITE_ALTITUDE_M)
    ghi = site.get_clearsky(times, model="ineichen")["ghi"].to_numpy()
    return np.asarray(pvlib.pvsystem.pvwatts_dc(ghi, 25.0, 1.0, PV_TEMP_COEFF_PER_C), dtype=np.float64)


@dataclass(frozen=True)
class DayProfiles:
    residential_kw: np.ndarray   # (T, n_loads) kW per residential load
    pv_kw: np.ndarray            # (T, n_pv) kW per PV system


def day_profiles(feeder: Feeder, day: str = DEFAULT_DAY, steps: int = STEPS_PER_DAY,
                 pv_scale: float = 1.0) -> DayProfiles:
    """The smooth load + clear-sky PV profiles of `feeder`'s residential loads and PV systems."""
    if not 1 <= steps <= STEPS_PER_DAY:
        raise ValueError(f"steps must be in 1..{STEPS_PER_DAY}, got {steps}")
    if not (np.isfinite(pv_scale) and pv_scale >= 0):
        raise ValueError(f"pv_scale must be a finite number >= 0, got {pv_scale}")
    minutes = np.arange(steps) * STEP_MINUTES
    t = feeder.tables
    res = residential_shape(minutes)[:, None] * t.max_load_kw[None, :]
    pv = clear_sky_pv_per_kw(day, steps)[:, None] * t.pv_kw_rated[None, :] * pv_scale
    if (pv > INJECTION_LIMIT_FACTOR * t.pv_kw_rated[None, :]).any():
        raise ValueError(f"pv_scale {pv_scale:g} puts PV above {INJECTION_LIMIT_FACTOR:g} x its rating "
                         "(not a physical injection)")
    return DayProfiles(residential_kw=res, pv_kw=pv)


@dataclass
class DayRecord:
    voltages_pu: np.ndarray      # (T, n_nodes)
    taps: np.ndarray             # (T, n_regs)
    initial_taps: np.ndarray     # (n_regs,)
    substation_kw: np.ndarray    # (T,)
    losses_kw: np.ndarray        # (T,)
    wall_s: float


def run_day(feeder: Feeder, profiles: DayProfiles, progress: bool = False) -> DayRecord:
    """Reset `feeder` on the first step's injections and step it through `profiles`."""
    steps = profiles.residential_kw.shape[0]
    feeder.reset(profiles.residential_kw[0], profiles.pv_kw[0])
    initial = feeder.tap_positions()
    v = np.empty((steps, len(feeder.node_names)))
    taps = np.empty((steps, len(feeder.regulator_names)), dtype=np.int64)
    p_kw, loss = np.empty(steps), np.empty(steps)
    rows = range(steps)
    if progress:
        from tqdm import tqdm

        rows = tqdm(rows, desc="feeder day", unit="step", leave=False)
    t0 = time.perf_counter()
    for k in rows:
        feeder.step(profiles.residential_kw[k], profiles.pv_kw[k])
        v[k] = feeder.voltages_pu()
        taps[k] = feeder.tap_positions()
        p_kw[k] = feeder.substation_power()[0]
        loss[k] = feeder.losses_kw()
    return DayRecord(v, taps, initial, p_kw, loss, time.perf_counter() - t0)


def day_metrics(feeder: Feeder, profiles: DayProfiles, record: DayRecord) -> dict:
    """`episode_metrics` of a recorded day (no homes: comfort and HVAC energy are null)."""
    return episode_metrics(
        voltages_pu=record.voltages_pu, node_bus_index=feeder.node_bus_index, bus_names=feeder.bus_names,
        customer_node_mask=feeder.customer_node_mask, tap_positions=record.taps,
        regulator_names=feeder.regulator_names, residential_kw=profiles.residential_kw,
        pv_kw=profiles.pv_kw, pv_load_index=feeder.tables.pv_load_index,
        load_names=feeder.tables.load_names, initial_taps=record.initial_taps)


def plot_day(feeder: Feeder, record: DayRecord, path: str) -> None:
    """PNG: customer-node voltages with the ANSI limits, and regulator taps, over the day."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gridhvac_env.constants import ANSI_HIGH_PU, ANSI_LOW_PU

    hours = np.arange(record.voltages_pu.shape[0]) * STEP_MINUTES / 60.0
    fig, (ax_v, ax_t) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    ax_v.plot(hours, record.voltages_pu[:, feeder.customer_node_mask], lw=0.6, alpha=0.6)
    for lim in (ANSI_LOW_PU, ANSI_HIGH_PU):
        ax_v.axhline(lim, color="red", lw=1.2)
    ax_v.set_ylabel("node voltage (p.u.)")
    ax_v.set_title(f"Modified {feeder.spec.title} feeder, smooth load + clear-sky PV")
    for j, name in enumerate(feeder.regulator_names):
        ax_t.step(hours, record.taps[:, j], where="post", label=name)
    ax_t.set_ylabel("tap position")
    ax_t.set_xlabel("hour of day")
    ax_t.legend(ncol=min(len(feeder.regulator_names), 7), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
