"""DPC training data from the project's home simulator under the paper's random schedules.

For every selected archetype, the 40 summer days of :data:`gridhvac_env.days.TRAINING_DAYS`
are simulated at 1 minute by :func:`gridhvac_env.homes.day.simulate_homes_day` (two-node
ETP home, single-speed AC, deadband thermostat, 5-minute compressor lockout, stochastic
internal gains with the heat-pump water heater). One home per archetype (its nominal
parameters) is simulated per day, all archetypes of a day in one vectorized call:

* thermostat: :func:`gridhvac_env.homes.thermostat.random_setpoint_schedule` (setpoint 22–28 °C,
  deadband 1–3 °C, held 2–4 h), drawn anew per archetype and day;
* availability: the AC is off all day on round(20 %) of each archetype's days
  (:func:`.schedule.availability_days`);
* weather: :func:`gridhvac_env.exogenous.weather.day_weather` (TMY3 Golden temperature, generated 1-min
  clouds, seeded), PV per kW from :func:`gridhvac_env.exogenous.pv.pv_ac_per_kw` and the binary signal
  of :func:`gridhvac_env.exogenous.pv.pv_signal` (PV >= 80 % of the day's peak), and the PV fraction
  itself (clipped to 0..1, for the PV-fraction variants);
* split 70 / 20 / 10 by day, stratified by availability (:func:`.schedule.split_days`).

Everything is seeded from one integer; the same seed gives the same arrays bit for bit.
"""

from __future__ import annotations

import numpy as np
from tqdm.auto import tqdm

from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.days import TRAINING_DAYS, check_training_days
from gridhvac_env.exogenous.pv import pv_ac_per_kw, pv_signal
from gridhvac_env.exogenous.weather import day_weather
from gridhvac_env.homes import N_ARCHETYPES, HomePopulation, archetype_params
from gridhvac_env.homes.day import simulate_homes_day
from gridhvac_env.homes.thermostat import random_setpoint_schedule
from gridhvac_env.seeding import Stream, stream_seed

from gridhvac_env.agents.dpc.dataset import DPCDataset
from gridhvac_env.agents.dpc.schedule import availability_days, split_days

ALL_ARCHETYPES: tuple[int, ...] = tuple(range(N_ARCHETYPES))


def check_archetypes(archetypes: list[int] | tuple[int, ...] | np.ndarray) -> np.ndarray:
    """Sorted unique archetype indices; ValueError for an empty list or one outside 0..17."""
    arr = np.asarray(sorted(set(int(a) for a in archetypes)), dtype=int)
    if arr.size == 0:
        raise ValueError("no archetypes given")
    if arr.min() < 0 or arr.max() >= N_ARCHETYPES:
        raise ValueError(f"archetypes must be in 0..{N_ARCHETYPES - 1}, got {list(archetypes)}")
    return arr


def _seed(seed: int, *keys: int) -> int:
    return stream_seed(seed, Stream.DPC_DATA, *keys)


def day_exogenous(day: str, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, object]:
    """(t_out_c, ghi_w_m2, pv_signal, weather) of `day` (first STEPS_PER_DAY minutes)."""
    wx = day_weather(day, seed=seed)
    pv_frac = pv_ac_per_kw(wx)
    signal = pv_signal(pv_frac[:, None])[:, 0]
    t = slice(0, STEPS_PER_DAY)
    return wx.t_out_c[t], wx.ghi_w_m2[t], signal[t], wx


