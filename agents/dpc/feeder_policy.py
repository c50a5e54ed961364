"""The ``feeder`` DPC variant's policy and agent (``dpc-feeder``): numpy only, no torch at run time.

One policy network shared by every home (2 × 64 ReLU, sigmoid output p = P(AC on)), trained in
closed loop through the batched torch feeder (:mod:`gridhvac_env.agents.dpc.feeder_train`).
Each home acts on its own observation only. Its input (:data:`N_INPUTS` columns, one
definition, :func:`policy_input`, used by training and by the agent):

=======  ==========================================================================
column   input
=======  ==========================================================================
0        band position (T_in − mid) / half, mid and half of the present comfort band (°C)
1        half band width − 0.75 (°C)
2-7      (T_out(t + k) − T_in) / 10 °C for k in :data:`T_OUT_LEADS`
8-37     PV fraction of the home's load over the horizon t ... t + 29 (observation)
38, 39   present AC state, compressor lockout (observation)
40-45    clock: one-hot of minute mod :data:`CLOCK_PERIOD_MIN` (shared by all homes)
46-51    phase: one-hot of (minute + d_h) mod :data:`CLOCK_PERIOD_MIN`, d_h the home's offset
=======  ==========================================================================

The shared clock lets the policy switch all homes at the same slot minutes, where turn-ons
cancel turn-offs (the ``slotted`` rule); the per-home phase lets it stagger homes instead.
The action is stochastic: home h requests AC on in minute t iff U[h, t] < p, U uniform on
[0, 1). Offsets d_h and uniforms U are drawn per home at ``reset(seed)`` from the stream
``(seed, crc32(agent id), tag)`` (as ``dithered``/``slotted``), so identical homes can act
differently, a home's draws do not depend on the other homes, and a seed gives the same
actions bit for bit.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gridhvac_env import observation as ob
from gridhvac_env.constants import STEPS_PER_DAY

from gridhvac_env.agents.base import BatchAgent, HomeInfo
from gridhvac_env.seeding import home_stream_seed

CLOCK_PERIOD_MIN: int = 6
"""Period of the clock and phase one-hots (minutes): slotted's slot length."""
T_OUT_LEADS: tuple[int, ...] = (0, 5, 10, 15, 20, 25)
"""Minutes ahead at which the policy reads the outdoor temperature."""
HALF_BAND_REF_C: float = 0.75
"""Typical half band (°C), subtracted from input 1 (the env's deadbands are 1-2 °C)."""
T_OUT_SCALE_C: float = 10.0
N_THERMAL = 2 + len(T_OUT_LEADS)
N_INPUTS: int = N_THERMAL + (ob.PV_FRACTION.stop - ob.PV_FRACTION.start) + 2 + 2 * CLOCK_PERIOD_MIN
"""Width of the policy input (52)."""
AC_STATE_COL: int = N_INPUTS - 2 * CLOCK_PERIOD_MIN - 2
"""Column of the present AC state in the policy input (38)."""
HIDDEN: tuple[int, ...] = (64, 64)
PHASE_TAG, UNIFORM_TAG = 3, 4
"""Third entropy word of the per-home streams (apart from dithered/slotted/dpc-phase/-stochastic)."""
POLICY_FILE, CARD_FILE = "policy.npz", "card.json"
WEIGHTS_ENV = "GRIDHVAC_DPC_FEEDER_WEIGHTS"
"""Environment variable naming the weights folder ``dpc-feeder`` loads when built without
`weights_dir` (e.g. by ``gridhvac compare``); unset or empty: the shipped folder."""
SLOTTED_WEIGHTS_ENV = "GRIDHVAC_DPC_SLOTTED_WEIGHTS"
"""As :data:`WEIGHTS_ENV`, for ``dpc-slotted``."""
DETERMINISTIC_KEY = "deterministic"
"""Entry of ``policy.npz`` marking a policy trained with deterministic actions: every home
requests AC on iff p > 0.5 and reads phase offset 0 (no per-home randomness)."""


