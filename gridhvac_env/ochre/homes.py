"""OCHRE dwellings as a home model: minute steps, the AC switched on/off from outside.

:class:`OchreHomes` has the shape of the env's home model (``precompute_day`` / ``initial_state``
/ ``step``) so the same thermostat code drives OCHRE and the ETP homes. Each home is an OCHRE
``Dwelling`` built from one of OCHRE's shipped HPXML files (``SHIPPED_HOMES``; envelope as OCHRE's
multi-node RC network, humidity model, single-speed AC or heat pump with its biquadratic
performance curves, duct losses, appliances, occupants and water heater from its schedule file),
on the env's Golden TMY3 day (:mod:`.weather`), at 1 minute.

Control: every minute each cooling unit gets OCHRE's external ``Duty Cycle`` 1 (on) or 0 (off)
for the whole minute, exactly the ``applied_on`` that the caller's lockout let through; heating
is held off (its thermostat setpoint is held at ``HEATING_OFF_SETPOINT_C``). OCHRE's own thermostat and minimum on/off times are not used.

Start of day: OCHRE builds a dwelling for a fixed day, so :meth:`precompute_day` comes first.
:meth:`initial_state` then builds the dwellings (OCHRE's stochastic appliance events seeded),
runs the day once under a deadband thermostat at the warm-up bounds (OCHRE's own way to reach a
realistic state, its ``initialization_time``, with our controller), rewinds the clock, and keeps a
snapshot so a second call with the same seed restarts from the same state bit for bit.

:meth:`save_state` / :meth:`restore_state` copy and put back the whole state mid-day (a deep copy
of OCHRE's Python objects: that is the only way; OCHRE 0.9.2 has no state API). What OCHRE does
not allow: setting a state it did not reach itself (e.g. an indoor temperature: we only read it),
random access in time (``step`` goes minute 0, 1, 2, ... in order; only a restored copy goes
back), or changing the day of a built dwelling. It seeds numpy's
global random generator; we restore that generator's state after each build. Same seed, same
numbers bit for bit within a process; across processes too only with the same ``PYTHONHASHSEED``
(OCHRE's RC model eliminates its floating nodes in Python set order, so with a random hash seed
the last 1-2 digits move: measured 23.484286206793175 / ...207 / ...23 °C after 2 h).
"""

from __future__ import annotations

import contextlib
import copy
import datetime as dt
import io
import os
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.exogenous.weather import DayWeather, day_weather
from gridhvac_env.homes.thermostat import NO_LOCKOUT_MIN, CompressorLockout, deadband_request
from gridhvac_env.ochre._compat import fix_event_times, require_ochre
from gridhvac_env.ochre.weather import day_start, mains_and_ground_c, weather_metadata, write_weather_file
from gridhvac_env.seeding import Stream, stream_seed


HEATING_OFF_SETPOINT_C = 5.0
"""Heating setpoint sent to OCHRE every minute so that no heater runs in these summer days (°C)."""


@dataclass(frozen=True)
class OchreHome:
    """One of OCHRE's shipped HPXML homes (files in OCHRE's ``defaults/Input Files``)."""

    name: str
    hpxml_file: str
    schedule_file: str
    description: str


SHIPPED_HOMES: tuple[OchreHome, ...] = (
    OchreHome("bldg0112631_up00", "bldg0112631-up00.xml", "bldg0112631_schedule.csv",
              "ResStock single-family house (conditioned basement, attic, garage): central AC + gas furnace"),
    OchreHome("bldg0112631_up11", "bldg0112631-up11.xml", "bldg0112631_schedule.csv",
              "the same house after ResStock upgrade 11: air-source heat pump, heat-pump water heater"),
    OchreHome("beopt_example", "BEopt_example.xml", "BEopt_example_schedule.csv",
              "BEopt example house (slab, attic): air-source heat pump"),
)


def home_names() -> tuple[str, ...]:
    """Names of the shipped OCHRE homes."""
    return tuple(h.name for h in SHIPPED_HOMES)


def select_homes(names: Sequence[str] | None) -> tuple[OchreHome, ...]:
    """The shipped homes called `names` (all by default); ValueError naming the known ones."""
    if names is None:
        return SHIPPED_HOMES
    by_name = {h.name: h for h in SHIPPED_HOMES}
    unknown = [n for n in names if n not in by_name]
    if unknown or not names:
        raise ValueError(f"unknown OCHRE home(s) {unknown or '(none given)'}; known: {', '.join(by_name)}")
    return tuple(by_name[n] for n in dict.fromkeys(names))


@dataclass
class _Step:
    """What OCHRE reported for the last minute, (n,) each."""

    t_air_c: np.ndarray
    hvac_kw: np.ndarray
    internal_gain_w: np.ndarray
    t_out_c: np.ndarray


