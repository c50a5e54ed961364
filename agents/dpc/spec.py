"""Sizes and input encoding of the DPC networks (Table II), torch-free so the agent and the
weight store import without torch."""

from __future__ import annotations

from gridhvac_env.constants import HORIZON_STEPS

NODE_HIDDEN: tuple[int, int] = (100, 100)
CLASSIFIER_HIDDEN: tuple[int, int] = (64, 64)
POLICY_HIDDEN: tuple[int, int] = (100, 100)
POLICY_INPUTS: int = 1 + 4 * HORIZON_STEPS
"""Policy input width: T_in, comfort low (H), comfort high (H), PV signal (H), T_out (H)
(bounds relative to T_in, see :func:`gridhvac_env.agents.dpc.models.policy_features`)."""
BOUND_OFFSET_SCALE_C: float = 10.0
"""Comfort bounds enter the policy relative to the indoor temperature:
0.5 + (bound − T_in) / BOUND_OFFSET_SCALE_C, so ±5 °C spans [0, 1]. The same information as
the bounds themselves, but a 1 °C margin moves the input by 0.1 instead of 1/span ≈ 0.03; with
absolute bounds the policy collapsed to "never cool" in development."""
