"""PPO with parameter sharing: one Stable-Baselines3 policy acting for every home.

Owns the thin PettingZoo -> SB3 ``VecEnv`` adapter (:class:`SharedPolicyVecEnv`: each home is
one "sub-environment" of the vector, all stepped together by one env step), the trainer
behind ``gridhvac train ppo`` and the agents that load the shipped models:

* :class:`PPOAgent` (``ppo``): ``agents/ppo_model/ppo_gridhvac.zip`` + ``ppo_gridhvac.json``
  (the model card), trained on the environment's default per-home reward ``linear_comfort``
  (minus the paper's objective of the minute with the PV fraction and linear comfort,
  :mod:`gridhvac_env.rewards`; its card calls it by its v0 name ``dpc``) on the ``paper``
  layout of the no-sync scenario;
* :class:`PPOGridAgent` (``ppo-grid``): ``agents/ppo_grid_model/``, trained on the grid reward
  ``load_step`` (each home charged for its share of its load's one-minute net-power step), the
  RL reference of the grid challenge (docs/controllers.md, section PPO); its card names the layout.

Both learn from the per-home observation of :mod:`gridhvac_env.observation` (155 values in
[0, 1]) on whole days drawn from the training days of :mod:`gridhvac_env.days` (never an
evaluation day). Either acts greedily (the policy's most likely action) or, with
``sample=True``, draws each home's action from the policy with the home's own random stream
(seeded per ``reset``).
"""

from __future__ import annotations

import argparse
import os
import json
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from gridhvac_env.agents.base import BatchAgent, HomeInfo
from gridhvac_env.observation import OBS_DIM
from gridhvac_env.rewards import DEFAULT_REWARD

MODEL_FILE = "ppo_gridhvac.zip"
CARD_FILE = "ppo_gridhvac.json"
TRAIN_HELP = ("train the shared-parameter PPO policy on the training days (writes the model "
              "zip and its JSON card)")


DEFAULT_MODEL_DIR = "ppo_model"
GRID_MODEL_DIR = "ppo_grid_model"
DRAW_BLOCK_MIN = 1440
"""Uniform draws per home made at a time by a sampling agent (one day of minutes)."""


def shipped_model_dir(name: str = DEFAULT_MODEL_DIR) -> Path:
    """Folder of a shipped PPO model and card (``ppo_model`` or ``ppo_grid_model``)."""
    from gridhvac_env.paths import agents_dir

    return agents_dir() / name


# --- PettingZoo -> SB3 VecEnv ------------------------------------------------------------

class VecEnvHousekeeping:
    """The attribute, method and seed calls of an SB3 ``VecEnv`` whose sub-envs are one object's
    homes (every sub-env answers alike); mixed in before ``VecEnv`` by the package's adapters."""

    num_envs: int

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self, method_name)(*args, **kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices

    def seed(self, seed: int | None = None):
        self._seed = seed
        return [seed] * self.num_envs


def _make_vec_env_class():
    from stable_baselines3.common.vec_env import VecEnv

    class SharedPolicyVecEnv(VecEnvHousekeeping, VecEnv):
        """A GridHVAC PettingZoo env seen by SB3 as ``n_homes`` single-home envs.

        Every home's (observation, reward) is one sub-env's; all homes step together. When the
        day ends every sub-env is done (``TimeLimit.truncated``), the terminal observation goes
        into its info, and the env is reset to a new day (drawn by the env's own generator).
        """

        def __init__(self, penv, seed: int | None = None):
            self.penv = penv
            self.agent_ids = list(penv.possible_agents)
            self.render_mode = None  # read by VecEnv.__init__ through get_attr
            n = len(self.agent_ids)
            super().__init__(n, spaces.Box(0.0, 1.0, (OBS_DIM,), dtype=np.float32), spaces.Discrete(2))
            self._seed = seed
            self._actions: np.ndarray | None = None
            self._returns = np.zeros(n)
            self.episode_mean_returns: list[float] = []   # mean over homes of each episode's return
            self.episode_steps: list[int] = []
            self.raw_reward_sum = 0.0                     # raw (unnormalized) rewards since last read
            self.raw_reward_count = 0

        def _obs_array(self, obs: dict[str, np.ndarray]) -> np.ndarray:
            return np.stack([obs[a] for a in self.agent_ids]).astype(np.float32)

        def reset(self) -> np.ndarray:
            obs, _ = self.penv.reset(seed=self._seed)
            self._seed = None  # later resets continue the env's own generator
            self._returns[:] = 0.0
            self._steps = 0
            return self._obs_array(obs)

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions).reshape(-1)

        def step_wait(self):
            acts = dict(zip(self.agent_ids, self._actions.astype(np.int64).tolist()))
            obs, rew, _term, trunc, _info = self.penv.step(acts)
            rewards = np.array([rew[a] for a in self.agent_ids], dtype=np.float32)
            self._returns += rewards
            self._steps += 1
            self.raw_reward_sum += float(rewards.sum())
            self.raw_reward_count += rewards.size
            obs_arr = self._obs_array(obs)
            done = bool(trunc[self.agent_ids[0]])
            dones = np.full(self.num_envs, done)
            if done:
                infos = [{"terminal_observation": obs_arr[i], "TimeLimit.truncated": True,
                          "episode": {"r": float(self._returns[i]), "l": self._steps}}
                         for i in range(self.num_envs)]
                self.episode_mean_returns.append(float(self._returns.mean()))
                self.episode_steps.append(self._steps)
                obs_arr = self.reset()
            else:
                infos = [{} for _ in range(self.num_envs)]
            return obs_arr, rewards, dones, infos

        def close(self) -> None:
            self.penv.close()

    return SharedPolicyVecEnv


