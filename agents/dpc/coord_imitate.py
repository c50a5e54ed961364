"""Imitation start of ``dpc-coord``: the per-load policy fitted to the ``coordinator``'s requests.

Data (training days and training home populations only): on the batched training cores, windows
of :data:`WINDOW_MIN` minutes from a uniform start in the training window range; every minute
the coordinator (one agent per sub-env, built from the homes' public nameplates) gives its
request for every home, the policy input and the load of every row are stored. Round 0 steps
the env on the coordinator's requests; later rounds (DAgger) step it on the policy's own
requests (the agent's rule), still labelled by the coordinator, so the data cover the states
the policy itself reaches. Fit: binary cross-entropy of P(on) on the request, Adam, minibatches
of whole minutes (the pooling needs every home of a load).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gridhvac_env import observation as ob

from gridhvac_env.agents.dpc.feeder_policy import AC_STATE_COL, clock_one_hot, policy_input
from gridhvac_env.agents.dpc.feeder_train import FeederTrainConfig, _offsets, _start, agent_actor

WINDOW_MIN = 240
"""Minutes per imitation window."""
MINUTES_PER_STEP = 16
"""Minutes (each all homes of all sub-envs of a core) per imitation minibatch."""


def collect(policy, cores: list, cfg: FeederTrainConfig, rng: np.random.Generator, act_with_policy: bool,
            sampling: str) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]]:
    """One window per core: per minute (x (rows, N_INPUTS) float32, request (rows,) bool, group
    (rows,), weight (rows,), n_groups), the env stepped on the coordinator's or the policy's requests."""
    from gridhvac_env.agents.dpc.coord_train import PEER_AGENT, coord_act, core_groups

    out = []
    for core in cores:
        days = list(rng.choice(cfg.train_days, size=core.batch_size))
        lo, hi = cfg.window_start_min
        _start(core, rng, days, int(rng.integers(lo - cfg.burn_in_min, hi - WINDOW_MIN // 2)), WINDOW_MIN)
        offsets = _offsets(core, rng, cfg)
        expert = agent_actor(PEER_AGENT, int(rng.integers(2**31)))
        arrays = policy.arrays()
        group, weight, n_groups = core_groups(core)
        for _ in range(WINDOW_MIN):
            obs = core.write_observation().reshape(-1, ob.OBS_DIM).astype(np.float64)
            x = policy_input(obs, clock_one_hot(core.minute, offsets)).astype(np.float32)
            label = expert(core, offsets, None)
            out.append((x, label.reshape(-1), group, weight, n_groups))
            act = coord_act(arrays, core, offsets, rng.random(len(x)), sampling, rng) if act_with_policy else label
            core.step(act)
    return out


def fit(policy, data: list, steps: int, rng: np.random.Generator, lr: float = 3e-3) -> dict:
    """BCE of the policy's P(on) on the stored requests over `steps` minibatches of minutes."""
    opt = torch.optim.Adam(policy.parameters(), lr=lr)
    loss = torch.zeros(())
    for _ in range(steps):
        pick = rng.choice(len(data), size=min(MINUTES_PER_STEP, len(data)), replace=False)
        xs, ys, gs, ws, shift = [], [], [], [], 0
        for k in pick:
            x, y, g, w, n_groups = data[k]
            xs.append(x)
            ys.append(y)
            gs.append(g + shift)
            ws.append(w)
            shift += n_groups
        logit = policy.logit(torch.as_tensor(np.concatenate(xs), dtype=torch.float64),
                             torch.as_tensor(np.concatenate(gs)), torch.as_tensor(np.concatenate(ws)), shift)
        loss = nn.functional.binary_cross_entropy_with_logits(
            logit, torch.as_tensor(np.concatenate(ys), dtype=torch.float64))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return {"steps": steps, "final_bce": float(loss.detach())}


def agreement(policy, data: list) -> dict:
    """Share of rows where P(on) > 0.5 equals the coordinator's request, overall and where the
    coordinator switches the home (its request differs from the present AC state)."""
    agree, n, agree_sw, n_sw = 0, 0, 0, 0
    with torch.no_grad():
        for x, y, g, w, n_groups in data:
            p = torch.sigmoid(policy.logit(torch.as_tensor(x, dtype=torch.float64), torch.as_tensor(g),
                                           torch.as_tensor(w), n_groups)).numpy() > 0.5
            sw = y != (x[:, AC_STATE_COL] > 0.5)
            agree, n = agree + int((p == y).sum()), n + len(y)
            agree_sw, n_sw = agree_sw + int((p == y)[sw].sum()), n_sw + int(sw.sum())
    return {"rows": n, "agreement": agree / max(n, 1), "switch_rows": n_sw, "switch_agreement": agree_sw / max(n_sw, 1)}


def imitate(policy, cores: list, cfg: FeederTrainConfig, rng: np.random.Generator, steps: int, rounds: int,
            sampling: str) -> dict:
    """`rounds` rounds of data (round 0 on the coordinator's requests, then on the policy's) and
    `steps` fit steps after each; returns the record for the card."""
    data, record = [], []
    for r in range(rounds):
        data += collect(policy, cores, cfg, rng, act_with_policy=r > 0, sampling=sampling)
        step = fit(policy, data, steps, rng)
        record.append({"round": r, "minutes": len(data), **step, **agreement(policy, data[-WINDOW_MIN * len(cores):])})
    return {"expert": "coordinator", "window_min": WINDOW_MIN, "rounds": record}
