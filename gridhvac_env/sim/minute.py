"""The rules of one co-simulation minute, written once for both cores.

:class:`gridhvac_env.sim.core.CoSimulation` (one OpenDSS feeder, homes as ``(n,)`` arrays) and
:class:`gridhvac_env.envs.batched.core.BatchedCoSimulation` (B torch feeders, homes as
``(B, n)`` arrays) call these functions on numpy arrays of any leading shape ``(..., n)``;
each core owns only its feeder and how it lays out its days. The minute::

    requested AC -> apply_lockout -> the home model's step -> load_sums_kw (kW per feeder load)
    -> the feeder's solve -> advance_lockout -> comfort violation, set_reward_inputs /
    rewards_of -> ObservationWriter.write

The lockout (:class:`LockoutState`) is kept as the minutes each compressor stays locked
(``lock_left_min``, <= 0: free): minutes in state = need(state) - lock_left, the same rule as
:class:`gridhvac_env.homes.thermostat.CompressorLockout` (tested equal). The observation columns are
:mod:`gridhvac_env.observation`'s normalizations, computed in float64 and cast to float32.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gridhvac_env import observation as ob
from gridhvac_env.exogenous.daysource import OBS_EXOGENOUS
from gridhvac_env.homes.thermostat import NO_LOCKOUT_MIN, CompressorLockout
from gridhvac_env.rewards import RewardInputs

__all__ = ["LockoutState", "ObservationWriter", "advance_lockout", "apply_lockout", "check_reward_fn",
           "load_sums_kw", "lockout_state", "previous_minute", "reset_lockout", "rewards_of",
           "set_reward_inputs"]

_BOOL = np.dtype(bool)

try:
    # np.clip's ufunc itself: one call, without np.clip's Python wrapper (the same values as
    # np.maximum then np.minimum, NaN propagating); used with out= into scratch arrays
    from numpy._core.umath import clip as _CLIP_UFUNC      # numpy >= 2
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core.umath import clip as _CLIP_UFUNC


# -- compressor lockout -------------------------------------------------------------------------

@dataclass
class LockoutState:
    """The compressor lockout of every home (shapes ``(..., n)``: one core's homes)."""

    lock_left_min: np.ndarray      # (..., n) int minutes each compressor stays locked (<= 0: free)
    locked: np.ndarray             # (..., n) bool lock_left_min > 0, as of refresh_locked
    need_min: np.ndarray           # (2,) int minimum minutes in state, [off, on]
    step: np.ndarray               # (..., n) int minutes per step (an array operand: cheaper)
    restart: np.ndarray | None     # (..., n) int need - step of a home that switched (None: on != off)
    zero: np.ndarray               # (..., n) int zeros

    @property
    def symmetric(self) -> bool:
        """The minimum on and off times are equal (a switched home restarts at one value)."""
        return self.restart is not None


def lockout_state(lockout: CompressorLockout, shape: tuple[int, ...]) -> LockoutState:
    """A free lockout state of `lockout`'s rule for homes of `shape` (``(n,)`` or ``(B, n)``)."""
    step = lockout.step_minutes
    symmetric = lockout.min_off_min == lockout.min_on_min
    return LockoutState(
        lock_left_min=np.zeros(shape, dtype=np.int64), locked=np.zeros(shape, dtype=bool),
        need_min=np.array([lockout.min_off_min, lockout.min_on_min], dtype=np.int64),
        step=np.full(shape, step, dtype=np.int64),
        restart=np.full(shape, lockout.min_on_min - step, dtype=np.int64) if symmetric else None,
        zero=np.zeros(shape, dtype=np.int64))


def reset_lockout(state: LockoutState, ac_on: np.ndarray) -> None:
    """Start of an episode: every home has held `ac_on` (..., n) bool for NO_LOCKOUT_MIN minutes."""
    state.lock_left_min = state.need_min.take(ac_on.view(np.uint8)) - NO_LOCKOUT_MIN


def minutes_in_state(state: LockoutState, ac_on: np.ndarray) -> np.ndarray:
    """(..., n) int minutes each AC has held its present state `ac_on`."""
    return state.need_min.take(ac_on.view(np.uint8)) - state.lock_left_min


def refresh_locked(state: LockoutState) -> np.ndarray:
    """(..., n) bool: the lockout would override a change of AC state now (stored in `state`)."""
    state.locked = locked = np.greater(state.lock_left_min, state.zero)
    return locked


def apply_lockout(state: LockoutState, requested: np.ndarray, ac_prev: np.ndarray, *,
                  overridden_out: np.ndarray | None = None,
                  applied_out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The request `requested` (..., n) bool through the lockout (its ``locked`` flags):
    returns (applied, overridden, switched), each (..., n) bool; an overridden home keeps
    `ac_prev`. `*_out`: arrays to write applied / overridden into."""
    if type(requested) is not np.ndarray or requested.dtype is not _BOOL:
        requested = np.asarray(requested, dtype=bool)
    switched = np.not_equal(requested, ac_prev)
    overridden = np.bitwise_and(switched, state.locked, out=overridden_out)
    applied = np.bitwise_xor(requested, overridden, out=applied_out)
    switched ^= overridden                                    # the homes that do switch
    return applied, overridden, switched


def advance_lockout(state: LockoutState, applied: np.ndarray, switched: np.ndarray) -> None:
    """After a simulated minute: every lock counts down one step; a home that switched starts
    over at need(its new state) - step."""
    left = state.lock_left_min
    np.subtract(left, state.step, out=left)
    if state.restart is not None:
        np.copyto(left, state.restart, where=switched)
    else:
        np.copyto(left, state.need_min.take(applied.view(np.uint8)) - state.step, where=switched)


# -- loads ----------------------------------------------------------------------------------------

def load_sums_kw(load_index: np.ndarray, home_kw: np.ndarray, n_loads: int) -> np.ndarray:
    """(n_loads,) kW per feeder load: the sum of `home_kw` (n,) over each load's homes
    (`load_index` (n,) int). A batch of B cores passes indices offset by b * n_loads and
    ``B * n_loads`` (reshape the result to (B, n_loads))."""
    return np.bincount(load_index, weights=home_kw, minlength=n_loads)


# -- rewards --------------------------------------------------------------------------------------

def previous_minute(minute: int) -> int:
    """The minute a reward's "previous" inputs are read at (minute 0: itself)."""
    return minute - 1 if minute > 0 else 0


def set_reward_inputs(ri: RewardInputs, applied: np.ndarray, pv_fraction: np.ndarray,
                      pv_fraction_prev: np.ndarray, pv_signal: np.ndarray, pv_signal_prev: np.ndarray,
                      comfort_violation_c: np.ndarray, v_bus_pu: np.ndarray) -> None:
    """The minute's fields of `ri` ((..., n) each): the AC state now (float 0/1) and the
    previous one, the PV fraction and signal of this and the previous minute, °C outside the
    comfort band and the home's bus voltage (p.u.). The load-step fields are
    :func:`gridhvac_env.rewards.load_step_inputs`'."""
    ri.ac_on_prev = ri.ac_on
    ri.ac_on = applied.astype(np.float64)
    ri.pv_fraction, ri.pv_fraction_prev = pv_fraction, pv_fraction_prev
    ri.pv_signal, ri.pv_signal_prev = pv_signal, pv_signal_prev
    ri.comfort_violation_c = comfort_violation_c
    ri.v_bus_pu = v_bus_pu


def rewards_of(reward_fn: Callable[[RewardInputs], object], ri: RewardInputs,
               shape: tuple[int, ...]) -> np.ndarray:
    """`reward_fn` on `ri` as float64 of `shape` (a scalar result is repeated)."""
    rewards = np.asarray(reward_fn(ri), dtype=np.float64)
    if rewards.shape != shape:       # a scalar (checked at reset by check_reward_fn)
        rewards = np.full(shape, float(rewards))
    return rewards


def check_reward_fn(reward_fn: Callable[[RewardInputs], object], ri: RewardInputs,
                    shape: tuple[int, ...], expected: str) -> None:
    """A custom reward must return `shape` or a scalar: ValueError otherwise (`expected`: the
    shape in words, for the message)."""
    try:
        out = np.asarray(reward_fn(ri), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"reward function {reward_fn!r} failed on RewardInputs: {exc}") from exc
    if out.shape not in ((), shape):
        raise ValueError(f"reward function returned shape {out.shape}; {expected}")


# -- observation ----------------------------------------------------------------------------------

class ObservationWriter:
    """Writes the per-step observation columns of homes shaped `shape` (``(n,)`` or
    ``(B, n)``) into ``(..., n, OBS_DIM)`` float32 arrays: observation.py's normalizations
    (same values), computed into preallocated float64 scratch and cast on the copy."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self._t_min = np.full(shape, ob.T_MIN_C) if ob.T_MIN_C else None   # x - 0.0 == x: skipped
        self._t_span = np.full(shape, ob.T_MAX_C - ob.T_MIN_C)
        self._v_min = np.full(shape, ob.V_MIN_PU)
        self._v_span = np.full(shape, ob.V_MAX_PU - ob.V_MIN_PU)
        self._clip_lo, self._clip_hi = np.zeros((2, *shape)), np.ones((2, *shape))
        self._norm = np.zeros((2, *shape))     # (2, ..., n) normalized t_in, v_bus before the cast
        self._out: np.ndarray | None = None
        self._views: tuple[np.ndarray, ...] = ()

    @staticmethod
    def write_static(out: np.ndarray, comfort_low_c: np.ndarray, comfort_high_c: np.ndarray) -> None:
        """The columns constant over an episode: the comfort band (..., n) °C over the horizon."""
        out[..., ob.COMFORT_LOW] = ob.normalize_temperature(comfort_low_c)[..., None]
        out[..., ob.COMFORT_HIGH] = ob.normalize_temperature(comfort_high_c)[..., None]

    def write(self, out: np.ndarray, t_air_c: np.ndarray, v_home_pu: np.ndarray, ac_on: np.ndarray,
              locked: np.ndarray, exogenous: np.ndarray | None = None) -> None:
        """The columns of the minute: indoor air (°C), the home's bus voltage (p.u.), AC state
        and lockout flag ((..., n) each) and, unless None, the exogenous block (T_OUT ..
        TIME_OF_DAY; broadcastable to (..., n, 91))."""
        if out is not self._out:
            self._out = out
            self._views = (out[..., ob.T_IN], out[..., ob.V_BUS], out[..., ob.AC_ON], out[..., ob.LOCKED],
                           out[..., OBS_EXOGENOUS])
        o_t, o_v, o_ac, o_lk, o_exo = self._views
        norm = self._norm
        t, v = norm
        np.divide(t_air_c if self._t_min is None else t_air_c - self._t_min, self._t_span, out=t)
        np.subtract(v_home_pu, self._v_min, out=v)
        np.divide(v, self._v_span, out=v)
        _CLIP_UFUNC(norm, self._clip_lo, self._clip_hi, out=norm)   # in float64, then cast to float32
        np.copyto(o_t, t)
        np.copyto(o_v, v)
        if exogenous is not None:
            np.copyto(o_exo, exogenous)
        np.copyto(o_ac, ac_on)
        np.copyto(o_lk, locked)
