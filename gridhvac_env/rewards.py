"""The DPC objective, written once, and the per-home reward functions built on it.

**The objective** (Salter et al., eq. 1 and Table III; the comfort constraint as a penalty),
per home and minute::

    cost = W1 * u_t + W2 * ((pv_t - pv_{t-1}) - (u_t - u_{t-1}))**2 + W_COMFORT * c(v_t)

with ``u`` the AC state (0/1), ``pv`` a PV signal (0..1), ``v`` the distance (°C) of the indoor
temperature outside the comfort band and ``c`` the comfort form: ``"squared"`` (c(v) = v²,
what DPC is trained on and the MPC oracle minimizes) or ``"linear"`` (c(v) = v). The paper
does not say which; :func:`dpc_objective` takes it explicitly. Its arithmetic is plain
``+ - *`` so it works on numpy arrays and torch tensors alike; :func:`weighted_sum` is the same
weighting applied to terms already summed over a horizon (DPC's loss, the MPC's cost).

**Rewards.** A reward function takes one :class:`RewardInputs` (arrays over homes, for the
minute just simulated) and returns every home's reward, shape ``(n_homes,)`` float64. Pass a
name of :data:`REWARDS` or any callable with that signature as the environments' ``reward``:

- ``dpc_objective``: minus the objective DPC optimizes: binary PV signal (PV >= 80 % of the
  day's peak), squared comfort.
- ``linear_comfort`` (default, :data:`DEFAULT_REWARD`): minus the objective with the load's PV
  as a fraction of its rated kW and linear comfort (the v0 default, then called ``dpc``).
- ``linear_comfort_pv_signal``: the same with the binary PV signal (v0: ``dpc_binary``).
- ``grid``: ``linear_comfort`` minus ``W_VOLTAGE * |v - 1| / (ANSI_HIGH_PU - 1)`` (1 at an
  ANSI limit) of the home's bus voltage.
- ``load_step``: the objective with linear comfort whose PV-tracking term is lifted from the
  home to its feeder load: minus ``W1 * u + W_COMFORT * v + W_LOAD_STEP * s`` with ``s``
  (:func:`load_step_share`) what the home's own switch added to the square of its load's
  one-minute net-power step (residential minus PV kW), per kW of the switch, over
  :data:`P_REF_KW`. Each home is charged for the step it *causes* given what the others and the
  PV did (a difference reward): following a PV drop pays only while the load's step is not yet
  cancelled, and joining a herd costs what the herd costs. What trained ``ppo-grid``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from gridhvac_env.constants import ANSI_HIGH_PU, W1_CONTROL, W2_PV_TRACKING, W_COMFORT

W_VOLTAGE: float = 1.0
"""Weight of the normalized bus-voltage deviation in the ``grid`` reward (per minute)."""

W_LOAD_STEP: float = W2_PV_TRACKING
"""Weight of the load-step share in the ``load_step`` reward: a lone switch costs what the
paper's PV-tracking term charges it under steady PV (W2)."""

P_REF_KW: float = 3.0
"""Reference AC power (kW, about one home's AC electrical power) of the load-step share."""

COMFORT_FORMS: tuple[str, ...] = ("squared", "linear")
"""Comfort forms of :func:`dpc_objective`: penalty on v² or on v (v in °C)."""


@dataclass(frozen=True)
class ObjectiveWeights:
    """Weights of the DPC objective (defaults: the paper's Table III)."""

    control: float = W1_CONTROL
    pv_tracking: float = W2_PV_TRACKING
    comfort: float = W_COMFORT


PAPER_WEIGHTS = ObjectiveWeights()


def check_comfort_form(comfort: str) -> str:
    """`comfort` if it is one of :data:`COMFORT_FORMS`; ValueError listing them otherwise."""
    if comfort not in COMFORT_FORMS:
        raise ValueError(f"unknown comfort form {comfort!r}; valid: {', '.join(COMFORT_FORMS)}")
    return comfort


def pv_tracking_error(u: Any, u_prev: Any, pv: Any, pv_prev: Any) -> Any:
    """(pv − pv_prev) − (u − u_prev): how far the AC's change misses the PV's change."""
    return (pv - pv_prev) - (u - u_prev)


