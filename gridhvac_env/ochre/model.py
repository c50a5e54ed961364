"""OCHRE dwellings as the co-simulation's home model (``home_model="ochre"``; extra ``ochre``).

:class:`OchreHomeModel` implements :class:`gridhvac_env.types.HomeModel` over
:class:`~gridhvac_env.ochre.homes.OchreHomes`: every home of the env's population is its own
OCHRE ``Dwelling``, built from OCHRE's shipped HPXML home ``SHIPPED_HOMES[i % 3]`` (home i in
agent order; the population's archetype and ETP parameters are not used, its comfort band is:
it is the band of the warm-up thermostat and of the comfort metrics), on the day's weather
(``DayData.weather``: the same Golden TMY3 day and clouds the ETP homes see).

Per minute: OCHRE runs the minute with each AC on or off as the core's lockout applied it; the
home sends ``(OCHRE's cooling kW + the day source's base load) x weight`` to the feeder (OCHRE's
own appliances heat the house, but the feeder sees the project's base load, so the grid side
stays comparable with the ETP homes).

What it cannot do (documented in docs/homes.md and docs/extending.md):

* retry after a feeder failure: OCHRE's state advances inside ``step`` and copying it every
  minute would cost ~40 ms per house; ``retry_safe`` is False, so a ``FeederError`` during a step
  ends the episode (``reset()`` needed);
* start at any minute cheaply: OCHRE steps minute 0, 1, 2, ... in order, so an episode starting
  at ``start_minute`` m first runs minutes 0..m-1 under the deadband thermostat at the comfort
  band (the same controller as the warm-up);
* an affine model: no ``affine_step``, so the MPC oracle refuses it;
* speed: about 2 ms per home and minute, plus about 4 s per home to build and warm up at the
  first reset of a seed (OCHRE 0.9.2, measured in docs/extending.md): validation, not training.
"""

from __future__ import annotations

import numpy as np

from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.homes import HomePopulation
from gridhvac_env.homes.thermostat import NO_LOCKOUT_MIN, CompressorLockout, deadband_request
from gridhvac_env.ochre._compat import require_ochre
from gridhvac_env.ochre.homes import SHIPPED_HOMES, OchreHomes
from gridhvac_env.types import DayData, HomeState


class _OchreDay:
    """What :meth:`OchreHomeModel.precompute_day` hands back to the steps."""

    def __init__(self, data: DayData, weight: np.ndarray):
        self.data = data
        self.weight = np.asarray(weight, dtype=np.float64)       # (n,)


class OchreHomeModel:
    """The population's homes as OCHRE dwellings (see the module docstring)."""

    retry_safe = False
    state_names = ("t_air_c",)
    require = staticmethod(require_ochre)
    """Raises a one-line ValueError naming the 'ochre' extra when OCHRE is not installed."""

    def __init__(self, population: HomePopulation, warmup_minutes: int = STEPS_PER_DAY):
        self.population = population
        self.n_homes = population.n
        self.lockout = CompressorLockout()
        houses = [SHIPPED_HOMES[i % len(SHIPPED_HOMES)] for i in range(population.n)]
        self.ochre = OchreHomes(houses, warmup_low_c=population.comfort_low_c,
                                warmup_high_c=population.comfort_high_c, lockout=self.lockout,
                                warmup_minutes=warmup_minutes)
        self._last_kw = np.zeros(population.n)                  # (n,) cooling kW of the last minute

    def precompute_day(self, data: DayData, weight: np.ndarray) -> _OchreDay:
        """Fix OCHRE's day (the dwellings are built at the first reset of the day)."""
        if data.weather is None:
            raise ValueError("OchreHomeModel needs DayData.weather (the day source's DayWeather)")
        if self.ochre.weather is None or self.ochre.weather.day != data.day or self.ochre.weather is not data.weather:
            self.ochre.precompute_day(data.day, weather=data.weather)
        return _OchreDay(data, weight)

    def initial_state(self, day: _OchreDay, seed: int, start_minute: int = 0) -> tuple[HomeState, np.ndarray]:
        """Build and warm up the dwellings (cached per seed), then run minutes 0..start_minute-1
        under the deadband thermostat at the comfort band; ((t_air_c,), ac_on) at start_minute."""
        t_air, on = self.ochre.initial_state(seed)
        minutes = np.full(self.n_homes, NO_LOCKOUT_MIN, dtype=np.int64)
        low, high = self.population.comfort_low_c, self.population.comfort_high_c
        self._last_kw = np.zeros(self.n_homes)
        for m in range(int(start_minute)):
            request = deadband_request(t_air, low, high, on)
            on, _, minutes = self.lockout.apply(request, on, minutes)
            t_air, self._last_kw = self.ochre.step(on, m)
        return (t_air,), np.asarray(on, dtype=bool).copy()

    def start_feeder_kw(self, day: _OchreDay, state: HomeState, ac_on: np.ndarray, minute: int) -> np.ndarray:
        """(n,) kW sent at the start minute: the last cooling kW where the AC runs, plus base load."""
        hvac = np.where(ac_on, self._last_kw, 0.0)
        return (hvac + day.data.baseload_kw[minute]) * day.weight

    def step(self, day: _OchreDay, state: HomeState, applied_on: np.ndarray,
             minute: int) -> tuple[HomeState, np.ndarray, np.ndarray]:
        """OCHRE's minute: ((t_air_c,), cooling kW (n,), feeder kW (n,)); advances the dwellings."""
        t_air, kw = self.ochre.step(applied_on, minute)
        if not (np.isfinite(kw).all() and kw.min() >= 0.0 and np.isfinite(t_air).all()):
            raise ValueError(f"OCHRE returned non-finite or negative values at minute {minute}")
        self._last_kw = kw
        return (t_air,), kw, (kw + day.data.baseload_kw[minute]) * day.weight
