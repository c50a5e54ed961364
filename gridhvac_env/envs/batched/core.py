"""B co-simulations in lockstep over arrays: ``(B, n)`` homes on B torch feeders.

:class:`BatchedCoSimulation` is the batched counterpart of :class:`gridhvac_env.sim.core.CoSimulation`:
B sub-environments of one scenario row (each with its own day, home seed and reset generator)
advance one minute at a time together, every quantity a ``(B, ...)`` array and the feeders one
:class:`~gridhvac_env.torchfeeder.BatchedFeeder` step::

    requested AC (B, n) -> apply_lockout -> EtpHomes.step on the B x n homes flattened
    -> residential kW (B, n_loads) -> BatchedFeeder.step (B feeders) -> load voltages (B, n_loads)
    -> rewards (the env's reward function on (B, n) RewardInputs) and observations (B, n, 155)

The minute's rules are the OpenDSS core's, the same functions of :mod:`gridhvac_env.sim.minute`
on ``(B, n)`` arrays: the lockout, the load sums, the reward inputs (their load-step fields by
``rewards.load_step_inputs``), the reward check and the observation columns. The thermal step is
``EtpHomes.step`` of the sub-envs' homes laid side by side (one ``(B * n,)`` population) on a day
whose per-minute selection rows are gathered from each sub-env's
:class:`~gridhvac_env.homes.ThermalDay`; the exogenous observation block is each day's
precomputed one, and the metrics :func:`gridhvac_env.envs.episode.episode_metrics_of` on a
per-sub-env view. Only the feeder differs: the torch power flow with OpenDSS's load models
and RegControl logic (docs/torch_feeder.md). Sub-env ``i`` is therefore the OpenDSS env with the same
kwargs reset with the same generator, but for the feeder's 1e-5 p.u.-level differences.

All sub-envs start at ``start_minute`` and run ``episode_minutes`` steps, so they are always at the
same minute and end together (a reset resets all of them). Cores at different minutes can share
one BatchedFeeder, each its block of rows (:func:`share_feeder`), and then step together with
one feeder call (:func:`step_together`).

The record keeps per minute what cannot be recomputed (node voltages, taps, the applied AC
states, overrides, mean rewards); the homes' temperatures, HVAC kW and the residential kW of a
sub-env are recomputed for its metrics by replaying ``EtpHomes.step`` with its applied AC states
(the same arithmetic, so the same bits). Memory per sub-env-day: about 0.9 MB (float32 voltages).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch
from gymnasium.error import ResetNeeded

from gridhvac_env import observation as ob
from gridhvac_env.envs.batched.inverters import InverterRecord
from gridhvac_env.exogenous.daysource import OBS_EXOGENOUS
from gridhvac_env.grid.feeder import Feeder, FeederError
from gridhvac_env.homes import EtpHomes, HomeParams, HomePopulation, ThermalDay
from gridhvac_env.homes.thermostat import CompressorLockout
from gridhvac_env.metrics import comfort_distance_c, pv_by_load
from gridhvac_env.rewards import RewardFn, RewardInputs, load_step_inputs, resolve_reward
from gridhvac_env.scenarios import DataOptions, EnvConfig, Scenario, data_options_dict
from gridhvac_env.sim import minute as mn
from gridhvac_env.sim.core import EpisodeRecord
from gridhvac_env.torchfeeder import BatchedFeeder, TorchFeederError
from gridhvac_env.torchfeeder.batched import FeederRows
from gridhvac_env.types import DayData, DaySource

_EXO_WIDTH = OBS_EXOGENOUS.stop - OBS_EXOGENOUS.start


def concat_populations(pops: Sequence[HomePopulation]) -> HomePopulation:
    """The homes of `pops` side by side, one population (sub-env b's homes at b*n .. (b+1)*n)."""
    p0 = pops[0]
    if len(pops) == 1:
        return p0
    cat = np.concatenate
    params = HomeParams(**{f.name: cat([getattr(p.params, f.name) for p in pops]) for f in fields(HomeParams)})
    return HomePopulation(names=tuple(n for p in pops for n in p.names),
                          load_index=cat([p.load_index for p in pops]), weight=cat([p.weight for p in pops]),
                          archetype=cat([p.archetype for p in pops]), params=params,
                          setpoint_c=cat([p.setpoint_c for p in pops]), deadband_c=cat([p.deadband_c for p in pops]))


class _GatheredRows:
    """``rows[minute]`` -> (4, B * n): every sub-env's ThermalDay selection rows of that minute
    (``sel_on`` or ``sel_off``), sub-env b's homes at b*n .. (b+1)*n."""

    def __init__(self, tables: list[np.ndarray], combo: np.ndarray):
        self.tables, self.combo = tables, combo           # K arrays (T + H, 4, n); (B,) int

    def __getitem__(self, minute: int) -> np.ndarray:
        if len(self.tables) == 1:
            rows = self.tables[0][minute]                                           # (4, n)
            return np.broadcast_to(rows[:, None, :], (4, len(self.combo), rows.shape[1])).reshape(4, -1)
        rows = np.stack([t[minute] for t in self.tables], axis=1)                    # (4, K, n)
        return rows.take(self.combo, axis=1).reshape(4, -1)                        # (4, B * n)


@dataclass(frozen=True)
class _BatchDay:
    """What ``EtpHomes.step`` reads of a ThermalDay (``sel_on[m]``, ``sel_off[m]``), for all
    sub-envs at once."""

    sel_on: _GatheredRows
    sel_off: _GatheredRows


@dataclass
class BatchedRecord:
    """Per-minute arrays of the B episodes so far, time-major (row k = k-th step)."""

    minute: np.ndarray             # (T,) int minute of day
    node_v_pu: np.ndarray          # (T, B, n_nodes) node voltages after the solve, p.u. (feeder dtype)
    tap_positions: np.ndarray      # (T + 1, B, R) int8, row 0 = after reset
    ac_on: np.ndarray              # (T, B, n) bool applied AC state
    overridden: np.ndarray         # (T, B, n) bool: the lockout overrode the request
    reward_mean: np.ndarray        # (T, B) mean reward over each sub-env's homes
    inverters: InverterRecord | None = None   # losses, PV kW and kvar under an inverter control

    @classmethod
    def allocate(cls, steps: int, batch: int, n_nodes: int, n_regs: int, n_homes: int,
                 v_dtype: np.dtype) -> BatchedRecord:
        # np.zeros: pages are committed as the day is written, not up front
        return cls(minute=np.zeros(steps, np.int64), node_v_pu=np.zeros((steps, batch, n_nodes), v_dtype),
                   tap_positions=np.zeros((steps + 1, batch, n_regs), np.int8),
                   ac_on=np.zeros((steps, batch, n_homes), bool), overridden=np.zeros((steps, batch, n_homes), bool),
                   reward_mean=np.zeros((steps, batch)))


@dataclass(frozen=True)
class _Minute:
    """One core's minute before the feeders' step: the lockout's outcome ((B, n) bool each), the
    homes' next state and HVAC kW (B * n,), the loads' kW (B, n_loads) and the PV kW (B, n_pv)."""

    applied: np.ndarray
    overridden: np.ndarray
    switched: np.ndarray
    state: tuple[np.ndarray, ...]
    hvac_kw: np.ndarray
    residential_kw: np.ndarray
    pv_kw: np.ndarray


class BatchedCoSimulation:
    """B sub-environments of one scenario row stepped together (see the module docstring).

    Parts (built by :func:`gridhvac_env.sim.compose.compose_batched`): `feeder` (a BatchedFeeder of B feeders),
    `reference` (the OpenDSS Feeder of the row, for names and metadata only: never stepped),
    `populations` (B, one per sub-env; the same object where sub-envs share a home seed),
    `homes` and `days` (an EtpHomes and a DaySource per distinct population, keyed by
    ``id(population)``), `configs` (B validated EnvConfig, differing only in ``day`` and
    ``home_seed``); `record` keeps what :meth:`sub_env` needs for metrics.
    """

    def __init__(self, feeder: BatchedFeeder, reference: Feeder, populations: Sequence[HomePopulation],
                 homes: dict[int, EtpHomes], days: dict[int, DaySource], configs: Sequence[EnvConfig],
                 *, record: bool = True) -> None:
        b = len(configs)
        if feeder.batch_size != b or len(populations) != b:
            raise ValueError(f"{b} configurations need {b} feeders and populations, got "
                             f"{feeder.batch_size} and {len(populations)}")
        self.batch_size = b
        self.configs = tuple(configs)
        self.config = c0 = configs[0]
        self.scenario: Scenario = c0.scenario_row
        self.layout: str = c0.layout
        self.start_minute, self.episode_minutes = c0.start_minute, c0.episode_minutes
        self.reward_fn: RewardFn = resolve_reward(c0.reward)
        self.options: DataOptions = c0.data_options()
        self.feeder, self.reference = feeder, reference
        self.tables = reference.tables
        self.populations = tuple(populations)
        self.homes_by_pop, self.days_by_pop = homes, days
        self.keep_record = bool(record)
        p0 = populations[0]
        if any(not np.array_equal(p.load_index, p0.load_index) or not np.array_equal(p.weight, p0.weight)
               for p in populations):
            raise ValueError("the sub-envs' populations must have the same homes per load and weights")
        self.n_homes = n = p0.n
        self.n_loads = len(self.tables.load_names)
        self.load_index = np.asarray(p0.load_index, dtype=np.int64)                 # (n,)
        self.weight = np.asarray(p0.weight, dtype=np.float64)                       # (n,)
        self._flat_load = (np.arange(b)[:, None] * self.n_loads + self.load_index).reshape(-1)   # (B * n,)
        self.comfort_low_c = np.stack([p.comfort_low_c for p in populations])       # (B, n) °C
        self.comfort_high_c = np.stack([p.comfort_high_c for p in populations])     # (B, n) °C
        self.homes = EtpHomes(concat_populations(populations))                      # B * n homes
        self.lockout = CompressorLockout()
        self._lock = mn.lockout_state(self.lockout, (b, n))                         # the minute's lockout rule
        self.obs = np.zeros((b, n, ob.OBS_DIM), dtype=np.float32)                   # (B, n, 155)
        self._obs_writer = mn.ObservationWriter((b, n))
        self.episode = 0                  # counts successful resets (observation buffers' static part)
        self._obs_episode = -1
        self.rewards = np.zeros((b, n))
        self.reward_mean = np.zeros(b)
        self.comfort_violation_c = np.zeros((b, n))
        self.overridden = np.zeros((b, n), dtype=bool)
        self.reward_inputs = RewardInputs(*(np.zeros((b, n)) for _ in range(7)), np.ones((b, n)),
                                          load_net_step_kw=np.zeros((b, n)), home_ac_step_kw=np.zeros((b, n)))
        self.days_now: tuple[str, ...] = tuple(c.days[0] for c in configs)
        self.record: BatchedRecord | None = None
        self._combos: list[tuple[int, str]] | None = None
        self._prepared: dict[tuple[int, str], tuple[DayData, ThermalDay]] = {}
        self.steps_done = 0
        self.minute = self.start_minute
        self._v_dtype = np.float32 if feeder.dtype == torch.float32 else np.float64

    # -- episode -----------------------------------------------------------------------------
    @property
    def ready(self) -> bool:
        """True while an episode started by a successful :meth:`reset` is under way."""
        return self._combos is not None

    @property
    def done(self) -> bool:
        """True once the episode's last minute was simulated."""
        return self.steps_done >= self.episode_minutes

    @property
    def data_options(self) -> dict[str, Any]:
        """The episode's data options, as ``CoSimulation.data_options`` (JSON-ready)."""
        out = data_options_dict(self.options)
        out["regulator_delay_s"] = dict(self.reference.regulator_delay_s)
        return out

    def reset(self, rngs: Sequence[np.random.Generator], days: Sequence[str]) -> None:
        """Start B episodes: sub-env b on ``days[b]`` with its initial home state drawn from
        ``rngs[b]`` (as ``CoSimulation.reset`` draws it). All or nothing: the days' data and
        initial states are built first; a failure of the feeders' reset ends the episodes."""
        b, m0 = self.batch_size, self.start_minute
        if len(rngs) != b or len(days) != b:
            raise ValueError(f"reset needs {b} generators and days, got {len(rngs)} and {len(days)}")
        keys = [(id(p), d) for p, d in zip(self.populations, days)]
        uniq = list(dict.fromkeys(keys))
        combo = np.array([uniq.index(k) for k in keys], dtype=np.int64)             # (B,)
        old = self._prepared
        prepared: dict[tuple[int, str], tuple[DayData, ThermalDay]] = {}
        for key in uniq:
            if key in old:
                prepared[key] = old[key]
                continue
            pop_id, day = key
            data = self.days_by_pop[pop_id].day_data(day)
            pop = next(p for p in self.populations if id(p) == pop_id)
            prepared[key] = (data, self.homes_by_pop[pop_id].precompute_day(data, pop.weight))
        datas = [prepared[k][0] for k in uniq]
        thermal = [prepared[k][1] for k in uniq]
        day_view = _BatchDay(_GatheredRows([t.sel_on for t in thermal], combo),
                             _GatheredRows([t.sel_off for t in thermal], combo))
        states, acs = [], []
        for i, (rng, key) in enumerate(zip(rngs, keys)):
            state, ac = self.homes_by_pop[key[0]].initial_state(prepared[key][1], int(rng.integers(2**63)), m0)
            states.append(state)
            acs.append(ac)
        state = tuple(np.concatenate([s[j] for s in states]) for j in range(len(states[0])))   # (B * n,) each
        ac_on = np.concatenate(acs)                                                 # (B * n,)
        _, hvac_kw0, feeder_kw0 = self.homes.step(day_view, state, ac_on, m0)
        res0 = self._residential_kw(feeder_kw0)
        pv_kw = self._day_rows([d.pv_kw for d in datas], combo)                  # minute -> (B, n_pv)
        pv_load_kw = self._day_rows([pv_by_load(d.pv_kw, self.tables.pv_load_index, self.n_loads)
                                     for d in datas], combo)                     # minute -> (B, n_loads)
        self._check_reward_fn()
        record = (BatchedRecord.allocate(self.episode_minutes, b, len(self.reference.node_names),
                                         len(self.reference.regulator_names), self.n_homes, self._v_dtype)
                  if self.keep_record else None)
        if record is not None:
            record.inverters = InverterRecord.allocate(self.feeder, self.episode_minutes)
        self._combos = None                       # the feeders are about to change: no episode
        try:
            self.feeder.reset(res0, pv_kw(m0), start_minute=m0)
        except TorchFeederError as exc:
            raise FeederError(f"{exc.cause} (reset of the batched feeders)") from exc
        # -- commit --
        n = self.n_homes
        self._prepared = prepared
        self._datas, self._thermal, self._combo, self._day_view, self._pv_kw = datas, thermal, combo, day_view, pv_kw
        # each load's net kW and each home's weighted AC kW at the last solve (as CoSimulation.reset):
        # the previous minute of the load-step reward inputs
        self._pv_load_kw = pv_load_kw
        self._net_kw_prev = res0 - pv_load_kw(m0)                                  # (B, n_loads)
        self._ac_kw_prev = hvac_kw0.reshape(b, n) * self.weight                      # (B, n)
        self.days_now = tuple(days)
        self.home_state = state
        self.ac_on = ac_on.reshape(b, n)
        self.initial_state = tuple(s.reshape(b, n).copy() for s in state)
        self.initial_ac_on = self.ac_on.copy()
        mn.reset_lockout(self._lock, self.ac_on)        # minutes in state NO_LOCKOUT_MIN: long free
        mn.refresh_locked(self._lock)
        self._v_load_pu = self.feeder.load_voltages_pu().double().cpu().numpy()   # (B, n_loads)
        self.steps_done, self.minute = 0, m0
        self.comfort_violation_c = np.zeros((b, n))
        self.overridden = np.zeros((b, n), dtype=bool)
        self.rewards = np.zeros((b, n))
        self.reward_mean = np.zeros(b)
        self.reward_inputs.ac_on = self.ac_on.astype(np.float64)
        self.record = record
        if record is not None:
            record.tap_positions[0] = self.feeder.tap_positions().cpu().numpy()
        self._combo_envs = [np.flatnonzero(combo == k) for k in range(len(uniq))]   # sub-envs of each day
        # minutes m0 - 1 .. m0 + episode of each day's home-major (n, T + H) PV tables, time-major
        # (rows, K, n): a minute's (B, n) is one row and one take (K > 1 days)
        self._minute0 = first = mn.previous_minute(m0)
        rows = slice(first, m0 + self.episode_minutes)
        self._pvf = np.stack([d.pv_fraction_home_major[:, rows].T for d in datas], axis=1)
        self._pvs = np.stack([d.pv_signal_home_major[:, rows].T for d in datas], axis=1)
        self.episode += 1
        self._combos = uniq

    @staticmethod
    def _day_rows(tables: list[np.ndarray], combo: np.ndarray):
        """minute -> (B, k) row m of every sub-env's day's (T + H, k) table (`tables`: one per
        distinct day, `combo` (B,) each sub-env's)."""
        if len(tables) == 1:
            return lambda m: np.repeat(tables[0][m][None, :], len(combo), axis=0)
        return lambda m: np.stack([t[m] for t in tables]).take(combo, axis=0)

    def _residential_kw(self, feeder_kw: np.ndarray) -> np.ndarray:
        """(B, n_loads) kW per feeder load: each sub-env's ``np.bincount`` (same order of sums)."""
        b = self.batch_size
        return mn.load_sums_kw(self._flat_load, feeder_kw, b * self.n_loads).reshape(b, self.n_loads)

    def _check_reward_fn(self) -> None:
        shape = (self.batch_size, self.n_homes)
        mn.check_reward_fn(self.reward_fn, self.reward_inputs, shape,
                           f"the batched env passes (num_envs, n_homes) = {shape} arrays and expects "
                           "that shape or a scalar")

    @property
    def minutes_in_state(self) -> np.ndarray:
        """(B, n) int minutes each AC has held its present state."""
        return mn.minutes_in_state(self._lock, self.ac_on)

    def locked(self) -> np.ndarray:
        """(B, n) bool: the lockout would override a change of AC state right now."""
        return self._lock.locked

    def write_observation(self, out: np.ndarray | None = None, *, static: bool | None = None) -> np.ndarray:
        """The observation now, written into `out` (B, n, 155) float32 (default: ``self.obs``) and
        returned; `static` also writes the episode's constant columns (the comfort band), which a
        buffer written since the last reset already holds (None: for ``self.obs``, when it has
        not been written since the reset). As ``CoSimulation._write_observation``, column by
        column, with ``observation.normalize_*``."""
        if out is None:
            out = self.obs
            if static is None:
                static = self._obs_episode != self.episode
            self._obs_episode = self.episode
        elif static is None:
            raise ValueError("write_observation(out) needs static=True or False")
        b, n, m = self.batch_size, self.n_homes, self.minute
        if static:
            mn.ObservationWriter.write_static(out, self.comfort_low_c, self.comfort_high_c)
        for envs, data in zip(self._combo_envs, self._datas):      # one day's rows per pass (K <= B)
            block = data.obs_exogenous[m].take(data.obs_group_index, axis=0)            # (n, 91)
            out[envs if len(envs) < b else slice(None), :, OBS_EXOGENOUS] = block
        self._obs_writer.write(out, self.home_state[0].reshape(b, n), self._v_load_pu.take(self.load_index, axis=1),
                               self.ac_on, self._lock.locked)
        return out

    def _per_day(self, table: np.ndarray, m: int) -> np.ndarray:
        """(B, n) minute m of each sub-env's day's PV table (`self._pvf` / `self._pvs`)."""
        row = table[m - self._minute0]                                              # (K, n)
        if len(row) == 1:
            return np.broadcast_to(row[0], (self.batch_size, self.n_homes))
        return row.take(self._combo, axis=0)

    def step(self, requested_on: np.ndarray) -> None:
        """One minute of every sub-env with the requested AC states (B, n) bool. On a feeder
        failure (:class:`FeederError`) nothing changed: the step can be retried or the env reset."""
        step_together([self], [requested_on])

    def _homes_minute(self, requested_on: np.ndarray) -> _Minute:
        """The homes' minute (the lockout, the thermal step, the loads' kW), nothing committed."""
        if not self.ready:
            raise ResetNeeded("no episode: call reset() (successfully) before step()")
        b, n = self.batch_size, self.n_homes
        requested = np.asarray(requested_on, dtype=bool).reshape(b, n)
        applied, overridden, switched = mn.apply_lockout(self._lock, requested, self.ac_on)
        state, hvac_kw, feeder_kw = self.homes.step(self._day_view, self.home_state, applied.reshape(-1), self.minute)
        return _Minute(applied, overridden, switched, state, hvac_kw, self._residential_kw(feeder_kw),
                       self._pv_kw(self.minute))

    def _feeder_error(self, exc: TorchFeederError) -> FeederError:
        day = self.days_now[0] if len(set(self.days_now)) == 1 else "per sub-env"
        return FeederError(f"{exc.cause} (day {day}, episode step {self.steps_done}; the homes were not advanced)",
                           step=self.minute)

    def _commit_minute(self, mi: _Minute) -> None:
        """The minute `mi` committed after the feeders' step: homes, lockout, rewards, record."""
        b, n = self.batch_size, self.n_homes
        m, k = self.minute, self.steps_done
        applied, state = mi.applied, mi.state
        self.home_state = state
        t_air = state[0].reshape(b, n)
        mn.advance_lockout(self._lock, applied, mi.switched)
        mn.refresh_locked(self._lock)
        self.ac_on, self.overridden = applied, mi.overridden
        self.comfort_violation_c = viol = comfort_distance_c(t_air, self.comfort_low_c, self.comfort_high_c)
        self._v_load_pu = self.feeder.load_voltages_pu().double().cpu().numpy()    # (B, n_loads)
        ri = self.reward_inputs
        prev = mn.previous_minute(m)
        mn.set_reward_inputs(ri, applied, self._per_day(self._pvf, m), self._per_day(self._pvf, prev),
                             self._per_day(self._pvs, m), self._per_day(self._pvs, prev), viol,
                             self._v_load_pu.take(self.load_index, axis=1))
        ri.load_net_step_kw, ri.home_ac_step_kw, self._net_kw_prev, self._ac_kw_prev = load_step_inputs(
            mi.residential_kw, self._pv_load_kw(m), self._net_kw_prev, mi.hvac_kw.reshape(b, n), self.weight,
            self.load_index, self._ac_kw_prev)
        rewards = mn.rewards_of(self.reward_fn, ri, (b, n))
        self.rewards = rewards
        self.reward_mean = np.add.reduce(rewards, axis=1) / n
        rec = self.record
        if rec is not None:
            rec.minute[k] = m
            rec.node_v_pu[k] = self.feeder.voltages_pu().cpu().numpy()
            rec.tap_positions[k + 1] = self.feeder.tap_positions().cpu().numpy()
            rec.ac_on[k] = applied
            rec.overridden[k] = mi.overridden
            rec.reward_mean[k] = self.reward_mean
            if rec.inverters is not None:
                rec.inverters.write(k, self.feeder)
        self.steps_done, self.minute = k + 1, m + 1

    # -- one sub-env, as the OpenDSS env's core -------------------------------------------------
    def sub_env(self, index: int) -> SubEnvView:
        """Sub-env `index` as a read-only :class:`SubEnvView` of its episode so far (the homes
        replayed), for :func:`gridhvac_env.envs.episode.episode_metrics_of` / ``timeseries_of``."""
        if not self.ready:
            raise ResetNeeded("call reset() (successfully) first")
        if self.record is None:
            raise ValueError("this batched env was made with record=False: no per-minute record, no metrics")
        if not 0 <= int(index) < self.batch_size:
            raise ValueError(f"sub-env index must be in [0, {self.batch_size - 1}], got {index}")
        return SubEnvView(self, int(index))


class SubEnvView:
    """Sub-env `index` of a :class:`BatchedCoSimulation` with the attributes of a
    ``CoSimulation`` that ``envs.episode`` reads (record, feeder, tables, day data, homes, ...).
    The homes' trajectory is replayed from the initial state and the applied AC states."""

    def __init__(self, core: BatchedCoSimulation, index: int):
        i, k = index, core.steps_done
        rec = core.record
        pop = core.populations[i]
        key = (id(pop), core.days_now[i])
        data, thermal = core._prepared[key]
        homes = core.homes_by_pop[id(pop)]
        self.steps_done, self.n_homes, self.n_loads = k, pop.n, core.n_loads
        self.feeder, self.tables, self.data = core.reference, core.tables, data
        if rec.inverters is not None:
            self.feeder = rec.inverters.view(core.reference, i, k)
        self.population, self.scenario, self.layout, self.day = pop, core.scenario, core.layout, core.days_now[i]
        self.comfort_low_c, self.comfort_high_c = core.comfort_low_c[i], core.comfort_high_c[i]
        self.weight, self.load_index = core.weight, core.load_index
        self.initial_ac_on = core.initial_ac_on[i]
        self.data_options = core.data_options
        self.metrics_version = core.config.metrics_version
        out = EpisodeRecord.allocate(k, len(core.reference.node_names), core.n_loads,
                                     len(core.reference.regulator_names), len(core.reference.capacitor_names), pop.n)
        out.minute[:] = rec.minute[:k]
        out.node_v_pu[:] = rec.node_v_pu[:k, i]
        out.tap_positions[:] = rec.tap_positions[:k + 1, i]
        out.capacitor_states[:] = core.feeder.capacitor_states()[i].cpu().numpy()
        out.ac_on[:] = rec.ac_on[:k, i]
        out.overridden[:] = rec.overridden[:k, i]
        out.reward_mean[:] = rec.reward_mean[:k, i]
        state = tuple(s[i] for s in core.initial_state)
        for j in range(k):                   # the homes again, minute by minute (same arithmetic)
            state, hvac_kw, feeder_kw = homes.step(thermal, state, out.ac_on[j], int(out.minute[j]))
            out.t_air_c[j], out.hvac_kw[j] = state[0], hvac_kw
            out.residential_kw[j] = np.bincount(core.load_index, weights=feeder_kw, minlength=core.n_loads)
        self.record = out


def share_feeder(cores: Sequence[BatchedCoSimulation]) -> BatchedFeeder:
    """Make the cores' feeders row blocks of one new BatchedFeeder (core i's sub-envs its rows,
    in order; each core's feeder becomes a :class:`~gridhvac_env.torchfeeder.batched.FeederRows`
    that keeps its state and minute), so that :func:`step_together` steps them all in one call.
    The cores may run different minutes of the day; they need the same feeder settings (network,
    dtype, solver) and unity power factor (ValueError otherwise). Returns the shared feeder."""
    own = [c.feeder.own if isinstance(c.feeder, FeederRows) else c.feeder for c in cores]
    f0 = own[0]
    key = lambda f: (f.network, f.dtype, f.device, f.solver, f.tol_pu, f.max_iterations,  # noqa: E731
                     f.max_control_iter, f.compiled, f.inverter_control)
    if any(key(f) != key(f0) for f in own):
        raise ValueError("feeders shared by cores need one network and the same settings (dtype, solver, ...)")
    if f0.inverters is not None:
        raise ValueError(f"a shared feeder needs inverter_control 'none', got {f0.inverter_control!r}")
    shared = f0.resized(sum(f.batch_size for f in own))
    start = 0
    for core, f in zip(cores, own):
        core.feeder = FeederRows(shared, slice(start, start + f.batch_size), f)
        start += f.batch_size
    return shared


def step_together(cores: Sequence[BatchedCoSimulation], requested_on: Sequence[np.ndarray]) -> None:
    """One minute of each core (its requested AC states (B, n) bool): cores with their own
    feeders one after the other, as ``core.step``; the cores of one :func:`share_feeder` (all
    of them, in its row order) with that feeder stepped once for all (on a feeder failure,
    FeederError, no core changed)."""
    views = [c.feeder for c in cores]
    if not any(isinstance(v, FeederRows) for v in views):
        for core, r in zip(cores, requested_on, strict=True):
            _step_feeder(core.feeder, [core], [core._homes_minute(r)])
        return
    feeder = views[0].shared if isinstance(views[0], FeederRows) else None
    stops = [v.rows.stop if isinstance(v, FeederRows) else -1 for v in views]
    if any(not isinstance(v, FeederRows) or v.shared is not feeder for v in views) \
            or [v.rows.start for v in views] != [0, *stops[:-1]] or stops[-1] != feeder.batch_size:
        raise ValueError("cores that share a feeder step together: all of them, in the feeder's row order")
    _step_feeder(feeder, cores, [c._homes_minute(r) for c, r in zip(cores, requested_on, strict=True)])


def _step_feeder(feeder: BatchedFeeder, cores: Sequence[BatchedCoSimulation], minutes: Sequence[_Minute]) -> None:
    """`feeder` one minute with the cores' loads and PV (their rows in order), then each core's commit."""
    cat = (lambda a: a[0]) if len(minutes) == 1 else np.concatenate
    try:
        feeder.step(cat([mi.residential_kw for mi in minutes]), cat([mi.pv_kw for mi in minutes]))
    except TorchFeederError as exc:
        raise cores[0]._feeder_error(exc) from exc
    for core, mi in zip(cores, minutes):
        core._commit_minute(mi)


def compose_batched(configs: Sequence[EnvConfig], **kwargs: Any) -> BatchedCoSimulation:
    """The batched core of `configs`, from the composition root
    (:func:`gridhvac_env.sim.compose.compose_batched`, same keywords): the name an agent's trainer
    imports, since agents do not import the composition root."""
    from gridhvac_env.sim.compose import compose_batched as compose

    return compose(configs, **kwargs)