def comfort_penalty(violation_c: Any, comfort: str = "squared") -> Any:
    """c(v) of the comfort form: v·v (``"squared"``) or v (``"linear"``); v in °C, >= 0."""
    if check_comfort_form(comfort) == "squared":
        return violation_c * violation_c
    return violation_c


def weighted_sum(control: Any, tracking: Any, comfort_term: Any,
                 weights: ObjectiveWeights = PAPER_WEIGHTS) -> Any:
    """W1·control + W2·tracking + W_COMFORT·comfort_term, for per-minute terms or their sums
    (control = Σu, tracking = Σ tracking error², comfort_term = Σ c(v))."""
    return weights.control * control + weights.pv_tracking * tracking + weights.comfort * comfort_term


def dpc_objective(u: Any, u_prev: Any, pv: Any, pv_prev: Any, violation_c: Any, *,
                  comfort: str = "squared", weights: ObjectiveWeights = PAPER_WEIGHTS) -> Any:
    """The DPC objective of one minute (module docstring), elementwise over homes/windows;
    numpy arrays or torch tensors."""
    e = pv_tracking_error(u, u_prev, pv, pv_prev)
    return weighted_sum(u, e * e, comfort_penalty(violation_c, comfort), weights)


@dataclass
class RewardInputs:
    """What a reward function may read; every array is ``(n_homes,)`` for one minute.

    The environment owns these arrays and refills them in place each step: a reward
    function must not keep references to them or write to them.
    """

    ac_on: np.ndarray                # (n,) float 0/1, applied AC state this minute
    ac_on_prev: np.ndarray           # (n,) float 0/1, AC state the minute before
    pv_fraction: np.ndarray          # (n,) bus PV / rated kW this minute, 0..1
    pv_fraction_prev: np.ndarray     # (n,) the minute before
    pv_signal: np.ndarray            # (n,) float 0/1, PV >= 80 % of peak this minute
    pv_signal_prev: np.ndarray       # (n,) the minute before
    comfort_violation_c: np.ndarray  # (n,) °C outside [low, high] at the end of the minute
    v_bus_pu: np.ndarray             # (n,) voltage of the home's load after the solve, p.u.
    load_net_step_kw: np.ndarray | None = None  # (n,) change over the minute of the home's
    #   load's net power (residential - PV kW, as OpenDSS receives them), kW
    home_ac_step_kw: np.ndarray | None = None   # (n,) change over the minute of the home's AC
    #   power on the feeder (electrical kW x weight), kW


RewardFn = Callable[[RewardInputs], np.ndarray]


def objective_of(inputs: RewardInputs, *, pv: str, comfort: str) -> np.ndarray:
    """:func:`dpc_objective` per home from reward inputs; `pv` is ``"signal"`` or ``"fraction"``."""
    if pv == "signal":
        now, before = inputs.pv_signal, inputs.pv_signal_prev
    elif pv == "fraction":
        now, before = inputs.pv_fraction, inputs.pv_fraction_prev
    else:
        raise ValueError(f"pv must be 'signal' or 'fraction', got {pv!r}")
    return dpc_objective(inputs.ac_on, inputs.ac_on_prev, now, before, inputs.comfort_violation_c,
                         comfort=comfort)


def dpc_objective_reward(inputs: RewardInputs) -> np.ndarray:
    """Minus what DPC optimizes: binary PV signal, squared comfort."""
    return -objective_of(inputs, pv="signal", comfort="squared")


def linear_comfort_reward(inputs: RewardInputs) -> np.ndarray:
    """Minus the objective with the PV fraction and linear comfort (the default)."""
    return -objective_of(inputs, pv="fraction", comfort="linear")


def linear_comfort_pv_signal_reward(inputs: RewardInputs) -> np.ndarray:
    """Minus the objective with the binary PV signal and linear comfort."""
    return -objective_of(inputs, pv="signal", comfort="linear")


