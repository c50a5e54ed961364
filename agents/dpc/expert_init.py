"""Expert start of the ``feeder`` DPC policy: the per-home policy fitted to a rule agent's requests.

``gridhvac train dpc --variant feeder --init-expert slotted`` starts the closed-loop training
from an imitation of a built-in autonomous rule agent (``slotted``) instead of the noisy
deadband thermostat. Data (training days and training home populations only): on the batched
training cores, windows of :data:`WINDOW_MIN` minutes from a uniform start over the whole day
(the evaluation runs whole days; the closed-loop windows cover only the afternoon); every
minute the expert (one agent per sub-env, built from the homes' public nameplates, its own
per-home random streams) gives its request for every home, and the policy input of every home
is stored with it. Round 0 steps the env on the expert's requests; later rounds (DAgger) step
it on the policy's own hard requests (``U < p``, the agent's rule), still labelled by the
expert, so the data cover the states the policy itself reaches. Fit: binary cross-entropy of
P(on) on the request over all rounds' rows (:func:`~gridhvac_env.agents.dpc.feeder_train.fit_rows`).
"""

from __future__ import annotations

import numpy as np
import torch

from gridhvac_env import observation as ob
from gridhvac_env.constants import STEPS_PER_DAY

from gridhvac_env.agents.dpc.feeder_policy import AC_STATE_COL, clock_one_hot, policy_input
from gridhvac_env.agents.dpc.feeder_train import (FeederTrainConfig, Policy, _act_numpy, _offsets, _start,
                                                   agent_actor, fit_rows)

WINDOW_MIN = 180
"""Minutes per imitation window."""
STEPS_PER_ROUND = 3000
"""Minibatches (2,048 rows) fitted after each round."""


def collect(policy: Policy, cores: list, cfg: FeederTrainConfig, rng: np.random.Generator, expert: str,
            act_with_policy: bool) -> tuple[np.ndarray, np.ndarray]:
    """One window per core: (policy inputs (rows, N_INPUTS) float32, expert requests (rows,) bool),
    the env stepped on the expert's or on the policy's requests."""
    xs, ys = [], []
    for core in cores:
        days = list(rng.choice(cfg.train_days, size=core.batch_size))
        _start(core, rng, days, int(rng.integers(0, STEPS_PER_DAY - WINDOW_MIN + 1)), WINDOW_MIN)
        offsets = _offsets(core, rng, cfg)
        expert_act = agent_actor(expert, int(rng.integers(2**31)))
        arrays = policy.arrays()
        for _ in range(WINDOW_MIN):
            obs = core.write_observation().reshape(-1, ob.OBS_DIM).astype(np.float64)
            xs.append(policy_input(obs, clock_one_hot(core.minute, offsets)).astype(np.float32))
            label = expert_act(core, offsets, None)
            ys.append(label.reshape(-1))
            draws = rng.random(core.batch_size * core.n_homes)
            core.step(_act_numpy(arrays, core, offsets, draws) if act_with_policy else label)
    return np.concatenate(xs), np.concatenate(ys)


def agreement(policy: Policy, x: np.ndarray, y: np.ndarray) -> dict:
    """Share of rows where P(on) > 0.5 equals the expert's request, overall and on the rows
    where the expert switches the home (its request differs from the present AC state)."""
    with torch.no_grad():
        p = torch.sigmoid(policy.logit(torch.as_tensor(x, dtype=torch.float64))).numpy() > 0.5
    switch = y != (x[:, AC_STATE_COL] > 0.5)
    return {"rows": int(len(y)), "agreement": float((p == y).mean()), "switch_rows": int(switch.sum()),
            "switch_agreement": float((p == y)[switch].mean()) if switch.any() else float("nan")}


def expert_init(policy: Policy, cores: list, cfg: FeederTrainConfig, rng: np.random.Generator) -> dict:
    """``cfg.init_rounds`` rounds of data (round 0 on ``cfg.init_expert``'s requests, then on the
    policy's) with :data:`STEPS_PER_ROUND` fit steps after each; returns the record for the card."""
    xs, ys, record = [], [], []
    for r in range(cfg.init_rounds):
        x, y = collect(policy, cores, cfg, rng, cfg.init_expert, act_with_policy=r > 0)
        xs.append(x)
        ys.append(y)
        fit = fit_rows(policy, np.concatenate(xs), np.concatenate(ys).astype(np.float64), STEPS_PER_ROUND, rng)
        record.append({"round": r, **fit, **agreement(policy, x, y)})
    return {"expert": cfg.init_expert, "window_min": WINDOW_MIN, "rounds": record}
