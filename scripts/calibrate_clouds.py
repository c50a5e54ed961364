"""Calibrate the 1-minute clear-sky-index cloud model to measured data; write data/cloud_model.json.

Measured inputs (not shipped; see ../shared/data/SOURCES.md):

* ``srrl_bms_20120517_1min.csv`` — NREL SRRL BMS, Golden CO, 17 May 2012, 1-minute GHI
  (a variable-cloud day): fixes the sun and shade levels of the clear-sky index, their
  spread and persistence, the switching time scale, and (by simulation) the edge smoothing
  that reproduces the share of 1-minute ramps larger than 10 % of clear sky.
* ``nsrdb_psm4_2023_30min_co.csv`` — NSRDB PSM v4, Colorado 2023, 30-minute: the July/August
  distribution of daily clearness, stored as a reference the shipped TMY3 days are checked
  against (tests/test_weather_clouds.py).

Clear-sky index kc = GHI / Ineichen clear-sky GHI (pvlib, the same as the package), used
where clear-sky GHI > 200 W/m². Sun minutes: kc >= 0.9; shade minutes: kc < 0.65
(the histogram's two modes; minutes in between are cloud edges).

Run:  python scripts/calibrate_clouds.py [--shared PATH] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pvlib

from gridhvac_env.constants import SITE_ALTITUDE_M, SITE_LATITUDE_DEG, SITE_LONGITUDE_DEG, SITE_TZ
from gridhvac_env.exogenous.weather import (
    CloudModelParams,
    clear_sky_index_1min,
    clear_sky_index_ramps,
    hourly_clear_sky_index,
)

REPO = Path(__file__).resolve().parents[1]
SUN_KC, SHADE_KC = 0.9, 0.65
RAMP_THRESHOLD = 0.1
N_SEEDS = 20


def srrl_clear_sky_index(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ghi, clear-sky ghi, kc) at the 1440 minute centres of the SRRL day."""
    data, _ = pvlib.iotools.read_tmy3(str(path), coerce_year=2012, map_variables=True)
    ghi = data["ghi"].to_numpy(float)
    if len(ghi) != 1440:
        raise SystemExit(f"{path}: expected 1440 minutes, got {len(ghi)}")
    ghi = np.where(ghi < -1000, np.nan, ghi)   # -9900 = missing
    # rows are stamped at the end of each minute: take the centre
    times = pd.date_range("2012-05-17 00:00:30", periods=1440, freq="1min", tz=SITE_TZ)
    site = pvlib.location.Location(SITE_LATITUDE_DEG, SITE_LONGITUDE_DEG, SITE_TZ, SITE_ALTITUDE_M)
    clear = site.get_clearsky(times, model="ineichen")["ghi"].to_numpy(float)
    kc = np.where(clear > 1.0, np.nan_to_num(ghi) / np.maximum(clear, 1.0), 1.0)
    return np.nan_to_num(ghi), clear, kc


def ramp_stats(kc: np.ndarray, clear: np.ndarray) -> dict[str, float]:
    """Share of |1-min ramps| > 0.1 and quantiles of |ramp| (sun well up)."""
    r = np.abs(clear_sky_index_ramps(kc, clear))
    q = np.percentile(r, [50, 75, 90, 95, 99])
    return {"fraction_ramps_gt_0p1": float((r > RAMP_THRESHOLD).mean()),
            **{f"abs_ramp_p{p}": float(v) for p, v in zip((50, 75, 90, 95, 99), q)}}


def fit_levels(kc: np.ndarray, clear: np.ndarray) -> dict[str, float]:
    """Sun/shade levels, spreads, AR(1) of the fluctuation and the switching time scale."""
    up = clear > 200.0
    k = kc[up]
    sun, shade = k >= SUN_KC, k < SHADE_KC
    kc_sun, kc_shade = float(k[sun].mean()), float(k[shade].mean())
    def ar1(mask: np.ndarray, level: float, robust: bool) -> float:
        # from the 1-minute changes inside a state: var(diff) = 2 sd^2 (1 - rho). In sun the
        # robust (median-based) s.d. of the changes: its rare big jumps are cloud edges, left to
        # the switching; under clouds the plain variance (broken cloud really is that rough)
        both = mask[1:] & mask[:-1]
        d = np.diff(k)[both]
        var_diff = (float(np.median(np.abs(d))) / 0.6745) ** 2 if robust else float(np.var(d))
        return float(np.clip(1.0 - var_diff / (2.0 * np.var(k[mask] - level)), 0.0, 0.99))
    # hysteresis state: enter sun at kc >= SUN_KC, shade at kc < SHADE_KC
    state = np.empty(len(k), bool)
    s = bool(k[0] >= SUN_KC)
    for i, v in enumerate(k):
        s = True if v >= SUN_KC else (False if v < SHADE_KC else s)
        state[i] = s
    p = float(state.mean())
    switches = int(np.sum(state[1:] != state[:-1]))
    tau = 2.0 * p * (1.0 - p) * len(k) / max(switches, 1)
    return {"kc_sun": kc_sun, "kc_sun_sd": float(k[sun].std()), "kc_shade": kc_shade,
            "kc_shade_sd": float(k[shade].std()), "noise_ar1_sun": ar1(sun, kc_sun, True),
            "noise_ar1_shade": ar1(shade, kc_shade, False),
            "switch_timescale_min": float(tau), "sun_share": p, "switches": switches}


