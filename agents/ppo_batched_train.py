"""Parameter-shared PPO in pure torch on the batched env: the trainer behind ``gridhvac train ppo-batched``.

Every step of ``GridHVAC-Batched-*`` gives ``B x n`` home-steps (B feeders, n homes each); one
actor-critic (an MLP trunk over :func:`~gridhvac_env.agents.ppo_batched.policy_features` with a
logit head and a value head) acts and judges for every home. The loop exchanges torch tensors with the env
(:meth:`~gridhvac_env.envs.batched.env.BatchedGridHVACVectorEnv.step_tensors`: the env's own
buffers, no copies, no info dicts), samples every home's action with its own draw (a Bernoulli
per home-step: synchronization can be unlearned), and updates with the clipped PPO objective,
GAE, a value loss and an entropy bonus. Rewards are scaled for learning only by a running std of
the discounted return (as SB3's ``VecNormalize(norm_reward=True)``); the card reports raw ones.

The day's minutes are split into ``windows`` consecutive windows, one batched env each, whose
torch feeders are row blocks of one shared feeder (``envs.batched.share_feeders``): every minute
steps all windows' feeders in one call (``step_tensors_together``).

Episodes are whole days (by default) of training days less the held-out validation days (the
last ones of :data:`gridhvac_env.days.TRAINING_DAYS`: validation stays inside the training list,
never an evaluation day); the rollout length divides the episode, so an episode ends at a rollout
end, where the value of its last observation bootstraps the return. Validation runs the sampling
actor (as :class:`~gridhvac_env.agents.ppo_batched.PPOBatchedAgent` acts) on the validation days,
one sub-env each, and reports the metrics' VFI, taps and comfort beside the deadband thermostat's
on the same days.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gridhvac_env.agents.ppo_batched import (CARD_FILE, CURVE_FILE, FEATURE_COLUMNS, FEATURES, N_FEATURES,
                                             WEIGHTS_FILE, PPOConfig, features_of_columns, home_phase, mlp)

VALIDATION_METRICS: tuple[str, ...] = ("vfi_mean", "tap_changes_total", "comfort_hot_deg_h", "net_energy_kwh")
"""Episode metrics reported at each validation (mean over the validation days)."""


class SigmoidTanh(torch.autograd.Function):
    """``tanh(x)`` as ``2 sigmoid(2x) - 1`` (float32: within 3e-7 of ``torch.tanh``, whose CPU
    kernel takes about twice as long here); the backward is tanh's own, ``(1 - y^2) g``."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        y = torch.sigmoid(x * 2.0).mul_(2.0).sub_(1.0)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)


class ActorCritic(torch.nn.Module):
    """A tanh MLP trunk over the features with two linear heads: the actor's logit of "on" and
    the critic's value. The actor (trunk + its head) is what the agent runs, by the same
    :func:`~gridhvac_env.agents.ppo_batched.mlp`; sharing the trunk halves the passes per sample.
    Training (`forward`) takes the trunk's tanh as `SigmoidTanh`."""

    def __init__(self, hidden: list[int]):
        super().__init__()
        sizes = [N_FEATURES, *hidden]
        self.trunk = [self._layer(f"trunk{i}", a, b, 2.0**0.5) for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:]))]
        self.actor_head = self._layer("actor", sizes[-1], 1, 0.01)
        self.critic_head = self._layer("critic", sizes[-1], 1, 1.0)

    def _layer(self, name: str, n_in: int, n_out: int, gain: float) -> tuple[torch.nn.Parameter, torch.nn.Parameter]:
        w = torch.empty(n_in, n_out)
        torch.nn.init.orthogonal_(w, gain=gain)
        pw, pb = torch.nn.Parameter(w), torch.nn.Parameter(torch.zeros(n_out))
        self.register_parameter(f"{name}_w", pw)
        self.register_parameter(f"{name}_b", pb)
        return pw, pb

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(logit (N,), value (N,)) of features (N, N_FEATURES)."""
        for w, b in self.trunk:
            x = SigmoidTanh.apply(torch.addmm(b, x, w))
        # the two heads' (hidden, 2) weights column-major: BLAS's kernel for a 2-column product
        # takes about half as long that way here
        heads = torch.cat([self.actor_head[0].T, self.critic_head[0].T]).T
        both = torch.addmm(torch.cat([self.actor_head[1], self.critic_head[1]]), x, heads)
        return both[:, 0], both[:, 1]

    def logit(self, x: torch.Tensor) -> torch.Tensor:
        """The actor alone, as the agent computes it."""
        return mlp(x, [*self.trunk, self.actor_head], torch.tanh)

    def actor_arrays(self) -> dict[str, np.ndarray]:
        """The actor as the agent's ``.npz`` arrays (``w0, b0, ...``)."""
        out = {}
        for i, (w, b) in enumerate([*self.trunk, self.actor_head]):
            out[f"w{i}"], out[f"b{i}"] = w.detach().numpy().copy(), b.detach().numpy().copy()
        return out


