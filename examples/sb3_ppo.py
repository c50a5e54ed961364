"""Train PPO (Stable-Baselines3) on GridHVAC the recommended way and show that it learns.

The recipe: one policy shared by every home. :class:`gridhvac_env.agents.ppo.SharedPolicyVecEnv`
turns the PettingZoo env into an SB3 ``VecEnv`` whose sub-envs are the homes (66 in the
``paper`` layout: one env step gives PPO 66 samples of a 155-value observation and a
two-action choice); ``VecNormalize(norm_reward=True)`` rescales the reward for learning only
(observations are already in [0, 1]); the policy adds the two comfort-margin inputs of
:class:`gridhvac_env.agents.ppo.ComfortMarginFeatures`, as ``gridhvac train ppo`` does
(without them this run stayed at the "AC always off" return for all of 101,376 home-steps).
The reward's scale is why normalizing matters: per home and minute it is minus the paper's
DPC objective, so a day sums to about -3,300 under the deadband thermostats and -170,000
under random switching.

Every ``--eval-every`` rollouts the policy runs one whole evaluation day
(:data:`gridhvac_env.days.DEFAULT_DAY`, never a training day) through ``gym.make``, once
with actions sampled from it (the policy PPO trains; untrained, it flips coins) and once
greedy; the day return (the sum over minutes of the mean reward over homes) is printed next
to those of a random policy, of the AC always off and of the deadband thermostats, with the
first evaluation whose sampled-policy return beats each by :data:`BEAT_MARGIN`. (The untrained *greedy* policy is
close to "always off", which already beats random: greedy returns do not show learning.) Writes ``OUT/learning_curve.png`` and ``OUT/result.json``.

    python examples/sb3_ppo.py              # 405,504 home-steps (6,144 env steps), a few minutes
    python examples/sb3_ppo.py --quick      # smoke run: 60-minute episodes, two tiny rollouts

What the full run printed is quoted in docs/usage.md ("Training with Stable-Baselines3").
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

DEADBAND = "deadband"
BEAT_MARGIN = 0.10
"""A policy beats a baseline when its day return is higher by at least this share of the
baseline's |return| (the untrained policy flips coins: it ties the random policy by chance)."""