def simulated_stats(params: CloudModelParams, hourly_kc: np.ndarray, clear: np.ndarray) -> dict[str, float]:
    """Mean ramp statistics and daily clearness over N_SEEDS generated days."""
    rows = []
    for seed in range(N_SEEDS):
        kc = clear_sky_index_1min(hourly_kc, np.random.default_rng(seed), params)[: len(clear)]
        st = ramp_stats(kc, clear)
        st["daily_clearness"] = float((kc * clear).sum() / clear.sum())
        rows.append(st)
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}


def nsrdb_daily_clearness(path: Path) -> dict[str, float]:
    """July/August 2023 daily clearness (Σ GHI / Σ clear-sky GHI, NSRDB's own clear sky)."""
    data, _ = pvlib.iotools.read_nsrdb_psm4(str(path))
    summer = data[data.index.month.isin([7, 8])]
    daily = summer.groupby(summer.index.date)[["ghi", "ghi_clear"]].sum()
    kd = (daily["ghi"] / daily["ghi_clear"]).to_numpy(float)
    q = np.percentile(kd, [10, 25, 50, 75, 90])
    return {"days": int(len(kd)), "mean": float(kd.mean()),
            **{f"p{p}": float(v) for p, v in zip((10, 25, 50, 75, 90), q)}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=REPO.parent / "shared" / "data",
                        help="folder with the measured files (default: ../shared/data)")
    parser.add_argument("--out", type=Path, default=REPO / "gridhvac_env" / "data" / "cloud_model.json")
    args = parser.parse_args()
    ghi, clear, kc = srrl_clear_sky_index(args.shared / "srrl_bms_20120517_1min.csv")
    levels = fit_levels(kc, clear)
    measured = ramp_stats(kc, clear)
    measured["daily_clearness"] = float(ghi.sum() / clear.sum())
    hourly_kc = hourly_clear_sky_index(ghi.reshape(24, 60).mean(axis=1), clear)  # hour mean W/m² = Wh/m²
    base = {k: levels[k] for k in ("kc_sun", "kc_sun_sd", "kc_shade", "kc_shade_sd",
                                   "noise_ar1_sun", "noise_ar1_shade")}
    # switching time scale and edge smoothing by simulation: match the ramp distribution
    best = None
    for tau in (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, levels["switch_timescale_min"]):
        for smoothing in (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0):
            params = CloudModelParams(**base, switch_timescale_min=tau, edge_smoothing=smoothing)
            sim = simulated_stats(params, hourly_kc, clear)
            err = (abs(sim["fraction_ramps_gt_0p1"] - measured["fraction_ramps_gt_0p1"]) / 0.05
                   + abs(sim["abs_ramp_p90"] - measured["abs_ramp_p90"]) / 0.05
                   + abs(sim["abs_ramp_p99"] - measured["abs_ramp_p99"]) / 0.2)
            if best is None or err < best[0]:
                best = (err, tau, smoothing, sim)
    _, tau, smoothing, sim = best
    base["switch_timescale_min"] = float(tau)
    out = {
        "about": ("Two-state (sun/shade) Markov clear-sky-index model, see gridhvac_env.exogenous.weather."
                  " Fitted by scripts/calibrate_clouds.py to NREL SRRL BMS 1-min GHI, Golden CO,"
                  " 2012-05-17 (DOI 10.5439/1052221); NSRDB PSM v4 2023 (lat 40.53, lon -108.54)"
                  " July/August daily clearness kept as a reference."),
        "params": {**base, "edge_smoothing": smoothing},
        "fit": {"hysteresis_switch_timescale_min": levels["switch_timescale_min"], "sun_share": levels["sun_share"], "switches": levels["switches"],
                "sun_kc_threshold": SUN_KC, "shade_kc_threshold": SHADE_KC, "seeds": N_SEEDS},
        "measured_srrl_20120517": measured,
        "simulated_srrl_hours": sim,
        "nsrdb_2023_jul_aug_daily_clearness": nsrdb_daily_clearness(args.shared / "nsrdb_psm4_2023_30min_co.csv"),
    }
    args.out.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
