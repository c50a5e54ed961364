"""`gridhvac simulate`: run one episode of a registered env under an agent, write its metrics,
time series and the paper's figures."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
from tqdm import tqdm

from gridhvac_env.cli._common import ensure_dir, print_json, to_jsonable
from gridhvac_env.scenarios import DEFAULT_ENV_ID, ENV_IDS, get_variant

TIMESERIES_FORMATS = ("csv", "parquet")


def make_env(env_id: str = DEFAULT_ENV_ID, **kwargs: Any) -> gym.Env:
    """``gym.make(env_id, **kwargs)`` for a GridHVAC id (ValueError listing the valid ids)."""
    get_variant(env_id)
    import gridhvac_env  # noqa: F401 - registers the ids

    return gym.make(env_id, **kwargs)


def run_episode(env: gym.Env, agent: Any, *, seed: int | None = 0,
                options: dict[str, Any] | None = None, progress: bool = True,
                desc: str = "simulate") -> tuple[dict[str, Any], pd.DataFrame]:
    """Run one whole episode of a GridHVAC Gymnasium env under `agent`.

    `agent` is a :class:`~gridhvac_env.agents.base.BatchAgent` (``act_array``) or any
    dict-form :class:`~gridhvac_env.agents.base.Agent`. Returns (metrics, time series).
    """
    from gridhvac_env.agents.base import as_array_policy

    base = env.unwrapped
    policy = agent.act_array if hasattr(agent, "act_array") else as_array_policy(
        agent, tuple(base.possible_agents))
    if hasattr(agent, "reset"):
        agent.reset(seed=seed)
    obs, _ = env.reset(seed=seed, options=options)
    total = base.core.episode_minutes
    info: dict[str, Any] = {}
    with tqdm(total=total, desc=desc, unit="min", disable=not progress, leave=False) as bar:
        truncated = terminated = False
        while not (truncated or terminated):
            obs, _, terminated, truncated, info = env.step(np.asarray(policy(obs)))
            bar.update(1)
    return info.get("metrics", base.metrics()), base.timeseries()


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate one day under a controller; write metrics, time series, figures",
        description=(
            "Run one episode (a day, 1440 one-minute steps) of a GridHVAC environment under a "
            "controller and write OUT/metrics.json (the episode metrics), OUT/run.json (the "
            "configuration and wall time), OUT/timeseries.csv (per-minute voltages, loads, PV, "
            "taps, sampled homes) and the paper's figures as PNG: bus voltages with the ANSI "
            "limits, VFI per bus, tap changes per regulator, net energy per residential bus "
            "and the S890 panel. With no arguments: the no-sync scenario under deadband "
            "thermostats."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--env", default=DEFAULT_ENV_ID, choices=ENV_IDS, help="registered env id")
    p.add_argument("--agent", default="deadband",
                   help="controller: deadband, dpc, ppo, mpc, or 'package.module:Class'")
    p.add_argument("--out", default=None,
                   help="output folder (default: runs/<scenario>[-individual]-<agent>)")
    p.add_argument("--seed", type=int, default=0, help="reset seed (initial home states)")
    p.add_argument("--day", default=None, help="day 'MM-DD' (default: the paper's day, 07-15)")
    p.add_argument("--home-seed", type=int, default=None,
                   help="seed of the home population (default: the scenario's)")
    p.add_argument("--reward", default="dpc", help="reward function name (dpc, dpc_binary, grid)")
    p.add_argument("--start-minute", type=int, default=0, help="first minute of day simulated")
    p.add_argument("--episode-minutes", type=int, default=None,
                   help="minutes to simulate (default: to midnight)")
    p.add_argument("--timeseries-format", choices=TIMESERIES_FORMATS, default="csv",
                   help="time-series file format (parquet needs pyarrow)")
    p.add_argument("--all-homes", action="store_true",
                   help="time series with every home's temperature (default: one per load)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=simulate_from_args)


def default_out_dir(env_id: str, agent: str) -> Path:
    """runs/<scenario>[-individual]-<agent> (agent specs 'mod:Class' keep the class name)."""
    v = get_variant(env_id)
    layout = "" if v.layout == "paper" else f"-{v.layout}"
    name = agent.rsplit(":", 1)[-1].lower()
    return Path("runs") / f"{v.scenario}{layout}-{name}"


def simulate_from_args(args: argparse.Namespace) -> int:
    """Run `gridhvac simulate` from parsed arguments; returns the exit code."""
    from gridhvac_env.agents.registry import make_agent
    from gridhvac_env.plots import save_figures

    out = ensure_dir(args.out or default_out_dir(args.env, args.agent))
    env = make_env(args.env, day=args.day, home_seed=args.home_seed, reward=args.reward,
                   start_minute=args.start_minute, episode_minutes=args.episode_minutes)
    agent = make_agent(args.agent, env)
    t0 = time.perf_counter()
    metrics, _ = run_episode(env, agent, seed=args.seed, progress=not args.no_progress,
                             desc=f"{args.env} / {args.agent}")
    wall_s = time.perf_counter() - t0
    ts = env.unwrapped.timeseries(homes="all" if args.all_homes else "sample")
    files = {"metrics": out / "metrics.json", "run": out / "run.json"}
    files["metrics"].write_text(json.dumps(to_jsonable(metrics), indent=2) + "\n")
    if args.timeseries_format == "csv":
        files["timeseries"] = out / "timeseries.csv"
        ts.to_csv(files["timeseries"], float_format="%.6g")
    else:
        files["timeseries"] = out / "timeseries.parquet"
        ts.to_parquet(files["timeseries"])
    if not args.no_plots:
        for path in save_figures(ts, metrics, out):
            files[path.stem] = path
    run = {
        "env": args.env, "agent": args.agent, "seed": args.seed,
        "day": env.unwrapped.core.day, "home_seed": env.unwrapped.core.home_seed,
        "reward": args.reward, "start_minute": args.start_minute,
        "episode_minutes": env.unwrapped.core.episode_minutes,
        "n_agents": env.unwrapped.n_agents, "wall_seconds": round(wall_s, 3),
        "timeseries_attrs": ts.attrs,
    }
    files["run"].write_text(json.dumps(to_jsonable(run), indent=2) + "\n")
    env.close()
    print_json({"out": str(out), "files": {k: str(v) for k, v in files.items()},
                "wall_seconds": round(wall_s, 3), "metrics": metrics})
    return 0