class ReturnScaler:
    """Rewards divided by the running std of each home's discounted return (clipped to ±10)."""

    def __init__(self, n: int, gamma: float):
        self.gamma, self.ret = gamma, torch.zeros(n, dtype=torch.float64)
        self.count, self.mean, self.var = 1e-4, 0.0, 1.0

    def __call__(self, reward: torch.Tensor, done: bool) -> torch.Tensor:
        self.ret.mul_(self.gamma).add_(reward)
        m, v, k = float(self.ret.mean()), float(self.ret.var(unbiased=False)), self.ret.numel()
        total = self.count + k
        delta = m - self.mean
        self.mean += delta * k / total
        self.var = (self.var * self.count + v * k + delta * delta * self.count * k / total) / total
        self.count = total
        if done:
            self.ret.zero_()
        return (reward / (self.var + 1e-8) ** 0.5).clamp_(-10.0, 10.0).float()


def _bernoulli_logp(logit: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """log P(action) of a Bernoulli with log-odds `logit` (action float 0/1)."""
    return -torch.nn.functional.binary_cross_entropy_with_logits(logit, action, reduction="none")


def _entropy(logit: torch.Tensor) -> torch.Tensor:
    p = torch.sigmoid(logit)
    return torch.nn.functional.binary_cross_entropy_with_logits(logit, p, reduction="none")


class Trainer:
    """One PPO run on one batched env (see the module docstring); :meth:`train` runs it."""

    def __init__(self, cfg: PPOConfig):
        from gridhvac_env.envs.batched import BatchedGridHVACVectorEnv, share_feeders

        cfg.check()
        self.cfg = cfg
        torch.manual_seed(cfg.seed)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        train_days, self.val_days = cfg.days
        w = cfg.episode_minutes // cfg.windows
        self.envs = [BatchedGridHVACVectorEnv(
            cfg.num_envs // cfg.windows, scenario=cfg.scenario, layout=cfg.layout, day=list(train_days),
            reward=cfg.reward, start_minute=cfg.start_minute + k * w, episode_minutes=w, record=False, copy=False,
            autoreset_mode="Disabled") for k in range(cfg.windows)]
        if len(self.envs) > 1 and self.envs[0].core.feeder.inverters is None:
            share_feeders(self.envs)          # one feeder call per minute for every window
        self.b, self.n = self.envs[0].num_envs, self.envs[0].n_agents
        self.homes = cfg.windows * self.b * self.n
        self.phase = torch.from_numpy(np.tile(home_phase(self.envs[0].possible_agents),
                                              cfg.windows * self.b)).float()       # (windows * B * n,)
        self.net = ActorCritic(cfg.hidden)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.learning_rate, eps=1e-5, foreach=True)
        self.scaler = ReturnScaler(self.homes, cfg.gamma)
        t, n = cfg.rollout, self.homes
        # one row per home-step: features, action, log-prob, advantage, return (a minibatch is one row gather)
        self.buf = torch.zeros(t, n, N_FEATURES + 4)
        self.buf_x = self.buf[..., :N_FEATURES]
        self._columns = torch.tensor(FEATURE_COLUMNS)
        self.buf_cols = torch.zeros(n, len(FEATURE_COLUMNS))        # one minute's observation columns
        self.buf_a, self.buf_logp = self.buf[..., N_FEATURES], self.buf[..., N_FEATURES + 1]
        self.buf_v = torch.zeros(t + 1, n)
        self.buf_r = torch.zeros(t, n)
        self.buf_done = torch.zeros(t, dtype=torch.bool)
        self.raw_reward_sum = 0.0
        self.home_steps = 0
        self.env_steps = 0
        self.curve: list[dict[str, Any]] = []
        self._obs: list[torch.Tensor] | None = None
        self._reset_seed: int | None = cfg.seed

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _reset(self) -> list[torch.Tensor]:
        """Reset every window's env (the first time with seeds seed + i over all sub-envs; later
        resets continue each env's generators)."""
        out = []
        for k, env in enumerate(self.envs):
            seed = None if self._reset_seed is None else self._reset_seed + k * self.b
            out.append(torch.from_numpy(env.reset(seed=seed)[0]))
        self._reset_seed = None
        return out

    def features(self, obs: list[torch.Tensor], out: torch.Tensor | None = None) -> torch.Tensor:
        """(homes, N_FEATURES) of every window's homes, window by window (written into `out` if
        given): each window's observation columns gathered into one buffer, the features of all
        homes computed at once (``features_of_columns``: as ``policy_features`` row by row)."""
        bn = self.b * self.n
        for k, o in enumerate(obs):
            torch.index_select(o.reshape(bn, -1), 1, self._columns, out=self.buf_cols[k * bn:(k + 1) * bn])
        f = features_of_columns(self.buf_cols, self.phase, torch)
        return f if out is None else out.copy_(f)

    def _step(self, actions: torch.Tensor) -> tuple[list[torch.Tensor], torch.Tensor, bool]:
        """Every window's env one minute: actions (homes,) bool -> (observations, rewards (homes,), done)."""
        from gridhvac_env.envs.batched import step_tensors_together

        outs = step_tensors_together(self.envs, [a.view(self.b, self.n) for a in actions.split(self.b * self.n)])
        reward = torch.cat([r.reshape(-1) for _, r, _ in outs]) if len(outs) > 1 else outs[0][1].reshape(-1)
        return [o for o, _, _ in outs], reward, outs[0][2]

    def collect(self) -> dict[str, float]:
        """One rollout of ``cfg.rollout`` env-steps into the buffers; raw reward per home-minute."""
        cfg, net = self.cfg, self.net
        obs = self._obs if self._obs is not None else self._reset()
        raw = 0.0
        with torch.inference_mode():               # the env steps and the actor: no autograd state
            for t in range(cfg.rollout):
                logit, v = net(self.features(obs, out=self.buf_x[t]))
                a = torch.rand(self.homes, generator=self.gen) < torch.sigmoid(logit)
                af = a.float()
                self.buf_a[t], self.buf_v[t] = af, v
                self.buf_logp[t] = _bernoulli_logp(logit, af)
                obs, r, done = self._step(a)
                raw += float(r.sum())
                self.buf_r[t] = self.scaler(r, done)
                self.buf_done[t] = done
                self.env_steps += len(self.envs) * self.b             # one feeder's minute each
            self.buf_v[cfg.rollout] = net(self.features(obs))[1]   # bootstraps the last step (done or not)
        self._obs = self._reset() if done else obs
        self.home_steps += cfg.rollout * self.homes
        return {"reward_per_home_minute": raw / (cfg.rollout * self.homes)}

    def update(self) -> dict[str, float]:
        """PPO epochs over the rollout in the buffers."""
        cfg, net = self.cfg, self.net
        t_len = cfg.rollout
        with torch.no_grad():
            adv = torch.zeros_like(self.buf_r)
            last = torch.zeros(self.homes)
            for t in reversed(range(t_len)):
                # an episode ends only at the rollout's end (rollout divides the episode), so the
                # value after step t is buf_v[t + 1] in every case
                delta = self.buf_r[t] + cfg.gamma * self.buf_v[t + 1] - self.buf_v[t]
                last = delta + cfg.gamma * cfg.gae_lambda * last
                adv[t] = last
            ret = adv + self.buf_v[:t_len]
        rows = self.buf.view(-1, N_FEATURES + 4)
        adv = adv.reshape(-1)
        rows[:, N_FEATURES + 2] = (adv - adv.mean()) / (adv.std() + 1e-8)
        rows[:, N_FEATURES + 3] = ret.reshape(-1)
        stats = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "clip_fraction": 0.0}
        steps = 0
        for _ in range(cfg.epochs):
            for idx in torch.randperm(rows.shape[0], generator=self.gen).split(cfg.minibatch):
                mb = rows.index_select(0, idx)          # row gathers: index_select, ~10x x[idx] here
                a, logp_old, ab, ret_b = mb[:, N_FEATURES:].unbind(1)
                logit, v = net(mb[:, :N_FEATURES])
                logp = _bernoulli_logp(logit, a)
                ratio = torch.exp(logp - logp_old)
                pg = -torch.min(ratio * ab, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * ab).mean()
                vl = 0.5 * (v - ret_b).square().mean()
                ent = _entropy(logit).mean()
                loss = pg + cfg.vf_coef * vl - cfg.ent_coef * ent
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.max_grad_norm)
                self.opt.step()
                with torch.no_grad():
                    stats["policy_loss"] += float(pg)
                    stats["value_loss"] += float(vl)
                    stats["entropy"] += float(ent)
                    stats["clip_fraction"] += float(((ratio - 1).abs() > cfg.clip).float().mean())
                steps += 1
        return {k: v / steps for k, v in stats.items()}

    # -- validation ---------------------------------------------------------------------------
    def validate(self, agent: str = "policy") -> dict[str, float]:
        """Mean over the validation days (one sub-env each, reset seed = the run's seed) of the
        episode metrics of :data:`VALIDATION_METRICS`: the sampling actor (`agent` "policy", its
        per-home draws as the agent's) or the deadband thermostat ("deadband")."""
        from gridhvac_env.agents.deadband import DeadbandAgent
        from gridhvac_env.agents.ppo_batched import PPOBatchedAgent
        from gridhvac_env.envs.batched import BatchedGridHVACVectorEnv

        cfg = self.cfg
        env = BatchedGridHVACVectorEnv(len(self.val_days), days=list(self.val_days), scenario=cfg.scenario,
                                       layout=cfg.layout, reward=cfg.reward, start_minute=cfg.start_minute,
                                       episode_minutes=cfg.episode_minutes, autoreset_mode="Disabled",
                                       copy=False)
        try:
            homes = env.agent_metadata(0)
            if agent == "deadband":
                agents = [DeadbandAgent(homes) for _ in self.val_days]
            else:
                weights = self._weights_file()
                agents = [PPOBatchedAgent(homes, model_path=weights) for _ in self.val_days]
            for a in agents:
                a.reset(cfg.seed)
            obs, _ = env.reset(seed=cfg.seed)
            done = False
            while not done:
                actions = np.stack([a.act_array(o) for a, o in zip(agents, obs)]).astype(bool)
                obs, _, _, trunc, _ = env.step(actions)
                done = bool(trunc[0])
            metrics = env.metrics()
        finally:
            env.close()
        return {k: float(np.mean([m[k] for m in metrics])) for k in VALIDATION_METRICS}

    def _weights_file(self) -> Path:
        path = Path(self.out) / WEIGHTS_FILE
        np.savez(path, **self.net.actor_arrays())
        return path

    # -- the run -----------------------------------------------------------------------------
    def train(self, out: str | Path, on_validation=None) -> dict[str, Any]:
        """Train until ``cfg.home_steps`` or ``cfg.time_limit_s``; write the weights; return the
        run's summary (curve, timings, final validation)."""
        from tqdm import tqdm

        cfg = self.cfg
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        torch.set_num_threads(cfg.threads)
        per_rollout = cfg.rollout * self.homes
        rollouts = max(1, -(-cfg.home_steps // per_rollout))
        val_at = set(np.linspace(0, rollouts, cfg.validations + 1).round().astype(int).tolist()[1:]) \
            if cfg.validations else set()
        baseline = self.validate("deadband") if cfg.validations else None
        if cfg.validations:
            self.curve.append({"home_steps": 0, "wall_s": 0.0, **self.validate()})
        bar = tqdm(total=rollouts * per_rollout, desc="train ppo-batched", unit="home-step", unit_scale=True,
                   disable=not cfg.progress)
        t0 = time.perf_counter()
        train_s = val_s = 0.0
        last: dict[str, float] = {}
        k = 0
        while k < rollouts:
            t1 = time.perf_counter()
            last = self.collect() | self.update()
            train_s += time.perf_counter() - t1
            k += 1
            bar.update(per_rollout)
            bar.set_postfix(reward_per_min=f"{last['reward_per_home_minute']:.3f}")
            elapsed = time.perf_counter() - t0
            stop = cfg.time_limit_s is not None and elapsed >= cfg.time_limit_s
            due = k in val_at if cfg.time_limit_s is None else \
                len(self.curve) - 1 < int(cfg.validations * elapsed / cfg.time_limit_s)
            if (due or stop or k == rollouts) and cfg.validations:
                t2 = time.perf_counter()
                point = {"home_steps": self.home_steps, "wall_s": round(time.perf_counter() - t0, 1),
                         **self.validate(), **last}
                val_s += time.perf_counter() - t2
                self.curve.append(point)
                if on_validation is not None:
                    on_validation(point)
            if stop:
                break
        bar.close()
        wall = time.perf_counter() - t0
        self._weights_file()
        return {"home_steps": self.home_steps, "env_steps": self.env_steps, "homes_per_env_step": self.n,
                "feeders_per_step": len(self.envs) * self.b,
                "wall_time_s": round(wall, 1), "train_time_s": round(train_s, 1),
                "validation_time_s": round(val_s, 1),
                "home_steps_per_s": round(self.home_steps / train_s, 1) if train_s else None,
                "last_rollout": last, "curve": self.curve, "deadband_validation": baseline}


def timed_home_steps_per_s(cfg: PPOConfig, seconds: float) -> dict[str, float]:
    """Training home-steps per wall second of the trainer (whole rollouts + updates; the env built
    and reset before the clock starts; no validation) over about `seconds`."""
    import tempfile

    cfg = PPOConfig(**{**asdict(cfg), "validations": 0, "progress": False, "time_limit_s": seconds,
                       "home_steps": 10**12})
    trainer = Trainer(cfg)
    try:
        trainer._obs = trainer._reset()                  # the first reset (the days' data) untimed
        with tempfile.TemporaryDirectory() as tmp:
            summary = trainer.train(tmp)
    finally:
        trainer.close()
    return {"home_steps": summary["home_steps"], "seconds": summary["train_time_s"],
            "home_steps_per_s": summary["home_steps_per_s"], "feeders_per_step": len(trainer.envs) * trainer.b,
            "homes_per_step": trainer.homes}


# --- the command ------------------------------------------------------------------------------

def plot_curve(curve: list[dict[str, Any]], baseline: dict[str, float] | None, path: Path) -> None:
    """Validation VFI, taps and hot-side comfort against home-steps (the deadband's as lines)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = (("vfi_mean", "VFI (mean over customer buses)"), ("tap_changes_total", "tap changes per day"),
            ("comfort_hot_deg_h", "hot-side comfort (°C·h per home-day)"))
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    x = [p["home_steps"] for p in curve]
    for ax, (key, label) in zip(axes, keys):
        ax.plot(x, [p[key] for p in curve], "o-", label="ppo-batched (sampled)")
        if baseline is not None:
            ax.axhline(baseline[key], color="gray", ls="--", label="deadband")
        ax.set_xlabel("home-steps")
        ax.set_title(label, fontsize=10)
    axes[0].legend(fontsize=8)
    fig.suptitle("validation days (held out from the training list)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _command(args: argparse.Namespace) -> str:
    """The command line of this run, every setting spelled out (defaults included)."""
    parts = ["gridhvac", "train", "ppo-batched"]
    for key, value in vars(args).items():
        if key not in PPOConfig.__dataclass_fields__ and key != "out" or value is None:
            continue
        flag = "--" + key.replace("_", "-")
        parts += [flag, *map(str, value)] if isinstance(value, list) else [flag, str(value)]
    if getattr(args, "no_progress", False):
        parts.append("--no-progress")
    return " ".join(shlex.quote(p) for p in parts)


def config_from_args(args: argparse.Namespace) -> PPOConfig:
    names = set(PPOConfig.__dataclass_fields__)
    kw = {k: v for k, v in vars(args).items() if k in names}
    return PPOConfig(**kw, progress=not getattr(args, "no_progress", False))


def train_from_args(args: argparse.Namespace) -> int:
    """Train, write the weights, the JSON card and the learning curve; print the card."""
    from gridhvac_env._version import __version__
    from gridhvac_env.agents.ppo import _source_revision

    cfg = config_from_args(args)
    trainer = Trainer(cfg)
    out = Path(args.out)
    try:
        summary = trainer.train(out)
    finally:
        trainer.close()
    train_days, val_days = cfg.days
    final = summary["curve"][-1] if summary["curve"] else None
    base = summary["deadband_validation"]
    card = {
        "model": WEIGHTS_FILE,
        "algorithm": "PPO (pure torch, gridhvac_env.agents.ppo_batched_train), one actor and one critic MLP "
                     "shared by every home; actions sampled per home-step",
        "command": _command(args),
        "seed": cfg.seed,
        "wall_time_s": summary["wall_time_s"],
        "train_time_s": summary["train_time_s"],
        "home_steps": summary["home_steps"],
        "env_steps": summary["env_steps"],
        "homes_per_env_step": summary["homes_per_env_step"],
        "feeders_per_step": summary["feeders_per_step"],
        "home_steps_per_s": summary["home_steps_per_s"],
        "env": {"id": f"GridHVAC-Batched-{'NoSync' if cfg.scenario == 'nosync' else 'Sync'}-v1",
                "scenario": cfg.scenario, "layout": cfg.layout, "num_envs": cfg.num_envs,
                "episode": f"minutes {cfg.start_minute}..{cfg.start_minute + cfg.episode_minutes} of the day in "
                           f"{cfg.windows} windows, one batched env of {cfg.num_envs // cfg.windows} feeders each "
                           "(validation: the whole span, one episode per day)",
                "training_days": list(train_days)},
        "reward": cfg.reward,
        "reward_scaling": "rewards / running std of the discounted return, during training only",
        "features": list(FEATURES),
        "validation": {"days": list(val_days), "reset_seed": cfg.seed,
                       "agent": "PPOBatchedAgent (per-home sampled actions)",
                       "final": {k: final[k] for k in ("home_steps", *VALIDATION_METRICS)} if final else None,
                       "deadband": base,
                       "final_vs_deadband_pct": {k: round(100.0 * (final[k] / base[k] - 1.0), 2)
                                                 for k in ("vfi_mean", "tap_changes_total")
                                                 if base and final and base[k]} or None,
                       "curve": summary["curve"]},
        "last_rollout": summary["last_rollout"],
        "hyperparameters": {k: v for k, v in asdict(cfg).items()
                            if k not in ("home_steps", "time_limit_s", "seed", "scenario", "layout", "reward",
                                         "progress")},
        "versions": {"gridhvac_env": __version__, "source": _source_revision(), "torch": torch.__version__,
                     "python": platform.python_version()},
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs (times are the machine's)",
    }
    (out / CARD_FILE).write_text(json.dumps(card, indent=2) + "\n")
    if summary["curve"]:
        plot_curve(summary["curve"], base, out / CURVE_FILE)
    print(json.dumps({k: v for k, v in card.items() if k != "validation"}
                     | {"validation": {k: v for k, v in card["validation"].items() if k != "curve"}}, indent=2))
    return 0
