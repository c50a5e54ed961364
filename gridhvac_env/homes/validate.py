"""The ETP homes checked against OCHRE: same thermostat schedule, same weather, same days.

For each OCHRE home (:mod:`gridhvac_env.ochre`):

1. **Data**: OCHRE runs the fit days and the test days under the paper's random thermostat
   schedules (:func:`~gridhvac_env.homes.thermostat.random_setpoint_schedule`: setpoint 22-28 °C,
   deadband 1-3 °C, held 2-4 h), the deadband thermostat and the 5-minute compressor lockout
   (:func:`run_deadband`, the same code for both models), on the env's Golden TMY3 weather.
2. **Fit**: the nearest ETP parameters (``UA``, ``C_a``, ``C_m``, ``H_m``, solar aperture,
   cooling capacity, plus each fit day's initial mass temperature) by least squares on OCHRE's
   indoor air trajectory of the fit days, the ETP driven open loop by OCHRE's own AC on/off
   sequence, outdoor temperature, irradiance and internal gains. The electric side is separate:
   OCHRE's rated blower W, and the compressor W at the rated point by linear least squares of
   OCHRE's on-minute power on the ETP's outdoor-temperature curve; the ETP's ``ac_cop`` is then
   the fitted (effective, air-node) capacity over that compressor power. The start (the prior)
   is the archetype nearest in volume, scaled to the OCHRE home's conditioned volume, with
   OCHRE's rated AC.
3. **Validate** on the test days: both models in closed loop under the same schedule, from the
   same indoor temperature (each warmed up on the day first), the ETP fed OCHRE's internal gains.

Numbers (per home): ``t_air_mae_c`` = mean over the test minutes of |T_etp - T_ochre| (°C, closed
loop, so cycling out of phase counts); ``hvac_energy_ratio`` = ETP / OCHRE AC electric energy;
``cycles_per_h_*`` = off-to-on switches per hour; ``fit`` = RMSE / MAE of the open-loop fit on
the fit days and, with the fitted parameters, on the test days (°C).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields

import numpy as np
from tqdm.auto import tqdm

from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.days import DEFAULT_DAY, HOME_FIT_DAYS as FIT_DAYS, HOME_TEST_DAYS as TEST_DAYS, parse_day  # noqa: F401
from gridhvac_env.homes import HomeParams, HomeThermalModel, archetype_params, capacity_multiplier, eir_multiplier, load_archetypes
from gridhvac_env.homes.thermostat import CompressorLockout, deadband_request, random_setpoint_schedule
from gridhvac_env.seeding import Stream, stream_rng

FIT_FIELDS: tuple[str, ...] = ("ua_w_k", "air_capacitance_j_k", "mass_capacitance_j_k",
                               "air_mass_conductance_w_k", "solar_aperture_m2", "ac_capacity_w")
"""ETP parameters fitted (as log-factors on the prior); the AC electric side is fitted linearly."""
LOG_FACTOR_BOUND = 4.6
"""Each fitted parameter stays within a factor exp(4.6) = 100 of its prior."""

StepFn = Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray]]


# --- one closed loop for every home model ------------------------------------------------------

@dataclass(frozen=True)
class DeadbandTrace:
    """Minute arrays (T, n): air at the start of each minute, AC state and electric power during it."""

    t_air_c: np.ndarray
    ac_on: np.ndarray
    hvac_kw: np.ndarray
    t_air_end_c: np.ndarray      # (n,) after the last minute


def run_deadband(step: StepFn, t_air_c: np.ndarray, low_c: np.ndarray, high_c: np.ndarray,
                 ac_on: np.ndarray | None = None, lockout: CompressorLockout | None = None,
                 available: np.ndarray | None = None,
                 on_minute: Callable[[int], None] | None = None) -> DeadbandTrace:
    """Deadband thermostat + compressor lockout over the minutes of `low_c`/`high_c` (T, n).

    `step(applied_on (n,), minute) -> (t_air_c (n,), hvac_kw (n,))` is the home model;
    `available` (n,) bool turns an AC off all day; `on_minute(m)` runs after each step.
    """
    low_c, high_c = np.atleast_2d(low_c), np.atleast_2d(high_c)
    n_t, n = low_c.shape
    lock = lockout or CompressorLockout()
    on = np.zeros(n, dtype=bool) if ac_on is None else np.asarray(ac_on, dtype=bool).copy()
    avail = np.ones(n, dtype=bool) if available is None else np.asarray(available, dtype=bool)
    minutes = np.full(n, 10**6, dtype=np.int64)
    t_air = np.asarray(t_air_c, dtype=np.float64).copy()
    out_t, out_on, out_kw = np.empty((n_t, n)), np.empty((n_t, n), dtype=bool), np.empty((n_t, n))
    for m in range(n_t):
        request = deadband_request(t_air, low_c[m], high_c[m], on) & avail
        on, _, minutes = lock.apply(request, on, minutes)
        out_t[m], out_on[m] = t_air, on
        t_air, out_kw[m] = step(on, m)
        if on_minute is not None:
            on_minute(m)
    return DeadbandTrace(out_t, out_on, out_kw, t_air)


class EtpHomes:
    """ETP homes with the same step signature as :class:`~gridhvac_env.ochre.OchreHomes`.

    Inputs are minute arrays (T, n) or (T,): outdoor °C, GHI W/m², internal gains W.
    """

    def __init__(self, params: HomeParams, t_out_c: np.ndarray, ghi_w_m2: np.ndarray, internal_w: np.ndarray):
        self.model = HomeThermalModel(params)
        shape = (len(t_out_c), params.n)
        self.t_out_c = np.broadcast_to(np.asarray(t_out_c, float).reshape(len(t_out_c), -1), shape)
        self.ghi_w_m2 = np.broadcast_to(np.asarray(ghi_w_m2, float).reshape(len(ghi_w_m2), -1), shape)
        self.internal_w = np.broadcast_to(np.asarray(internal_w, float).reshape(len(internal_w), -1), shape)
        self.t_air = self.t_mass = np.zeros(params.n)

    def reset(self, t_air_c: np.ndarray, t_mass_c: np.ndarray) -> None:
        """Set the state (°C), (n,) each."""
        self.t_air = np.asarray(t_air_c, float).copy()
        self.t_mass = np.asarray(t_mass_c, float).copy()

    def step(self, applied_on: np.ndarray, minute: int) -> tuple[np.ndarray, np.ndarray]:
        """Advance one minute; returns (t_air_c, hvac_kw), (n,) each."""
        self.t_air, self.t_mass, kw = self.model.step(self.t_air, self.t_mass, applied_on, self.t_out_c[minute],
                                                      self.ghi_w_m2[minute], self.internal_w[minute])
        return self.t_air, kw


def open_loop_air_c(params: HomeParams, t_air0_c: np.ndarray, t_mass0_c: np.ndarray, ac_on: np.ndarray,
                    t_out_c: np.ndarray, ghi_w_m2: np.ndarray, internal_w: np.ndarray) -> np.ndarray:
    """ETP air temperature (T + 1, n) from the given start under a fixed AC sequence (T, n)."""
    homes = EtpHomes(params, t_out_c, ghi_w_m2, internal_w)
    homes.reset(t_air0_c, t_mass0_c)
    out = np.empty((ac_on.shape[0] + 1, params.n))
    out[0] = t_air0_c
    for m in range(ac_on.shape[0]):
        out[m + 1] = homes.step(ac_on[m], m)[0]
    return out


# --- data from a home model ----------------------------------------------------------------

@dataclass(frozen=True)
class HomeDays:
    """One home on D days: minute arrays (D, T) (``t_air_c`` is (D, T + 1))."""

    days: tuple[str, ...]
    t_air_c: np.ndarray
    ac_on: np.ndarray
    hvac_kw: np.ndarray
    t_out_c: np.ndarray
    ghi_w_m2: np.ndarray
    internal_w: np.ndarray
    low_c: np.ndarray
    high_c: np.ndarray
    rated: dict               # the home's volume and rated AC (OchreHomes.rated)


def schedule_bounds(seed: int, home: int, day: str, n_minutes: int = STEPS_PER_DAY) -> tuple[np.ndarray, np.ndarray]:
    """(low_c, high_c) (n_minutes,) of the random schedule of `home` on `day` (seeded)."""
    month, dom = parse_day(day)
    rng = stream_rng(seed, home, month, dom, Stream.SCHEDULE)
    sp, db = random_setpoint_schedule(1, n_minutes, rng)
    return sp[:, 0] - db[:, 0] / 2.0, sp[:, 0] + db[:, 0] / 2.0


def ochre_days(homes, days: Sequence[str], seed: int = 0, progress: bool = False) -> list[HomeDays]:
    """Run the OCHRE homes (a sequence of :class:`~gridhvac_env.ochre.OchreHome`) on `days` under
    their random schedules; one :class:`HomeDays` per home."""
    from gridhvac_env.ochre import OchreHomes  # noqa: PLC0415 - optional extra

    homes = tuple(homes)
    rec = {k: [[] for _ in homes] for k in ("t_air_c", "ac_on", "hvac_kw", "t_out_c", "ghi_w_m2",
                                             "internal_w", "low_c", "high_c")}
    rated: list[dict] = []
    for day in tqdm(days, desc="OCHRE days", disable=not progress, leave=False):
        bounds = [schedule_bounds(seed, i, day) for i in range(len(homes))]
        low = np.stack([b[0] for b in bounds], axis=1)                         # (T, n)
        high = np.stack([b[1] for b in bounds], axis=1)
        model = OchreHomes(homes, warmup_low_c=low[0], warmup_high_c=high[0])
        wx = model.precompute_day(day, seed=seed)
        t0, on0 = model.initial_state(seed)
        rated = rated or model.rated()
        gains = np.empty_like(low)

        def keep(m: int) -> None:
            gains[m] = model.last.internal_gain_w

        trace = run_deadband(model.step, t0, low, high, on0, on_minute=keep)
        for i in range(len(homes)):
            rec["t_air_c"][i].append(np.append(trace.t_air_c[:, i], trace.t_air_end_c[i]))
            rec["ac_on"][i].append(trace.ac_on[:, i])
            rec["hvac_kw"][i].append(trace.hvac_kw[:, i])
            rec["t_out_c"][i].append(wx.t_out_c[:STEPS_PER_DAY])
            rec["ghi_w_m2"][i].append(wx.ghi_w_m2[:STEPS_PER_DAY])
            rec["internal_w"][i].append(gains[:, i])
            rec["low_c"][i].append(low[:, i])
            rec["high_c"][i].append(high[:, i])
    return [HomeDays(days=tuple(days), rated=rated[i], **{k: np.stack(v[i]) for k, v in rec.items()})
            for i in range(len(homes))]


# --- the fit -----------------------------------------------------------------------------------

def prior_params(volume_m3: float, ac_capacity_w: float, ac_cop: float, fan_w: float) -> tuple[HomeParams, int]:
    """The archetype nearest in conditioned volume, its envelope scaled to `volume_m3`, with the
    given rated AC; returns (params (1,), archetype index)."""
    table = load_archetypes()
    volumes = (table["floor_area_m2"] * table["wall_height_m"]).to_numpy(float)
    k = int(np.argmin(np.abs(volumes - volume_m3)))
    base = archetype_params(np.array([k]))
    ratio = volume_m3 / volumes[k]
    scale = {f: np.array([ratio]) for f in ("floor_area_m2", "ua_w_k", "air_capacitance_j_k", "mass_capacitance_j_k",
                                             "air_mass_conductance_w_k", "solar_aperture_m2")}
    p = base.scaled(scale)
    kw = {f.name: getattr(p, f.name) for f in fields(HomeParams)}
    kw.update(ac_capacity_w=np.array([ac_capacity_w]), ac_cop=np.array([ac_cop]), fan_w=np.array([fan_w]))
    return HomeParams(**kw), k


def _with_factors(prior: HomeParams, log_factors: np.ndarray) -> HomeParams:
    """HomeParams (P,) from the prior (1,) and log-factors (P, len(FIT_FIELDS))."""
    p = prior.take(np.zeros(len(log_factors), dtype=int))
    return p.scaled({f: np.exp(log_factors[:, j]) for j, f in enumerate(FIT_FIELDS)})


@dataclass(frozen=True)
class EtpFit:
    """Fitted ETP parameters of one home and the fit's errors (°C)."""

    params: HomeParams           # (1,)
    prior: HomeParams            # (1,)
    prior_archetype: int
    rmse_c: float                # open loop on the fit days
    mae_c: float
    prior_rmse_c: float          # the prior, same data
    n_evaluations: int
    at_bound: tuple[str, ...]    # fitted fields that ended on a bound of LOG_FACTOR_BOUND


