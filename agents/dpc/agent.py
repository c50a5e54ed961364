"""DPCAgent: the trained policy + classifier of each home's archetype, all homes in one pass.

The agent reads only the observation vector (:mod:`gridhvac_env.observation`): indoor
temperature, comfort bounds, outdoor temperature and the binary PV signal over the 30-minute
horizon. The observation's temperature scaling (0–50 °C) is undone and the archetype's own
input encoding applied — together one affine map, folded once into the policy's first
layer (so the layer reads the observation's columns directly). A decision is then one
batched matrix product per layer over homes grouped by archetype (padded to the largest
group) and ``classifier(policy(obs)) > 0.5``. Pure numpy float32: no torch at run time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS

from gridhvac_env.agents.base import BatchAgent, HomeInfo
from gridhvac_env.agents.dpc.spec import BOUND_OFFSET_SCALE_C, POLICY_INPUTS
from gridhvac_env.agents.dpc.store import ArchetypeWeights, load_archetype

H = HORIZON_STEPS
OBS_COLUMNS = ob.PV_SIGNAL.stop
"""Observation columns 0 .. OBS_COLUMNS − 1 (t_in ... pv_signal) hold every policy input."""
USED_COLUMNS = np.r_[ob.T_IN, np.arange(ob.COMFORT_LOW.start, ob.T_OUT.stop),
                     np.arange(ob.PV_SIGNAL.start, ob.PV_SIGNAL.stop)]
"""The 121 columns the policy reads (t_in, comfort bounds, t_out, pv_signal; not pv_fraction)."""
CHUNK_HOMES = 16
"""Rows per batched chunk of one archetype's homes (less padding than one block per archetype)."""


def observation_to_policy_input(w: ArchetypeWeights) -> tuple[np.ndarray, np.ndarray]:
    """The affine map policy_input = P @ obs[:OBS_COLUMNS] + q of one archetype.

    Undoes the observation's temperature scaling (y = (T − T_MIN_C)/(T_MAX_C − T_MIN_C)) and
    applies the model's (see :func:`gridhvac_env.agents.dpc.models.policy_features`).
    Returns P (POLICY_INPUTS, OBS_COLUMNS) and q (POLICY_INPUTS,), float64.
    """
    g = ob.T_MAX_C - ob.T_MIN_C
    span = w.t_high_c - w.t_low_c
    offset = (ob.T_MIN_C - w.t_low_c) / span
    rel = g / BOUND_OFFSET_SCALE_C
    p = np.zeros((POLICY_INPUTS, OBS_COLUMNS))
    q = np.zeros(POLICY_INPUTS)
    p[0, ob.T_IN], q[0] = g / span, offset
    k = np.arange(H)
    for first, cols in ((1, ob.COMFORT_LOW), (1 + H, ob.COMFORT_HIGH)):
        p[first + k, cols.start + k] = rel
        p[first + k, ob.T_IN] = -rel
        q[first + k] = 0.5
    p[1 + 2 * H + k, ob.PV_SIGNAL.start + k] = 1.0
    p[1 + 3 * H + k, ob.T_OUT.start + k] = g / span
    q[1 + 3 * H + k] = offset
    return p, q


def fold_first_layer(w: ArchetypeWeights) -> tuple[np.ndarray, np.ndarray]:
    """(W (OBS_COLUMNS, hidden), b (hidden,)) of the policy's first layer acting directly on
    the observation vector: W = Pᵀ W0, b = b0 + q W0 (exact algebra, float64 then float32)."""
    p, q = observation_to_policy_input(w)
    w0 = np.asarray(w.policy["w0"], dtype=np.float64)
    return (p.T @ w0).astype(np.float32), (np.asarray(w.policy["b0"], dtype=np.float64) + q @ w0).astype(np.float32)


class DPCAgent(BatchAgent):
    """Differentiable predictive control with the shipped (or given) per-archetype weights.

    Parameters
    ----------
    homes:
        The homes in environment order (``env.agent_metadata()``); each home's
        ``archetype`` selects its weights.
    weights_dir:
        Folder of ``archetype_XX.npz`` files (default: the weights shipped in the package).
    """

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], weights_dir: str | Path | None = None,
                 chunk: int = CHUNK_HOMES):
        super().__init__(homes)
        if not self.homes:
            raise ValueError("DPCAgent needs at least one home")
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        arch = np.array([h.archetype for h in self.homes], dtype=int)
        self.archetypes = np.unique(arch)                              # (G,)
        weights = [load_archetype(int(a), weights_dir) for a in self.archetypes]
        # Homes of one archetype in chunks of <= `chunk` rows: one batched matmul over all
        # chunks with little padding (padding repeats a real row and is dropped at the end).
        rows, valid, owner = [], [], []
        for g, a in enumerate(self.archetypes):
            members = np.flatnonzero(arch == a)
            for start in range(0, members.size, chunk):
                part = members[start:start + chunk]
                rows.append(np.concatenate([part, np.repeat(part[:1], chunk - part.size)]))
                valid.append(np.arange(chunk) < part.size)
                owner.append(g)
        self._rows = np.stack(rows)                                    # (K, chunk) home index
        self._valid = np.stack(valid)                                  # (K, chunk) real rows
        self._dest = self._rows[self._valid]
        own = np.asarray(owner)
        folded = [fold_first_layer(w) for w in weights]
        self._pw = [np.stack([f[0][USED_COLUMNS] for f in folded])[own]] + [
            np.stack([w.policy[f"w{i}"] for w in weights])[own] for i in (1, 2)]
        self._pb = [np.stack([f[1] for f in folded])[own, None, :]] + [
            np.stack([w.policy[f"b{i}"] for w in weights])[own, None, :] for i in (1, 2)]
        self._cw = [np.stack([w.classifier[f"w{i}"] for w in weights])[own] for i in (0, 1, 2)]
        self._cb = [np.stack([w.classifier[f"b{i}"] for w in weights])[own, None, :] for i in (0, 1, 2)]
        self._gather = (self._rows[:, :, None], USED_COLUMNS[None, None, :])
        self.weights = tuple(weights)

    @staticmethod
    def _sigmoid_mlp(x: np.ndarray, ws: list[np.ndarray], bs: list[np.ndarray]) -> np.ndarray:
        """ReLU hidden layers, sigmoid output; a first layer of fan-in 1 is a broadcast."""
        for i, (w, b) in enumerate(zip(ws, bs)):
            x = x * w if w.shape[1] == 1 else np.matmul(x, w)
            x += b
            if i < len(ws) - 1:
                np.maximum(x, 0.0, out=x)
        return 1.0 / (1.0 + np.exp(-x))

    def mode(self, observations: np.ndarray) -> np.ndarray:
        """Classifier output (HVAC mode in (0, 1)) per home, (n_homes,) float32."""
        obs = np.asarray(observations, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[0] != len(self.homes) or obs.shape[1] < OBS_COLUMNS:
            raise ValueError(f"observations must be ({len(self.homes)}, >= {OBS_COLUMNS}), got {obs.shape}")
        x = obs[self._gather]                                          # (K, chunk, 121)
        action = self._sigmoid_mlp(x, self._pw, self._pb)              # (K, chunk, 1) policy output
        mode = self._sigmoid_mlp(action, self._cw, self._cb)           # (K, chunk, 1) classifier
        out = np.empty(len(self.homes), dtype=np.float32)
        out[self._dest] = mode[..., 0][self._valid]
        return out

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """On/off (n_homes,) int64 from observations (n_homes, obs_dim): classifier > 0.5."""
        return (self.mode(observations) > 0.5).astype(np.int64)
