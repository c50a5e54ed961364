"""Tutorial: two controllers on one feeder, their headline metrics side by side, and a figure.

    python examples/tutorial.py                                  # the whole default day
    python examples/tutorial.py --start-minute 720 --minutes 60  # one hour from noon (the quick tests)

It makes the Gymnasium env ``GridHVAC-NoSync-v1`` (the IEEE 34 feeder on OpenDSS, 66 home
models, 15 July), runs the plain deadband thermostats and the ``slotted`` controller over the
same window with the same seed, prints VFI, tap changes, comfort and net energy of both (and
slotted's change against deadband), and plots the feeder's highest customer voltage and the
residential net load of both runs into ``OUT/tutorial.png``; ``OUT/metrics.json`` holds every
metric of both runs. docs/tutorial.md walks through it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")                      # no display needed: the figure goes to a file
import matplotlib.pyplot as plt  # noqa: E402

import gridhvac_env  # noqa: E402,F401  (registers the GridHVAC-* ids)
from gridhvac_env.agents.registry import make_agent  # noqa: E402
from gridhvac_env.constants import ANSI_HIGH_PU  # noqa: E402
from gridhvac_env.envs.episode import columns  # noqa: E402
from gridhvac_env.evaluation.plots import customer_voltages  # noqa: E402

ENV_ID = "GridHVAC-NoSync-v1"
AGENTS = ("deadband", "slotted")
HEADLINE = (  # (metric key, label, format, change in %: else a plain difference)
    ("vfi_mean", "VFI (p.u. per minute)", "{:.6f}", True),
    ("tap_changes_total", "tap changes", "{:.0f}", True),
    ("comfort_hot_deg_h", "comfort above the band (°C·h/home)", "{:.3f}", False),
    ("comfort_cold_deg_h", "comfort below the band (°C·h/home)", "{:.3f}", False),
    ("net_energy_kwh", "net energy from the grid (kWh)", "{:,.0f}", True),
)


def run(agent_name: str, start_minute: int, minutes: int | None, seed: int = 0):
    """One episode of `agent_name` on ENV_ID: returns (its metrics dict, its time series)."""
    env = gym.make(ENV_ID, start_minute=start_minute, episode_minutes=minutes)
    agent = make_agent(agent_name, env)    # what `gridhvac simulate --agent NAME` builds
    agent.reset(seed=seed)
    obs, info = env.reset(seed=seed)       # obs: (66, 155) float32, one row per home model
    done = False
    while not done:
        action = agent.act_array(obs)      # (66,) in {0, 1}: AC off / on per home model
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    timeseries = env.unwrapped.timeseries()    # one row per minute: voltages, taps, loads, ...
    env.close()
    return info["metrics"], timeseries


def headline_table(metrics: dict[str, dict]) -> str:
    """The HEADLINE rows, one column per agent, and the second agent's change against the first
    (% for VFI, taps and energy; °C·h for comfort, as `gridhvac compare` reports them)."""
    base, other = AGENTS
    lines = [f"{'metric':<38}{base:>12}{other:>12}   change"]
    for key, label, fmt, pct in HEADLINE:
        a, b = metrics[base][key], metrics[other][key]
        change = (f"{100 * (b - a) / a:+.1f} %" if a else "n/a") if pct else f"{b - a:+.3f}"
        lines.append(f"{label:<38}{fmt.format(a):>12}{fmt.format(b):>12}   {change}")
    return "\n".join(lines)


def plot(timeseries: dict, path: Path) -> None:
    """Highest customer-node voltage (p.u.) and residential net load (kW) per minute, per agent."""
    fig, (ax_v, ax_p) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, layout="constrained")
    for name, ts in timeseries.items():
        hours = ts.index.to_numpy() / 60.0
        ax_v.plot(hours, customer_voltages(ts).max(axis=1), lw=0.9, label=name)
        ax_p.plot(hours, columns(ts, "net_kw").sum(axis=1), lw=0.9, label=name)
    ax_v.axhline(ANSI_HIGH_PU, color="red", ls="--", lw=0.8, label="ANSI range A limit")
    ax_v.set_ylabel("highest customer voltage (p.u.)")
    ax_p.set_ylabel("residential net load (kW)")
    ax_p.set_xlabel("hour of day")
    for ax in (ax_v, ax_p):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    day = next(iter(timeseries.values())).attrs["day"]
    fig.suptitle(f"{ENV_ID}, day {day}: {' vs '.join(timeseries)}")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--start-minute", type=int, default=0, help="first minute of the window (0 = midnight)")
    ap.add_argument("--minutes", type=int, default=None, help="length of the window (default: the rest of the day)")
    ap.add_argument("--out", type=Path, default=Path("runs/tutorial"), help="folder for tutorial.png and metrics.json")
    args = ap.parse_args(argv)

    metrics, timeseries = {}, {}
    for name in AGENTS:
        metrics[name], timeseries[name] = run(name, args.start_minute, args.minutes)
    steps = len(timeseries[AGENTS[0]])
    print(f"{ENV_ID}, {steps} minutes from minute {args.start_minute}, seed 0:\n")
    print(headline_table(metrics))

    args.out.mkdir(parents=True, exist_ok=True)
    figure, table = args.out / "tutorial.png", args.out / "metrics.json"
    plot(timeseries, figure)
    table.write_text(json.dumps(metrics, indent=1, default=float) + "\n")
    print(f"\nwrote {figure} and {table}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
