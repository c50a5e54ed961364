"""One day of every home under a deadband thermostat (no feeder): the homes-only simulator.

Used by ``gridhvac homes day`` and to generate thermal-model training data (random
thermostat schedules, the AC made unavailable on some days). The per-minute loop advances all
homes at once (:class:`~gridhvac_env.homes.HomeThermalModel`); nothing loops over homes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.exogenous.baseload import BaseloadDay, daily_baseload
from gridhvac_env.exogenous.weather import DayWeather
from gridhvac_env.homes import HomePopulation, HomeThermalModel, initial_state, is_double_wide
from gridhvac_env.homes.thermostat import NO_LOCKOUT_MIN, CompressorLockout, deadband_request


@dataclass(frozen=True)
class HomesDayTrace:
    """Per-minute results, time-major (n_steps, n_homes) unless noted."""

    t_air_c: np.ndarray        # indoor air temperature at the start of each minute
    t_mass_c: np.ndarray
    ac_on: np.ndarray          # bool, AC state during each minute
    hvac_kw: np.ndarray        # electrical AC power
    baseload_kw: np.ndarray    # non-HVAC electrical load
    comfort_low_c: np.ndarray
    comfort_high_c: np.ndarray
    t_out_c: np.ndarray        # (n_steps,)
    ghi_w_m2: np.ndarray       # (n_steps,)


def simulate_homes_day(
    population: HomePopulation,
    weather: DayWeather,
    *,
    seed: int = 0,
    n_steps: int = STEPS_PER_DAY,
    setpoint_c: np.ndarray | None = None,
    deadband_c: np.ndarray | None = None,
    ac_available: np.ndarray | None = None,
    baseload: BaseloadDay | None = None,
    lockout: CompressorLockout | None = None,
    progress: bool = False,
) -> HomesDayTrace:
    """Simulate `n_steps` minutes of all homes under the deadband thermostat (seeded).

    `setpoint_c` / `deadband_c`: (n,) or (n_steps, n) schedules (default: the population's);
    `ac_available` (n,) bool: homes whose AC stays off all day (training days without HVAC).
    `progress` shows a tqdm bar on stderr.
    """
    n = population.n
    if n_steps < 1 or n_steps > weather.n_minutes:
        raise ValueError(f"n_steps must be in 1..{weather.n_minutes}, got {n_steps}")
    sp = np.broadcast_to(population.setpoint_c if setpoint_c is None else setpoint_c, (n_steps, n))
    db = np.broadcast_to(population.deadband_c if deadband_c is None else deadband_c, (n_steps, n))
    low, high = sp - db / 2.0, sp + db / 2.0
    avail = np.ones(n, bool) if ac_available is None else np.asarray(ac_available, bool)
    if avail.shape != (n,):
        raise ValueError(f"ac_available must have shape ({n},)")
    base = baseload or daily_baseload(population.params.floor_area_m2, is_double_wide(population.archetype), seed=seed,
                                      n_minutes=n_steps)
    model = HomeThermalModel(population.params)
    lock = lockout or CompressorLockout()
    t_air, t_mass, ac_on = initial_state(population, seed)
    minutes = np.full(n, NO_LOCKOUT_MIN, dtype=np.int64)  # long since the last switch
    out_air = np.empty((n_steps, n))
    out_mass = np.empty((n_steps, n))
    out_on = np.empty((n_steps, n), dtype=bool)
    out_kw = np.empty((n_steps, n))
    for t in tqdm(range(n_steps), desc="homes day", unit="min", disable=not progress, leave=False):
        request = deadband_request(t_air, low[t], high[t], ac_on) & avail
        ac_on, _, minutes = lock.apply(request, ac_on, minutes)
        out_air[t], out_mass[t], out_on[t] = t_air, t_mass, ac_on
        t_air, t_mass, out_kw[t] = model.step(t_air, t_mass, ac_on, weather.t_out_c[t],
                                              weather.ghi_w_m2[t], base.internal_gain_w[t])
    return HomesDayTrace(
        t_air_c=out_air, t_mass_c=out_mass, ac_on=out_on, hvac_kw=out_kw,
        baseload_kw=np.asarray(base.electric_kw[:n_steps]),
        comfort_low_c=np.asarray(low), comfort_high_c=np.asarray(high),
        t_out_c=weather.t_out_c[:n_steps], ghi_w_m2=weather.ghi_w_m2[:n_steps],
    )
