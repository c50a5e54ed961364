"""PPO (Stable-Baselines3) on the batched env and on the OpenDSS env, the same work, timed.

Both runs train the same shared policy (one MLP for every home, the comfort-margin inputs of
:class:`gridhvac_env.agents.ppo.ComfortMarginFeatures`, ``VecNormalize(norm_reward=True)``) on
the same samples per rollout, so the gradient work is identical; only who produces the samples
differs:

* **OpenDSS**: ``agents.ppo.SharedPolicyVecEnv`` over one PettingZoo env (66 homes), ``--num-envs``
  episodes of ``--minutes`` minutes from 16:00 one after the other (one OpenDSS feeder, stepped
  ``num_envs x minutes`` times), days drawn from the first four training days (built before
  the timing);
* **batched**: :class:`BatchedHomesVecEnv` (below, a few lines) over
  ``gym.make_vec("GridHVAC-Batched-NoSync-v1", num_envs=B)``: the B x 66 homes are SB3's
  sub-envs, one batched step gives PPO ``B x 66`` samples; B episodes of the same window at once.

Each rollout holds ``--rollout`` env-steps (OpenDSS ``n_steps = rollout``, batched
``n_steps = rollout / B``), so both runs see ``num_envs x minutes`` env-steps (x 66 home-steps),
the same number of rollouts and the same minibatches. Printed as JSON: per run the wall time
of ``model.learn`` (environment construction excluded), the part of it spent in the env's
``reset``/``step`` (``env_s``) and the rest (``learner_s``: policy inference, the PPO updates),
the speed-ups of the whole and of the env part, and the last rollout's mean reward per
home-minute (the runs learn from different episode orders: the rewards agree only roughly).
With SB3's PPO the updates (``--epochs`` passes over every sample) cost more than the
OpenDSS env's samples, so the whole run speeds up much less than its env part; measured
numbers in docs/torch_feeder.md ("Training demo").

    python examples/batched_ppo.py            # 16 x 96 env-steps = 101,376 home-steps each
    python examples/batched_ppo.py --quick    # 4 x 8 env-steps, one day (tests/test_batched_ppo.py)
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from gridhvac_env.agents.ppo import VecEnvHousekeeping

START_MINUTE = 960          # 16:00: PV ramping down, homes cooling, the regulators moving
TRAINING_DAY_COUNT = 4
"""Episodes are drawn from the first training days (built before the timing, for both runs)."""


class BatchedHomesVecEnv(VecEnvHousekeeping, VecEnv):
    """The batched env's ``num_envs x n_homes`` homes as SB3 sub-envs of one shared policy:
    observations ``(B * n, 155)``, actions ``(B * n,)``, every home's own reward
    (``infos["home_reward"]``). The env runs with ``autoreset_mode="SameStep"``: at the end of the
    episodes the returned observations are the next episodes' and each home's last observation
    goes into its info as ``terminal_observation`` (SB3's convention)."""

    def __init__(self, vec, seed: int | None = None):
        from gridhvac_env.observation import OBS_DIM

        self.vec, self.render_mode, self._seed = vec, None, seed
        self.shape = (vec.num_envs, vec.n_agents)
        super().__init__(vec.num_envs * vec.n_agents, spaces.Box(0.0, 1.0, (OBS_DIM,), dtype=np.float32),
                         spaces.Discrete(2))
        self._actions = None
        self.raw_reward_sum, self.raw_reward_count = 0.0, 0

    def reset(self):
        obs, _ = self.vec.reset(seed=self._seed)
        self._seed = None
        return obs.reshape(self.num_envs, -1)

    def step_async(self, actions):
        self._actions = np.asarray(actions).reshape(self.shape)

    def step_wait(self):
        obs, _, _, truncated, info = self.vec.step(self._actions)
        done = bool(truncated.any())
        last = info["final_info"] if done else info
        rewards = last["home_reward"].reshape(-1).astype(np.float32)
        self.raw_reward_sum += float(rewards.sum())
        self.raw_reward_count += rewards.size
        if done:
            final = np.stack(list(info["final_obs"])).reshape(self.num_envs, -1)
            infos = [{"terminal_observation": final[i], "TimeLimit.truncated": True} for i in range(self.num_envs)]
        else:
            infos = [{} for _ in range(self.num_envs)]
        return obs.reshape(self.num_envs, -1), rewards, np.full(self.num_envs, done), infos

    def close(self):
        self.vec.close()


def train(venv, n_steps: int, batch_size: int, epochs: int, timesteps: int, seed: int) -> dict:
    """Wall seconds of PPO.learn, of the env's reset/step calls within it, and the mean raw
    reward per home-minute of the last rollout."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

    class Timed(VecEnvWrapper):
        seconds = 0.0

        def reset(self):
            t0 = time.perf_counter()
            obs = self.venv.reset()
            Timed.seconds += time.perf_counter() - t0
            return obs

        def step_wait(self):
            t0 = time.perf_counter()
            out = self.venv.step_wait()
            Timed.seconds += time.perf_counter() - t0
            return out

    from gridhvac_env.agents.ppo import ComfortMarginFeatures

    class LastRollout(BaseCallback):
        reward = float("nan")

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            LastRollout.reward = venv.raw_reward_sum / max(1, venv.raw_reward_count)
            venv.raw_reward_sum, venv.raw_reward_count = 0.0, 0

    torch.manual_seed(seed)
    model = PPO("MlpPolicy", VecNormalize(Timed(venv), norm_obs=False, norm_reward=True, gamma=0.99),
                n_steps=n_steps, batch_size=batch_size, n_epochs=epochs, learning_rate=3e-4, gamma=0.99,
                gae_lambda=0.95, ent_coef=0.01, seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": [64, 64], "features_extractor_class": ComfortMarginFeatures})
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=LastRollout())
    wall = time.perf_counter() - t0
    return {"learn_s": round(wall, 2), "env_s": round(Timed.seconds, 2), "learner_s": round(wall - Timed.seconds, 2),
            "last_rollout_reward_per_home_minute": round(LastRollout.reward, 4)}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--num-envs", type=int, default=16, help="B: sub-envs of the batched env")
    p.add_argument("--minutes", type=int, default=96, help="episode length from 16:00 (minutes)")
    p.add_argument("--rollout", type=int, default=96, help="env-steps per PPO rollout (a multiple of B)")
    p.add_argument("--epochs", type=int, default=5, help="PPO epochs per rollout (gridhvac train ppo: 5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch threads (policy and torch feeder)")
    p.add_argument("--quick", action="store_true", help="4 sub-envs x 8 minutes, rollouts of 8 env-steps")
    args = p.parse_args(argv)
    from gridhvac_env.days import TRAINING_DAYS

    n_days = TRAINING_DAY_COUNT
    if args.quick:
        args.num_envs, args.minutes, args.rollout, n_days = 4, 8, 8, 1
    b = args.num_envs
    if b < 1 or args.minutes < 2 or args.rollout % b or args.rollout < b:
        raise SystemExit(f"batched_ppo: error: need num-envs >= 1, minutes >= 2 and rollout a positive "
                         f"multiple of num-envs ({args.rollout} vs {b})")
    import torch

    import gridhvac_env  # noqa: F401 - registers the ids
    from gridhvac_env.agents.ppo import SharedPolicyVecEnv
    from gridhvac_env.envs.batched import BatchedGridHVACVectorEnv
    from gridhvac_env.envs.parallel import GridHVACParallelEnv

    torch.set_num_threads(args.threads)
    days = list(TRAINING_DAYS[:n_days])
    window = {"scenario": "nosync", "day": days, "start_minute": START_MINUTE, "episode_minutes": args.minutes}
    BatchedGridHVACVectorEnv(len(days), days=days, **{k: v for k, v in window.items() if k != "day"}).reset()
    # (builds the days once, for both envs: the process's day cache; not timed)
    opendss = SharedPolicyVecEnv(GridHVACParallelEnv(**window), seed=args.seed)
    batched = BatchedHomesVecEnv(BatchedGridHVACVectorEnv(b, autoreset_mode="SameStep", record=False, **window),
                                 seed=args.seed)
    n_homes = opendss.num_envs
    env_steps = b * args.minutes
    home_steps = env_steps * n_homes
    rollout_samples = args.rollout * n_homes
    batch_size = max(64, rollout_samples // 6)
    dss = train(opendss, args.rollout, batch_size, args.epochs, home_steps, args.seed)
    tf = train(batched, args.rollout // b, batch_size, args.epochs, home_steps, args.seed)
    out = {
        "env_steps": env_steps, "home_steps": home_steps, "homes": n_homes, "num_envs": b,
        "episode": f"{args.minutes} minutes from minute {START_MINUTE}, days drawn from {days}",
        "rollout_env_steps": args.rollout, "rollout_samples": rollout_samples, "batch_size": batch_size,
        "epochs": args.epochs, "opendss": dss, "batched": tf,
        "speedup": round(dss["learn_s"] / tf["learn_s"], 2),
        "batched_fraction_of_opendss_wall": round(tf["learn_s"] / dss["learn_s"], 3),
        "env_speedup": round(dss["env_s"] / tf["env_s"], 2),
        "threads": args.threads, "seed": args.seed,
    }
    opendss.close()
    batched.close()
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
