"""The co-simulation core: one minute of every home and the feeder, over arrays.

:class:`CoSimulation` owns the state of one episode (homes as ``(n_homes,)`` arrays, the
OpenDSS feeder, the day's exogenous inputs) and advances it one minute at a time:

requested AC on/off -> compressor lockout -> exact thermal step of every home ->
residential kW per feeder load (sum over its homes x weight, plus their base load) and PV
kW per PV system -> one OpenDSS solve -> voltages, taps, capacitors -> rewards and the next
observation (written in place into a preallocated ``(n_homes, OBS_DIM)`` float32 array).

Nothing here loops over homes in Python; the only external call per step is the feeder
solve (plus its bulk reads). The PettingZoo and Gymnasium facades (``envs/``) add only
input checking and the dict/array packaging.

The configuration is an :class:`gridhvac_env.scenarios.EnvConfig` (validated there once),
including the data options (``pv_resolution``, ``load_sizing``, ``regulator_delay_s``,
``pv_timing``, ``pv_spread_max_min``), recorded as :attr:`CoSimulation.data_options`.
A failed :meth:`CoSimulation.reset` changes nothing before the feeder's reset (the day's data
are built into locals first); if the feeder's reset fails, the episode is over and
:meth:`CoSimulation.step` raises ``gymnasium.error.ResetNeeded`` until a reset succeeds.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from gymnasium.error import ResetNeeded

from gridhvac_env import observation as ob
from gridhvac_env.constants import (HORIZON_STEPS, PV_THRESHOLD_FRACTION, STEP_MINUTES,
                                    STEPS_PER_DAY)
from gridhvac_env.baseload import daily_baseload
from gridhvac_env.days import DEFAULT_DAY, parse_day
from gridhvac_env.feeder import Feeder, FeederError, FeederTables
from gridhvac_env.forecast import NoisyForecast
from gridhvac_env.homes import (HomePopulation, HomeThermalModel, initial_state, load_archetypes,
                                make_population)
from gridhvac_env.pv import pv_ac_per_kw, pv_systems_kw, spread_rooftops
from gridhvac_env.rewards import RewardFn, RewardInputs, resolve_reward
from gridhvac_env.scenarios import (PV_RESOLUTIONS, PV_SPREAD_SEED_KEY, DataOptions, EnvConfig,
                                    Scenario, check_forecast, data_options_dict,
                                    load_sizing_factors)
from gridhvac_env.scenarios import (FORECASTS, MIN_EPISODE_MINUTES,  # noqa: F401 - re-exported
                                    check_episode_window)
from gridhvac_env.thermostat import CompressorLockout
from gridhvac_env.weather import block_mean_weather, day_weather

H = HORIZON_STEPS
T_DAY = STEPS_PER_DAY
NO_LOCKOUT_MIN = 10**6
"""minutes_in_state given at reset: long since the last switch, so no lockout is pending."""


@dataclass(frozen=True)
class DayData:
    """Exogenous inputs of one day, time-major, minute of day 0 .. T + H - 1 (the last H
    minutes are the next day's start, so a 30-minute forecast exists at minute 1439)."""

    day: str
    t_out_c: np.ndarray                  # (T + H,) outdoor temperature, °C
    ghi_w_m2: np.ndarray                 # (T + H,) irradiance used for solar gains, W/m²
    internal_w: np.ndarray               # (T + H, n_homes) internal sensible gains, W
    baseload_kw: np.ndarray              # (T + H, n_homes) non-HVAC load of one home, kW
    pv_kw: np.ndarray                    # (T + H, n_pv) PV AC power per PV system, kW
    pv_fraction_home_major: np.ndarray   # (n_homes, T + H) the home's PV / its rated kW, 0..1
    pv_signal_home_major: np.ndarray     # (n_homes, T + H) 0/1: PV >= 80 % of the day's peak
    obs_exogenous: np.ndarray            # (T + 1, n_groups, 91) float32: observation columns
    #   T_OUT .. TIME_OF_DAY (61-151) of the homes of each group at each minute, normalized
    obs_group_index: np.ndarray          # (n_homes,) int: the home's row of obs_exogenous
    #   (pv_timing "paper": its load; "spread": its (load profile, rooftop offset) group)
    group_pv_fraction: np.ndarray        # (T + H, n_groups) PV / rated kW of each group


def pv_signal(pv_fraction: np.ndarray, peak: np.ndarray | None = None) -> np.ndarray:
    """The paper's binary PV signal (the one rule): 1 where PV >= 80 % of the day's peak
    (and the peak > 0). `pv_fraction` (T + H, n) per load or rooftop group; `peak` defaults
    to its maximum over the day's minutes 0 .. T - 1 (pass it, broadcastable, for windows)."""
    if peak is None:
        peak = pv_fraction[:T_DAY].max(axis=0)
    return ((pv_fraction >= PV_THRESHOLD_FRACTION * peak) & (peak > 0)).astype(np.float64)


def _day_seed(home_seed: int, day: str) -> int:
    """Seed of the day's base load: differs by day and by population seed."""
    return int(np.random.SeedSequence([home_seed, *parse_day(day)]).generate_state(1)[0])


OBS_EXOGENOUS = slice(ob.T_OUT.start, ob.TIME_OF_DAY + 1)
"""Observation columns that depend only on the minute and the home's load (61-151)."""
assert (ob.T_OUT.stop, ob.PV_FRACTION.stop, ob.PV_SIGNAL.stop) == (
    ob.PV_FRACTION.start, ob.PV_SIGNAL.start, ob.TIME_OF_DAY)


def _exogenous_observation_block(t_out_c: np.ndarray, pv_fraction: np.ndarray,
                                 pv_signal_: np.ndarray) -> np.ndarray:
    """(T + 1, n_loads, 91) float32: for every minute 0..T, the normalized windows of
    outdoor temperature, PV fraction and PV signal (t..t+H-1) and the time of day, exactly
    as :func:`gridhvac_env.observation.build_observations` writes them."""
    from numpy.lib.stride_tricks import sliding_window_view

    t_win = sliding_window_view(ob.normalize_temperature(t_out_c), H)[:T_DAY + 1]      # (T+1, H)
    pvf = sliding_window_view(np.clip(pv_fraction, 0.0, 1.0), H, axis=0)[:T_DAY + 1]   # (T+1, L, H)
    pvs = sliding_window_view(pv_signal_, H, axis=0)[:T_DAY + 1]                       # (T+1, L, H)
    return _exogenous_block_from_windows(t_win, pvf, pvs)


def _exogenous_block_from_windows(t_win: np.ndarray, pvf_win: np.ndarray,
                                  pvs_win: np.ndarray) -> np.ndarray:
    """(T + 1, n_loads, 91) float32 from the windows of every minute: normalized outdoor
    temperature (T + 1, H), PV fraction and PV signal (T + 1, n_loads, H), plus the time."""
    n_loads = pvf_win.shape[1]
    block = np.empty((T_DAY + 1, n_loads, OBS_EXOGENOUS.stop - OBS_EXOGENOUS.start), np.float32)
    off = OBS_EXOGENOUS.start
    block[:, :, ob.T_OUT.start - off:ob.T_OUT.stop - off] = t_win[:, None, :]
    block[:, :, ob.PV_FRACTION.start - off:ob.PV_FRACTION.stop - off] = pvf_win
    block[:, :, ob.PV_SIGNAL.start - off:ob.PV_SIGNAL.stop - off] = pvs_win
    block[:, :, ob.TIME_OF_DAY - off] = ob.normalize_minute(np.arange(T_DAY + 1))[:, None]
    return block


def load_pv_fraction(pv_kw: np.ndarray, tables: FeederTables) -> np.ndarray:
    """(..., n_loads) PV of each residential load (sum of its PV systems) over its rated kW,
    clipped to [0, 1], from `pv_kw` (..., n_pv)."""
    n_loads = len(tables.load_names)
    rated_load_kw = np.bincount(tables.pv_load_index, weights=tables.pv_kw_rated, minlength=n_loads)
    pv_load_kw = np.zeros((*pv_kw.shape[:-1], n_loads))
    np.add.at(np.moveaxis(pv_load_kw, -1, 0), tables.pv_load_index, np.moveaxis(pv_kw, -1, 0))
    return np.clip(pv_load_kw / rated_load_kw, 0.0, 1.0)


def noisy_exogenous_block(data: DayData, tables: FeederTables, forecast: NoisyForecast,
                          perfect_block: np.ndarray, pv_timing: str = "paper") -> np.ndarray:
    """The day's exogenous observation block (as ``DayData.obs_exogenous``) with noisy
    forecasts of outdoor temperature and PV: per minute, the temperature window and every
    PV window get :class:`NoisyForecast` errors (growing with lead time) and ``pv_signal`` is
    recomputed from the noisy PV with the day's true peak. ``pv_timing="paper"``: every PV
    system's window (errors relative to its rating), summed per load into ``pv_fraction``;
    ``"spread"``: every rooftop group's window (errors relative to the rating). Lead 0 (the
    present minute) is copied from `perfect_block`: exact."""
    from numpy.lib.stride_tricks import sliding_window_view

    t_true = sliding_window_view(data.t_out_c, H)[:T_DAY + 1]                     # (T+1, H)
    t_win = ob.normalize_temperature(forecast.t_out_c_windows(t_true))
    if pv_timing == "paper":
        pv_true = sliding_window_view(data.pv_kw, H, axis=0)[:T_DAY + 1]          # (T+1, n_pv, H)
        pv_win = forecast.pv_kw_windows(pv_true, tables.pv_kw_rated)
        pvf_win = np.moveaxis(load_pv_fraction(np.moveaxis(pv_win, 1, -1), tables), -1, 1)  # (T+1, L, H)
        peak = load_pv_fraction(data.pv_kw, tables)[:T_DAY].max(axis=0)[None, :, None]
    else:
        group = data.group_pv_fraction                                           # (T+H, G)
        pv_true = sliding_window_view(group, H, axis=0)[:T_DAY + 1]               # (T+1, G, H)
        pvf_win = forecast.pv_kw_windows(pv_true, np.ones(group.shape[1]))
        peak = group[:T_DAY].max(axis=0)[None, :, None]
    pvs_win = pv_signal(pvf_win, peak)
    block = _exogenous_block_from_windows(t_win, pvf_win, pvs_win)
    off = OBS_EXOGENOUS.start
    for field in (ob.T_OUT, ob.PV_FRACTION, ob.PV_SIGNAL):   # lead 0 exact
        block[:, :, field.start - off] = perfect_block[:, :, field.start - off]
    block.flags.writeable = False
    return block


_DAY_CACHE: dict[tuple, DayData] = {}
DAY_CACHE_MAX_BYTES = 256 * 2**20
"""Memory bound of the per-process day cache (oldest days are dropped first)."""


def _nbytes(data: DayData) -> int:
    return sum(v.nbytes for v in vars(data).values() if isinstance(v, np.ndarray))


def cached_day_data(scenario: Scenario, layout: str, population: HomePopulation,
                    tables: FeederTables, home_seed: int, day: str,
                    options: DataOptions = DataOptions(),
                    home_pv_offset_min: np.ndarray | None = None) -> DayData:
    """:func:`load_day_data`, memoized on (scenario, layout, home seed, day, data options):
    the inputs are deterministic in those, and read-only, so environments of one process
    share them."""
    key = (scenario, layout, home_seed, day, options)
    data = _DAY_CACHE.get(key)
    if data is None:
        data = load_day_data(scenario, population, tables, home_seed, day, options,
                             home_pv_offset_min)
        _DAY_CACHE[key] = data
        while len(_DAY_CACHE) > 1 and sum(map(_nbytes, _DAY_CACHE.values())) > DAY_CACHE_MAX_BYTES:
            _DAY_CACHE.pop(next(iter(_DAY_CACHE)))
    return data


def home_pv_offsets(home_seed: int, n_homes: int, max_min: int) -> np.ndarray:
    """(n_homes,) int rooftop offsets of ``pv_timing="spread"``: uniform on 0..`max_min`
    minutes, drawn once from the home seed."""
    rng = np.random.default_rng([int(home_seed), PV_SPREAD_SEED_KEY])
    return rng.integers(0, int(max_min) + 1, size=n_homes)


def day_weather_of(scenario: Scenario, day: str, pv_resolution: str = "1min"):
    """The day's weather (TMY3 + generated clouds, seeded by the scenario) at the irradiance
    resolution `pv_resolution` (:data:`gridhvac_env.scenarios.PV_RESOLUTIONS`)."""
    wx = day_weather(day, seed=scenario.weather_seed, pad_minutes=H)
    block = PV_RESOLUTIONS[pv_resolution]
    return wx if block is None else block_mean_weather(wx, *block)


def load_day_data(scenario: Scenario, population: HomePopulation, tables: FeederTables,
                  home_seed: int, day: str, options: DataOptions = DataOptions(),
                  home_pv_offset_min: np.ndarray | None = None) -> DayData:
    """Weather (at ``options.pv_resolution``), pvlib PV of every PV system (the scenario's
    per-system offsets, or the homes' rooftop offsets `home_pv_offset_min` (n_homes,) under
    ``pv_timing="spread"``), and every home's base load and gains for `day`."""
    parse_day(day)
    wx = day_weather_of(scenario, day, options.pv_resolution)
    li = population.load_index
    if options.pv_timing == "paper":
        pv_kw = pv_systems_kw(tables.pv_kw_rated, scenario.pv_offsets(tables.pv_names),
                              weather=wx, horizon=H)
        group_pvf = load_pv_fraction(pv_kw, tables)                    # (T + H, n_loads)
        group_index = np.asarray(li, dtype=np.int64)
    else:
        if home_pv_offset_min is None or len(home_pv_offset_min) != len(li):
            raise ValueError("pv_timing='spread' needs one rooftop offset per home")
        # each load's PV per kW without offsets, then one rooftop per home, weighted by the
        # homes it represents (its share of the load's PV rating)
        per_kw = np.broadcast_to(pv_ac_per_kw(wx)[:T_DAY + H, None], (T_DAY + H, len(tables.load_names)))
        weight = np.asarray(population.weight, dtype=np.float64)
        share = weight / np.bincount(li, weights=weight, minlength=len(tables.load_names))[li]
        group_pvf, group_index, load_fraction = spread_rooftops(per_kw, li, share, home_pv_offset_min)
        pv_kw = load_fraction[:, tables.pv_load_index] * tables.pv_kw_rated     # (T + H, n_pv)
    signal = pv_signal(group_pvf)
    double_wide = load_archetypes()["width"].to_numpy()[population.archetype] == "double"
    base = daily_baseload(population.params.floor_area_m2, double_wide,
                          seed=_day_seed(home_seed, day), n_minutes=T_DAY + H)
    data = DayData(
        day=day,
        t_out_c=np.ascontiguousarray(wx.t_out_c[:T_DAY + H]),
        ghi_w_m2=np.ascontiguousarray(wx.ghi_w_m2[:T_DAY + H]),
        internal_w=np.ascontiguousarray(base.internal_gain_w),
        baseload_kw=np.ascontiguousarray(base.electric_kw),
        pv_kw=np.ascontiguousarray(pv_kw),
        pv_fraction_home_major=np.ascontiguousarray(group_pvf.T[group_index]),
        pv_signal_home_major=np.ascontiguousarray(signal.T[group_index]),
        obs_exogenous=_exogenous_observation_block(wx.t_out_c[:T_DAY + H], group_pvf, signal),
        obs_group_index=group_index,
        group_pv_fraction=np.ascontiguousarray(group_pvf),
    )
    for arr in vars(data).values():
        if isinstance(arr, np.ndarray):
            arr.flags.writeable = False
    return data


@dataclass(frozen=True)
class ThermalDay:
    """The thermal step of every home for every minute of a day, precomputed from
    :meth:`HomeThermalModel.step` (affine in the state, ``x' = A x + c(u)``): per minute and
    home the offsets ``c`` for AC off and on and the HVAC power when on. Selecting with the
    applied AC state reproduces ``HomeThermalModel.step`` bit for bit (tested).

    ``sel_off`` / ``sel_on`` stack, per minute, the rows the step selects with the applied
    AC state in one ``np.where``: air offset, mass offset, the home's weighted load
    ``(hvac + base load) * weight`` (kW sent to the feeder) and its HVAC kW. The load row is
    the same arithmetic as computing it after the selection (``hvac * on`` is exactly
    ``hvac`` or ``0.0``), so the feeder sees the same kW bit for bit."""

    c_off: np.ndarray         # (T + H, 2, n) °C, rows (air, mass), AC off
    c_on: np.ndarray          # (T + H, 2, n) °C, AC on
    hvac_on_kw: np.ndarray    # (T + H, n) kW electrical while on
    sel_off: np.ndarray       # (T + H, 4, n) rows (air offset, mass offset, weighted kW, hvac kW)
    sel_on: np.ndarray        # (T + H, 4, n) the same with the AC on

    @classmethod
    def build(cls, thermal: HomeThermalModel, data: DayData,
              weight: np.ndarray | None = None) -> ThermalDay:
        n = thermal.n
        zero = np.zeros(n)
        w = np.ones(n) if weight is None else np.asarray(weight, dtype=np.float64)
        t_out, ghi = data.t_out_c[:, None], data.ghi_w_m2[:, None]
        air_off, mass_off, hvac_off = thermal.step(zero, zero, np.zeros(n), t_out, ghi,
                                                   data.internal_w)
        air_on, mass_on, hvac_on = thermal.step(zero, zero, np.ones(n), t_out, ghi, data.internal_w)
        hvac_off = hvac_on * np.zeros(n, dtype=bool)             # as the step: hvac_on * applied
        sel_off = np.stack([air_off, mass_off, (hvac_off + data.baseload_kw) * w, hvac_off], axis=1)
        sel_on = np.stack([air_on, mass_on, (hvac_on + data.baseload_kw) * w, hvac_on], axis=1)
        # What the step sends to the feeder unchecked (Feeder.step(validate=False)) is
        # validated here once for the day: sums of finite kW >= 0, and the PV kW.
        for what, kw in (("home load", sel_off[:, 2]), ("home load", sel_on[:, 2]),
                         ("PV", data.pv_kw)):
            if kw.size and not (kw.min() >= 0.0 and np.isfinite(kw).all()):
                raise ValueError(f"{what} of day {data.day} must be finite and >= 0 kW")
        return cls(np.stack([air_off, mass_off], axis=1), np.stack([air_on, mass_on], axis=1),
                   hvac_on, sel_off, sel_on)


@dataclass
class EpisodeRecord:
    """Per-minute arrays of the episode so far (row k = k-th step); preallocated."""

    minute: np.ndarray             # (T,) int minute of day of each step
    node_v_pu: np.ndarray          # (T, n_nodes) node voltages after the solve, p.u.
    residential_kw: np.ndarray     # (T, n_loads) residential load sent to each feeder load, kW
    tap_positions: np.ndarray      # (T + 1, n_regulators) int, row 0 = before the first step
    capacitor_states: np.ndarray   # (T, n_caps) int 0/1
    t_air_c: np.ndarray            # (T, n_homes) indoor air temperature after the step, °C
    ac_on: np.ndarray              # (T, n_homes) bool applied AC state
    hvac_kw: np.ndarray            # (T, n_homes) HVAC electrical power of one home, kW
    overridden: np.ndarray         # (T, n_homes) bool: lockout overrode the request
    reward_mean: np.ndarray        # (T,) mean reward over homes

    @classmethod
    def allocate(cls, steps: int, n_nodes: int, n_loads: int, n_regs: int, n_caps: int,
                 n_homes: int) -> EpisodeRecord:
        return cls(
            minute=np.zeros(steps, np.int64),
            node_v_pu=np.zeros((steps, n_nodes)),
            residential_kw=np.zeros((steps, n_loads)),
            tap_positions=np.zeros((steps + 1, n_regs), np.int64),
            capacitor_states=np.zeros((steps, n_caps), np.int64),
            t_air_c=np.zeros((steps, n_homes)),
            ac_on=np.zeros((steps, n_homes), bool),
            hvac_kw=np.zeros((steps, n_homes)),
            overridden=np.zeros((steps, n_homes), bool),
            reward_mean=np.zeros(steps),
        )


class CoSimulation:
    """Homes + feeder + one day, stepped one minute at a time (see module docstring).

    Configured by an :class:`EnvConfig` (`config`) or its fields as keyword arguments (the
    environments' kwargs less ``day`` and ``render_mode``, which only the facades use); see
    ``envs/gym.py`` and docs/env.md.
    """

    def __init__(self, config: EnvConfig | None = None, **kwargs: Any) -> None:
        if config is None:
            config = EnvConfig.from_kwargs(kwargs)
        elif kwargs:
            raise ValueError("give either an EnvConfig or keyword arguments, not both")
        self.config = config
        self.scenario: Scenario = config.scenario_row
        self.forecast = config.forecast
        self._noisy_params = check_forecast(config.forecast)
        self.layout: str = config.layout
        self.start_minute, self.episode_minutes = config.start_minute, config.episode_minutes
        self.home_seed = self.scenario.home_seed if config.home_seed is None else config.home_seed
        self.reward_fn: RewardFn = resolve_reward(config.reward)
        self.options: DataOptions = config.data_options()

        self.feeder = Feeder(self.scenario.feeder, regulator_delay_s=(
            None if self.options.regulator_delay_s is None else dict(self.options.regulator_delay_s)))
        self.tables = self.feeder.tables
        t = self.tables
        population = make_population(
            self.layout, t.load_names, t.n_models, t.scaling, self.home_seed
        )
        if self.options.load_sizing == "table_iv":   # each load's homes re-weighted (factor per load)
            factors = load_sizing_factors(self.scenario.feeder, self.layout, t.load_names)
            population = replace(population, weight=population.weight * factors[population.load_index])
        self.population: HomePopulation = population
        self.home_pv_offset_min: np.ndarray | None = None                  # (n,) int minutes
        if self.options.pv_timing == "spread":
            self.home_pv_offset_min = home_pv_offsets(self.home_seed, population.n,
                                                      self.options.pv_spread_max_min)
            self.home_pv_offset_min.flags.writeable = False
        self.thermal = HomeThermalModel(self.population.params, STEP_MINUTES)
        self.lockout = CompressorLockout()
        pop = self.population
        self.n_homes = len(pop.names)
        self.n_loads = len(t.load_names)
        self.load_index = np.asarray(pop.load_index, dtype=np.int64)      # (n,)
        self.weight = np.asarray(pop.weight, dtype=np.float64)            # (n,)
        self.comfort_low_c = pop.comfort_low_c                            # (n,) °C
        self.comfort_high_c = pop.comfort_high_c                          # (n,) °C
        tm = self.thermal
        self._a_col0 = np.ascontiguousarray(tm.a[:, :, 0].T)              # (2, n): a00, a10
        self._a_col1 = np.ascontiguousarray(tm.a[:, :, 1].T)              # (2, n): a01, a11
        self._thermal_day: ThermalDay | None = None
        self._step_min = self.lockout.step_minutes
        lk = self.lockout                     # minimum minutes in the present state, by state
        self._lock_need = np.array([lk.min_off_min, lk.min_on_min], dtype=np.int64)
        self._locked = np.zeros(len(pop.names), dtype=bool)

        n = self.n_homes
        self.obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)            # (n, 155)
        self.rewards = np.zeros(n)                                        # (n,)
        self.comfort_violation_c = np.zeros(n)                            # (n,)
        self.overridden = np.zeros(n, dtype=bool)                         # (n,)
        self.reward_inputs = RewardInputs(*(np.zeros(n) for _ in range(7)), np.ones(n))
        self.reward_mean = 0.0
        self._t_span = ob.T_MAX_C - ob.T_MIN_C       # same arithmetic as observation.py
        self._v_span = ob.V_MAX_PU - ob.V_MIN_PU
        self.day: str = DEFAULT_DAY
        self.data: DayData | None = None
        self.record: EpisodeRecord | None = None
        self.steps_done = 0
        self.minute = self.start_minute

    # -- episode ------------------------------------------------------------------------
    @property
    def ready(self) -> bool:
        """True while an episode started by a successful :meth:`reset` is under way."""
        return self.record is not None

    @property
    def done(self) -> bool:
        """True once the episode's last minute was simulated."""
        return self.steps_done >= self.episode_minutes

    @property
    def data_options(self) -> dict[str, Any]:
        """The episode's data options (``pv_resolution``, ``load_sizing``,
        ``regulator_delay_s`` (the feeder's effective first-tap delay per regulator bank, s),
        ``pv_timing``, ``pv_spread_max_min`` (None unless spread)), JSON-ready."""
        out = data_options_dict(self.options)
        out["regulator_delay_s"] = dict(self.feeder.regulator_delay_s)
        return out

    def reset(self, rng: np.random.Generator, day: str) -> None:
        """Start an episode on `day` ("MM-DD") with initial home states drawn from `rng`.

        All or nothing: the day's data, the initial state and the observation block are
        built into locals and installed only after the feeder's reset succeeded. An error
        before the feeder's reset (bad day, bad data) leaves the env as it was; an error from
        the feeder's reset ends the episode (``step`` raises ResetNeeded until a reset works).
        """
        parse_day(day)
        if self.data is not None and self.data.day == day:
            data, thermal_day = self.data, self._thermal_day
        else:
            data = cached_day_data(self.scenario, self.layout, self.population, self.tables,
                                   self.home_seed, day, self.options, self.home_pv_offset_min)
            thermal_day = ThermalDay.build(self.thermal, data, self.weight)
        d = data
        n = self.n_homes
        m0 = self.start_minute
        # Initial state (homes.initial_state): air uniform in the comfort band, mass at the
        # air temperature, AC off, no lockout pending; seeded from `rng`.
        t_air, t_mass, ac_on = initial_state(self.population, seed=int(rng.integers(2**63)))
        ac_on = np.ascontiguousarray(ac_on, dtype=bool)
        obs_exo = d.obs_exogenous                                         # (T + 1, G, 91)
        forecast_seed = None
        if self._noisy_params is not None:    # drawn after the state: "perfect" is unchanged
            forecast_seed = int(rng.integers(2**63))
            fc = NoisyForecast(**self._noisy_params, seed=forecast_seed)
            obs_exo = noisy_exogenous_block(d, self.tables, fc, d.obs_exogenous,
                                            self.options.pv_timing)
        # The regulators settle (static solve) on the homes' load of the start minute.
        _, _, hvac0 = self.thermal.step(t_air, t_mass, ac_on, d.t_out_c[m0],
                                        d.ghi_w_m2[m0], d.internal_w[m0])
        res0 = np.bincount(self.load_index, weights=(hvac0 + d.baseload_kw[m0]) * self.weight,
                           minlength=self.n_loads)
        self._check_reward_fn()
        record = EpisodeRecord.allocate(
            self.episode_minutes, len(self.feeder.node_names), self.n_loads,
            len(self.feeder.regulator_names), len(self.feeder.capacitor_names), n,
        )
        self.record = None                    # the feeder is about to change: no episode
        self.feeder.reset(res0, d.pv_kw[m0], start_minute=m0)
        # -- commit (nothing below can fail on valid data) --
        self.data, self._thermal_day, self.day = data, thermal_day, day
        if forecast_seed is not None:
            self.forecast_seed = forecast_seed
        self.t_air_c, self.t_mass_c, self.ac_on = t_air, t_mass, ac_on
        self.initial_ac_on = ac_on.copy()             # (n,) state at reset: metrics' first switch
        self.minutes_in_state = np.full(n, NO_LOCKOUT_MIN, dtype=np.int64)
        self._v_load_pu = self.feeder.load_voltages_pu()                  # (n_loads,)
        self.v_home_pu = self._v_load_pu[self.load_index]
        self.steps_done = 0
        self.minute = m0
        self.comfort_violation_c = np.zeros(n)
        self.overridden = np.zeros(n, dtype=bool)
        self.rewards = np.zeros(n)
        self.reward_mean = 0.0
        self.reward_inputs.ac_on = self.ac_on.astype(np.float64)
        record.tap_positions[0] = self.feeder.tap_positions()
        # Static observation fields: the comfort band is constant over the day.
        self.obs[:, ob.COMFORT_LOW] = ob.normalize_temperature(self.comfort_low_c)[:, None]
        self.obs[:, ob.COMFORT_HIGH] = ob.normalize_temperature(self.comfort_high_c)[:, None]
        self._pvf_home = d.pv_fraction_home_major                         # (n, T + H)
        self._pvs_home = d.pv_signal_home_major                           # (n, T + H)
        self._obs_exo = obs_exo
        self._obs_group = d.obs_group_index                               # (n,)
        self._write_observation()
        self.record = record

    def _check_reward_fn(self) -> None:
        """A custom reward must return (n_homes,) or a scalar: ValueError at reset otherwise."""
        try:
            out = np.asarray(self.reward_fn(self.reward_inputs), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"reward function {self.reward_fn!r} failed on RewardInputs: {exc}") from exc
        if out.shape not in ((), (self.n_homes,)):
            raise ValueError(f"reward function returned shape {out.shape}; expected "
                             f"({self.n_homes},) or a scalar")

    def locked(self) -> np.ndarray:
        """(n,) bool: the lockout would override a change of AC state right now.

        Same rule as ``CompressorLockout.locked`` (minutes in state < the minimum of the
        present state), by a table lookup on the AC state (tested equal)."""
        need = self._lock_need.take(self.ac_on.view(np.uint8))    # min_off / min_on per home
        return self.minutes_in_state < need

    def _write_observation(self) -> None:
        m = self.minute
        obs = self.obs
        t = self.t_air_c - ob.T_MIN_C if ob.T_MIN_C else self.t_air_c   # x - 0.0 == x exactly
        # clipped in float64 and cast into the float32 column by the ufunc itself (one call)
        _CLIP_UFUNC(t / self._t_span, 0.0, 1.0, out=obs[:, ob.T_IN])
        obs[:, OBS_EXOGENOUS] = self._obs_exo[m].take(self._obs_group, axis=0)  # t_out, PV, time
        obs[:, ob.AC_ON] = self.ac_on
        self._locked = locked = self.locked()
        obs[:, ob.LOCKED] = locked
        # elementwise on the 14 load voltages, then gathered: the same values as on the homes'
        v = self._v_load_pu - ob.V_MIN_PU
        v /= self._v_span
        _CLIP_UFUNC(v.take(self.load_index), 0.0, 1.0, out=obs[:, ob.V_BUS])

    def step(self, requested_on: np.ndarray) -> None:
        """Simulate one minute with the requested AC states (n,) bool.

        On a :class:`FeederError` the homes are left as before the step (the error names
        the step and the cause) and the episode can be retried or reset. Before a successful
        :meth:`reset` (or after a failed one) raises ``gymnasium.error.ResetNeeded``.
        """
        rec = self.record
        if rec is None:
            raise ResetNeeded("no episode: call reset() (successfully) before step()")
        d, th = self.data, self._thermal_day
        m = self.minute
        k = self.steps_done
        ac_prev = self.ac_on
        # == CompressorLockout.apply(requested_on, ac_prev, minutes_in_state) (tested equal),
        # reusing the lockout flag already computed for the observation
        # (written straight into this step's record rows, never overwritten in the episode)
        requested_on = np.asarray(requested_on, dtype=bool)
        overridden = np.not_equal(requested_on, ac_prev, out=rec.overridden[k])
        overridden &= self._locked
        applied = np.bitwise_xor(requested_on, overridden, out=rec.ac_on[k])  # overridden keep ac_prev
        # minutes in state: +step, or step after a switch (int arithmetic: old * 0 + step)
        minutes_in_state = self.minutes_in_state * (applied == ac_prev)
        minutes_in_state += self._step_min
        # == HomeThermalModel.step(t_air, t_mass, applied, t_out[m], ghi[m], internal[m])
        # (air, mass) = A (air, mass) + c(applied), the same products and sums in the same
        # order; one selection gives c, the weighted feeder load and the HVAC kW
        sel = np.where(applied, th.sel_on[m], th.sel_off[m])                    # (4, n)
        state = self._a_col0 * self.t_air_c
        state += self._a_col1 * self.t_mass_c
        state += sel[:2]
        t_air, t_mass = state[0], state[1]
        hvac_kw = sel[3]                               # exactly hvac_on or 0.0
        residential_kw = np.bincount(self.load_index, weights=sel[2], minlength=self.n_loads)
        feeder = self.feeder
        try:
            # inputs validated once per day (load_day_data) and built here: skip the checks
            feeder.step(residential_kw, d.pv_kw[m], validate=False)
        except FeederError as exc:
            raise FeederError(f"{exc.cause} (day {self.day}, episode step {k}; the homes were "
                              "not advanced)", step=m) from exc
        # commit the new state
        self.t_air_c, self.t_mass_c = t_air, t_mass
        self.ac_on = applied
        self.minutes_in_state = minutes_in_state
        self.overridden = overridden
        # distance outside [low, high] (low <= high, so at most one side is positive)
        viol = self.comfort_low_c - t_air
        np.maximum(viol, t_air - self.comfort_high_c, out=viol)
        np.maximum(viol, 0.0, out=viol)
        self.comfort_violation_c = viol
        self._v_load_pu = v_load = feeder.load_voltages_pu()
        self.v_home_pu = v_load.take(self.load_index)
        ri = self.reward_inputs
        ri.ac_on_prev = ri.ac_on
        ri.ac_on = applied.astype(np.float64)
        prev = m - 1 if m > 0 else 0
        ri.pv_fraction = self._pvf_home[:, m]
        ri.pv_fraction_prev = self._pvf_home[:, prev]
        ri.pv_signal = self._pvs_home[:, m]
        ri.pv_signal_prev = self._pvs_home[:, prev]
        ri.comfort_violation_c = viol
        ri.v_bus_pu = self.v_home_pu
        rewards = np.asarray(self.reward_fn(ri), dtype=np.float64)
        if rewards.shape != applied.shape:   # a scalar (checked at reset)
            rewards = np.full(self.n_homes, float(rewards))
        self.rewards = rewards
        self.reward_mean = float(_SUM_REDUCE(rewards)) / self.n_homes   # == rewards.sum()

        rec.minute[k] = m
        feeder.read_into(rec.node_v_pu[k], rec.tap_positions[k + 1], rec.capacitor_states[k])
        rec.residential_kw[k] = residential_kw
        rec.t_air_c[k] = t_air
        rec.hvac_kw[k] = hvac_kw
        rec.reward_mean[k] = self.reward_mean

        self.steps_done = k + 1
        self.minute = m + 1
        self._write_observation()


_SUM_REDUCE = np.add.reduce


try:
    # np.clip's ufunc itself: one call, without np.clip's Python wrapper (the same values as
    # np.maximum then np.minimum, NaN propagating); used with out= into observation columns
    from numpy._core.umath import clip as _CLIP_UFUNC      # numpy >= 2
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core.umath import clip as _CLIP_UFUNC