class OchreHomes:
    """n OCHRE dwellings stepped together, one minute per :meth:`step`.

    `warmup_low_c`, `warmup_high_c`: (n,) comfort bounds of the deadband thermostat used for the
    warm-up day (°C); `warmup_minutes` how much of the day the warm-up runs (default all of it).
    Call :meth:`precompute_day`, then :meth:`initial_state`, then :meth:`step`
    for minutes 0, 1, ... of the day.
    """

    def __init__(self, homes: Sequence[OchreHome] = SHIPPED_HOMES, warmup_low_c: np.ndarray | float = 23.0,
                 warmup_high_c: np.ndarray | float = 25.0, lockout: CompressorLockout | None = None,
                 warmup_minutes: int = STEPS_PER_DAY):
        self._ochre = require_ochre()
        self.homes = tuple(homes)
        if not self.homes:
            raise ValueError("no OCHRE homes given")
        n = len(self.homes)
        self.warmup_low_c = np.broadcast_to(np.asarray(warmup_low_c, dtype=np.float64), (n,)).copy()
        self.warmup_high_c = np.broadcast_to(np.asarray(warmup_high_c, dtype=np.float64), (n,)).copy()
        if not np.all(self.warmup_low_c < self.warmup_high_c):
            raise ValueError("warmup_low_c must be below warmup_high_c for every home")
        self.lockout = lockout or CompressorLockout()
        if not 0 <= int(warmup_minutes) <= STEPS_PER_DAY:
            raise ValueError(f"warmup_minutes must be in [0, {STEPS_PER_DAY}], got {warmup_minutes}")
        self.warmup_minutes = int(warmup_minutes)
        self.weather: DayWeather | None = None
        self.log = io.StringIO()          # what OCHRE printed (warnings); it writes to stdout
        self._snapshots: dict[int, tuple[list, np.ndarray]] = {}
        self._dwellings: list = []
        self._minute = 0
        self.last: _Step | None = None

    @property
    def n(self) -> int:
        """Number of homes."""
        return len(self.homes)

    @property
    def names(self) -> tuple[str, ...]:
        """Home names, in order."""
        return tuple(h.name for h in self.homes)

    # -- day and start ----------------------------------------------------------------------
    def precompute_day(self, day: str, weather: DayWeather | None = None, seed: int = 0) -> DayWeather:
        """Fix the day (and its weather: the env's ``day_weather(day, seed=seed)`` by default)."""
        self.weather = weather if weather is not None else day_weather(day, seed=seed)
        if self.weather.day != day:
            raise ValueError(f"weather is for {self.weather.day}, not {day}")
        self._snapshots.clear()
        self._dwellings = []
        return self.weather

    def initial_state(self, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Build, warm up and rewind the dwellings; returns (t_air_c (n,), ac_on (n,) bool) at minute 0."""
        if self.weather is None:
            raise ValueError("call precompute_day(day) before initial_state()")
        if seed not in self._snapshots:
            dwellings = [self._build(h, i, seed) for i, h in enumerate(self.homes)]
            ac_on = self._warm_up(dwellings)
            self._snapshots[seed] = (dwellings, ac_on)
        dwellings, ac_on = self._snapshots[seed]
        self._dwellings = copy.deepcopy(dwellings)
        self._minute = 0
        self.last = None
        return self.t_air_c(), ac_on.copy()

    def _build(self, home: OchreHome, index: int, seed: int):
        from ochre import Dwelling  # noqa: PLC0415 - optional extra
        from ochre.utils import default_input_path  # noqa: PLC0415

        wx = self.weather
        mains_c, ground_c = mains_and_ground_c(wx.day)
        inputs = os.path.join(default_input_path, "Input Files")
        global_rng = np.random.get_state()
        with tempfile.TemporaryDirectory(prefix="gridhvac_ochre_") as tmp, self._quiet():
            weather_file = write_weather_file(wx, os.path.join(tmp, f"weather_{wx.day}.csv"))
            dwelling = Dwelling(
                name=home.name, start_time=day_start(wx.day), time_res=dt.timedelta(minutes=1),
                duration=dt.timedelta(days=1), hpxml_file=os.path.join(inputs, home.hpxml_file),
                hpxml_schedule_file=os.path.join(inputs, home.schedule_file),
                weather_file=str(weather_file), weather_metadata=weather_metadata(),
                seed=stream_seed(seed, index, Stream.OCHRE),
                verbosity=0, save_results=False, **{"Mains Temperature (C)": mains_c,
                                                    "Ground Temperature (C)": ground_c})
        np.random.set_state(global_rng)
        if dwelling.get_equipment_by_end_use("HVAC Cooling") is None:
            raise ValueError(f"OCHRE home {home.name} has no cooling equipment")
        fix_event_times(dwelling)
        return dwelling

    def _warm_up(self, dwellings: list) -> np.ndarray:
        saved, self._dwellings = self._dwellings, dwellings
        on = np.zeros(self.n, dtype=bool)
        minutes = np.full(self.n, NO_LOCKOUT_MIN, dtype=np.int64)
        t_air = self.t_air_c()
        for m in range(self.warmup_minutes):
            request = deadband_request(t_air, self.warmup_low_c, self.warmup_high_c, on)
            on, _, minutes = self.lockout.apply(request, on, minutes)
            self._minute = m
            t_air, _ = self.step(on, m)
        with self._quiet():
            for d in dwellings:
                d.reset_time()
        self._dwellings = saved
        return on

    def save_state(self) -> tuple[list, int]:
        """A copy of every dwelling and the clock (about 40 ms per house); see :meth:`restore_state`."""
        if not self._dwellings:
            raise ValueError("call initial_state() before save_state()")
        return copy.deepcopy(self._dwellings), self._minute

    def restore_state(self, state: tuple[list, int]) -> None:
        """Go back to a state from :meth:`save_state` (the same object can be restored again)."""
        dwellings, minute = state
        if len(dwellings) != self.n:
            raise ValueError(f"state holds {len(dwellings)} dwellings, this model has {self.n}")
        self._dwellings = copy.deepcopy(dwellings)
        self._minute = int(minute)
        self.last = None

    def rated(self) -> list[dict[str, float]]:
        """Per home: conditioned (indoor-zone) volume m³ and the cooling unit's rated capacity W
        (thermal), COP and blower W, as OCHRE read them from the HPXML file."""
        if not self._dwellings:
            raise ValueError("call initial_state() before rated()")
        out = []
        for d in self._dwellings:
            ac = d.get_equipment_by_end_use("HVAC Cooling")
            out.append({"volume_m3": float(d.envelope.indoor_zone.volume),
                        "ac_capacity_w": float(ac.capacity_list[-1]), "ac_cop": float(1.0 / ac.eir_list[-1]),
                        "fan_w": float(ac.fan_power_list[-1])})
        return out

    # -- minute steps ---------------------------------------------------------------------
    def t_air_c(self) -> np.ndarray:
        """Indoor air temperature of every home now (°C), (n,)."""
        return np.array([d.envelope.indoor_zone.temperature for d in self._dwellings])

    def step(self, applied_on: np.ndarray, minute: int) -> tuple[np.ndarray, np.ndarray]:
        """Run minute `minute` with the AC of each home on or off; returns (t_air_c, hvac_kw), (n,) each.

        t_air_c is the indoor air at the end of the minute; hvac_kw the cooling unit's electric
        power during it (compressor, fan, crankcase heater). ``self.last`` also holds the internal
        sensible gains (occupants + non-HVAC equipment, OCHRE's definition) and the outdoor
        temperature OCHRE used.
        """
        on = np.asarray(applied_on, dtype=bool)
        if on.shape != (self.n,):
            raise ValueError(f"applied_on must have shape ({self.n},), got {on.shape}")
        if not self._dwellings:
            raise ValueError("call initial_state() before step()")
        if minute != self._minute or minute >= STEPS_PER_DAY:
            raise ValueError(f"OCHRE steps in order: expected minute {self._minute}, got {minute}")
        t_air, kw, gain, t_out = (np.empty(self.n) for _ in range(4))
        with self._quiet():
            for i, d in enumerate(self._dwellings):
                d.update(control_signal={"HVAC Cooling": {"Duty Cycle": 1.0 if on[i] else 0.0},
                                         "HVAC Heating": {"Setpoint": HEATING_OFF_SETPOINT_C}})
                env = d.envelope
                t_air[i] = env.indoor_zone.temperature
                kw[i] = d.get_equipment_by_end_use("HVAC Cooling").electric_kw
                gain[i] = (env.current_schedule.get("Occupancy (Persons)", 0) * env.occupancy_sensible_gain
                           + env.indoor_zone.internal_sens_gain)
                t_out[i] = env.current_schedule["Ambient Dry Bulb (C)"]
        self._minute = minute + 1
        self.last = _Step(t_air, kw, gain, t_out)
        return t_air.copy(), kw.copy()

    @contextlib.contextmanager
    def _quiet(self):
        """OCHRE's prints go to ``self.log``; the deprecation warnings its code raises are hidden."""
        with contextlib.redirect_stdout(self.log), warnings.catch_warnings():
            warnings.filterwarnings("ignore", module=r"ochre(\.|$)")
            yield