def generate_dataset(archetypes: list[int] | tuple[int, ...] | np.ndarray = ALL_ARCHETYPES,
                     seed: int = 0, days: tuple[str, ...] = TRAINING_DAYS,
                     progress: bool = True) -> DPCDataset:
    """Simulate the training days of `archetypes` under random schedules (seeded)."""
    arch = check_archetypes(archetypes)
    days = check_training_days(days)
    n_a, n_d, n_t = arch.size, len(days), STEPS_PER_DAY
    # Schedules, availability and split depend only on (seed, archetype); the internal gains
    # and initial temperatures are drawn for the run's set of homes (same set, same data).
    rngs = {int(a): np.random.default_rng(_seed(seed, int(a))) for a in arch}
    available = np.stack([availability_days(rngs[int(a)], n_d) for a in arch])      # (A, D)
    split = np.stack([split_days(rngs[int(a)], available[i]) for i, a in enumerate(arch)])
    schedules = {}
    for a in arch:
        sched = [random_setpoint_schedule(1, n_t, rngs[int(a)]) for _ in range(n_d)]
        schedules[int(a)] = (np.stack([s[0][:, 0] for s in sched]), np.stack([s[1][:, 0] for s in sched]))
    setpoint = np.stack([schedules[int(a)][0] for a in arch])                       # (A, D, T)
    deadband = np.stack([schedules[int(a)][1] for a in arch])
    params = archetype_params(arch)
    shape = (n_a, n_d, n_t)
    out = {k: np.empty(shape, dtype=np.float32) for k in
           ("t_in_c", "t_out_c", "ghi_w_m2", "comfort_low_c", "comfort_high_c", "hvac_kw")}
    ac_on = np.empty(shape, dtype=np.uint8)
    signal = np.empty(shape, dtype=np.uint8)
    pv_fraction = np.empty(shape, dtype=np.float32)
    for d, day in enumerate(tqdm(days, desc="DPC data (days)", disable=not progress, leave=False)):
        t_out, ghi, sig, wx = day_exogenous(day, _seed(seed, 1000 + d))
        population = HomePopulation(
            names=tuple(f"archetype_{a:02d}" for a in arch), load_index=np.zeros(n_a, dtype=int),
            weight=np.ones(n_a), archetype=arch, params=params,
            setpoint_c=setpoint[:, d, 0].astype(np.float64), deadband_c=deadband[:, d, 0].astype(np.float64))
        trace = simulate_homes_day(population, wx, seed=_seed(seed, 2000 + d), n_steps=n_t,
                                   setpoint_c=setpoint[:, d].T, deadband_c=deadband[:, d].T,
                                   ac_available=available[:, d])
        out["t_in_c"][:, d] = trace.t_air_c.T
        out["comfort_low_c"][:, d] = trace.comfort_low_c.T
        out["comfort_high_c"][:, d] = trace.comfort_high_c.T
        out["hvac_kw"][:, d] = trace.hvac_kw.T
        out["t_out_c"][:, d] = t_out[None, :]
        out["ghi_w_m2"][:, d] = ghi[None, :]
        ac_on[:, d] = trace.ac_on.T
        signal[:, d] = sig[None, :].astype(np.uint8)
        pv_fraction[:, d] = np.clip(pv_ac_per_kw(wx)[:n_t], 0.0, 1.0)[None, :]
    day_ids = np.array([TRAINING_DAYS.index(d) if d in TRAINING_DAYS else -1 for d in days])
    return DPCDataset(archetypes=arch, days=np.tile(day_ids, (n_a, 1)), split=split,
                      ac_available=available, ac_on=ac_on, pv_signal=signal, seed=int(seed),
                      pv_fraction=pv_fraction, **out)


def load_or_generate_dataset(data: str | None, archetypes, seed: int, progress: bool = True):
    """The training data of `archetypes`: the dataset file `data` (written by `gridhvac dpc
    data`; ValueError naming the archetypes it lacks; a note on stderr if its seed is not
    `seed`), or a fresh one generated with `seed` when `data` is None."""
    import sys

    from gridhvac_env.agents.dpc.dataset import DPCDataset

    if data is None:
        return generate_dataset(archetypes, seed=seed, progress=progress)
    ds = DPCDataset.load(data)
    have = {int(a): i for i, a in enumerate(ds.archetypes)}
    missing = [int(a) for a in archetypes if int(a) not in have]
    if missing:
        raise ValueError(f"{data} has no data for archetypes {missing}")
    ds = ds.select([have[int(a)] for a in archetypes])
    if ds.seed != seed:
        print(f"note: dataset seed {ds.seed} differs from --seed {seed}", file=sys.stderr)
    return ds
