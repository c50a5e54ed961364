"""Multi-agent PPO in RLlib with one policy shared by every home, on the individual layout.

Every simulated home (477 in the individual layout) is an RLlib agent of the PettingZoo
env wrapped in ``ParallelPettingZooEnv``; all of them map to the one policy ``"shared"``
(parameter sharing: one MLP, trained on every home's experience). Episodes are drawn from the
training days (``day="training"``; the held-out evaluation days are never seen) and shortened to
``--minutes``; the reward is the env's default (``linear_comfort``, per home).

    pip install 'gridhvac-env[rllib]'
    python examples/rllib_ppo_individual.py                  # 3 iterations of 30-minute episodes
    python examples/rllib_ppo_individual.py --quick          # one tiny iteration (the test runs this)
    python examples/rllib_ppo_individual.py --layout paper --minutes 1440 --iterations 50 --save ckpt

Each printed line: the iteration, env steps and home-steps sampled, the mean per-home return
of the episodes that ended, and the seconds RLlib spent sampling and learning.

Cost, measured on the shared 2-core machine (RLlib 2.61, new API stack, one local env runner,
the default run): 14,310 home-steps per iteration, sampled in 2.6-2.7 s (0.19 ms per
home-step; the env itself needs about 1 µs per home-step) and learned from in 1.9 s; a whole
individual-layout day (687,000 home-steps) would take about 2 min to sample. Batches are
counted in home-steps: counted in env steps, RLlib caps the minibatch at that count and one
3-minute iteration took 62 s of learning. docs/scale.md.
"""

from __future__ import annotations

import argparse
import logging
import time


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--layout", default="individual", choices=("individual", "paper"),
                   help="home layout (default: individual, 477 homes)")
    p.add_argument("--scenario", default="nosync", help="scenario (default: nosync)")
    p.add_argument("--minutes", type=int, default=30, help="episode length in minutes (default: 30)")
    p.add_argument("--batch-minutes", type=int, default=None,
                   help="env steps per training batch (default: --minutes; each is one step of every home)")
    p.add_argument("--iterations", type=int, default=3, help="training iterations (default: 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of RLlib and of the env (default: 0)")
    p.add_argument("--num-cpus", type=int, default=2, help="CPUs of the local Ray cluster (default: 2)")
    p.add_argument("--save", default=None, metavar="DIR", help="save the trained algorithm (checkpoint) here")
    p.add_argument("--quick", action="store_true", help="one iteration of 3-minute episodes (smoke test)")
    args = p.parse_args(argv)
    if args.quick:
        args.minutes, args.batch_minutes, args.iterations = 3, 3, 1
    if not 2 <= args.minutes <= 1440:
        p.error(f"--minutes must be in [2, 1440], got {args.minutes}")
    if args.iterations < 1:
        p.error(f"--iterations must be >= 1, got {args.iterations}")
    args.batch_minutes = args.batch_minutes or args.minutes
    return args


def make_env(config: dict):
    """The RLlib env: the PettingZoo form of GridHVAC behind ``ParallelPettingZooEnv``."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    import gridhvac_env

    return ParallelPettingZooEnv(gridhvac_env.parallel_env(
        scenario=config["scenario"], layout=config["layout"], day="training",
        episode_minutes=config["minutes"]))


def build(args: argparse.Namespace, n_homes: int):
    """The PPO algorithm: every agent (home) -> the one shared policy; batches counted in
    home-steps (``count_steps_by="agent_steps"``: counted in env steps, RLlib would cap the
    minibatch at the env-step count and run hundreds of tiny minibatches)."""
    batch = args.batch_minutes * n_homes
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env("gridhvac_parallel", make_env)
    config = (
        PPOConfig()
        .environment("gridhvac_parallel", env_config={"scenario": args.scenario, "layout": args.layout,
                                                      "minutes": args.minutes})
        .env_runners(num_env_runners=0)
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, *a, **kw: "shared",
                     count_steps_by="agent_steps")
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={"shared": RLModuleSpec()}))
        .training(train_batch_size_per_learner=batch, minibatch_size=min(batch, 4096),
                  num_epochs=2, lr=3e-4, gamma=0.99)
        .debugging(seed=args.seed)
    )
    return config.build_algo()


def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    import ray

    import gridhvac_env

    n_homes = len(gridhvac_env.parallel_env(scenario=args.scenario, layout=args.layout,
                                            episode_minutes=2).possible_agents)
    ray.init(num_cpus=args.num_cpus, include_dashboard=False, logging_level=logging.WARNING)
    rows = []
    try:
        algo = build(args, n_homes)
        print(f"PPO, one policy shared by {n_homes} homes ({args.layout} layout, {args.scenario}), "
              f"{args.minutes}-minute episodes of training days, {args.batch_minutes} env steps per batch")
        for it in range(1, args.iterations + 1):
            t0 = time.perf_counter()
            result = algo.train()
            runners, timers = result.get("env_runners", {}), result.get("timers", {})
            ret = runners.get("episode_return_mean")
            row = {"iteration": it, "env_steps": int(runners.get("num_env_steps_sampled", 0)),
                   "home_steps": int(runners.get("num_env_steps_sampled", 0)) * n_homes,
                   "return_per_home": None if ret is None else float(ret) / n_homes,
                   "sample_s": timers.get("env_runner_sampling_timer"),
                   "learn_s": timers.get("learner_update_timer"),
                   "wall_s": time.perf_counter() - t0}
            rows.append(row)
            per_home = "n/a" if row["return_per_home"] is None else f"{row['return_per_home']:.1f}"
            print(f"iter {it}: {row['env_steps']} env steps = {row['home_steps']} home-steps, "
                  f"mean return per home {per_home}, sampling {row['sample_s'] or float('nan'):.1f} s, "
                  f"learning {row['learn_s'] or float('nan'):.1f} s, wall {row['wall_s']:.1f} s")
        if args.save:
            print(f"saved {algo.save(args.save)}")
        algo.stop()
    finally:
        ray.shutdown()
    return rows


if __name__ == "__main__":
    main()
