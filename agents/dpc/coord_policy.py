"""The coordinated DPC policy and agent (``dpc-coord``): one policy per residential load, numpy only.

The controller of a feeder load sees the observations of every home on that load (the
``coordinated`` track's contract, as ``coordinator``: homes grouped by ``HomeInfo.load``) and
outputs each home's P(AC on). The network is permutation-equivariant over the load's homes
(a DeepSets layer):

    x_h   = policy_input(obs_h, clock_h)                      (N_INPUTS columns, dpc-feeder's)
    e_h   = relu(x_h · E + e_b)                               (N_EMBED, per home)
    m_L   = Σ_{h ∈ L} w_h e_h / Σ_{h ∈ L} w_h                 (the load's weighted mean, w = HomeInfo.weight)
    p_h   = σ(MLP([x_h, m_L(h)]))                             (HIDDEN ReLU layers, sigmoid output)

so a home's decision depends on its own inputs and on its load's pooled embedding, never on
another load's homes. Training (:mod:`gridhvac_env.agents.dpc.coord_train`) starts from a
``dpc-feeder`` policy (the pooled columns of the first layer at zero: the same P(on)), fits it
to the ``coordinator``'s requests (:mod:`gridhvac_env.agents.dpc.coord_imitate`), and goes on
in closed loop through the batched torch feeder with dpc-feeder's loss.

The action is stochastic: home h requests AC on in minute t iff W[h, t] < p_h, W uniform on
[0, 1) for every home. How the W of a load's homes are drawn is the card's ``sampling``:

* ``independent``: W[h, t] independent per home (dpc-feeder's rule);
* ``systematic``: the load's switches are drawn by systematic sampling (:func:`systematic_w`):
  among its free homes that are off, the number that turn on is the sum of their switch
  probabilities q_h = p_h rounded up or down, and likewise for the homes that are on turning
  off (q_h = 1 − p_h), while each home still switches with probability q_h. The load's
  switching count follows the policy's expectation instead of a sum of independent coin flips.

Phase offsets, per-home and per-load uniforms are drawn at ``reset(seed)`` from the streams
``(seed, crc32(agent id or load name), tag)``.

This module also holds the arguments of ``gridhvac train dpc-coord`` (read without torch).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gridhvac_env import observation as ob
from gridhvac_env.constants import STEPS_PER_DAY

from gridhvac_env.agents.base import COORDINATED, BatchAgent, HomeInfo
from gridhvac_env.seeding import home_stream_seed
from gridhvac_env.agents.dpc.feeder_policy import (CLOCK_PERIOD_MIN, N_INPUTS, clock_one_hot, load_weights, mlp_numpy,
                                                    policy_input)

N_EMBED: int = 16
"""Width of the per-home embedding pooled over a load."""
PHASE_TAG, UNIFORM_TAG, LOAD_TAG = 5, 6, 7
"""Third entropy word of the per-home and per-load streams (apart from the other agents' tags)."""
SAMPLINGS: tuple[str, ...] = ("independent", "systematic")
"""How a load's uniforms W are drawn (module docstring)."""
EMBED_W, EMBED_B = "embed_w", "embed_b"


def load_pool(values: np.ndarray, group: np.ndarray, weight: np.ndarray, n_groups: int) -> np.ndarray:
    """(rows, k): every row's group mean of `values` (rows, k), weighted by `weight` (rows,);
    `group` (rows,) int in 0..n_groups-1."""
    total = np.zeros((n_groups, values.shape[1]), dtype=np.float64)
    np.add.at(total, group, values * weight[:, None])
    norm = np.bincount(group, weights=weight, minlength=n_groups)
    return (total / np.maximum(norm, 1e-12)[:, None])[group]


def coord_probability(arrays: dict[str, np.ndarray], x: np.ndarray, group: np.ndarray, weight: np.ndarray,
                      n_groups: int) -> np.ndarray:
    """P(AC on) (rows,) float64 of the coordinated policy from inputs `x` (rows, N_INPUTS)
    and each row's load `group` (rows,) and weight (rows,)."""
    e = np.maximum(x.astype(np.float32) @ arrays[EMBED_W] + arrays[EMBED_B], 0.0)
    m = load_pool(e.astype(np.float64), group, weight, n_groups).astype(np.float32)
    head = {k: v for k, v in arrays.items() if k[0] in "wb"}
    return mlp_numpy(head, np.concatenate([x.astype(np.float32), m], axis=1))


def systematic_w(q: np.ndarray, on: np.ndarray, group: np.ndarray, v: np.ndarray) -> np.ndarray:
    """W (rows,) in [0, 1) of systematic sampling: within each (load, AC state) stratum, in row
    order, home k switches iff frac(v − C_k) < q_k, C_k the sum of q over the stratum's earlier
    rows; the request is on iff W < p with W = frac(v − C_k) for off homes and 1 − frac(v − C_k)
    for on homes. `q` (rows,) switch probabilities (0 for a locked home), `on` (rows,) bool, `group`
    (rows,) load index, `v` (n_groups, 2) uniforms of the strata (column: AC state)."""
    stratum = 2 * group + on.astype(np.int64)
    order = np.argsort(stratum, kind="stable")
    s_sorted, q_sorted = stratum[order], q[order].astype(np.float64)
    csum = np.cumsum(q_sorted) - q_sorted                              # exclusive, over all rows
    first = np.r_[True, s_sorted[1:] != s_sorted[:-1]]
    start = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
    before = np.empty(len(order))
    before[order] = csum - csum[start]                                 # exclusive, within the stratum
    u = np.mod(v.reshape(-1)[stratum] - before, 1.0)
    return np.where(on, 1.0 - u, u)


def shipped_coord_dir() -> Path:
    """The shipped weights of ``dpc-coord`` (agents/dpc/weights/feeder_coord)."""
    return Path(__file__).resolve().parent / "weights" / "feeder_coord"


def _coord_problem(arrays: dict[str, np.ndarray]) -> str | None:
    if EMBED_W not in arrays or arrays[EMBED_W].shape[0] != N_INPUTS:
        return f"not a dpc-coord policy over {N_INPUTS} inputs"
    width = N_INPUTS + arrays[EMBED_W].shape[1]
    if arrays["w0"].shape[0] != width:
        return f"first layer reads {arrays['w0'].shape[0]} inputs, expected {width}"
    return None


def load_coord_policy(weights_dir: str | Path | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, card) of the coordinated policy in `weights_dir` (default: shipped);
    FileNotFoundError naming the training command if absent, ValueError on another input width."""
    folder = shipped_coord_dir() if weights_dir is None else Path(weights_dir)
    return load_weights(folder, "gridhvac train dpc-coord", _coord_problem)


class DPCCoordAgent(BatchAgent):
    """One learned controller per residential load (``dpc-coord``; module docstring).

    Parameters
    ----------
    homes:
        The homes in environment order (``env.agent_metadata()``); ``load`` groups them.
    weights_dir:
        Folder of ``policy.npz`` (default: the shipped ``agents/dpc/weights/feeder_coord``).
    """

    track = COORDINATED     # one controller per load sees all its homes

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], weights_dir: str | Path | None = None):
        super().__init__(homes)
        if not self.homes:
            raise ValueError("DPCCoordAgent needs at least one home")
        self.arrays, self.card = load_coord_policy(weights_dir)
        self.sampling = str(self.card.get("policy", {}).get("sampling", "independent"))
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"card sampling {self.sampling!r} is not one of {', '.join(SAMPLINGS)}")
        self.load_names: tuple[str, ...] = tuple(dict.fromkeys(h.load for h in self.homes))
        where = {name: g for g, name in enumerate(self.load_names)}
        self.load_index = np.array([where[h.load] for h in self.homes], dtype=np.int64)   # (n,)
        self.weight = np.array([h.weight for h in self.homes], dtype=np.float64)           # (n,)
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        """New episode: draw every home's phase offset and per-minute uniforms, and every load's
        per-minute strata uniforms (None -> seed 0)."""
        seed = 0 if seed is None else int(seed)
        self.offsets_min = np.array([np.random.default_rng([*home_stream_seed(seed, a), PHASE_TAG])
                                     .integers(0, CLOCK_PERIOD_MIN) for a in self.agent_ids], dtype=np.int64)
        self._uniform = np.stack([np.random.default_rng([*home_stream_seed(seed, a), UNIFORM_TAG])
                                  .random(STEPS_PER_DAY) for a in self.agent_ids]).astype(np.float32)   # (n, T)
        self._load_uniform = np.stack([np.random.default_rng([*home_stream_seed(seed, name), LOAD_TAG])
                                       .random((STEPS_PER_DAY, 2)) for name in self.load_names], axis=1)  # (T, L, 2)

    def _minute(self, obs: np.ndarray) -> int:
        return int(round(float(obs[0, ob.TIME_OF_DAY]) * STEPS_PER_DAY)) % STEPS_PER_DAY

    def probability(self, observations: np.ndarray) -> np.ndarray:
        """P(AC on) per home, (n_homes,) float64; a home's value reads only its load's homes."""
        obs = np.asarray(observations, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[0] != len(self.homes) or obs.shape[1] < ob.LOCKED + 1:
            raise ValueError(f"observations must be ({len(self.homes)}, >= {ob.LOCKED + 1}), got {obs.shape}")
        x = policy_input(obs.astype(np.float64), clock_one_hot(self._minute(obs), self.offsets_min))
        return coord_probability(self.arrays, x, self.load_index, self.weight, len(self.load_names))

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """On/off (n_homes,) int64: W[h, minute] < P(AC on), W by the card's ``sampling``."""
        p = self.probability(observations)
        obs = np.asarray(observations)
        minute = self._minute(obs)
        if self.sampling == "independent":
            return (self._uniform[:, minute] < p).astype(np.int64)
        on, free = obs[:, ob.AC_ON] > 0.5, obs[:, ob.LOCKED] < 0.5
        q = np.where(free, np.where(on, 1.0 - p, p), 0.0)
        w = systematic_w(q, on, self.load_index, self._load_uniform[minute])
        return (w < p).astype(np.int64)


# --- `gridhvac train dpc-coord` (arguments read without torch) -----------------------------------

TRAIN_HELP = ("train dpc-coord: one policy per feeder load over its homes (DeepSets), started from "
              "dpc-feeder, fitted to the coordinator's requests (imitation with DAgger rounds), then trained "
              "in closed loop through the batched torch feeder; writes policy.npz, card.json, "
              "learning_curve.png, README.md")
DEFAULT_THREADS = 1
DEFAULT_SAMPLING = "systematic"
DEFAULT_IMITATE_STEPS, DEFAULT_IMITATE_ROUNDS = 800, 3


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `gridhvac train dpc-coord` (the defaults run the shipped training)."""
    p.add_argument("--seed", type=int, default=0, help="seed of windows, days, embedding init (default 0)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: the shipped agents/dpc/weights/feeder_coord)")
    p.add_argument("--init-from", type=Path, default=None, metavar="DIR",
                   help="dpc-feeder weights the policy starts from (default: the shipped ones)")
    p.add_argument("--cpu-budget-s", type=float, default=None, metavar="S",
                   help="CPU seconds of training (default 1200)")
    p.add_argument("--wall-budget-s", type=float, default=None, metavar="S",
                   help="also stop after S seconds of wall time (default: no limit)")
    p.add_argument("--iterations", type=int, default=None, metavar="N",
                   help="stop after N training windows (default: the budgets only)")
    p.add_argument("--feeders", type=int, default=None, metavar="B", help="feeders per training window (default 8)")
    p.add_argument("--val-every", type=int, default=None, metavar="N",
                   help="training windows between validations (default 20)")
    p.add_argument("--sampling", choices=SAMPLINGS, default=DEFAULT_SAMPLING,
                   help=f"how a load's uniforms are drawn (module docstring; default {DEFAULT_SAMPLING})")
    p.add_argument("--imitate-steps", type=int, default=DEFAULT_IMITATE_STEPS, metavar="N",
                   help=f"imitation of the coordinator before the closed loop: fit steps per round "
                        f"(default {DEFAULT_IMITATE_STEPS}; 0: start from dpc-feeder as is)")
    p.add_argument("--imitate-rounds", type=int, default=DEFAULT_IMITATE_ROUNDS, metavar="R",
                   help=f"imitation rounds: the first on the coordinator's requests, then DAgger "
                        f"(default {DEFAULT_IMITATE_ROUNDS})")
    p.add_argument("--threads", type=int, default=DEFAULT_THREADS, help="torch CPU threads (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no per-iteration lines on stderr")


def train_from_args(args: argparse.Namespace) -> int:
    """Entry point of `gridhvac train dpc-coord`; prints a JSON summary, returns the exit code."""
    from gridhvac_env.agents.dpc.coord_train import train_coord

    return train_coord(args)

