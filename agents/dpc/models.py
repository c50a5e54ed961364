"""The three DPC blocks of the paper's Table II, stacked over building archetypes.

Every block is a :class:`StackedMLP`: ``n_models`` independent MLPs whose weights are
stacked along a leading axis and evaluated in one ``torch.baddbmm`` per layer, so the 18
archetypes train together (their losses are summed, their parameters never mix) and the
agent decides for all homes in one batched pass.

* :class:`ThermalNODE` — dT_in/dt from (T_in, T_out, AC mode [, extra features]), 2 × 100
  tanh hidden units, unbounded output, integrated by classic **RK4 at a 1-minute step** with
  the inputs held constant over each step (zero-order hold: the AC state is exactly the
  on/off value of that minute, never interpolated across a switching edge).
* classifier — 1 → 2 × 64 ReLU → sigmoid, approximates rounding; frozen after training.
* policy — 2 × 100 ReLU → sigmoid, inputs of :data:`POLICY_INPUTS`.

States are normalized to [0, 1] with a per-archetype temperature range
(:class:`TempScale`, stored with the weights); time inside the NODE is measured in units of
the 30-minute horizon, so one 1-minute step is ``1 / HORIZON_STEPS``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from gridhvac_env.constants import HORIZON_STEPS

from gridhvac_env.agents.dpc.spec import (BOUND_OFFSET_SCALE_C, CLASSIFIER_HIDDEN, NODE_HIDDEN,  # noqa: F401
                                          POLICY_HIDDEN, POLICY_INPUTS)

DT_HORIZON_UNITS: float = 1.0 / HORIZON_STEPS
"""One 1-minute integration step in the NODE's time unit (the horizon)."""

_ACTIVATIONS = {"tanh": torch.tanh, "relu": torch.relu, "sigmoid": torch.sigmoid,
                "identity": lambda x: x}


