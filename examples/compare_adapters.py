"""Speed of two ways to train one shared SB3 PPO policy for every home, at equal settings.

* ``project``: :class:`gridhvac_env.agents.ppo.SharedPolicyVecEnv`, the package's adapter
  (each home is one sub-env of an SB3 ``VecEnv``; what ``gridhvac train ppo`` uses);
* ``gym``: ``gym.make`` + ``DummyVecEnv``: one central policy, MultiBinary(66) actions on
  the (66, 155) observation (a different learning problem, listed for its speed);
* ``supersuit``: SuperSuit's ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``, as
  PettingZoo's own SB3 tutorials do (``pip install supersuit``).

Both wrap the same PettingZoo env and feed ``VecNormalize(norm_reward=True)`` and the same
PPO; the script prints, for each, env steps and home-steps (one home's decision) per second
of ``model.learn``, and env steps per second of the bare ``VecEnv`` under random actions. Run:
``python examples/compare_adapters.py [--env-steps N] [--adapters project supersuit gym]``.
"""

from __future__ import annotations

import argparse
import json
import time

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from gridhvac_env.agents.ppo import SharedPolicyVecEnv
from gridhvac_env.envs.parallel import GridHVACParallelEnv


def make_venv(adapter: str, seed: int):
    if adapter == "gym":  # one central policy over all homes: MultiBinary(66) actions
        import gymnasium as gym
        from stable_baselines3.common.vec_env import DummyVecEnv

        import gridhvac_env  # noqa: F401 - registers the ids
        from gridhvac_env.scenarios import DEFAULT_ENV_ID

        venv = DummyVecEnv([lambda: gym.make(DEFAULT_ENV_ID, day="training")])
        venv.seed(seed)
        return VecMonitor(venv)
    penv = GridHVACParallelEnv(scenario="nosync", layout="paper", day="training")
    if adapter == "project":
        return SharedPolicyVecEnv(penv, seed=seed)
    import supersuit as ss
    from supersuit.vector import ConcatVecEnv
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    vec = ss.pettingzoo_env_to_vec_env_v1(penv)
    # The tutorials' ss.concat_vec_envs_v1(vec, 1, base_class="stable_baselines3") copies the
    # env with cloudpickle, which fails on the env's OpenDSS context ("cannot pickle
    # '_cffi_backend.__CDataGCP' object"); its two parts, without the copy:
    venv = SB3VecEnvWrapper(ConcatVecEnv([lambda: vec], vec.observation_space, vec.action_space))
    penv.reset(seed=seed)  # seeds the env's generator; later resets continue it
    return VecMonitor(venv)


def stepping_speed(adapter: str, env_steps: int, seed: int) -> float:
    """Env steps per second of the bare VecEnv under random actions (no PPO)."""
    import numpy as np

    venv = make_venv(adapter, seed)
    venv.reset()
    rng = np.random.default_rng(seed)
    shape = (venv.num_envs, *venv.action_space.shape)
    t0 = time.perf_counter()
    for _ in range(env_steps):
        venv.step(rng.integers(0, 2, shape))
    return env_steps / (time.perf_counter() - t0)


def measure(adapter: str, env_steps: int, seed: int) -> dict:
    """Train for `env_steps` env steps (rollouts of 64 env steps) and time ``model.learn``."""
    from stable_baselines3.common.utils import set_random_seed

    venv = VecNormalize(make_venv(adapter, seed), norm_obs=False, norm_reward=True)
    per_env_step = venv.num_envs  # SB3 steps per env step (66 sub-envs, or 1 central env)
    set_random_seed(seed)
    # PPO(seed=...) would call venv.seed(), which SuperSuit's ConcatVecEnv does not have
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=max(64, 64 * per_env_step // 4), n_epochs=5,
                seed=None, device="cpu", verbose=0, policy_kwargs={"net_arch": [64, 64]})
    t0 = time.perf_counter()
    model.learn(total_timesteps=env_steps * per_env_step)
    wall = time.perf_counter() - t0
    done = model.num_timesteps // per_env_step
    return {"adapter": adapter, "env_steps": int(done), "ppo_wall_s": round(wall, 1),
            "ppo_env_steps_per_s": round(done / wall), "ppo_home_steps_per_s": round(done * 66 / wall),
            "bare_env_steps_per_s": round(stepping_speed(adapter, env_steps, seed))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env-steps", type=int, default=1024, help="env steps per adapter")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--adapters", nargs="+", default=["project", "supersuit", "gym"])
    args = p.parse_args()
    import torch

    torch.set_num_threads(1)
    for adapter in args.adapters:
        print(json.dumps(measure(adapter, args.env_steps, args.seed)), flush=True)


if __name__ == "__main__":
    main()