def fit_compressor_w(data: HomeDays, fan_w: float) -> float:
    """Compressor W at the rated point: least squares of OCHRE's on-minute power minus the blower
    (`fan_w`, OCHRE's rated blower) on the ETP's outdoor-temperature curve (capacity x EIR)."""
    on = data.ac_on.astype(bool)
    if not on.any():
        raise ValueError("the AC never ran on the fit days: nothing to fit the AC to; choose hotter fit days")
    shape = capacity_multiplier(data.t_out_c[on]) * eir_multiplier(data.t_out_c[on])
    return float(max(np.dot(shape, 1000.0 * data.hvac_kw[on] - fan_w) / np.dot(shape, shape), 1.0))


def _simulate(params: HomeParams, data: HomeDays, mass_offsets: np.ndarray) -> np.ndarray:
    """Open-loop air (P, D, T + 1) for P parameter sets (params (P,)) and offsets (P, D)."""
    n_p, n_d = mass_offsets.shape
    rows = np.repeat(np.arange(n_p), n_d)                                   # P*D homes, day fastest
    p = params.take(rows)
    t0 = np.tile(data.t_air_c[:, 0], n_p)
    ac = np.tile(data.ac_on.T, (1, n_p))                                    # (T, P*D)
    col = lambda a: np.tile(a.T, (1, n_p))  # noqa: E731
    air = open_loop_air_c(p, t0, t0 + mass_offsets.ravel(), ac, col(data.t_out_c), col(data.ghi_w_m2),
                          col(data.internal_w))
    return air.T.reshape(n_p, n_d, -1)


