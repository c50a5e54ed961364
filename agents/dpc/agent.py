"""DPCAgent: the trained policy + classifier of each home's archetype, all homes in one pass.

The agent reads only the observation vector (:mod:`gridhvac_env.observation`): indoor
temperature, comfort bounds, outdoor temperature and the binary PV signal over the 30-minute
horizon. The observation's temperature scaling (0–50 °C) is undone and the archetype's own
input encoding applied — together one affine map, folded once into the policy's first
layer (so the layer reads the observation's columns directly). A decision is then one
matrix product per layer and archetype over that archetype's contiguous block of homes,
and ``classifier(policy(obs)) > 0.5``. Pure numpy in float64 (:data:`DTYPE`): no torch at
run time, and a home's decision does not depend on which other homes share the matrix product
(BLAS picks kernels by the block's size; in float32 that moved an output near 0.5 across it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS

from gridhvac_env.agents.base import BatchAgent, HomeInfo
from gridhvac_env.agents.dpc.spec import BOUND_OFFSET_SCALE_C, POLICY_INPUTS
from gridhvac_env.agents.dpc.store import ArchetypeWeights, load_archetype, load_variant_archetype
from gridhvac_env.agents.dpc.variants import VARIANTS, Variant, get_variant

H = HORIZON_STEPS
OBS_COLUMNS = ob.PV_SIGNAL.stop
"""Observation columns 0 .. OBS_COLUMNS − 1 (t_in ... pv_signal) hold every policy input."""
DTYPE = np.float64
"""The arithmetic of a decision: float64, so that the rounding of a matrix product (which
differs with the number of rows BLAS is given) stays ~1e-16, far below any decision margin."""
USED_COLUMNS = np.r_[ob.T_IN, np.arange(ob.COMFORT_LOW.start, ob.T_OUT.stop),
                     np.arange(ob.PV_SIGNAL.start, ob.PV_SIGNAL.stop)]
"""The 121 columns the policy reads (t_in, comfort bounds, t_out, pv_signal; not pv_fraction)."""


def policy_columns(variant: Variant = VARIANTS["default"]) -> np.ndarray:
    """The observation columns the policy of `variant` reads, sorted."""
    if variant.pv_input == "signal" and not variant.ac_state_input:
        return USED_COLUMNS
    pv = ob.PV_FRACTION if variant.pv_input == "fraction" else ob.PV_SIGNAL
    cols = [ob.T_IN, *range(ob.COMFORT_LOW.start, ob.T_OUT.stop), *range(pv.start, pv.stop)]
    if variant.ac_state_input:
        cols.append(ob.AC_ON)
    return np.array(sorted(cols))


def observation_to_policy_input(w: ArchetypeWeights, variant: Variant = VARIANTS["default"]
                                ) -> tuple[np.ndarray, np.ndarray]:
    """The affine map policy_input = P @ obs[:n_cols] + q of one archetype.

    Undoes the observation's temperature scaling (y = (T − T_MIN_C)/(T_MAX_C − T_MIN_C)) and
    applies the model's (see :func:`gridhvac_env.agents.dpc.models.policy_features`); the PV
    block reads the binary signal or the PV fraction (`variant.pv_input`) and the last input is
    the present AC state if `variant.ac_state_input`. Returns P (policy_inputs, n_cols) and q
    (policy_inputs,), float64; n_cols = OBS_COLUMNS, or OBS_DIM with the AC state.
    """
    g = ob.T_MAX_C - ob.T_MIN_C
    span = w.t_high_c - w.t_low_c
    offset = (ob.T_MIN_C - w.t_low_c) / span
    rel = g / BOUND_OFFSET_SCALE_C
    n_cols = ob.OBS_DIM if variant.ac_state_input else OBS_COLUMNS
    p = np.zeros((variant.policy_inputs, n_cols))
    q = np.zeros(variant.policy_inputs)
    p[0, ob.T_IN], q[0] = g / span, offset
    k = np.arange(H)
    for first, cols in ((1, ob.COMFORT_LOW), (1 + H, ob.COMFORT_HIGH)):
        p[first + k, cols.start + k] = rel
        p[first + k, ob.T_IN] = -rel
        q[first + k] = 0.5
    pv = ob.PV_FRACTION if variant.pv_input == "fraction" else ob.PV_SIGNAL
    p[1 + 2 * H + k, pv.start + k] = 1.0
    p[1 + 3 * H + k, ob.T_OUT.start + k] = g / span
    q[1 + 3 * H + k] = offset
    if variant.ac_state_input:
        p[POLICY_INPUTS, ob.AC_ON] = 1.0
    return p, q


def fold_first_layer(w: ArchetypeWeights, variant: Variant = VARIANTS["default"]) -> tuple[np.ndarray, np.ndarray]:
    """(W (n_cols, hidden), b (hidden,)) of the policy's first layer acting directly on
    the observation vector: W = Pᵀ W0, b = b0 + q W0 (exact algebra, in :data:`DTYPE`)."""
    p, q = observation_to_policy_input(w, variant)
    w0 = np.asarray(w.policy["w0"], dtype=np.float64)
    return (p.T @ w0).astype(DTYPE), (np.asarray(w.policy["b0"], dtype=np.float64) + q @ w0).astype(DTYPE)


def load_variant_weights(variant: Variant, archetype: int, weights_dir: str | Path | None = None,
                         base_weights_dir: str | Path | None = None) -> ArchetypeWeights:
    """The weights `variant` runs for `archetype`: the default ones (from `weights_dir`, or
    shipped), or the variant's own policy (from `weights_dir`, or ``weights/<variant>``) on the
    NODE and classifier of `base_weights_dir` (shipped default by default)."""
    if variant.policy_variant == "default":
        return load_archetype(archetype, weights_dir)
    return load_variant_archetype(variant.name, variant.policy_inputs, archetype, weights_dir, base_weights_dir)


class DPCAgent(BatchAgent):
    """Differentiable predictive control with the shipped (or given) per-archetype weights.

    Parameters
    ----------
    homes:
        The homes in environment order (``env.agent_metadata()``); each home's
        ``archetype`` selects its weights.
    weights_dir:
        Folder of ``archetype_XX.npz`` files (default: the weights shipped in the package), or
        for a variant with its own policy, of its ``policy_XX.npz`` files (default: shipped).
    variant:
        A name of :data:`~gridhvac_env.agents.dpc.variants.VARIANTS` whose policy to run
        (default ``default``); the run-time variants subclass this agent
        (:mod:`gridhvac_env.agents.dpc.variant_agents`).
    base_weights_dir:
        For a variant with its own policy: the NODE and classifier it was trained through
        (default: the shipped default weights).

    A decision gathers the observation rows sorted by archetype (one ``take``) and the 121
    policy columns, then runs each layer as one matrix product per archetype over its
    contiguous block of homes (no padding) into preallocated buffers; biases, ReLUs and
    sigmoids act on the whole batch at once (per-row bias tables). ``act_array`` tests the
    classifier's pre-activation (sigmoid(z) > 0.5 is z > 0), computing the sigmoid itself
    only where z is within rounding of 0, so it equals ``mode(obs) > 0.5`` bit for bit.
    """

    variant_name: str = "default"

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], weights_dir: str | Path | None = None,
                 variant: str | None = None, base_weights_dir: str | Path | None = None):
        super().__init__(homes)
        if not self.homes:
            raise ValueError("DPCAgent needs at least one home")
        self.variant = get_variant(self.variant_name if variant is None else variant)
        arch = np.array([h.archetype for h in self.homes], dtype=int)
        self.archetypes = np.unique(arch)                              # (G,)
        weights = [load_variant_weights(self.variant, int(a), weights_dir, base_weights_dir)
                   for a in self.archetypes]
        self.weights = tuple(weights)
        n = len(self.homes)
        self._perm = np.argsort(arch, kind="stable")                   # (n,) rows by archetype
        group = np.searchsorted(self.archetypes, arch[self._perm])     # (n,) group of each row
        bounds = np.r_[0, np.flatnonzero(np.diff(group)) + 1, n]
        self._blocks = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]   # per group
        columns = policy_columns(self.variant)
        folded = [fold_first_layer(w, self.variant) for w in weights]
        as_dtype = lambda a: np.ascontiguousarray(a, dtype=DTYPE)                   # noqa: E731
        self._pw = [[as_dtype(f[0][columns]) for f in folded],
                    [as_dtype(w.policy["w1"]) for w in weights], [as_dtype(w.policy["w2"]) for w in weights]]
        self._cw = [None, [as_dtype(w.classifier["w1"]) for w in weights],
                    [as_dtype(w.classifier["w2"]) for w in weights]]
        rows = lambda per_group: as_dtype(np.stack(per_group)[group])               # noqa: E731
        self._pb = [rows([f[1] for f in folded]), rows([w.policy["b1"] for w in weights]),
                    rows([w.policy["b2"] for w in weights])]                         # (n, width)
        self._cw0 = rows([w.classifier["w0"][0] for w in weights])                  # (n, 64)
        self._cb = [rows([w.classifier[f"b{i}"] for w in weights]) for i in (0, 1, 2)]
        self._col_runs = _contiguous_runs(columns)
        width = [self._pb[0].shape[1], self._pb[1].shape[1], 1, self._cb[0].shape[1], self._cb[1].shape[1], 1]
        self._buf = [np.empty((n, w), dtype=DTYPE) for w in width]
        self._x = np.empty((n, columns.size), dtype=DTYPE)

    def _pre_activation(self, observations: np.ndarray) -> np.ndarray:
        """Classifier pre-activation z (n_homes, 1) in :data:`DTYPE`, rows sorted by archetype."""
        obs = np.asarray(observations)
        need = self._col_runs[-1][1]
        if obs.ndim != 2 or obs.shape[0] != len(self.homes) or obs.shape[1] < need:
            raise ValueError(f"observations must be ({len(self.homes)}, >= {need}), got {obs.shape}")
        rows = obs.take(self._perm, axis=0)                            # (n, obs_dim)
        x, at = self._x, 0
        for a, b in self._col_runs:                                    # the policy's columns
            x[:, at:at + b - a] = rows[:, a:b]
            at += b - a
        h1, h2, act, c1, c2, z = self._buf
        blocks = self._blocks
        self._layer(x, self._pw[0], h1, blocks)
        h1 += self._pb[0]
        np.maximum(h1, 0.0, out=h1)
        self._layer(h1, self._pw[1], h2, blocks)
        h2 += self._pb[1]
        np.maximum(h2, 0.0, out=h2)
        self._layer(h2, self._pw[2], act, blocks)
        act += self._pb[2]
        _sigmoid(act)                                                  # policy output in (0, 1)
        np.multiply(act, self._cw0, out=c1)                            # classifier fan-in 1
        c1 += self._cb[0]
        np.maximum(c1, 0.0, out=c1)
        self._layer(c1, self._cw[1], c2, blocks)
        c2 += self._cb[1]
        np.maximum(c2, 0.0, out=c2)
        self._layer(c2, self._cw[2], z, blocks)
        z += self._cb[2]
        return z

    @staticmethod
    def _layer(x: np.ndarray, ws: list[np.ndarray], out: np.ndarray, blocks: list[tuple[int, int]]) -> None:
        for w, (a, b) in zip(ws, blocks):
            np.matmul(x[a:b], w, out=out[a:b])

    def mode(self, observations: np.ndarray) -> np.ndarray:
        """Classifier output (HVAC mode in (0, 1)) per home, (n_homes,) in :data:`DTYPE`."""
        z = self._pre_activation(observations).copy()
        out = np.empty(len(self.homes), dtype=DTYPE)
        out[self._perm] = _sigmoid(z)[:, 0]
        return out

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """On/off (n_homes,) int64 from observations (n_homes, obs_dim): classifier > 0.5."""
        z = self._pre_activation(observations)[:, 0]
        on = z > 0.0
        edge = np.abs(z) < SIGMOID_EDGE                # sigmoid may round to exactly 0.5 here
        if edge.any():
            on[edge] = _sigmoid(z[edge].copy()) > 0.5
        out = np.empty(len(self.homes), dtype=np.int64)
        out[self._perm] = on
        return out


SIGMOID_EDGE = 1e-6
"""|z| below which ``act_array`` evaluates the sigmoid itself: 1/(1+exp(-z)) rounds to exactly
0.5 for |z| below a few ulps of 1 (so z > 0 alone could disagree with mode > 0.5)."""


def _sigmoid(x: np.ndarray) -> np.ndarray:
    """In place: x <- 1 / (1 + exp(-x)) (the same operations as the training code's export
    path, in x's dtype); returns x."""
    np.negative(x, out=x)
    np.exp(x, out=x)
    x += 1.0
    np.reciprocal(x, out=x)
    return x


def _contiguous_runs(columns: np.ndarray) -> list[tuple[int, int]]:
    """[(start, stop), ...] of the maximal runs of consecutive values in sorted `columns`."""
    breaks = np.flatnonzero(np.diff(columns) != 1) + 1
    return [(int(r[0]), int(r[-1]) + 1) for r in np.split(columns, breaks)]
