"""The day source of the shipped scenarios: weather, PV and base load of a day, as arrays.

:class:`TableDaySource` is the co-simulation's :class:`~gridhvac_env.types.DaySource`: for a
feeder's tables and a population of homes it builds a day's :class:`~gridhvac_env.types.DayData`
(TMY3 Golden weather with generated 1-minute clouds at the episode's ``pv_resolution``, pvlib PV
of every feeder PV system with the scenario's per-system offsets or the homes' rooftop offsets
under ``pv_timing="spread"``, every home's base load and internal gains), memoized per process.
It also holds the exogenous columns of the observation (stored once per *group* of homes that
see the same inputs) and their noisy-forecast form.

Imports point down only: physics (weather, pv, baseload, homes), metrics and observation.
"""

from __future__ import annotations

import hashlib
from collections.abc import Hashable

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS, PV_RESOLUTIONS, STEPS_PER_DAY
from gridhvac_env.days import parse_day
from gridhvac_env.exogenous.baseload import daily_baseload
from gridhvac_env.exogenous.forecast import NoisyForecast
from gridhvac_env.exogenous.pv import pv_ac_per_kw, pv_signal, pv_systems_kw, spread_rooftops
from gridhvac_env.exogenous.weather import DayWeather, block_mean_weather, day_weather
from gridhvac_env.grid.build import FeederTables
from gridhvac_env.homes import HomePopulation, is_double_wide
from gridhvac_env.metrics import pv_by_load
from gridhvac_env.seeding import Stream, stream_rng
from gridhvac_env.types import DayData

H = HORIZON_STEPS
T_DAY = STEPS_PER_DAY
DAY_CACHE_MAX_BYTES = 256 * 2**20
"""Memory bound of the per-process day cache (oldest days are dropped first)."""

OBS_EXOGENOUS = slice(ob.T_OUT.start, ob.TIME_OF_DAY + 1)
"""Observation columns that depend only on the minute and the home's group (61-151)."""
assert (ob.T_OUT.stop, ob.PV_FRACTION.stop, ob.PV_SIGNAL.stop) == (
    ob.PV_FRACTION.start, ob.PV_SIGNAL.start, ob.TIME_OF_DAY)

_DAY_CACHE: dict[tuple, DayData] = {}


def _nbytes(data: DayData) -> int:
    return sum(v.nbytes for v in vars(data).values() if isinstance(v, np.ndarray))


def day_seed(home_seed: int, day: str) -> int:
    """Seed of the day's base load: differs by day and by population seed."""
    return int(np.random.SeedSequence([home_seed, *parse_day(day)]).generate_state(1)[0])


def home_pv_offsets(home_seed: int, n_homes: int, max_min: int) -> np.ndarray:
    """(n_homes,) int rooftop offsets of ``pv_timing="spread"``: uniform on 0..`max_min`
    minutes, drawn once from the home seed."""
    rng = stream_rng(home_seed, Stream.PV_SPREAD)
    return rng.integers(0, int(max_min) + 1, size=n_homes)


def day_weather_at(day: str, weather_seed: int, pv_resolution: str = "1min") -> DayWeather:
    """The day's weather (TMY3 + generated clouds, seeded) at the irradiance resolution
    `pv_resolution` (:data:`PV_RESOLUTIONS`), padded by the horizon."""
    wx = day_weather(day, seed=weather_seed, pad_minutes=H)
    block = PV_RESOLUTIONS[pv_resolution]
    return wx if block is None else block_mean_weather(wx, *block)


def load_pv_fraction(pv_kw: np.ndarray, tables: FeederTables) -> np.ndarray:
    """(..., n_loads) PV of each residential load (:func:`metrics.pv_by_load`) over its rated
    kW, clipped to [0, 1], from `pv_kw` (..., n_pv)."""
    n_loads = len(tables.load_names)
    rated_load_kw = np.bincount(tables.pv_load_index, weights=tables.pv_kw_rated, minlength=n_loads)
    return np.clip(pv_by_load(pv_kw, tables.pv_load_index, n_loads) / rated_load_kw, 0.0, 1.0)