def fit_etp(data: HomeDays, prior: HomeParams, prior_archetype: int = -1) -> EtpFit:
    """Least-squares ETP parameters of one home from its OCHRE fit days (see the module docstring)."""
    from scipy.optimize import least_squares  # noqa: PLC0415 - keeps `gridhvac --help` light

    fan_w = float(prior.fan_w[0])
    compressor_w = fit_compressor_w(data, fan_w)
    n_f, n_d = len(FIT_FIELDS), len(data.days)
    target = data.t_air_c[:, 1:]
    count = [0]

    def unpack(x: np.ndarray) -> tuple[HomeParams, np.ndarray]:
        x = np.atleast_2d(x)
        return _with_factors(prior, x[:, :n_f]), x[:, n_f:]

    def residuals(x: np.ndarray) -> np.ndarray:
        params, offsets = unpack(x)
        count[0] += 1
        return (_simulate(params, data, offsets)[0, :, 1:] - target).ravel()

    def jacobian(x: np.ndarray) -> np.ndarray:
        step = 1e-4
        xs = np.vstack([x] + [x + step * np.eye(len(x))[j] for j in range(len(x))])
        params, offsets = unpack(xs)
        count[0] += 1
        sims = _simulate(params, data, offsets)[:, :, 1:].reshape(len(xs), -1)
        return ((sims[1:] - sims[0]) / step).T

    x0 = np.zeros(n_f + n_d)
    lb = np.r_[np.full(n_f, -LOG_FACTOR_BOUND), np.full(n_d, -15.0)]
    ub = np.r_[np.full(n_f, LOG_FACTOR_BOUND), np.full(n_d, 15.0)]
    prior_err = residuals(x0)
    sol = least_squares(residuals, x0, jac=jacobian, bounds=(lb, ub), x_scale=1.0, max_nfev=60)
    fitted, _ = unpack(sol.x)
    cap = fitted.ac_capacity_w
    kw = {f.name: getattr(fitted, f.name) for f in fields(HomeParams)}
    kw.update(ac_cop=cap / compressor_w)
    err = sol.fun
    return EtpFit(params=HomeParams(**kw), prior=prior, prior_archetype=prior_archetype,
                  rmse_c=float(np.sqrt(np.mean(err**2))), mae_c=float(np.mean(np.abs(err))),
                  prior_rmse_c=float(np.sqrt(np.mean(prior_err**2))), n_evaluations=count[0],
                  at_bound=tuple(f for j, f in enumerate(FIT_FIELDS) if abs(sol.x[j]) > LOG_FACTOR_BOUND - 1e-3))