@dataclass(frozen=True)
class TempScale:
    """Per-archetype min-max temperature normalization: x = (T - low_c) / (high_c - low_c)."""

    low_c: np.ndarray   # (n_models,) °C that maps to 0
    high_c: np.ndarray  # (n_models,) °C that maps to 1

    def __post_init__(self) -> None:
        if np.any(np.asarray(self.high_c) <= np.asarray(self.low_c)):
            raise ValueError("TempScale needs high_c > low_c for every model")

    def to_torch(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(low, span) as float32 tensors shaped (n_models, 1, 1) for broadcasting."""
        low = torch.as_tensor(np.asarray(self.low_c, dtype=np.float32)).view(-1, 1, 1)
        span = torch.as_tensor(np.asarray(self.high_c - self.low_c, dtype=np.float32)).view(-1, 1, 1)
        return low, span

    def select(self, index: np.ndarray | list[int]) -> TempScale:
        """The scales of the models at `index`."""
        return TempScale(np.asarray(self.low_c)[index], np.asarray(self.high_c)[index])


class StackedMLP(nn.Module):
    """``n_models`` independent MLPs: input (n_models, batch, in) -> (n_models, batch, out).

    Weights are stored as (n_models, fan_in, fan_out) so a layer is one ``baddbmm``.
    Initialization follows ``nn.Linear`` (uniform ±1/sqrt(fan_in)); model i draws from its own
    seeded generator (``seeds[i]``, or ``seeds + i`` for an int), so its start does not depend
    on which other models share the stack.
    """

    def __init__(self, n_models: int, sizes: tuple[int, ...], hidden: str, output: str,
                 seeds: int | Sequence[int] = 0):
        super().__init__()
        if n_models < 1 or len(sizes) < 2:
            raise ValueError("StackedMLP needs n_models >= 1 and at least input and output sizes")
        if hidden not in _ACTIVATIONS or output not in _ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(_ACTIVATIONS)}")
        seed_list = list(range(seeds, seeds + n_models)) if isinstance(seeds, int) else list(seeds)
        if len(seed_list) != n_models:
            raise ValueError(f"need one seed per model: {len(seed_list)} seeds for {n_models} models")
        self.n_models, self.sizes, self.hidden, self.output = n_models, tuple(sizes), hidden, output
        layers = list(zip(sizes[:-1], sizes[1:]))
        per_model = []
        for s in seed_list:  # each model's init depends only on its own seed
            gen = torch.Generator().manual_seed(int(s))
            per_model.append([((torch.rand(i, o, generator=gen) * 2 - 1) / math.sqrt(i),
                               (torch.rand(1, o, generator=gen) * 2 - 1) / math.sqrt(i))
                              for i, o in layers])
        self.weights = nn.ParameterList(
            nn.Parameter(torch.stack([m[j][0] for m in per_model])) for j in range(len(layers)))
        self.biases = nn.ParameterList(
            nn.Parameter(torch.stack([m[j][1] for m in per_model])) for j in range(len(layers)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_from_first(torch.baddbmm(self.biases[0], x, self.weights[0]))

    def forward_from_first(self, z0: torch.Tensor) -> torch.Tensor:
        """The network given the first layer's pre-activation z0 (M, B, hidden0)."""
        act_h, act_o = _ACTIVATIONS[self.hidden], _ACTIVATIONS[self.output]
        last = len(self.weights) - 1
        x = act_o(z0) if last == 0 else act_h(z0)
        for i in range(1, last + 1):
            x = torch.baddbmm(self.biases[i], x, self.weights[i])
            x = act_o(x) if i == last else act_h(x)
        return x

    # -- (de)serialization: plain arrays, one model at a time -------------------------
    def arrays(self, model: int) -> dict[str, np.ndarray]:
        """The weights of model `model` as float32 arrays ``w0, b0, w1, b1, ...``."""
        out: dict[str, np.ndarray] = {}
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            out[f"w{i}"] = w[model].detach().cpu().numpy().astype(np.float32)
            out[f"b{i}"] = b[model, 0].detach().cpu().numpy().astype(np.float32)
        return out

    @classmethod
    def from_arrays(cls, per_model: list[dict[str, np.ndarray]], hidden: str, output: str) -> StackedMLP:
        """Stack several models' arrays (as written by :meth:`arrays`) into one module."""
        if not per_model:
            raise ValueError("from_arrays needs at least one model")
        n_layers = sum(1 for k in per_model[0] if k.startswith("w"))
        sizes = [per_model[0]["w0"].shape[0]] + [per_model[0][f"w{i}"].shape[1] for i in range(n_layers)]
        for arr in per_model:
            got = [arr["w0"].shape[0]] + [arr[f"w{i}"].shape[1] for i in range(n_layers)]
            if got != sizes:
                raise ValueError(f"layer sizes differ between models: {got} vs {sizes}")
        mlp = cls(len(per_model), tuple(sizes), hidden, output)  # weights overwritten below
        with torch.no_grad():
            for i in range(n_layers):
                mlp.weights[i].copy_(torch.as_tensor(np.stack([a[f"w{i}"] for a in per_model])))
                mlp.biases[i].copy_(torch.as_tensor(np.stack([a[f"b{i}"] for a in per_model]))[:, None, :])
        return mlp

    def copy_model_from(self, other: StackedMLP, model: int) -> None:
        """Overwrite model `model` with the same model of `other` (early-stopping snapshot)."""
        with torch.no_grad():
            for mine, theirs in zip(list(self.weights) + list(self.biases),
                                    list(other.weights) + list(other.biases)):
                mine[model].copy_(theirs[model])


def make_node_mlp(n_models: int, n_extra_features: int = 0, seeds: int | Sequence[int] = 0) -> StackedMLP:
    """RHS network of the thermal NODE: (T_in, T_out, u, extra...) -> dT_in/dτ (normalized)."""
    return StackedMLP(n_models, (3 + n_extra_features, *NODE_HIDDEN, 1), "tanh", "identity", seeds)


def make_classifier(n_models: int, seeds: int | Sequence[int] = 0) -> StackedMLP:
    """Rounding classifier: policy output in [0, 1] -> HVAC mode in (0, 1)."""
    return StackedMLP(n_models, (1, *CLASSIFIER_HIDDEN, 1), "relu", "sigmoid", seeds)


def make_policy(n_models: int, seeds: int | Sequence[int] = 0, n_inputs: int = POLICY_INPUTS) -> StackedMLP:
    """Policy network: :data:`POLICY_INPUTS` normalized inputs (a variant may add some) ->
    continuous action in (0, 1)."""
    return StackedMLP(n_models, (n_inputs, *POLICY_HIDDEN, 1), "relu", "sigmoid", seeds)


def rk4_step(rhs: StackedMLP, x: torch.Tensor, exo: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """One classic Runge–Kutta 4 step of 1 minute with the inputs held over the step.

    Shapes: x (M, B, 1) normalized T_in; exo (M, B, F) normalized T_out (+ extras); u (M, B, 1).
    The first layer's share of the held inputs is computed once for the four stages.
    """
    w0 = rhs.weights[0]                      # (M, 1 + F + 1, hidden): rows T_in, exo..., u
    held = torch.baddbmm(rhs.biases[0], torch.cat([exo, u], dim=-1), w0[:, 1:, :])
    w_state = w0[:, :1, :]                   # (M, 1, hidden)
    h = DT_HORIZON_UNITS

    def f(state: torch.Tensor) -> torch.Tensor:
        return rhs.forward_from_first(held + state * w_state)

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def node_rollout(rhs: StackedMLP, x0: torch.Tensor, exo: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Open-loop rollout: states after each of the H steps.

    x0 (M, B) normalized T_in at t; exo (M, B, H, F); u (M, B, H) AC mode during each minute.
    Returns (M, B, H): predicted normalized T_in at t+1 ... t+H.
    """
    x = x0.unsqueeze(-1)
    out = []
    for k in range(u.shape[-1]):
        x = rk4_step(rhs, x, exo[:, :, k, :], u[:, :, k:k + 1])
        out.append(x)
    return torch.cat(out, dim=-1)


def policy_features(x: torch.Tensor, low: torch.Tensor, high: torch.Tensor, pv_signal: torch.Tensor,
                    t_out: torch.Tensor, t_span_c: torch.Tensor) -> torch.Tensor:
    """Policy input (M, B, POLICY_INPUTS): [T_in, low − T_in, high − T_in, PV signal, T_out].

    x (M, B, 1) and low/high/t_out (M, B, H) are min-max normalized temperatures; t_span_c
    (M, 1, 1) is the models' normalization span (°C).
    """
    k = t_span_c / BOUND_OFFSET_SCALE_C
    return torch.cat([x, 0.5 + (low - x) * k, 0.5 + (high - x) * k, pv_signal, t_out], dim=-1)