def exogenous_observation_block(t_out_c: np.ndarray, pv_fraction: np.ndarray,
                                pv_signal_: np.ndarray) -> np.ndarray:
    """(T + 1, n_groups, 91) float32: for every minute 0..T, the normalized windows of
    outdoor temperature, PV fraction and PV signal (t..t+H-1) and the time of day, exactly
    as :func:`gridhvac_env.observation.build_observations` writes them."""
    t_win = sliding_window_view(ob.normalize_temperature(t_out_c), H)[:T_DAY + 1]      # (T+1, H)
    pvf = sliding_window_view(np.clip(pv_fraction, 0.0, 1.0), H, axis=0)[:T_DAY + 1]   # (T+1, G, H)
    pvs = sliding_window_view(pv_signal_, H, axis=0)[:T_DAY + 1]                       # (T+1, G, H)
    return _block_from_windows(t_win, pvf, pvs)


def _block_from_windows(t_win: np.ndarray, pvf_win: np.ndarray, pvs_win: np.ndarray) -> np.ndarray:
    """(T + 1, n_groups, 91) float32 from the windows of every minute: normalized outdoor
    temperature (T + 1, H), PV fraction and PV signal (T + 1, n_groups, H), plus the time."""
    n_groups = pvf_win.shape[1]
    block = np.empty((T_DAY + 1, n_groups, OBS_EXOGENOUS.stop - OBS_EXOGENOUS.start), np.float32)
    off = OBS_EXOGENOUS.start
    block[:, :, ob.T_OUT.start - off:ob.T_OUT.stop - off] = t_win[:, None, :]
    block[:, :, ob.PV_FRACTION.start - off:ob.PV_FRACTION.stop - off] = pvf_win
    block[:, :, ob.PV_SIGNAL.start - off:ob.PV_SIGNAL.stop - off] = pvs_win
    block[:, :, ob.TIME_OF_DAY - off] = ob.normalize_minute(np.arange(T_DAY + 1))[:, None]
    return block


def noisy_exogenous_block(data: DayData, tables: FeederTables, forecast: NoisyForecast,
                          pv_timing: str = "paper") -> np.ndarray:
    """The day's exogenous observation block (as ``DayData.obs_exogenous``) with noisy
    forecasts of outdoor temperature and PV: per minute, the temperature window and every
    PV window get :class:`NoisyForecast` errors (growing with lead time) and ``pv_signal`` is
    recomputed from the noisy PV with the day's true peak. ``pv_timing="paper"``: every PV
    system's window (errors relative to its rating), summed per load into ``pv_fraction``;
    ``"spread"``: every rooftop group's window (errors relative to the rating). Lead 0 (the
    present minute) is copied from ``data.obs_exogenous``: exact."""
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
    block = _block_from_windows(t_win, pvf_win, pvs_win)
    off = OBS_EXOGENOUS.start
    perfect = data.obs_exogenous
    for field in (ob.T_OUT, ob.PV_FRACTION, ob.PV_SIGNAL):   # lead 0 exact
        block[:, :, field.start - off] = perfect[:, :, field.start - off]
    block.flags.writeable = False
    return block


def population_digest(population: HomePopulation) -> str:
    """SHA-1 of what a day's data depend on in `population` (names, loads, weights, archetypes,
    floor areas)."""
    h = hashlib.sha1("\x1f".join(population.names).encode())
    for arr in (population.load_index, population.weight, population.archetype,
                population.params.floor_area_m2):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


