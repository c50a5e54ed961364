"""Accuracy of the trained blocks on held-out days (used by the cards and `gridhvac dpc report`).

* NODE: 30-minute open-loop rollouts from the measured T_in, started at every minute
  (``stride`` 1) of the test days that leaves a full horizon, driven by the recorded AC
  modes and outdoor temperature. ``mae_c`` = mean over windows and over the 30 predicted
  minutes of |T_pred − T_true| (°C); ``mae_pct`` = 100 · mae_c / mean |T_true| (°C), the
  mean absolute error relative to the mean indoor temperature (our reading of the paper's
  "mean absolute error of 2.7 %"); ``mae_c_at_30min`` is the error of the last minute only.
* classifier: on 10,001 evenly spaced inputs in [0, 1], the mean distance of its output from
  the nearest of {0, 1} and the share of inputs it rounds correctly (output > 0.5 ⇔ x > 0.5).
* policy (model-based): the closed-loop objective terms over 30-minute windows of the test
  days, every 30 minutes, as in training.
"""

from __future__ import annotations

import numpy as np
import torch

from gridhvac_env.constants import HORIZON_STEPS, STEPS_PER_DAY

from gridhvac_env.agents.dpc.dataset import (SplitTensors, node_windows, policy_batch, window_starts,
                                             with_previous_minute)
from gridhvac_env.agents.dpc.models import StackedMLP, TempScale, node_rollout
from gridhvac_env.agents.dpc.objective import closed_loop

NODE_MAE_PCT_TARGET: float = 2.7
"""The paper's mean NODE error over the 18 building models (30-minute horizon), %."""


def _chunks(n: int, size: int):
    for i in range(0, n, size):
        yield slice(i, min(i + size, n))


def node_errors(node: StackedMLP, st: SplitTensors, scale: TempScale, use_ghi: bool,
                stride: int = 1, horizon: int = HORIZON_STEPS, chunk: int = 512) -> dict[str, np.ndarray]:
    """Per-model errors (each (M,)): mae_c, mae_pct, mae_c_at_30min, n_windows."""
    m = st.t_in.shape[0]
    low, span = (t.double() for t in scale.to_torch())
    day, start = window_starts(st.n_days, STEPS_PER_DAY, horizon + 1, stride)
    day, start = day.expand(m, -1).contiguous(), start.expand(m, -1).contiguous()
    abs_sum = torch.zeros(m, dtype=torch.float64)
    last_sum = torch.zeros(m, dtype=torch.float64)
    t_sum = torch.zeros(m, dtype=torch.float64)
    with torch.no_grad():
        for sl in _chunks(day.shape[1], chunk):
            x0, exo, u, target = node_windows(st, day[:, sl], start[:, sl], use_ghi, horizon)
            err = (node_rollout(node, x0, exo, u) - target).double().abs() * span
            abs_sum += err.sum(dim=(1, 2))
            last_sum += err[:, :, -1].sum(dim=1)
            t_sum += (low + span * target.double()).abs().sum(dim=(1, 2))
    n = day.shape[1]
    mae = (abs_sum / (n * horizon)).numpy()
    return {"mae_c": mae, "mae_pct": 100.0 * mae / (t_sum / (n * horizon)).numpy(),
            "mae_c_at_30min": (last_sum / n).numpy(), "n_windows": np.full(m, n)}


def node_trajectory(node: StackedMLP, st: SplitTensors, use_ghi: bool, model: int,
                    horizon: int = HORIZON_STEPS) -> tuple[np.ndarray, np.ndarray]:
    """Fig. 5 style: back-to-back 30-minute rollouts over all days of `st` for one model.

    Returns (predicted, actual) normalized T_in, each (n_days · n_windows · horizon,); every
    window restarts from the measured temperature.
    """
    day, start = window_starts(st.n_days, STEPS_PER_DAY, horizon + 1, horizon)
    sub = _select(node, model)
    one = _one(st, model, day, start, use_ghi, horizon)
    with torch.no_grad():
        pred = node_rollout(sub, one[0], one[1], one[2])
    return pred[0].reshape(-1).numpy(), one[3][0].reshape(-1).numpy()


def _select(mlp: StackedMLP, model: int) -> StackedMLP:
    return StackedMLP.from_arrays([mlp.arrays(model)], mlp.hidden, mlp.output)


def _one(st: SplitTensors, model: int, day: torch.Tensor, start: torch.Tensor, use_ghi: bool, horizon: int):
    one = SplitTensors(*(getattr(st, f)[model:model + 1] for f in
                         ("t_in", "t_out", "ghi", "ac_on", "low", "high", "pv_signal")))
    return node_windows(one, day[None], start[None], use_ghi, horizon)


def classifier_stats(classifier: StackedMLP, n_points: int = 10_001) -> dict[str, np.ndarray]:
    """Per-model (M,): mean_distance from {0, 1}, rounding_accuracy on a grid of [0, 1]."""
    x = torch.linspace(0.0, 1.0, n_points).view(1, -1, 1).expand(classifier.n_models, -1, -1)
    with torch.no_grad():
        y = classifier(x)[..., 0].double()
    label = x[..., 0] > 0.5
    return {"mean_distance": torch.minimum(y, 1.0 - y).mean(dim=1).numpy(),
            "rounding_accuracy": ((y > 0.5) == label).double().mean(dim=1).numpy()}


def policy_terms(policy: StackedMLP, classifier: StackedMLP, node: StackedMLP, st: SplitTensors,
                 scale: TempScale, use_ghi: bool, stride: int = HORIZON_STEPS,
                 horizon: int = HORIZON_STEPS, chunk: int = 512, pv_input: str = "signal",
                 ac_state: bool = False) -> dict[str, np.ndarray]:
    """Per-model means over windows of the closed-loop objective and its terms (on the NODE);
    `pv_input`/`ac_state` as the variant's policy reads (windows start at minute 1 or later
    with `ac_state`, which needs the minute before)."""
    m = st.t_in.shape[0]
    low, span = scale.to_torch()
    day, start = window_starts(st.n_days, STEPS_PER_DAY - int(ac_state), 2 * horizon, stride)
    start = start + int(ac_state)
    day, start = day.expand(m, -1).contiguous(), start.expand(m, -1).contiguous()
    sums = {k: torch.zeros(m, dtype=torch.float64) for k in ("loss", "control", "tracking", "violation", "violation_c_min")}
    with torch.no_grad():
        for sl in _chunks(day.shape[1], chunk):
            batch = policy_batch(st, day[:, sl], start[:, sl], use_ghi, horizon, pv_input)
            if ac_state:
                batch = with_previous_minute(batch, st, day[:, sl], start[:, sl], pv_input)
            ro = closed_loop(policy, classifier, node, batch, low, span, horizon, ac_state=ac_state)
            sums["loss"] += ro.loss().double().sum(1)
            for k in ("control", "tracking", "violation", "violation_c_min"):
                sums[k] += getattr(ro, k).double().sum(1)
    return {k: (v / day.shape[1]).numpy() for k, v in sums.items()}