def clock_one_hot(minute: int, offsets_min: np.ndarray) -> np.ndarray:
    """(n, 2 P) float32: one-hot of minute mod P, then of (minute + d_h) mod P (P = CLOCK_PERIOD_MIN)."""
    n, p = len(offsets_min), CLOCK_PERIOD_MIN
    out = np.zeros((n, 2 * p), dtype=np.float32)
    out[:, int(minute) % p] = 1.0
    out[np.arange(n), p + (int(minute) + np.asarray(offsets_min)) % p] = 1.0
    return out


def policy_input(obs: Any, clock: Any, cat: Callable[[list[Any]], Any] = lambda xs: np.concatenate(xs, axis=1),
                 t_in_c: Any = None) -> Any:
    """(n, N_INPUTS) policy input from observations (n, >= 154) and :func:`clock_one_hot` (n, 12).

    The same arithmetic for numpy arrays and torch tensors (`cat` joins columns: numpy's
    concatenate by default, ``lambda xs: torch.cat(xs, 1)`` in training); `t_in_c` (n,)
    replaces the observation's indoor temperature (°C) where training needs its gradient."""
    g = ob.T_MAX_C - ob.T_MIN_C
    t_in = obs[:, ob.T_IN] * g + ob.T_MIN_C if t_in_c is None else t_in_c
    low = obs[:, ob.COMFORT_LOW.start] * g + ob.T_MIN_C
    high = obs[:, ob.COMFORT_HIGH.start] * g + ob.T_MIN_C
    half = 0.5 * (high - low)
    pos = (t_in - 0.5 * (low + high)) / half
    leads = [ob.T_OUT.start + k for k in T_OUT_LEADS]
    t_out = obs[:, leads] * g + ob.T_MIN_C
    cols = [pos[:, None], (half - HALF_BAND_REF_C)[:, None], (t_out - t_in[:, None]) / T_OUT_SCALE_C,
            obs[:, ob.PV_FRACTION], obs[:, ob.AC_ON:ob.LOCKED + 1], clock]
    return cat(cols)


def mlp_numpy(arrays: dict[str, np.ndarray], x: np.ndarray) -> np.ndarray:
    """p (n,) float64: ReLU hidden layers, sigmoid output, weights ``w0, b0, w1, b1, ...``.

    Computed in float64 from the float32 weights and inputs: a home's p then does not depend on
    how many rows share the product (BLAS picks float32 kernels by matrix size, which moved
    outputs near a decision by ~1e-7 between populations)."""
    n_layers = sum(1 for k in arrays if k.startswith("w"))
    h = np.asarray(x, dtype=np.float32).astype(np.float64)
    for i in range(n_layers):
        h = h @ arrays[f"w{i}"].astype(np.float64) + arrays[f"b{i}"].astype(np.float64)
        if i < n_layers - 1:
            np.maximum(h, 0.0, out=h)
    z = h[:, 0]
    with np.errstate(over="ignore"):                     # exp(-z) = inf for z << 0: p = 0 exactly
        return 1.0 / (1.0 + np.exp(-z))


def shipped_feeder_dir(folder: str = "feeder") -> Path:
    """The shipped weights of a closed-loop variant (agents/dpc/weights/`folder`; default ``feeder``)."""
    return Path(__file__).resolve().parent / "weights" / folder


def load_weights(folder: Path, train_command: str, problem: Callable[[dict[str, np.ndarray]], str | None]
                 ) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays float32, card) of ``policy.npz`` and ``card.json`` (``{}`` if absent) in `folder`;
    FileNotFoundError naming `train_command` without the policy, ValueError ``"<path>: <problem>"``
    when ``problem(arrays)`` names one (None: the arrays fit the agent)."""
    path = folder / POLICY_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: train it with `{train_command}`")
    with np.load(path) as z:
        arrays = {k: np.asarray(z[k], dtype=np.float32) for k in z.files}
    issue = problem(arrays)
    if issue:
        raise ValueError(f"{path}: {issue}")
    card_path = folder / CARD_FILE
    card = json.loads(card_path.read_text()) if card_path.is_file() else {}
    return arrays, card


def _input_width_problem(arrays: dict[str, np.ndarray]) -> str | None:
    width = arrays["w0"].shape[0]
    return None if width == N_INPUTS else f"policy reads {width} inputs, this agent builds {N_INPUTS}"


def load_feeder_policy(weights_dir: str | Path | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, card) of the feeder policy in `weights_dir` (default: shipped); FileNotFoundError
    naming the training command if absent, ValueError on a policy of another input width."""
    folder = shipped_feeder_dir() if weights_dir is None else Path(weights_dir)
    return load_weights(folder, "gridhvac train dpc --variant feeder", _input_width_problem)