class TableDaySource:
    """Weather, PV and base load of a day for `population` on the feeder of `tables`.

    `weather_seed` seeds the generated clouds (the same for every controller); `home_seed`
    seeds the base load (with the day). PV timing: ``pv_timing="paper"`` delays each feeder PV
    system by `pv_offsets_min` (n_pv,) int minutes; ``"spread"`` gives each home's rooftop its
    own offset `home_pv_offset_min` (n_homes,) int. `pv_resolution` coarsens the day's
    irradiance (PV and solar gains alike). `cache_key` names everything else the data depend
    on (with the population's digest), for the per-process cache (``None``: no caching).
    """

    def __init__(self, tables: FeederTables, population: HomePopulation, *, weather_seed: int,
                 home_seed: int, pv_timing: str = "paper", pv_offsets_min: np.ndarray | None = None,
                 home_pv_offset_min: np.ndarray | None = None, pv_resolution: str = "1min",
                 cache_key: Hashable | None = None):
        if pv_timing not in ("paper", "spread"):
            raise ValueError(f"unknown pv_timing {pv_timing!r}; valid: paper, spread")
        if pv_resolution not in PV_RESOLUTIONS:
            raise ValueError(f"unknown pv_resolution {pv_resolution!r}; valid: "
                             f"{', '.join(PV_RESOLUTIONS)}")
        n_pv, n = len(tables.pv_names), population.n
        if pv_timing == "paper":
            offsets = np.zeros(n_pv, np.int64) if pv_offsets_min is None else np.asarray(pv_offsets_min)
            if offsets.shape != (n_pv,):
                raise ValueError(f"pv_offsets_min must have one offset per PV system ({n_pv},)")
        elif home_pv_offset_min is None or np.shape(home_pv_offset_min) != (n,):
            raise ValueError("pv_timing='spread' needs one rooftop offset per home")
        self.tables, self.population = tables, population
        self.weather_seed, self.home_seed = int(weather_seed), int(home_seed)
        self.pv_timing, self.pv_resolution = pv_timing, pv_resolution
        self.pv_offsets_min = offsets if pv_timing == "paper" else None
        self.home_pv_offset_min = None if pv_timing == "paper" else np.asarray(home_pv_offset_min)
        # the key names the configuration; the population's own digest makes a hand-built
        # population (another subset of homes under the same key) a different entry
        self.cache_key = None if cache_key is None else (cache_key, population_digest(population))

    def day_data(self, day: str) -> DayData:
        """:meth:`build`, memoized on (`cache_key`, day): the inputs are deterministic in
        those and read-only, so sources of one process share them."""
        parse_day(day)
        if self.cache_key is None:
            return self.build(day)
        key = (self.cache_key, day)
        data = _DAY_CACHE.get(key)
        if data is None:
            data = self.build(day)
            _DAY_CACHE[key] = data
            while len(_DAY_CACHE) > 1 and sum(map(_nbytes, _DAY_CACHE.values())) > DAY_CACHE_MAX_BYTES:
                _DAY_CACHE.pop(next(iter(_DAY_CACHE)))
        return data

    def build(self, day: str) -> DayData:
        """The day's DayData (not cached)."""
        tables, population = self.tables, self.population
        parse_day(day)
        wx = day_weather_at(day, self.weather_seed, self.pv_resolution)
        li = population.load_index
        n_loads = len(tables.load_names)
        if self.pv_timing == "paper":
            pv_kw = pv_systems_kw(tables.pv_kw_rated, self.pv_offsets_min, weather=wx, horizon=H)
            group_pvf = load_pv_fraction(pv_kw, tables)                    # (T + H, n_loads)
            group_index = np.asarray(li, dtype=np.int64)
        else:
            # each load's PV per kW without offsets, then one rooftop per home, weighted by the
            # homes it represents (its share of the load's PV rating)
            per_kw = np.broadcast_to(pv_ac_per_kw(wx)[:T_DAY + H, None], (T_DAY + H, n_loads))
            weight = np.asarray(population.weight, dtype=np.float64)
            share = weight / np.bincount(li, weights=weight, minlength=n_loads)[li]
            group_pvf, group_index, load_fraction = spread_rooftops(per_kw, li, share,
                                                                    self.home_pv_offset_min)
            pv_kw = load_fraction[:, tables.pv_load_index] * tables.pv_kw_rated     # (T + H, n_pv)
        signal = pv_signal(group_pvf)
        base = daily_baseload(population.params.floor_area_m2, is_double_wide(population.archetype),
                              seed=day_seed(self.home_seed, day), n_minutes=T_DAY + H)
        data = DayData(
            day=day,
            t_out_c=np.ascontiguousarray(wx.t_out_c[:T_DAY + H]),
            ghi_w_m2=np.ascontiguousarray(wx.ghi_w_m2[:T_DAY + H]),
            internal_w=np.ascontiguousarray(base.internal_gain_w),
            baseload_kw=np.ascontiguousarray(base.electric_kw),
            pv_kw=np.ascontiguousarray(pv_kw),
            pv_fraction_home_major=np.ascontiguousarray(group_pvf.T[group_index]),
            pv_signal_home_major=np.ascontiguousarray(signal.T[group_index]),
            obs_exogenous=exogenous_observation_block(wx.t_out_c[:T_DAY + H], group_pvf, signal),
            obs_group_index=group_index,
            group_pv_fraction=np.ascontiguousarray(group_pvf),
            weather=wx,
        )
        for arr in vars(data).values():
            if isinstance(arr, np.ndarray):
                arr.flags.writeable = False
        return data
