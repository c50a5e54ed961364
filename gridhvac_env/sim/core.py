"""The co-simulation core: one minute of every home and the feeder, over arrays.

:class:`CoSimulation` owns the state of one episode (homes as ``(n_homes,)`` arrays, the
OpenDSS feeder, the day's exogenous inputs) and advances it one minute at a time:

requested AC on/off -> compressor lockout -> the home model's step (ETP: the exact thermal
step of every home) -> residential kW per feeder load (sum over its homes x weight, plus their
base load) and PV kW per PV system -> one OpenDSS solve -> voltages, taps, capacitors ->
rewards and the next observation (written in place into a preallocated ``(n_homes, OBS_DIM)``
float32 array).

The minute's rules (lockout, load sums, reward inputs, observation columns) are
:mod:`gridhvac_env.sim.minute`'s, which the batched torch core calls too; this core owns the
OpenDSS feeder, the episode record and the built-in rewards' per-step form.

The core RECEIVES its parts (:mod:`gridhvac_env.types`): a :class:`~gridhvac_env.grid.feeder.Feeder`
(built from a FeederSpec), the population of homes, a
:class:`~gridhvac_env.types.HomeModel` and a :class:`~gridhvac_env.types.DaySource`, plus the
episode's validated options (an :class:`gridhvac_env.scenarios.EnvConfig`). It builds nothing
from names: :func:`gridhvac_env.sim.compose.compose` does, from a scenario row.

Nothing here loops over homes in Python; the only external call per step is the feeder
solve (plus its bulk reads). The PettingZoo and Gymnasium facades (``envs/``) add only
input checking and the dict/array packaging.

A failed :meth:`CoSimulation.reset` changes nothing before the feeder's reset (the day's data
are built into locals first); if the feeder's reset fails, the episode is over and
:meth:`CoSimulation.step` raises ``gymnasium.error.ResetNeeded`` until a reset succeeds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.error import ResetNeeded

from gridhvac_env import observation as ob
from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.days import DEFAULT_DAY, parse_day
from gridhvac_env.exogenous.daysource import noisy_exogenous_block
from gridhvac_env.exogenous.forecast import NoisyForecast
from gridhvac_env.grid.feeder import Feeder, FeederError, FeederTables
from gridhvac_env.homes import HomePopulation
from gridhvac_env.metrics import comfort_distance_c, pv_by_load
from gridhvac_env.rewards import (REWARD_FORMS, FormReward, RewardFn, RewardInputs, load_step_inputs,
                                  resolve_reward)
from gridhvac_env.scenarios import DataOptions, EnvConfig, Scenario, check_forecast, data_options_dict
from gridhvac_env.scenarios import (FORECASTS, MIN_EPISODE_MINUTES,  # noqa: F401 - re-exported
                                    check_episode_window)
from gridhvac_env.homes.thermostat import CompressorLockout
from gridhvac_env.sim import minute as mn
from gridhvac_env.types import DayData, DaySource, HomeModel, HomeState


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

    Parts: `feeder` (its own OpenDSS context), `population` (the homes' names, loads, weights
    and comfort bands, (n,) arrays), `homes` (a HomeModel of those homes), `days` (a
    DaySource for them). `config`: the validated options (layout, seeds, reward, episode
    window, forecast, data options). Build one with :func:`gridhvac_env.sim.compose.compose`.
    """

    def __init__(self, feeder: Feeder, population: HomePopulation, homes: HomeModel,
                 days: DaySource, config: EnvConfig) -> None:
        if homes.n_homes != population.n:
            raise ValueError(f"the home model has {homes.n_homes} homes, the population {population.n}")
        self.config = config
        self.scenario: Scenario = config.scenario_row
        self.forecast = config.forecast
        self._noisy_params = check_forecast(config.forecast)
        self.layout: str = config.layout
        self.start_minute, self.episode_minutes = config.start_minute, config.episode_minutes
        self.home_seed = config.home_seed_used
        self.reward_fn: RewardFn = resolve_reward(config.reward)
        form = REWARD_FORMS.get(self.reward_fn)
        self._reward_form = None if form is None else FormReward(form, len(population.names))
        """The built-in reward's per-step form (None: a custom callable, on RewardInputs)."""
        self.options: DataOptions = config.data_options()
        self.metrics_version: int = config.metrics_version
        """Which metric definitions the episode reports (1; 0 for the v0 ids)."""
        self.feeder = feeder
        self.tables: FeederTables = feeder.tables
        t = self.tables
        self.population: HomePopulation = population
        self.homes: HomeModel = homes
        self.days: DaySource = days
        self.home_pv_offset_min: np.ndarray | None = getattr(days, "home_pv_offset_min", None)
        self.lockout = CompressorLockout()
        pop = self.population
        self.n_homes = len(pop.names)
        self.n_loads = len(t.load_names)
        self.load_index = np.asarray(pop.load_index, dtype=np.int64)      # (n,)
        self.weight = np.asarray(pop.weight, dtype=np.float64)            # (n,)
        self.comfort_low_c = pop.comfort_low_c                            # (n,) °C
        self.comfort_high_c = pop.comfort_high_c                          # (n,) °C
        self._home_day: Any = None                                         # homes.precompute_day's
        self.home_state: HomeState = ()                                    # homes' state arrays
        n = self.n_homes
        self._lock = mn.lockout_state(self.lockout, (n,))                 # the minute's lockout rule
        self.obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)            # (n, 155)
        self.rewards = np.zeros(n)                                        # (n,)
        self.comfort_violation_c = np.zeros(n)                            # (n,)
        self.overridden = np.zeros(n, dtype=bool)                         # (n,)
        self._reward_inputs = RewardInputs(*(np.zeros(n) for _ in range(7)), np.ones(n),
                                           load_net_step_kw=np.zeros(n), home_ac_step_kw=np.zeros(n))
        self.reward_mean = 0.0
        self._u = self._u_prev = np.zeros(n)     # (n,) float AC state now / before (built-in rewards)
        self._pv_change: np.ndarray | None = None  # (T, n) pv - pv_prev of the reward's PV, per minute
        self._pv_change_of: Any = None             # the DayData it was computed from
        self._obs_writer = mn.ObservationWriter((n,))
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
    def t_mass_c(self) -> np.ndarray:
        """(n,) building mass temperature now (°C), for a home model with that state."""
        if "t_mass_c" not in self.homes.state_names:
            raise AttributeError(f"the home model {type(self.homes).__name__} has no t_mass_c state")
        return self.home_state[self.homes.state_names.index("t_mass_c")]

    @property
    def minutes_in_state(self) -> np.ndarray:
        """(n,) int minutes each AC has held its present state (NO_LOCKOUT_MIN + elapsed
        minutes for a home that has not switched since reset)."""
        return mn.minutes_in_state(self._lock, self.ac_on)

    @property
    def reward_inputs(self) -> RewardInputs:
        """The :class:`RewardInputs` of the last simulated minute (after a reset: ``ac_on``
        the state at reset). A custom reward (``load_step`` among them) is called on this
        object each step; for the built-in form rewards it is filled when read, without the
        load-step fields (``load_net_step_kw``, ``home_ac_step_kw``: None there)."""
        ri = self._reward_inputs
        if self._reward_form is not None:
            ri.load_net_step_kw = ri.home_ac_step_kw = None
            m = self.minute - 1
            prev = mn.previous_minute(m)
            ri.ac_on, ri.ac_on_prev = self._u, self._u_prev
            if self.steps_done:
                ri.pv_fraction, ri.pv_fraction_prev = self._pvf_home[:, m], self._pvf_home[:, prev]
                ri.pv_signal, ri.pv_signal_prev = self._pvs_home[:, m], self._pvs_home[:, prev]
                ri.comfort_violation_c, ri.v_bus_pu = self.comfort_violation_c, self.v_home_pu
        return ri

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
        A home model that is not ``retry_safe`` (its own state moves when used) ends the running
        episode as soon as it is touched, before the day is prepared.
        """
        parse_day(day)
        if not self.homes.retry_safe:
            self.record = None
        if self.data is not None and self.data.day == day:
            data, home_day = self.data, self._home_day
        else:
            data = self.days.day_data(day)
            home_day = self.homes.precompute_day(data, self.weight)
        d = data
        n = self.n_homes
        m0 = self.start_minute
        # Initial state (ETP: homes.initial_state: air uniform in the comfort band, mass at the
        # air temperature, AC off), no lockout pending; seeded from `rng`.
        state, ac_on = self.homes.initial_state(home_day, int(rng.integers(2**63)), m0)
        obs_exo = d.obs_exogenous                                         # (T + 1, G, 91)
        forecast_seed = None
        if self._noisy_params is not None:    # drawn after the state: "perfect" is unchanged
            forecast_seed = int(rng.integers(2**63))
            fc = NoisyForecast(**self._noisy_params, seed=forecast_seed)
            obs_exo = noisy_exogenous_block(d, self.tables, fc, self.options.pv_timing)
        # The regulators settle (static solve) on the homes' load of the start minute (what
        # the start minute would send with the AC states at reset; the homes are not advanced).
        hvac_kw0 = None
        if self.homes.retry_safe:
            _, hvac_kw0, feeder_kw0 = self.homes.step(home_day, state, ac_on, m0)
        else:       # a model whose step advances it: the load of the AC states at reset, directly
            feeder_kw0 = self.homes.start_feeder_kw(home_day, state, ac_on, m0)
        res0 = mn.load_sums_kw(self.load_index, feeder_kw0, self.n_loads)
        if self._reward_form is None:
            self._check_reward_fn()
            pv_change = None
        else:
            pv_change = self._pv_change_table(d)
        record = EpisodeRecord.allocate(
            self.episode_minutes, len(self.feeder.node_names), self.n_loads,
            len(self.feeder.regulator_names), len(self.feeder.capacitor_names), n,
        )
        self.record = None                    # the feeder is about to change: no episode
        self.feeder.reset(res0, d.pv_kw[m0], start_minute=m0)
        # -- commit (nothing below can fail on valid data) --
        self.data, self._home_day, self.day = data, home_day, day
        if forecast_seed is not None:
            self.forecast_seed = forecast_seed
        self.home_state, self.t_air_c, self.ac_on = state, state[0], ac_on
        self.initial_ac_on = ac_on.copy()             # (n,) state at reset: metrics' first switch
        mn.reset_lockout(self._lock, ac_on)          # minutes in state NO_LOCKOUT_MIN: long free
        self._v_load_pu = self.feeder.load_voltages_pu()                  # (n_loads,)
        self.v_home_pu = self._v_load_pu[self.load_index]
        self.steps_done = 0
        self.minute = m0
        self.comfort_violation_c = np.zeros(n)
        self.overridden = np.zeros(n, dtype=bool)
        self.rewards = np.zeros(n)
        self.reward_mean = 0.0
        self._u = self._u_prev = self._reward_inputs.ac_on = self.ac_on.astype(np.float64)
        if pv_change is not None:
            self._pv_change, self._pv_change_of = pv_change, d
        # rows known at reset: the minutes, and the capacitor states (the feeder reads them
        # at reset only: fixed over the episode)
        record.minute[:] = np.arange(m0, m0 + self.episode_minutes)
        record.capacitor_states[:] = self.feeder.capacitor_states()
        # net kW of each load (residential - PV) and weighted AC kW of each home at the last
        # solve, for the step fields of a custom reward's RewardInputs (None: a model without
        # the AC kW at reset)
        self._pv_load_kw = pv_by_load(d.pv_kw, self.tables.pv_load_index, self.n_loads)  # (T + H, n_loads)
        self._net_kw_prev = res0 - self._pv_load_kw[m0]                   # (n_loads,)
        self._ac_kw_prev = None if hvac_kw0 is None else hvac_kw0 * self.weight  # (n,)
        record.tap_positions[0] = self.feeder.tap_positions()
        # Static observation fields: the comfort band is constant over the day.
        mn.ObservationWriter.write_static(self.obs, self.comfort_low_c, self.comfort_high_c)
        self._pvf_home = d.pv_fraction_home_major                         # (n, T + H)
        self._pvs_home = d.pv_signal_home_major                           # (n, T + H)
        self._obs_exo = obs_exo
        self._obs_group = d.obs_group_index                               # (n,)
        self._write_observation()
        self.record = record

    def _check_reward_fn(self) -> None:
        """A custom reward must return (n_homes,) or a scalar: ValueError at reset otherwise."""
        mn.check_reward_fn(self.reward_fn, self.reward_inputs, (self.n_homes,),
                           f"expected ({self.n_homes},) or a scalar")

    def locked(self) -> np.ndarray:
        """(n,) bool: the lockout would override a change of AC state right now.

        Same rule as ``CompressorLockout.locked`` (minutes in state < the minimum of the
        present state): with ``lock_left = need - minutes_in_state``, that is ``lock_left > 0``
        (tested equal)."""
        return self._lock.lock_left_min > self._lock.zero

    def _pv_change_table(self, d: DayData) -> np.ndarray:
        """(T, n) pv - pv_prev of the built-in reward's PV at every minute (pv_prev = pv at
        minute 0), exactly the difference the reward would take; cached per day."""
        if self._pv_change_of is d:
            return self._pv_change
        pv = d.pv_signal_home_major if self._reward_form.form.pv == "signal" else d.pv_fraction_home_major
        out = np.empty((STEPS_PER_DAY, self.n_homes))
        out[0] = pv[:, 0] - pv[:, 0]
        np.subtract(pv[:, 1:STEPS_PER_DAY].T, pv[:, :STEPS_PER_DAY - 1].T, out=out[1:])
        return out

    def _write_observation(self) -> None:
        """The observation's per-step fields (:class:`~gridhvac_env.sim.minute.ObservationWriter`)."""
        self._obs_writer.write(self.obs, self.t_air_c, self.v_home_pu, self.ac_on, mn.refresh_locked(self._lock),
                               self._obs_exo[self.minute].take(self._obs_group, axis=0))

    def step(self, requested_on: np.ndarray) -> None:
        """Simulate one minute with the requested AC states (n,) bool.

        On a :class:`FeederError` the homes are left as before the step (the error names
        the step and the cause) and the episode can be retried or reset. Before a successful
        :meth:`reset` (or after a failed one) raises ``gymnasium.error.ResetNeeded``.
        """
        rec = self.record
        if rec is None:
            raise ResetNeeded("no episode: call reset() (successfully) before step()")
        m = self.minute
        k = self.steps_done
        ac_prev = self.ac_on
        # the lockout flag already computed for the observation; written straight into this
        # step's record rows, never overwritten in the episode
        applied, overridden, switched = mn.apply_lockout(self._lock, requested_on, ac_prev,
                                                         overridden_out=rec.overridden[k], applied_out=rec.ac_on[k])
        # the homes propose the state after the minute (ETP: the exact thermal step, one
        # selection); committed below only once the feeder solved
        state, hvac_kw, feeder_kw = self.homes.step(self._home_day, self.home_state, applied, m)
        t_air = state[0]
        residential_kw = mn.load_sums_kw(self.load_index, feeder_kw, self.n_loads)
        feeder = self.feeder
        try:
            # inputs validated once per day (precompute_day) and built here: skip the checks
            feeder.step(residential_kw, self.data.pv_kw[m], validate=False)
        except FeederError as exc:
            if not self.homes.retry_safe:      # the homes already moved: the episode is over
                self.record = None
                raise FeederError(f"{exc.cause} (day {self.day}, episode step {k}; the home model "
                                  "cannot be rolled back: reset() needed)", step=m) from exc
            raise FeederError(f"{exc.cause} (day {self.day}, episode step {k}; the homes were "
                              "not advanced)", step=m) from exc
        # commit the new state; the lockout counts down, a home that switched starts over
        mn.advance_lockout(self._lock, applied, switched)
        self.home_state, self.t_air_c = state, t_air
        self.ac_on = applied
        self.overridden = overridden
        self.comfort_violation_c = viol = comfort_distance_c(t_air, self.comfort_low_c,
                                                             self.comfort_high_c)
        self._v_load_pu = v_load = feeder.load_voltages_pu()
        self.v_home_pu = v_home = v_load.take(self.load_index)
        if self._reward_form is not None:
            u = applied.astype(np.float64)
            self._u_prev = u_prev = self._u
            self._u = u
            rewards = self._reward_form(u, u_prev, self._pv_change[m], viol, v_home)
        else:
            rewards = self._custom_reward(applied, m, residential_kw, hvac_kw, ac_prev)
        self.rewards = rewards
        self.reward_mean = float(_SUM_REDUCE(rewards)) / self.n_homes   # == rewards.sum()

        feeder.read_into(rec.node_v_pu[k], rec.tap_positions[k + 1])
        rec.residential_kw[k] = residential_kw
        rec.t_air_c[k] = t_air
        rec.hvac_kw[k] = hvac_kw
        rec.reward_mean[k] = self.reward_mean

        self.steps_done = k + 1
        self.minute = m + 1
        self._write_observation()

    def _custom_reward(self, applied: np.ndarray, m: int, residential_kw: np.ndarray,
                       hvac_kw: np.ndarray, ac_prev: np.ndarray) -> np.ndarray:
        """A custom reward function on this minute's :class:`RewardInputs` (filled in place;
        `residential_kw` (n_loads,) and `hvac_kw` (n,) kW of this step, `ac_prev` (n,) bool)."""
        ri = self._reward_inputs
        prev = mn.previous_minute(m)
        mn.set_reward_inputs(ri, applied, self._pvf_home[:, m], self._pvf_home[:, prev], self._pvs_home[:, m],
                             self._pvs_home[:, prev], self.comfort_violation_c, self.v_home_pu)
        ri.load_net_step_kw, ri.home_ac_step_kw, self._net_kw_prev, self._ac_kw_prev = load_step_inputs(
            residential_kw, self._pv_load_kw[m], self._net_kw_prev, hvac_kw, self.weight, self.load_index,
            self._ac_kw_prev, ac_prev)
        rewards = mn.rewards_of(self.reward_fn, ri, applied.shape)
        self._u_prev, self._u = ri.ac_on_prev, ri.ac_on
        return rewards


_SUM_REDUCE = np.add.reduce

