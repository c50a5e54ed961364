"""PRIVILEGED read-only view of the simulator, for the MPC oracle only.

``env.unwrapped.oracle()`` (Gymnasium) / ``penv.oracle()`` (PettingZoo) return an
:class:`OracleView`: the true thermal model, the whole day's exogenous inputs including the
horizon tail, and the current physical state. A real controller has none of this; an agent
that uses it is an *oracle* (a bound on what a controller could reach on its objective): the
leaderboard lists it as an oracle (``mpc-oracle``), outside the controllers' ranking.

Every array is read-only (``flags.writeable`` is False): day arrays are views of the
episode's data, state arrays are copies taken at the call. Index ``m`` of a day array is
minute of day ``m`` (0 .. 1440 + 30 - 1, the tail running into the next day); the next step
simulates minute ``minute``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gridhvac_env.homes import HomePopulation
from gridhvac_env.homes.thermostat import CompressorLockout
from gridhvac_env.types import AffineHomes

if TYPE_CHECKING:
    from gridhvac_env.sim.core import CoSimulation


@dataclass(frozen=True)
class OracleView:
    """Snapshot of the simulator (see module docstring); shapes per field."""

    population: HomePopulation        # the homes (names, load_index, weight, params, setpoints)
    thermal_model: AffineHomes | None # the env's home model if it has the affine capability
    #   (``affine_step``: x' = A x + c(u), what MPC plans on; ETP homes), else None (OCHRE)
    lockout: CompressorLockout        # the compressor lockout the env applies
    day: str                          # "MM-DD"
    minute: int                       # minute of day the next step simulates
    end_minute: int                   # the episode is truncated when `minute` reaches it
    t_out_c: np.ndarray               # (T + H,) outdoor temperature, °C
    ghi_w_m2: np.ndarray            # (T + H,) irradiance used for solar gains, W/m²
    internal_w: np.ndarray            # (T + H, n_homes) internal heat gains, W
    baseload_kw: np.ndarray           # (T + H, n_homes) non-HVAC load of one home, kW
    pv_kw: np.ndarray                 # (T + H, n_pv) PV power per PV system, kW
    pv_fraction: np.ndarray           # (T + H, n_homes) PV of the home's load / rated kW
    pv_signal: np.ndarray             # (T + H, n_homes) 0/1 PV >= 80 % of the day's peak
    comfort_low_c: np.ndarray         # (n_homes,) °C
    comfort_high_c: np.ndarray        # (n_homes,) °C
    t_air_c: np.ndarray               # (n_homes,) indoor air now, °C
    t_mass_c: np.ndarray | None       # (n_homes,) building mass now, °C (None: no such state)
    ac_on: np.ndarray                 # (n_homes,) bool AC state now
    minutes_in_state: np.ndarray      # (n_homes,) int minutes since the last AC switch
    locked: np.ndarray                # (n_homes,) bool: a switch now would be overridden


def _ro(a: np.ndarray, copy: bool = False) -> np.ndarray:
    v = np.array(a, copy=True) if copy else np.asarray(a).view()
    v.flags.writeable = False
    return v


def make_oracle_view(core: CoSimulation) -> OracleView:
    """Build the read-only view of `core` now."""
    d = core.data
    return OracleView(
        population=core.population,
        thermal_model=core.homes if isinstance(core.homes, AffineHomes) else None,
        lockout=core.lockout,
        day=core.day,
        minute=core.minute,
        end_minute=core.start_minute + core.episode_minutes,
        t_out_c=_ro(d.t_out_c),
        ghi_w_m2=_ro(d.ghi_w_m2),
        internal_w=_ro(d.internal_w),
        baseload_kw=_ro(d.baseload_kw),
        pv_kw=_ro(d.pv_kw),
        pv_fraction=_ro(d.pv_fraction_home_major.T),
        pv_signal=_ro(d.pv_signal_home_major.T),
        comfort_low_c=_ro(core.comfort_low_c, copy=True),
        comfort_high_c=_ro(core.comfort_high_c, copy=True),
        t_air_c=_ro(core.t_air_c, copy=True),
        t_mass_c=_ro(core.t_mass_c, copy=True) if "t_mass_c" in core.homes.state_names else None,
        ac_on=_ro(core.ac_on, copy=True),
        minutes_in_state=_ro(core.minutes_in_state, copy=True),
        locked=_ro(core.lockout.locked(core.ac_on, core.minutes_in_state), copy=True),
    )
