"""The parts a co-simulation is composed of, as small typed descriptions.

:class:`gridhvac_env.sim.core.CoSimulation` receives three parts, built from a scenario row by
:func:`gridhvac_env.sim.compose.compose` (docs/extending.md):

* FeederSpec (feeder area): what the generic feeder code needs to know about one feeder. Each
  feeder package ``gridhvac_env.feeders.<name>`` has a factory ``spec()`` that returns one;
  ``gridhvac_env.feeders.feeder_spec(name)`` finds it. Every fact particular to a feeder lives in
  its package (tables + factory), never in the generic code.
* :class:`HomeModel`: the homes behind the feeder's residential loads (ETP:
  :class:`gridhvac_env.homes.EtpHomes`; OCHRE: :class:`gridhvac_env.ochre.model.OchreHomeModel`).
  :class:`AffineHomes` is the optional capability ``x' = A x + c(u)`` that the MPC oracle, the
  oracle view and the DPC closed loop check for.
* :class:`DaySource`: weather, PV and base load of a day, as a :class:`DayData`
  (:class:`gridhvac_env.exogenous.daysource.TableDaySource`).
* :class:`FeederBackend`: the solved feeder one core steps, whatever computes it (OpenDSS:
  :class:`gridhvac_env.grid.feeder.Feeder`, arrays ``(n,)``; torch:
  :class:`gridhvac_env.torchfeeder.BatchedFeeder`, tensors ``(B, n)``).

Also here: :class:`HomeInfo`, the public nameplate of a home (agents and envs both use it, so it
lives below both). This module imports only numpy and the standard library at run time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # annotations only: types never imports the core at run time
    from gridhvac_env.grid.build import FeederNetwork


# --- HomeInfo ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HomeInfo:
    """Public nameplate of one simulated home (what a real controller would be told)."""

    agent: str          # agent id: the load name lower-case + index, e.g. "s12_07"
    load: str           # feeder load the home feeds, e.g. "S12"
    bus: str            # feeder bus of that load, e.g. "12"
    archetype: int      # building-model archetype index, 0..17
    weight: float       # number of real homes this instance represents


# --- FeederSpec ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class FeederValidation:
    """How ``gridhvac feeder validate <name>`` checks the unmodified feeder.

    The feeder is solved as a snapshot with the regulator taps fixed at ``published_tap``
    (regulators.csv) and every node of `reference_file` (CSV: node, phase A/B/C, vmag_pu,
    vang_deg) is compared; then once with the regulator controls running free
    (``controlmode=static``), whose taps are reported (and compared with regulators.csv's
    ``reference_free_tap`` when `compare_free_running_taps`).
    """

    reference: str                          # what the reference is, in words
    reference_file: str                     # CSV in the feeder folder
    bound_pu: float                         # max |V - V_ref| allowed (p.u.)
    node_aliases: Mapping[str, str] = field(default_factory=dict)   # reference node -> model bus
    not_modelled: tuple[str, ...] = ()      # reference nodes without a model counterpart
    free_run_max_control_iter: int = 100    # MaxControlIter of the free-running solve
    free_run_max_tap_change: int | None = None   # RegControl MaxTapChange there (None: OpenDSS's 16)
    compare_free_running_taps: bool = False


@dataclass(frozen=True, eq=False)
class FeederSpec:
    """One feeder: where its tables are and the facts the generic code must not hard-code."""

    name: str                                # id: the package name, e.g. "ieee34"
    title: str                               # for figures and docs, e.g. "IEEE 34-bus"
    folder: Path                             # the feeder's tables (CSV + circuit.toml)
    source_bus: str                          # bus of the OpenDSS source (Vsource)
    source_held_buses: tuple[str, ...]       # buses the source holds at its set point (no customer)
    no_customer_buses: tuple[str, ...]       # other model buses no customer sees (open switch ends)
    regulator_aliases: Mapping[str, str]     # display name "<bank>.<phases>" -> RegControl element
    regulator_banks: Mapping[str, tuple[str, ...]]   # bank -> its RegControl elements
    panel_loads: tuple[str, ...]             # residential loads the "panel" figures show
    validation: FeederValidation
    prepare_network: Callable[[FeederNetwork], FeederNetwork] | None = None
    """Feeder-specific modelling applied to the tables before the circuit is built (IEEE 34:
    the Mod-2 split of segments that carry a distributed load at their mid-point)."""

    @property
    def panel_load(self) -> str:
        """The residential load of the default panel figure (IEEE 34: its bus 890 load)."""
        return self.panel_loads[0]

    @property
    def regulator_names(self) -> tuple[str, ...]:
        """Display names of the regulators, in regulators.csv order."""
        return tuple(self.regulator_aliases)

    def is_customer_node(self, node: str) -> bool:
        """Whether node ``"<bus>.<phase>"`` (or a bus name) is one a customer sees."""
        bus = node.split(".")[0].lower()
        return bus not in self.source_held_buses and bus not in self.no_customer_buses


# --- FeederBackend -------------------------------------------------------------------------------

@runtime_checkable
class FeederBackend(Protocol):
    """A feeder a core steps one minute at a time, built from its network by the composition
    root (arrays of the backend's library: numpy ``(n,)`` for one feeder, torch ``(B, n)`` for B).

    Inputs in the orders of the feeder's ``FeederTables``: kW per residential load
    (``load_names``) and kW per PV system (``pv_names``). A failed solve raises the backend's
    error and leaves the feeder as before the step.
    """

    @property
    def minute(self) -> int:
        """Minute of day of the next step."""
        ...

    def reset(self, residential_kw: Any = None, pv_kw: Any = None, *, start_minute: int = 0) -> None:
        """Back to `start_minute`: the regulators settle on these injections (kW)."""
        ...

    def step(self, residential_kw: Any, pv_kw: Any) -> None:
        """Solve the next minute with these injections (kW)."""
        ...

    def voltages_pu(self) -> Any:
        """Every node's voltage magnitude after the last solve, p.u."""
        ...

    def load_voltages_pu(self) -> Any:
        """Each residential load's voltage (mean over its nodes), p.u."""
        ...

    def tap_positions(self) -> Any:
        """Regulator tap positions (int, -16..16)."""
        ...

    def capacitor_states(self) -> Any:
        """Capacitors in service (0/1)."""
        ...

    def substation_power(self) -> Any:
        """Power drawn at the substation, (kW, kvar)."""
        ...

    def losses_kw(self) -> Any:
        """Active losses of the feeder, kW."""
        ...


# --- DaySource -----------------------------------------------------------------------------------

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
    weather: Any = None                  # the gridhvac_env.exogenous.weather.DayWeather it came from
    #   (a home model that needs more than t_out / GHI, e.g. OCHRE, reads it)


@runtime_checkable
class DaySource(Protocol):
    """Weather, PV and base load of a day for one feeder and one population of homes."""

    def day_data(self, day: str) -> DayData:
        """The day's exogenous inputs (read-only arrays; deterministic in the day)."""
        ...


# --- HomeModel -----------------------------------------------------------------------------------

HomeState = tuple  # tuple of (n_homes,) float arrays; element 0 is the indoor air, °C


@runtime_checkable
class HomeModel(Protocol):
    """The homes behind the feeder's residential loads, stepped one minute at a time.

    The core calls :meth:`precompute_day` once per day, :meth:`initial_state` at reset, and per
    minute :meth:`step`, which *proposes* the state after the minute; the core commits it only
    after the feeder solved, so a failed feeder step leaves the homes as they were when
    ``retry_safe`` is True. A model that advances internal state in ``step`` sets it False: the
    core then ends the episode on a feeder failure, and asks ``start_feeder_kw(day, state,
    ac_on, minute) -> (n,)`` for the load the regulators settle on at reset.
    """

    n_homes: int
    retry_safe: bool
    state_names: tuple[str, ...]         # names of the state arrays, e.g. ("t_air_c", "t_mass_c")

    def precompute_day(self, data: DayData, weight: np.ndarray) -> Any:
        """Prepare `data`'s day for homes representing `weight` (n,) homes each; the returned
        object is handed back to :meth:`step`. Validates the kW the day will send (ValueError)."""
        ...

    def initial_state(self, day: Any, seed: int, start_minute: int = 0) -> tuple[HomeState, np.ndarray]:
        """(state, ac_on (n,) bool) at the episode's first minute `start_minute`, seeded."""
        ...

    def step(self, day: Any, state: HomeState, applied_on: np.ndarray,
             minute: int) -> tuple[HomeState, np.ndarray, np.ndarray]:
        """Minute `minute` with the AC states `applied_on` (n,) bool: returns (the proposed
        state after the minute, HVAC kW of one home (n,), kW the home sends to the feeder
        ((HVAC + base load) x weight, (n,)))."""
        ...


@runtime_checkable
class AffineHomes(Protocol):
    """Optional capability of a :class:`HomeModel`: the minute is affine in a 2-state
    (t_air_c, t_mass_c) model, ``x' = A x + c(u)`` (what the MPC oracle plans on)."""

    n: int                               # number of homes

    def affine_step(self, ac_on: np.ndarray | float, t_out_c: np.ndarray | float,
                    ghi_w_m2: np.ndarray | float,
                    internal_w: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(A (n, 2, 2), c (n, 2)) of the minute with these inputs."""
        ...