def grid_reward(inputs: RewardInputs) -> np.ndarray:
    """Minus (linear_comfort objective + W_VOLTAGE * |v_bus - 1| / (ANSI_HIGH_PU - 1))."""
    deviation = np.abs(inputs.v_bus_pu - 1.0) / (ANSI_HIGH_PU - 1.0)
    return -(objective_of(inputs, pv="fraction", comfort="linear") + W_VOLTAGE * deviation)


@dataclass(frozen=True)
class RewardForm:
    """What a built-in reward is made of, for :class:`FormReward` (the environments'
    per-step path: no :class:`RewardInputs`, the PV change of every minute precomputed)."""

    pv: str                          # "fraction" | "signal": which PV the tracking term follows
    comfort: str                     # "linear" | "squared"
    voltage_weight: float = 0.0      # W_VOLTAGE for ``grid``, else 0 (no voltage term)


class FormReward:
    """The built-in reward `form` for `n` homes, stepped without :class:`RewardInputs`: bit
    for bit what its function gives on the same inputs (tested), in fewer array operations
    (each weight an (n,) array: an array operand is cheaper than a Python scalar).

    ``__call__(u, u_prev, pv_change, violation_c, v_bus_pu) -> (n,)`` with `u`, `u_prev` (n,)
    float 0/1 AC state now and before, `pv_change` (n,) = pv − pv_prev of the form's PV
    (exactly that difference), `violation_c` and `v_bus_pu` (n,). Minus the objective is summed
    with the weights negated: IEEE rounding is symmetric in sign, so −(a + b + c) equals
    ((−a) − b) − c exactly, signed zeros included."""

    def __init__(self, form: RewardForm, n: int):
        w = PAPER_WEIGHTS
        self.form = form
        self._squared = check_comfort_form(form.comfort) == "squared"
        self._neg_w2 = np.full(n, -w.pv_tracking)                    # (n,) each
        self._w1 = np.full(n, w.control)
        self._wc = np.full(n, w.comfort)
        self._one = np.ones(n)
        self._ansi_span = np.full(n, ANSI_HIGH_PU - 1.0)
        self._wv = np.full(n, form.voltage_weight) if form.voltage_weight else None
        self._e, self._p = np.zeros(n), np.zeros(n)                # work space

    def __call__(self, u: np.ndarray, u_prev: np.ndarray, pv_change: np.ndarray,
                 violation_c: np.ndarray, v_bus_pu: np.ndarray) -> np.ndarray:
        e, p = self._e, self._p
        np.subtract(u, u_prev, out=e)                              # u − u_prev
        np.subtract(pv_change, e, out=e)                           # tracking error
        np.multiply(e, e, out=e)
        np.multiply(e, self._neg_w2, out=e)                        # −W2·e²
        np.multiply(u, self._w1, out=p)
        np.subtract(e, p, out=e)                                   # −(W1·u + W2·e²)
        if self._squared:
            np.multiply(violation_c, violation_c, out=p)
            np.multiply(p, self._wc, out=p)
        else:
            np.multiply(violation_c, self._wc, out=p)
        if self._wv is None:
            return np.subtract(e, p)                               # −(... + W_COMFORT·c(v))
        np.subtract(e, p, out=e)
        np.subtract(v_bus_pu, self._one, out=p)                    # grid: W_VOLTAGE·|v − 1| / (ANSI − 1)
        np.abs(p, out=p)
        np.divide(p, self._ansi_span, out=p)
        np.multiply(p, self._wv, out=p)
        return np.subtract(e, p)


