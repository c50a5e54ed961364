"""PPO at the batched env's speed: the shared policy's definition and the agent that runs it.

One small actor MLP acts for every home from that home's own observation, trained by
``gridhvac train ppo-batched`` (:mod:`gridhvac_env.agents.ppo_batched_train`: pure-torch PPO
stepping ``GridHVAC-Batched-*``, B feeders x their homes per step). This module holds what
training and acting share, without torch:

* :func:`policy_features`: the policy's input, computed from one home's observation row and
  the home's phase (numpy arrays or torch tensors alike, plain arithmetic);
* :func:`home_phase`: a fixed per-home phase in [0, 1) from a stable hash of the home's id,
  so that identical homes in identical states can still act differently;
* :func:`mlp`: the actor's (and critic's) forward pass over a list of (weight, bias) pairs;
* :class:`PPOBatchedAgent` (``ppo-batched``): the trained actor in numpy; each home draws its
  action from the policy's probability with its own random stream (seeded per ``reset`` by the
  episode seed and the home's id), so the agent is autonomous and deterministic per seed.

Weights are an ``.npz`` of the actor's layers (``w0, b0, w1, b1, ...``) beside a JSON card
(command, seed, wall time, home-steps, final validation metrics) and a learning-curve PNG.
"""

from __future__ import annotations

import argparse
import json
import math
import zlib
from dataclasses import dataclass, field
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gridhvac_env.agents.base import BatchAgent, HomeInfo
from gridhvac_env.constants import STEPS_PER_DAY
from gridhvac_env.days import TRAINING_DAYS, check_training_days
from gridhvac_env.observation import (AC_ON, COMFORT_HIGH, COMFORT_LOW, LOCKED, OBS_DIM, PV_FRACTION,
                                      PV_SIGNAL, T_IN, T_MAX_C, T_MIN_C, T_OUT, TIME_OF_DAY, V_BUS,
                                      V_MAX_PU, V_MIN_PU)

MODEL_DIR = "ppo_batched_model"
WEIGHTS_FILE = "policy.npz"
CARD_FILE = "card.json"
CURVE_FILE = "learning_curve.png"
TRAIN_HELP = ("train a shared PPO policy in pure torch on the batched env (B torch feeders x their "
              "homes per step) on a grid reward; writes the weights, a JSON card and a learning curve")

CLOCK_PERIOD_MIN = 6
"""Period (minutes) of the policy's shared clock feature: a policy can time its switches to
shared slot minutes, as the ``slotted`` rule does (its default slot is 6 minutes)."""
_T_SPAN_C = T_MAX_C - T_MIN_C
_V_SPAN_PU = V_MAX_PU - V_MIN_PU
H_LAST = COMFORT_LOW.stop - COMFORT_LOW.start - 1      # last minute of the horizon (t + 29)

FEATURES: tuple[str, ...] = (
    "margin_low_2c", "margin_high_2c", "band_low_change_2c", "band_high_change_2c",
    "t_out_minus_t_in_10c", "t_out_change_2c", "pv_fraction", "pv_change_5min", "pv_change_horizon",
    "pv_signal", "day_sin", "day_cos", "clock_sin", "clock_cos", "phase_sin", "phase_cos",
    "ac_on", "locked", "v_bus_dev_0p02pu",
)
"""The policy's inputs, in order (units in the names: °C per 2 °C, p.u. per 0.02 p.u.)."""
N_FEATURES = len(FEATURES)


def home_phase(agent_ids: Sequence[str]) -> np.ndarray:
    """(n,) float64 in [0, 1): a fixed phase per home from crc32 of its id (the same home has the
    same phase in every env and run)."""
    return np.array([zlib.crc32(str(a).encode("utf-8")) / 2.0**32 for a in agent_ids], dtype=np.float64)