def day_return(env, policy, seed: int = 0) -> float:
    """Sum over the episode of the env's reward (mean over homes) under ``policy(obs)``."""
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += float(reward)
        done = terminated or truncated
    return total


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--timesteps", type=int, default=66 * 64 * 96,
                   help="SB3 timesteps = home-steps (66 per env step)")
    p.add_argument("--n-steps", type=int, default=64, help="env steps per PPO rollout")
    p.add_argument("--eval-every", type=int, default=8, help="rollouts between evaluation days")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/sb3_ppo", help="folder for the PNG and the JSON")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 60-minute episodes, 2 rollouts of 16 env steps, 2 evaluations")
    args = p.parse_args(argv)

    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    import gridhvac_env  # noqa: F401 - registers the ids
    from gridhvac_env.agents.ppo import ComfortMarginFeatures, SharedPolicyVecEnv
    from gridhvac_env.agents.registry import make_agent
    from gridhvac_env.days import DEFAULT_DAY
    from gridhvac_env.envs.parallel import GridHVACParallelEnv
    from gridhvac_env.scenarios import DEFAULT_ENV_ID

    torch.set_num_threads(1)
    episode = {"start_minute": 600, "episode_minutes": 60} if args.quick else {}
    if args.quick:
        args.timesteps, args.n_steps, args.eval_every = 66 * 16 * 2, 16, 1
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # evaluation: one held-out day, the env's reward as it is
    eval_env = gym.make(DEFAULT_ENV_ID, day=DEFAULT_DAY, **episode)
    n_homes = eval_env.unwrapped.n_agents
    rng = np.random.default_rng(args.seed)
    random_return = day_return(eval_env, lambda obs: rng.integers(0, 2, n_homes), args.seed)
    deadband = make_agent(DEADBAND, eval_env)
    deadband.reset(seed=args.seed)
    deadband_return = day_return(eval_env, deadband.act_array, args.seed)
    off_return = day_return(eval_env, lambda obs: np.zeros(n_homes, dtype=np.int64), args.seed)
    print(f"evaluation day {DEFAULT_DAY}: random policy {random_return:,.0f}, AC always off "
          f"{off_return:,.0f}, deadband thermostats {deadband_return:,.0f}", flush=True)

    # training: the shared-policy adapter on the training days, reward normalized for learning
    penv = GridHVACParallelEnv(scenario="nosync", layout="paper", day="training", **episode)
    venv = VecNormalize(SharedPolicyVecEnv(penv, seed=args.seed), norm_obs=False, norm_reward=True)
    model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=max(64, args.n_steps * n_homes // 4),
                n_epochs=5, learning_rate=3e-4, gamma=0.99, ent_coef=0.01, seed=args.seed,
                device="cpu", verbose=0,
                policy_kwargs={"net_arch": [64, 64], "features_extractor_class": ComfortMarginFeatures})

    def policy(deterministic: bool):
        return lambda obs: model.predict(obs, deterministic=deterministic)[0]

    curve: list[dict] = []
    train_s = 0.0

    def evaluate() -> None:
        rng_state = torch.get_rng_state()  # evaluating must not change the training's draws
        sampled = day_return(eval_env, policy(False), args.seed)
        greedy = day_return(eval_env, policy(True), args.seed)
        torch.set_rng_state(rng_state)
        curve.append({"home_steps": int(model.num_timesteps), "env_steps": int(model.num_timesteps // n_homes),
                      "train_wall_s": round(train_s, 1), "day_return": round(sampled, 1),
                      "greedy_day_return": round(greedy, 1)})
        print(f"  after {model.num_timesteps:>7,} home-steps ({model.num_timesteps // n_homes:>5,} env steps, "
              f"{train_s:6.1f} s of training): day return {sampled:>9,.0f} (greedy {greedy:,.0f})", flush=True)

    class EvalEvery(BaseCallback):
        """Evaluates every `eval_every` rollouts; evaluation time is not training time."""

        def __init__(self):
            super().__init__()
            self.rollouts, self.eval_s, self.t0 = 0, 0.0, time.perf_counter()

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:  # the previous rollout's PPO update is done
            nonlocal train_s
            self.rollouts += 1
            if self.rollouts > 1 and (self.rollouts - 1) % args.eval_every == 0:
                train_s = time.perf_counter() - self.t0 - self.eval_s
                t = time.perf_counter()
                evaluate()
                self.eval_s += time.perf_counter() - t

        def _on_training_end(self) -> None:
            nonlocal train_s
            train_s = time.perf_counter() - self.t0 - self.eval_s

    evaluate()  # the untrained policy
    t_start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=EvalEvery())
    total_s = time.perf_counter() - t_start
    if curve[-1]["home_steps"] != model.num_timesteps:
        evaluate()

    def first_above(level: float) -> dict | None:
        return next((c for c in curve if c["day_return"] > level + BEAT_MARGIN * abs(level)), None)

    result = {"evaluation_day": DEFAULT_DAY, "quick": args.quick, "seed": args.seed,
              "random_return": round(random_return, 1), "always_off_return": round(off_return, 1),
              "deadband_return": round(deadband_return, 1), "untrained_return": curve[0]["day_return"],
              "first_beats_random": first_above(random_return),
              "first_beats_always_off": first_above(off_return),
              "first_beats_deadband": first_above(deadband_return),
              "curve": curve, "home_steps": int(model.num_timesteps), "wall_s_total": round(total_s, 1)}
    (out / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    _plot(result, out / "learning_curve.png")
    for name, level in (("the random policy", random_return), ("AC always off", off_return),
                        ("the deadband thermostats", deadband_return)):
        hit = first_above(level)
        if hit is None:
            print(f"does not beat {name} ({level:,.0f}) by {100 * BEAT_MARGIN:.0f} % within "
                  f"{model.num_timesteps:,} home-steps")
        elif hit["home_steps"] == 0:
            print(f"the untrained policy already beats {name} ({level:,.0f}) by {100 * BEAT_MARGIN:.0f} %")
        else:
            print(f"beats {name} ({level:,.0f}) by {100 * BEAT_MARGIN:.0f} % after {hit['home_steps']:,} home-steps = "
                  f"{hit['env_steps']:,} env steps, {hit['train_wall_s']:.1f} s of training: "
                  f"day return {hit['day_return']:,.0f}")
    print(f"wrote {out / 'learning_curve.png'} and {out / 'result.json'} ({total_s:.0f} s with evaluations)")
    return result


def _plot(result: dict, path: Path) -> None:
    """The learning curve: minus the day's return on a log axis (every return is negative)."""
    from matplotlib.figure import Figure

    steps = [c["home_steps"] for c in result["curve"]]
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(steps, [-c["day_return"] for c in result["curve"]], marker="o", label="PPO (sampled actions)")
    ax.plot(steps, [-c["greedy_day_return"] for c in result["curve"]], marker=".", ls=":", color="C0",
            alpha=0.6, label="PPO (greedy actions)")
    ax.axhline(-result["random_return"], color="C3", ls="--", label="random policy")
    ax.axhline(-result["always_off_return"], color="gray", ls="-.", label="AC always off")
    ax.axhline(-result["deadband_return"], color="C2", ls=":", label="deadband thermostats")
    ax.set_yscale("log")
    ax.set_xlabel("training home-steps (SB3 timesteps; 66 per env step)")
    ax.set_ylabel(f"minus the return of {result['evaluation_day']} (lower is better)")
    ax.set_title("PPO shared by every home: SharedPolicyVecEnv + VecNormalize")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
