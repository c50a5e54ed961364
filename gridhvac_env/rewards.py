"""Per-home reward functions (swappable): the paper's DPC objective and a grid-aware variant.

A reward function takes one :class:`RewardInputs` (arrays over homes, all for the minute just
simulated) and returns the reward of every home, shape ``(n_homes,)`` float64. Pass a name
of :data:`REWARDS` or any callable with that signature as the environments' ``reward``.

``dpc`` (default) is minus the paper's DPC objective (Salter et al., eq. 5 and Table III)
for one minute::

    cost = W1 * u_t + W2 * ((pv_t - pv_{t-1}) - (u_t - u_{t-1}))**2 + W_COMFORT * viol_t

with ``u`` the applied AC state (0/1), ``pv`` the PV of the home's bus as a fraction of its
rated kW (0..1), and ``viol`` the distance of the indoor temperature outside the comfort
band at the end of the minute (°C). ``dpc_binary`` uses the paper's binary PV signal
(PV >= 80 % of peak) in place of ``pv``. ``grid`` adds the voltage deviation at the home's
bus, ``W_VOLTAGE * |v - 1| / (ANSI_HIGH_PU - 1)`` (1 at an ANSI limit).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gridhvac_env.constants import ANSI_HIGH_PU, W1_CONTROL, W2_PV_TRACKING, W_COMFORT

W_VOLTAGE: float = 1.0
"""Weight of the normalized bus-voltage deviation in the ``grid`` reward (per minute)."""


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


RewardFn = Callable[[RewardInputs], np.ndarray]


def dpc_cost(inputs: RewardInputs, *, binary_pv: bool = False) -> np.ndarray:
    """The paper's DPC objective for one minute, per home (dimensionless, >= 0)."""
    pv, pv_prev = (
        (inputs.pv_signal, inputs.pv_signal_prev)
        if binary_pv
        else (inputs.pv_fraction, inputs.pv_fraction_prev)
    )
    cost = (pv - pv_prev) - (inputs.ac_on - inputs.ac_on_prev)   # tracking error
    cost *= cost
    cost *= W2_PV_TRACKING
    cost += W1_CONTROL * inputs.ac_on
    cost += W_COMFORT * inputs.comfort_violation_c
    return cost


def dpc_reward(inputs: RewardInputs) -> np.ndarray:
    """Minus the DPC objective with the normalized bus PV (the default reward)."""
    return np.negative(dpc_cost(inputs), out=None)


def dpc_binary_reward(inputs: RewardInputs) -> np.ndarray:
    """Minus the DPC objective with the paper's binary PV signal."""
    return -dpc_cost(inputs, binary_pv=True)


def grid_reward(inputs: RewardInputs) -> np.ndarray:
    """Minus (DPC objective + W_VOLTAGE * |v_bus - 1| / (ANSI_HIGH_PU - 1))."""
    deviation = np.abs(inputs.v_bus_pu - 1.0) / (ANSI_HIGH_PU - 1.0)
    return -(dpc_cost(inputs) + W_VOLTAGE * deviation)


REWARDS: dict[str, RewardFn] = {
    "dpc": dpc_reward,
    "dpc_binary": dpc_binary_reward,
    "grid": grid_reward,
}
"""Built-in reward functions by name."""


def resolve_reward(reward: str | RewardFn) -> RewardFn:
    """A reward function from a name of :data:`REWARDS` or a callable."""
    if callable(reward):
        return reward
    if isinstance(reward, str) and reward in REWARDS:
        return REWARDS[reward]
    raise ValueError(
        f"unknown reward {reward!r}; valid rewards: {', '.join(REWARDS)} or a callable "
        "taking RewardInputs and returning an (n_homes,) array"
    )