FEATURE_COLUMNS: tuple[int, ...] = (
    T_IN, COMFORT_LOW.start, COMFORT_HIGH.start, COMFORT_LOW.start + H_LAST, COMFORT_HIGH.start + H_LAST,
    T_OUT.start, T_OUT.start + H_LAST, PV_FRACTION.start, PV_FRACTION.start + 5, PV_FRACTION.start + H_LAST,
    PV_SIGNAL.start, TIME_OF_DAY, AC_ON, LOCKED, V_BUS)
"""The observation columns that the features read (`observation_columns`), in its order."""


def policy_features(obs: Any, phase: Any, lib: Any = np) -> Any:
    """(N, N_FEATURES) float32 policy input from observations (N, 155) and phases (N,); `lib` is
    ``numpy`` or ``torch`` (the array library of both)."""
    return features_of_columns(observation_columns(obs, lib), phase, lib)


def observation_columns(obs: Any, lib: Any = np) -> Any:
    """(N, len(FEATURE_COLUMNS)) the observation columns (N, 155) that the features read, contiguous."""
    if lib is np:
        return obs[:, list(FEATURE_COLUMNS)]
    return obs.index_select(1, lib.tensor(FEATURE_COLUMNS, device=obs.device))


def features_of_columns(o: Any, phase: Any, lib: Any = np) -> Any:
    """`policy_features` from the :func:`observation_columns` `o` of the observations."""
    t_scale = _T_SPAN_C / 2.0                         # normalized temperature -> units of 2 °C
    t_in, low0, high0, lowh, highh, t_out0, t_outh, pv0, pv5, pvh, pv_signal, tod, ac_on, locked, v_bus = \
        (o[:, k] for k in range(len(FEATURE_COLUMNS)))
    minute = tod * STEPS_PER_DAY
    two_pi = 2.0 * math.pi
    day, clock = two_pi * tod, two_pi * minute / CLOCK_PERIOD_MIN
    ph = two_pi * phase
    cols = [
        (low0 - t_in) * t_scale, (high0 - t_in) * t_scale, (lowh - low0) * t_scale, (highh - high0) * t_scale,
        (t_out0 - t_in) * (_T_SPAN_C / 10.0), (t_outh - t_out0) * t_scale, pv0, pv5 - pv0, pvh - pv0,
        pv_signal, lib.sin(day), lib.cos(day), lib.sin(clock), lib.cos(clock),
        lib.sin(ph), lib.cos(ph), ac_on, locked,
        (v_bus * _V_SPAN_PU + (V_MIN_PU - 1.0)) / 0.02,
    ]
    if lib is np:
        return np.stack([np.asarray(c, dtype=np.float32) for c in cols], axis=1)
    return lib.stack(cols, dim=1)


def mlp(x: Any, layers: Sequence[tuple[Any, Any]], tanh: Callable[[Any], Any]) -> Any:
    """``x @ w + b`` through `layers` with `tanh` between them; (N, 1) output squeezed to (N,)."""
    for i, (w, b) in enumerate(layers):
        x = x @ w + b
        if i < len(layers) - 1:
            x = tanh(x)
    return x[:, 0]