# --- policy input ------------------------------------------------------------------------

COMFORT_MARGIN_SCALE_C = 2.0
"""Comfort margins enter the policy in units of this many °C."""


def _features_extractor_class():
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    from gridhvac_env.observation import COMFORT_HIGH, COMFORT_LOW, T_IN, T_MAX_C, T_MIN_C

    scale = (T_MAX_C - T_MIN_C) / COMFORT_MARGIN_SCALE_C

    class ComfortMarginFeatures(BaseFeaturesExtractor):
        """The observation plus two fixed (not learned) features: the margins of the indoor
        temperature to the current comfort bounds, (bound - t_in) / 2 °C.

        In the observation a 1 °C margin is a 0.02 difference of two inputs; the DPC
        engineers saw policies collapse to "never cool" on such inputs, and so did PPO here
        (two 6M-step runs without these features learned "always off")."""

        def __init__(self, observation_space):
            super().__init__(observation_space, features_dim=OBS_DIM + 2)

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            t_in = obs[:, T_IN : T_IN + 1]
            low = obs[:, COMFORT_LOW.start : COMFORT_LOW.start + 1]
            high = obs[:, COMFORT_HIGH.start : COMFORT_HIGH.start + 1]
            return torch.cat([obs, (low - t_in) * scale, (high - t_in) * scale], dim=1)

    return ComfortMarginFeatures


_LAZY = {"SharedPolicyVecEnv": _make_vec_env_class, "ComfortMarginFeatures": _features_extractor_class}


def __getattr__(name: str):
    """``SharedPolicyVecEnv`` and ``ComfortMarginFeatures`` need SB3/torch: built on first use,
    so that importing this module (``gridhvac --help``) stays fast."""
    if name in _LAZY:
        value = _LAZY[name]()
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --- the agent ---------------------------------------------------------------------------