def load_step_inputs(residential_kw: np.ndarray, pv_load_kw: np.ndarray, net_kw_prev: np.ndarray,
                     hvac_kw: np.ndarray, weight: np.ndarray, load_index: np.ndarray,
                     ac_kw_prev: np.ndarray | None = None, ac_on_prev: np.ndarray | None = None,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The load-step fields of :class:`RewardInputs` for one minute, the rule both cores use.

    Arrays may carry leading batch axes (``...``): `residential_kw` and `pv_load_kw`
    (..., n_loads) kW sent to / produced at each feeder load this minute, `net_kw_prev`
    (..., n_loads) each load's net kW (residential - PV) the minute before, `hvac_kw` (..., n) one
    home's HVAC electrical kW this minute, `weight` (n,) homes per modeled home, `load_index` (n,)
    each home's load, `ac_kw_prev` (..., n) each home's weighted AC kW the minute before (None:
    unknown, taken as this minute's AC kW times `ac_on_prev`, the AC state the minute before).

    Returns ``(load_net_step_kw, home_ac_step_kw, net_kw, ac_kw)``: the two fields (..., n) and
    this minute's net kW per load (..., n_loads) and weighted AC kW per home (..., n), the next
    minute's `net_kw_prev` and `ac_kw_prev`."""
    net_kw = residential_kw - pv_load_kw
    load_net_step_kw = (net_kw - net_kw_prev).take(load_index, axis=-1)
    ac_kw = hvac_kw * weight
    if ac_kw_prev is None:
        ac_kw_prev = ac_kw * ac_on_prev
    return load_net_step_kw, ac_kw - ac_kw_prev, net_kw, ac_kw


def load_step_share(inputs: RewardInputs) -> np.ndarray:
    """(n,) what each home's switch added to its load's squared net step, per kW of the switch,
    over P_REF_KW: ``du * (2 * dL - dh) / P_REF_KW`` = ``(dL**2 - (dL - dh)**2) / (|dh| * P_REF_KW)``
    with du = u - u_prev (0 without a switch), dL the load's net step and dh the home's AC step
    (kW). A lone switch scores ``|dh| / P_REF_KW`` (about 1 for one home); one that cancels
    an opposite step of the load (others' switches, PV) scores below 0."""
    if inputs.load_net_step_kw is None or inputs.home_ac_step_kw is None:
        raise ValueError("reward 'load_step' needs RewardInputs.load_net_step_kw and "
                         "home_ac_step_kw (the environment fills them)")
    du = inputs.ac_on - inputs.ac_on_prev
    return du * (2.0 * inputs.load_net_step_kw - inputs.home_ac_step_kw) / P_REF_KW


def load_step_reward(inputs: RewardInputs) -> np.ndarray:
    """Minus (W1 * u + W_COMFORT * v + W_LOAD_STEP * load_step_share): linear comfort, no
    per-home PV tracking; the load's net step stands for it."""
    cost = W1_CONTROL * inputs.ac_on + W_COMFORT * inputs.comfort_violation_c
    return -(cost + W_LOAD_STEP * load_step_share(inputs))


REWARDS: dict[str, RewardFn] = {
    "linear_comfort": linear_comfort_reward,
    "linear_comfort_pv_signal": linear_comfort_pv_signal_reward,
    "dpc_objective": dpc_objective_reward,
    "grid": grid_reward,
    "load_step": load_step_reward,
}
"""Built-in reward functions by name."""

REWARD_FORMS: dict[RewardFn, RewardForm] = {
    linear_comfort_reward: RewardForm("fraction", "linear"),
    linear_comfort_pv_signal_reward: RewardForm("signal", "linear"),
    dpc_objective_reward: RewardForm("signal", "squared"),
    grid_reward: RewardForm("fraction", "linear", W_VOLTAGE),
}
"""The form of every built-in reward function (the environments step them by
:class:`FormReward`; a custom callable gets :class:`RewardInputs`)."""

DEFAULT_REWARD: str = "linear_comfort"
"""The environments' default reward."""

RENAMED_REWARDS: dict[str, str] = {"dpc": "linear_comfort", "dpc_binary": "linear_comfort_pv_signal"}
"""v0 reward names and the name of the same function now."""


def resolve_reward(reward: str | RewardFn) -> RewardFn:
    """A reward function from a name of :data:`REWARDS` or a callable."""
    if callable(reward):
        return reward
    if isinstance(reward, str) and reward in REWARDS:
        return REWARDS[reward]
    if isinstance(reward, str) and reward in RENAMED_REWARDS:
        raise ValueError(
            f"reward {reward!r} was renamed: it is {RENAMED_REWARDS[reward]!r} (linear comfort); "
            "what DPC optimizes is 'dpc_objective'")
    raise ValueError(
        f"unknown reward {reward!r}; valid rewards: {', '.join(REWARDS)} or a callable "
        "taking RewardInputs and returning an (n_homes,) array"
    )