def load_actor(path: str | Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The actor's layers from a weights ``.npz`` (``w0, b0, w1, b1, ...``); ValueError if unusable."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"ppo-batched weights not found: {path} (train them with `gridhvac train ppo-batched`)")
    with np.load(path) as z:
        layers = [(z[f"w{i}"].astype(np.float32), z[f"b{i}"].astype(np.float32)) for i in range(len(z.files) // 2)]
    if not layers or layers[0][0].shape[0] != N_FEATURES or layers[-1][0].shape[1] != 1:
        raise ValueError(f"{path}: an actor from {N_FEATURES} features to one logit expected")
    return layers


def shipped_model_dir() -> Path:
    """Folder of the shipped ``ppo-batched`` weights and card."""
    from gridhvac_env.paths import agents_dir

    return agents_dir() / MODEL_DIR


class PPOBatchedAgent(BatchAgent):
    """``ppo-batched``: the shared actor trained by ``gridhvac train ppo-batched``, in numpy.

    Each home's action is drawn from the policy's probability of "on" with the home's own
    uniform stream, seeded by ``(reset seed, crc32(agent id))``: the same seed gives the same
    actions bit for bit, and a home's action depends on its own observation, id and stream only.
    `model_path`: a weights ``.npz`` (default: the shipped one); `sample` False acts greedily
    (probability >= 0.5; identical homes then differ only through their phase input)."""

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], model_path: str | Path | None = None,
                 sample: bool = True):
        super().__init__(homes)
        if not isinstance(sample, (bool, np.bool_)):
            raise ValueError(f"sample must be True or False, got {sample!r}")
        self.model_path = Path(model_path) if model_path is not None else shipped_model_dir() / WEIGHTS_FILE
        self.layers = load_actor(self.model_path)
        self.sample = bool(sample)
        self.phase = home_phase(self.agent_ids)
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        """New episode: reseed every home's stream (None -> 0)."""
        from gridhvac_env.seeding import home_stream_seed

        seed = 0 if seed is None else int(seed)
        self._rngs = [np.random.default_rng(home_stream_seed(seed, a)) for a in self.agent_ids]
        self._uniform = np.empty((len(self.agent_ids), 0))
        self._used = 0

    def probabilities_on(self, observations: np.ndarray) -> np.ndarray:
        """(n,) float64: the policy's probability of "AC on" for each home."""
        obs = np.asarray(observations, dtype=np.float32)
        if obs.shape != (len(self.agent_ids), OBS_DIM):
            raise ValueError(f"observations must have shape ({len(self.agent_ids)}, {OBS_DIM}), got {obs.shape}")
        logit = mlp(policy_features(obs, self.phase), self.layers, np.tanh).astype(np.float64)
        return 1.0 / (1.0 + np.exp(-logit))

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        p_on = self.probabilities_on(observations)
        if not self.sample:
            return (p_on >= 0.5).astype(np.int64)
        if self._used == self._uniform.shape[1]:
            self._uniform = np.stack([g.random(STEPS_PER_DAY) for g in self._rngs])
            self._used = 0
        u = self._uniform[:, self._used]
        self._used += 1
        return (u < p_on).astype(np.int64)


def load_card(model_dir: str | Path | None = None) -> dict[str, Any]:
    """The JSON card of a trained policy (default: the shipped one)."""
    folder = Path(model_dir) if model_dir is not None else shipped_model_dir()
    return json.loads((folder / CARD_FILE).read_text())


# --- the command ------------------------------------------------------------------------------
@dataclass
class PPOConfig:
    """Settings of one training run (the command's arguments)."""

    home_steps: int = 20_000_000
    time_limit_s: float | None = None
    seed: int = 0
    scenario: str = "nosync"
    layout: str = "paper"
    reward: str = "load_step"
    num_envs: int = 258
    rollout: int = 48
    episode_minutes: int = 1440
    start_minute: int = 0
    windows: int = 3
    epochs: int = 1
    minibatch: int = 16384
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    hidden: list[int] = field(default_factory=lambda: [32, 32])
    validation_days: int = 3
    validations: int = 6
    threads: int = 1
    progress: bool = True

    def check(self) -> None:
        """ValueError naming the first bad setting."""
        for name in ("home_steps", "num_envs", "rollout", "episode_minutes", "epochs", "minibatch", "threads"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"--{name.replace('_', '-')} must be > 0, got {getattr(self, name)}")
        if self.windows <= 0 or self.num_envs % self.windows or self.episode_minutes % self.windows \
                or (self.episode_minutes // self.windows) % self.rollout:
            raise ValueError(f"--windows ({self.windows}) must divide --episode-minutes ({self.episode_minutes}) into "
                             f"windows that --rollout ({self.rollout}) divides, and --num-envs ({self.num_envs}) "
                             "into as many equal batches")
        if not 0 < self.validation_days < len(TRAINING_DAYS):
            raise ValueError(f"--validation-days must be in [1, {len(TRAINING_DAYS) - 1}], got {self.validation_days}")
        if self.validations < 0:
            raise ValueError(f"--validations must be >= 0, got {self.validations}")
        if not self.hidden or min(self.hidden) <= 0:
            raise ValueError(f"--hidden widths must be > 0, got {self.hidden}")
        if self.time_limit_s is not None and self.time_limit_s <= 0:
            raise ValueError(f"--time-limit-s must be > 0, got {self.time_limit_s}")

    @property
    def days(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """(training days, validation days): both from the training list, disjoint."""
        k = self.validation_days
        return check_training_days(TRAINING_DAYS[:-k]), check_training_days(TRAINING_DAYS[-k:])


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``gridhvac train ppo-batched`` (defaults: :class:`PPOConfig`'s)."""
    d = PPOConfig()
    p.formatter_class = argparse.ArgumentDefaultsHelpFormatter
    p.add_argument("--home-steps", type=int, default=d.home_steps, help="home-steps to train (env steps x homes)")
    p.add_argument("--time-limit-s", type=float, default=argparse.SUPPRESS,
                   help="stop after this many wall seconds, whichever of the two comes first (default: no limit)")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the policy, the sampling and the env's day draws")
    p.add_argument("--out", default="runs/ppo_batched",
                   help=f"folder for {WEIGHTS_FILE}, {CARD_FILE} and {CURVE_FILE} (shipped: agents/{MODEL_DIR})")
    p.add_argument("--scenario", default=d.scenario, choices=("nosync", "sync"))
    p.add_argument("--layout", default=d.layout, choices=("paper", "individual"))
    p.add_argument("--reward", default=d.reward, help="env reward name (gridhvac_env.rewards)")
    p.add_argument("--num-envs", type=int, default=d.num_envs, help="B: feeders stepped together")
    p.add_argument("--rollout", type=int, default=d.rollout,
                   help="env-steps per rollout (must divide each window)")
    p.add_argument("--episode-minutes", type=int, default=d.episode_minutes,
                   help="minutes of the day trained and validated on, from --start-minute")
    p.add_argument("--start-minute", type=int, default=d.start_minute, help="first minute (of day)")
    p.add_argument("--windows", type=int, default=d.windows,
                   help="the minutes split into this many consecutive windows, each a batched env of "
                        "num-envs / windows feeders, stepped together (every rollout sees every part of the day)")
    p.add_argument("--epochs", type=int, default=d.epochs, help="PPO passes over each rollout")
    p.add_argument("--minibatch", type=int, default=d.minibatch, help="home-steps per gradient step")
    p.add_argument("--learning-rate", type=float, default=d.learning_rate)
    p.add_argument("--gamma", type=float, default=d.gamma, help="discount per minute")
    p.add_argument("--gae-lambda", type=float, default=d.gae_lambda)
    p.add_argument("--clip", type=float, default=d.clip, help="PPO ratio clip")
    p.add_argument("--ent-coef", type=float, default=d.ent_coef, help="entropy bonus")
    p.add_argument("--hidden", type=int, nargs="+", default=d.hidden, help="hidden layer widths")
    p.add_argument("--validation-days", type=int, default=d.validation_days,
                   help="training days held out for validation (the last ones of the training list)")
    p.add_argument("--validations", type=int, default=d.validations, help="validations over the run (plus one before)")
    p.add_argument("--threads", type=int, default=d.threads, help="torch CPU threads")
    p.add_argument("--no-progress", action="store_true", default=argparse.SUPPRESS, help="no progress bar")


def train_from_args(args: argparse.Namespace) -> int:
    """``gridhvac train ppo-batched``: train, write the weights, card and curve; print the card."""
    from gridhvac_env.agents.ppo_batched_train import train_from_args as run

    return run(args)
