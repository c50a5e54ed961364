"""`gridhvac bench train`: training home-steps/s of the batched PPO trainer vs SB3 PPO on the OpenDSS env.

One home-step = one home's minute that a trainer learns from (SB3's timesteps with one home per
sub-env). Both trainers run their own command's defaults on the same reward (``load_step``), the
same scenario and layout and the training days, each for about ``--seconds`` of wall time, one
after the other in this process (SB3 first), with the same torch thread count:

* ``sb3_opendss``: ``gridhvac train ppo`` (Stable-Baselines3 PPO, one MLP for every home through
  ``agents.ppo.SharedPolicyVecEnv`` over the PettingZoo env on OpenDSS, ``VecNormalize`` rewards,
  its default rollout and 5 epochs); timed from SB3's ``on_training_start`` (after its first
  reset) until a step callback stops it, counted in ``model.num_timesteps``;
* ``batched``: ``gridhvac train ppo-batched`` (:mod:`gridhvac_env.agents.ppo_batched_train`:
  pure-torch PPO on ``GridHVAC-Batched-*`` with B feeders), timed over whole rollouts + updates
  after its first reset (no validation), until ``--seconds`` have passed.

Construction and the first reset (the day's data, for B sub-envs) are not timed on either side.
``--layout individual`` runs both on the one-house-per-home layout (477 homes per feeder instead of
66). Reported: ``home_steps_per_s`` of each, their ``ratio`` (batched / SB3), and what each ran.
"""

from __future__ import annotations

import argparse
import time

TARGET_RATIO = 30.0
"""The batched trainer's target: at least this many times SB3's home-steps/s on the OpenDSS env."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=25.0, help="wall seconds per trainer (default: 25)")
    parser.add_argument("--num-envs", type=int, default=None,
                        help="B of the batched trainer (default: gridhvac train ppo-batched's)")
    parser.add_argument("--seed", type=int, default=0, help="seed of both trainers (default: 0)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of both (default: 1)")
    parser.add_argument("--layout", choices=("paper", "individual"), default="paper",
                        help="home layout of both (default: paper, as both train commands)")


def _defaults(add_arguments_of) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_arguments_of(p)
    return p.parse_args([])


def sb3_opendss(seconds: float, seed: int, threads: int, reward: str = "load_step", layout: str = "paper") -> dict:
    """SB3 PPO as ``gridhvac train ppo`` builds it, on `reward`, for about `seconds`."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from gridhvac_env.agents import ppo
    from gridhvac_env.envs.parallel import GridHVACParallelEnv

    a = _defaults(ppo.add_train_arguments)
    torch.set_num_threads(threads)
    penv = GridHVACParallelEnv(scenario=a.scenario, layout=layout, day="training", reward=reward)
    venv = ppo.SharedPolicyVecEnv(penv, seed=seed)
    n = venv.num_envs
    model = PPO("MlpPolicy", VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=a.gamma),
                n_steps=a.n_steps, batch_size=max(64, (a.n_steps * n) // 8), n_epochs=5,
                learning_rate=a.learning_rate, gamma=a.gamma, gae_lambda=0.95, ent_coef=a.ent_coef,
                policy_kwargs={"net_arch": [64, 64], "features_extractor_class": ppo.ComfortMarginFeatures},
                seed=seed, device="cpu", verbose=0)

    class Clock(BaseCallback):
        t0 = steps0 = 0.0

        def _on_training_start(self) -> None:
            Clock.t0, Clock.steps0 = time.perf_counter(), self.model.num_timesteps

        def _on_step(self) -> bool:
            return time.perf_counter() - Clock.t0 < seconds

    model.learn(total_timesteps=10**12, callback=Clock())
    wall = time.perf_counter() - Clock.t0
    steps = int(model.num_timesteps - Clock.steps0)
    venv.close()
    return {"home_steps": steps, "seconds": round(wall, 2), "home_steps_per_s": round(steps / wall, 1),
            "homes_per_env_step": n, "n_steps": a.n_steps, "n_epochs": 5}


def batched(seconds: float, seed: int, threads: int, num_envs: int | None = None,
            reward: str = "load_step", layout: str = "paper") -> dict:
    """The batched trainer with ``gridhvac train ppo-batched``'s defaults, for about `seconds`."""
    from gridhvac_env.agents.ppo_batched import add_train_arguments
    from gridhvac_env.agents.ppo_batched_train import config_from_args, timed_home_steps_per_s

    a = _defaults(add_train_arguments)
    a.seed, a.threads, a.reward, a.layout = seed, threads, reward, layout
    if num_envs is not None:
        a.num_envs = num_envs
    cfg = config_from_args(a)
    out = timed_home_steps_per_s(cfg, seconds)
    return out | {"num_envs": cfg.num_envs, "windows": cfg.windows, "rollout": cfg.rollout, "epochs": cfg.epochs,
                  "minibatch": cfg.minibatch, "hidden": cfg.hidden}


def run(args: argparse.Namespace) -> dict:
    """Both trainers' home-steps/s, measured in this run, and their ratio."""
    seconds = float(getattr(args, "seconds", 25.0))
    seed, threads = int(getattr(args, "seed", 0)), int(getattr(args, "threads", 1))
    num_envs, layout = getattr(args, "num_envs", None), getattr(args, "layout", "paper")
    if seconds <= 0 or threads < 1 or (num_envs is not None and num_envs < 1):
        raise ValueError("--seconds must be > 0 and --threads, --num-envs >= 1")
    sb3 = sb3_opendss(seconds, seed, threads, layout=layout)
    fast = batched(seconds, seed, threads, num_envs, layout=layout)
    ratio = fast["home_steps_per_s"] / sb3["home_steps_per_s"]
    return {"home_steps_per_s": {"batched": fast["home_steps_per_s"], "sb3_opendss": sb3["home_steps_per_s"]},
            "ratio": round(ratio, 1), "target_ratio": TARGET_RATIO, "meets_target": ratio >= TARGET_RATIO,
            "reward": "load_step", "layout": layout, "torch_threads": threads, "detail": {"batched": fast, "sb3_opendss": sb3}}