class DPCFeederAgent(BatchAgent):
    """DPC trained through the batched torch feeder (``dpc-feeder``; module docstring).

    Parameters
    ----------
    homes:
        The homes in environment order (``env.agent_metadata()``).
    weights_dir:
        Folder of ``policy.npz`` (default: ``$GRIDHVAC_DPC_FEEDER_WEIGHTS`` if set, else the
        shipped ``agents/dpc/weights/feeder``).
    """

    weights_folder: str = "feeder"
    weights_env: str = WEIGHTS_ENV

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], weights_dir: str | Path | None = None):
        super().__init__(homes)
        if not self.homes:
            raise ValueError("DPCFeederAgent needs at least one home")
        self.arrays, self.card = load_feeder_policy(weights_dir or os.environ.get(self.weights_env)
                                                    or shipped_feeder_dir(self.weights_folder))
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        """New episode: draw every home's phase offset and per-minute uniforms (None -> seed 0);
        a deterministic policy (:data:`DETERMINISTIC_KEY`) gets offsets 0 and uniforms 0.5."""
        seed = 0 if seed is None else int(seed)
        if DETERMINISTIC_KEY in self.arrays:
            self.offsets_min = np.zeros(len(self.agent_ids), dtype=np.int64)
            self._uniform = np.full((len(self.agent_ids), STEPS_PER_DAY), 0.5, dtype=np.float32)
            return
        self.offsets_min = np.array([np.random.default_rng([*home_stream_seed(seed, a), PHASE_TAG])
                                     .integers(0, CLOCK_PERIOD_MIN) for a in self.agent_ids], dtype=np.int64)
        self._uniform = np.stack([np.random.default_rng([*home_stream_seed(seed, a), UNIFORM_TAG])
                                  .random(STEPS_PER_DAY) for a in self.agent_ids]).astype(np.float32)   # (n, T)

    def probability(self, observations: np.ndarray) -> np.ndarray:
        """P(AC on) per home, (n_homes,) float64."""
        obs = np.asarray(observations, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[0] != len(self.homes) or obs.shape[1] < ob.LOCKED + 1:
            raise ValueError(f"observations must be ({len(self.homes)}, >= {ob.LOCKED + 1}), got {obs.shape}")
        minute = int(round(float(obs[0, ob.TIME_OF_DAY]) * STEPS_PER_DAY)) % STEPS_PER_DAY
        x = policy_input(obs.astype(np.float64), clock_one_hot(minute, self.offsets_min))
        return mlp_numpy(self.arrays, x.astype(np.float32))

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """On/off (n_homes,) int64: U[h, minute] < P(AC on)."""
        minute = int(round(float(np.asarray(observations)[0, ob.TIME_OF_DAY]) * STEPS_PER_DAY)) % STEPS_PER_DAY
        return (self._uniform[:, minute] < self.probability(observations)).astype(np.int64)


class DPCSlottedAgent(DPCFeederAgent):
    """``dpc-slotted``: the feeder policy trained from an imitation of ``slotted`` (variant
    ``feeder-slotted``; weights ``agents/dpc/weights/feeder_slotted``, or
    ``$GRIDHVAC_DPC_SLOTTED_WEIGHTS`` if set). Same inputs, actions and streams as ``dpc-feeder``."""

    weights_folder = "feeder_slotted"
    weights_env = SLOTTED_WEIGHTS_ENV