class PPOAgent(BatchAgent):
    """The trained shared PPO policy for any set of homes.

    ``model_path``: a model zip written by ``gridhvac train ppo`` (default: the shipped
    ``ppo_model``). ``sample``: False = greedy (the most likely action of each home), True =
    each home's action drawn from the policy's probabilities with its own stream, seeded by
    ``(reset seed, crc32(agent id))`` (the same seed gives the same actions bit for bit, and a
    home's draws do not depend on the other homes).
    """

    MODEL_DIR = DEFAULT_MODEL_DIR
    SAMPLE = False

    def __init__(self, homes: list[HomeInfo] | tuple[HomeInfo, ...], model_path: str | Path | None = None,
                 sample: bool | None = None):
        super().__init__(homes)
        from stable_baselines3 import PPO

        path = Path(model_path) if model_path is not None else shipped_model_dir(self.MODEL_DIR) / MODEL_FILE
        if not path.is_file():
            raise ValueError(f"PPO model not found: {path} (train one with `gridhvac train ppo`)")
        sample = self.SAMPLE if sample is None else sample
        if not isinstance(sample, (bool, np.bool_)):
            raise ValueError(f"sample must be True or False, got {sample!r}")
        self.sample = bool(sample)
        self.model_path = path
        self.model = PPO.load(str(path), device="cpu")
        shape = self.model.observation_space.shape
        if shape != (OBS_DIM,):
            raise ValueError(f"PPO model {path} expects observations of shape {shape}, not ({OBS_DIM},)")
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        """New episode: reseed every home's stream (None -> 0); greedy agents ignore it."""
        from gridhvac_env.seeding import home_stream_seed

        seed = 0 if seed is None else int(seed)
        self._rngs = [np.random.default_rng(home_stream_seed(seed, a)) for a in self.agent_ids] \
            if self.sample else []
        self._uniform = np.empty((len(self.agent_ids), 0))     # (n, drawn) uniforms in [0, 1)
        self._used = 0

    def _next_uniforms(self) -> np.ndarray:
        """(n,) the next uniform of every home's stream."""
        if self._used == self._uniform.shape[1]:
            self._uniform = np.stack([g.random(DRAW_BLOCK_MIN) for g in self._rngs]) if self._rngs \
                else np.empty((0, DRAW_BLOCK_MIN))
            self._used = 0
        u = self._uniform[:, self._used]
        self._used += 1
        return u

    def probabilities_on(self, observations: np.ndarray) -> np.ndarray:
        """(n,) float64: the policy's probability of "AC on" for each row of `observations`."""
        import torch

        obs = self._check_obs(observations)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            with torch.no_grad():
                probs = self.model.policy.get_distribution(torch.as_tensor(obs)).distribution.probs
        finally:
            torch.set_num_threads(threads)
        return probs[:, 1].numpy().astype(np.float64)

    def _check_obs(self, observations: np.ndarray) -> np.ndarray:
        obs = np.asarray(observations, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[1] != OBS_DIM:
            raise ValueError(f"observations must have shape (n_agents, {OBS_DIM}), got {obs.shape}")
        return obs

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """Actions (n,) of the shared policy, greedy or sampled. Runs torch on one thread for
        the call: a (n, 155) forward pass took ~1 ms on one thread and ~55 ms on two busy cores."""
        import torch

        if self.sample:
            p_on = self.probabilities_on(observations)
            if len(p_on) != len(self.agent_ids):
                raise ValueError(f"sampling needs one row per home ({len(self.agent_ids)}), got {len(p_on)}")
            return (self._next_uniforms() < p_on).astype(np.int64)
        obs = self._check_obs(observations)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            with torch.no_grad():
                actions = self.model.policy.get_distribution(torch.as_tensor(obs)).mode()
        finally:
            torch.set_num_threads(threads)
        return actions.numpy().astype(np.int64).reshape(-1)


class PPOGridAgent(PPOAgent):
    """``ppo-grid``: the shared PPO policy trained on the ``load_step`` grid reward (shipped in
    ``agents/ppo_grid_model``); same options as :class:`PPOAgent`."""

    MODEL_DIR = GRID_MODEL_DIR
    SAMPLE = False


# --- training ----------------------------------------------------------------------------

def _progress_callback(total: int, adapter):
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class TqdmCallback(BaseCallback):
        """tqdm bar over timesteps, showing the last rollout's mean raw reward per home-minute."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, desc="train ppo", unit="step", unit_scale=True)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_rollout_end(self) -> None:
            self.last_rollout_reward = adapter.raw_reward_sum / max(1, adapter.raw_reward_count)
            adapter.raw_reward_sum, adapter.raw_reward_count = 0.0, 0
            self.bar.set_postfix(reward_per_min=f"{self.last_rollout_reward:.3f}")

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmCallback()


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``gridhvac train ppo``."""
    p.formatter_class = argparse.ArgumentDefaultsHelpFormatter
    p.add_argument("--timesteps", type=int, default=200_000,
                   help="total home-steps (SB3 timesteps: env steps x homes)")
    p.add_argument("--seed", type=int, default=0, help="seed of PPO, the env and its day draws")
    p.add_argument("--out", default="runs/ppo",
                   help=f"folder for {MODEL_FILE} and {CARD_FILE} (the shipped model lives in "
                        "agents/ppo_model)")
    p.add_argument("--scenario", default="nosync", choices=("nosync", "sync"))
    p.add_argument("--layout", default="paper", choices=("paper", "individual"))
    p.add_argument("--reward", default=DEFAULT_REWARD, help="env reward name (see gridhvac_env.rewards)")
    p.add_argument("--n-steps", type=int, default=256, help="env steps per rollout")
    p.add_argument("--learning-rate", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.99, help="discount per minute")
    p.add_argument("--ent-coef", type=float, default=0.01, help="entropy bonus")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")


def train_from_args(args: argparse.Namespace) -> int:
    """Train, save the model zip and the JSON card; print the card."""
    import torch
    import stable_baselines3
    from stable_baselines3 import PPO

    from gridhvac_env._version import __version__
    from gridhvac_env.envs.parallel import GridHVACParallelEnv
    from gridhvac_env.evaluation.outputs import to_jsonable

    if args.timesteps <= 0:
        raise ValueError(f"--timesteps must be > 0, got {args.timesteps}")
    torch.set_num_threads(max(1, args.threads))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    penv = GridHVACParallelEnv(scenario=args.scenario, layout=args.layout, day="training",
                               reward=args.reward)
    from stable_baselines3.common.vec_env import VecNormalize

    venv = __getattr__("SharedPolicyVecEnv")(penv, seed=args.seed)
    n = venv.num_envs
    batch = max(64, (args.n_steps * n) // 8)
    # Rewards are scaled for learning only (running return std); observations are already in
    # [0, 1] and are not normalized, so the saved policy needs no statistics at inference.
    learn_env = VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=args.gamma)
    model = PPO("MlpPolicy", learn_env, n_steps=args.n_steps, batch_size=batch, n_epochs=5,
                learning_rate=args.learning_rate, gamma=args.gamma, gae_lambda=0.95,
                ent_coef=args.ent_coef,
                policy_kwargs={"net_arch": [64, 64], "features_extractor_class": __getattr__("ComfortMarginFeatures")}, seed=args.seed, device="cpu", verbose=0)
    callback = _progress_callback(args.timesteps, venv)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=callback)
    wall = time.perf_counter() - t0
    model.save(str(out / MODEL_FILE))
    card = {
        "model": MODEL_FILE,
        "algorithm": "PPO (stable-baselines3), one MLP policy shared by every home",
        "timesteps": int(model.num_timesteps),
        "env_steps": int(model.num_timesteps // n),
        "homes_per_env_step": n,
        "wall_time_s": round(wall, 1),
        "seed": args.seed,
        "final_reward": {
            "last_rollout_mean_reward_per_home_minute": getattr(callback, "last_rollout_reward", None),
            "last_episode_mean_return_per_home": venv.episode_mean_returns[-1] if venv.episode_mean_returns else None,
            "episodes_completed": len(venv.episode_mean_returns),
            "episode_mean_returns_per_home": [round(r, 3) for r in venv.episode_mean_returns],
        },
        "command": "gridhvac train ppo " + " ".join(shlex.quote(a) for a in sys.argv[3:])
        if sys.argv[1:3] == ["train", "ppo"] else " ".join(shlex.quote(a) for a in sys.argv),
        "env": {"scenario": args.scenario, "layout": args.layout, "days": "training (gridhvac_env.days.TRAINING_DAYS)",
                "episode": "one day, 1440 one-minute steps"},
        "reward": args.reward,
        "reward_scaling": "VecNormalize(norm_reward=True) during training only; final_reward is raw",
        "observation": (f"per-home vector of {OBS_DIM} values in [0, 1] (gridhvac_env.observation), "
                        "plus two fixed features in the policy: (comfort bound - t_in) / 2 °C, low and high"),
        "hyperparameters": {"n_steps": args.n_steps, "batch_size": batch, "n_epochs": 5,
                            "learning_rate": args.learning_rate, "gamma": args.gamma, "gae_lambda": 0.95,
                            "ent_coef": args.ent_coef, "net_arch": [64, 64], "torch_threads": args.threads},
        "versions": {"gridhvac_env": __version__, "source": _source_revision(),
                     "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
                     "python": platform.python_version()},
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs (wall time is the machine's: "
                   "compare only runs on one machine)",
    }
    (out / CARD_FILE).write_text(json.dumps(card, indent=2) + "\n")
    print(json.dumps(to_jsonable({k: v for k, v in card.items() if k != "final_reward"} | {
        "final_reward": {k: v for k, v in card["final_reward"].items() if k != "episode_mean_returns_per_home"}}),
        indent=2))
    return 0


def _source_revision() -> str | None:
    """``git describe --always --dirty`` of the package's source tree, or None outside git."""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=12"],
                             cwd=Path(__file__).resolve().parent, capture_output=True, text=True,
                             timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return (out.stdout.strip() or None) if out.returncode == 0 else None


def load_card(model_dir: str | Path | None = None) -> dict[str, Any]:
    """The JSON card of a trained model (default: the shipped one)."""
    folder = Path(model_dir) if model_dir is not None else shipped_model_dir()
    return json.loads((folder / CARD_FILE).read_text())