# --- validation --------------------------------------------------------------------------------

def cycles_per_hour(ac_on: np.ndarray) -> float:
    """Off-to-on switches per hour of a minute series (…, T) of AC states."""
    on = np.asarray(ac_on, dtype=bool)
    starts = (on[..., 1:] & ~on[..., :-1]).sum()
    return float(starts) / (on.size / 60.0)


def closed_loop_etp(params: HomeParams, data: HomeDays) -> list[DeadbandTrace]:
    """The ETP (params (1,)) on each day of `data` under the same schedule, from OCHRE's start air
    temperature, its mass warmed up by running the day once first."""
    traces = []
    for d in range(len(data.days)):
        homes = EtpHomes(params, data.t_out_c[d], data.ghi_w_m2[d], data.internal_w[d])
        t0 = data.t_air_c[d, :1]
        homes.reset(t0, t0)
        warm = run_deadband(homes.step, t0, data.low_c[d, :, None], data.high_c[d, :, None])
        homes.reset(t0, homes.t_mass)
        traces.append(run_deadband(homes.step, t0, data.low_c[d, :, None], data.high_c[d, :, None],
                                   ac_on=warm.ac_on[-1]))
    return traces


def compare_closed_loop(params: HomeParams, data: HomeDays) -> dict[str, float]:
    """ETP (params (1,)) vs OCHRE in closed loop on the days of `data`: the module's numbers."""
    traces = closed_loop_etp(params, data)
    e_etp = sum(float(t.hvac_kw.sum()) for t in traces) / 60.0
    e_ochre = float(data.hvac_kw.sum()) / 60.0
    return {"t_air_mae_c": float(np.mean([np.abs(t.t_air_c[:, 0] - data.t_air_c[d, :-1])
                                          for d, t in enumerate(traces)])),
            "hvac_energy_ratio": e_etp / e_ochre if e_ochre > 0 else float("nan"),
            "hvac_kwh_per_day_etp": e_etp / len(data.days),
            "hvac_kwh_per_day_ochre": e_ochre / len(data.days),
            "cycles_per_h_etp": cycles_per_hour(np.stack([t.ac_on[:, 0] for t in traces])),
            "cycles_per_h_ochre": cycles_per_hour(data.ac_on)}


def open_loop_error_c(params: HomeParams, data: HomeDays) -> float:
    """MAE (°C) of the ETP driven open loop by OCHRE's AC sequence, mass warmed up as in the
    closed loop (the model error without the thermostat's phase)."""
    errs = []
    for d in range(len(data.days)):
        homes = EtpHomes(params, data.t_out_c[d], data.ghi_w_m2[d], data.internal_w[d])
        t0 = data.t_air_c[d, :1]
        homes.reset(t0, t0)
        run_deadband(homes.step, t0, data.low_c[d, :, None], data.high_c[d, :, None])
        air = open_loop_air_c(params, t0, homes.t_mass, data.ac_on[d, :, None], data.t_out_c[d], data.ghi_w_m2[d],
                              data.internal_w[d])
        errs.append(np.abs(air[1:, 0] - data.t_air_c[d, 1:]))
    return float(np.mean(errs))


def _params_dict(p: HomeParams) -> dict[str, float]:
    return {f.name: float(getattr(p, f.name)[0]) for f in fields(HomeParams)}


def check_days(fit_days: Sequence[str], test_days: Sequence[str]) -> None:
    """ValueError unless both lists are non-empty, July/August days, and disjoint."""
    from gridhvac_env.days import ALL_DAYS  # noqa: PLC0415

    bad = [d for d in (*fit_days, *test_days) if d not in ALL_DAYS]
    if bad or not fit_days or not test_days:
        raise ValueError(f"fit and test days must be July/August days MM-DD (07-01..08-31); got {bad or 'none'}")
    if set(fit_days) & set(test_days):
        raise ValueError(f"fit days and test days overlap: {sorted(set(fit_days) & set(test_days))}")


@dataclass(frozen=True)
class Curves:
    """One home's first test day for a figure: minute arrays (T,)."""

    name: str
    day: str
    t_ochre_c: np.ndarray
    t_etp_c: np.ndarray
    low_c: np.ndarray
    high_c: np.ndarray
    on_ochre: np.ndarray
    on_etp: np.ndarray
    t_out_c: np.ndarray


def validate_ochre(home_names: Sequence[str] | None = None, fit_days: Sequence[str] = FIT_DAYS,
                   test_days: Sequence[str] = TEST_DAYS, seed: int = 0,
                   progress: bool = True) -> tuple[dict, list[Curves]]:
    """Fit and validate the ETP against every selected OCHRE home: (JSON-ready result, curves)."""
    from gridhvac_env.ochre.homes import select_homes  # noqa: PLC0415 - optional extra

    check_days(fit_days, test_days)
    homes = select_homes(home_names)
    fit_data = ochre_days(homes, fit_days, seed, progress)
    test_data = ochre_days(homes, test_days, seed, progress)
    out, curves = [], []
    for i, home in enumerate(homes):
        prior, k = prior_params(**fit_data[i].rated)
        fit = fit_etp(fit_data[i], prior, k)
        first = closed_loop_etp(fit.params, test_data[i])[0]
        td = test_data[i]
        curves.append(Curves(home.name, td.days[0], td.t_air_c[0, :-1], first.t_air_c[:, 0], td.low_c[0],
                             td.high_c[0], td.ac_on[0], first.ac_on[:, 0], td.t_out_c[0]))
        fitted = compare_closed_loop(fit.params, test_data[i])
        base = compare_closed_loop(fit.prior, test_data[i])
        out.append({
            "name": home.name, "description": home.description,
            "t_air_mae_c": fitted["t_air_mae_c"], "hvac_energy_ratio": fitted["hvac_energy_ratio"],
            "cycles_per_h_etp": fitted["cycles_per_h_etp"], "cycles_per_h_ochre": fitted["cycles_per_h_ochre"],
            "hvac_kwh_per_day_etp": fitted["hvac_kwh_per_day_etp"],
            "hvac_kwh_per_day_ochre": fitted["hvac_kwh_per_day_ochre"],
            "fit": {"rmse_c": fit.rmse_c, "mae_c": fit.mae_c, "prior_rmse_c": fit.prior_rmse_c,
                    "test_open_loop_mae_c": open_loop_error_c(fit.params, test_data[i]),
                    "evaluations": fit.n_evaluations, "at_bound": list(fit.at_bound),
                    "params": _params_dict(fit.params)},
            "prior": {"archetype": k, "t_air_mae_c": base["t_air_mae_c"],
                      "hvac_energy_ratio": base["hvac_energy_ratio"], "cycles_per_h_etp": base["cycles_per_h_etp"],
                      "params": _params_dict(fit.prior)},
            "ochre_rated": fit_data[i].rated,
        })
    return {"backend": "ochre", "seed": seed, "fit_days": list(fit_days), "test_days": list(test_days),
            "schedule": "thermostat.random_setpoint_schedule per home and day (setpoint 22-28 °C, deadband 1-3 °C, "
                        "held 2-4 h), deadband thermostat, 5-min lockout",
            "homes": out}, curves
