"""`gridhvac compare`: agents vs the deadband base case on paired cells (days × home seeds)."""

from __future__ import annotations

import argparse
import time

from gridhvac_env.cli.runner_args import add_runner_arguments, runner_from_args
from gridhvac_env.days import DEFAULT_DAY, PAIRED_EVALUATION_DAYS
from gridhvac_env.evaluation import BASE_AGENT, PAIRED_HOME_SEEDS, PAIRED_RESET_SEED
from gridhvac_env.scenarios import LAYOUTS

DEFAULT_AGENTS = ("deadband", "dpc", "ppo")
FAST_AGENTS = ("deadband", "dpc", "ppo")


def _plan(args: argparse.Namespace) -> tuple[list[str], list[str], list[int], str, list]:
    """Validate every argument (before any output exists): agents, days, home seeds, cells."""
    from gridhvac_env.agents.registry import resolve_agent_class
    from gridhvac_env.baselines.compare import COMPARE_REWARD, SCENARIOS, scenario_env_ids
    from gridhvac_env.core import check_episode_window
    from gridhvac_env.days import parse_day
    from gridhvac_env.evaluation import paired_cells

    agents = list(dict.fromkeys(args.agents or (FAST_AGENTS if args.fast else DEFAULT_AGENTS)))
    if BASE_AGENT not in agents:
        agents.insert(0, BASE_AGENT)
    for a in agents:
        resolve_agent_class(a)                  # ValueError naming an unknown agent
    if args.fast:
        if args.day or args.days is not None or args.home_seeds is not None:
            raise ValueError("--fast runs one cell per scenario (day 07-15, home seed 0); drop "
                             "--day/--days/--home-seeds or --fast")
        days, home_seeds, layout = [DEFAULT_DAY], [PAIRED_HOME_SEEDS[0]], "paper"
    else:
        layout = args.layout
        if args.day:
            days = list(dict.fromkeys(args.day))
            for d in days:
                parse_day(d)
        else:
            n = len(PAIRED_EVALUATION_DAYS) if args.days is None else args.days
            if not 1 <= n <= len(PAIRED_EVALUATION_DAYS):
                raise ValueError(f"--days must be 1..{len(PAIRED_EVALUATION_DAYS)}, got {n}")
            days = list(PAIRED_EVALUATION_DAYS[:n])
        home_seeds = list(dict.fromkeys(PAIRED_HOME_SEEDS if args.home_seeds is None else args.home_seeds))
    if args.minutes is not None:
        check_episode_window(0, args.minutes)
    env_ids = scenario_env_ids(layout, SCENARIOS)
    cells = paired_cells(env_ids, days, home_seeds, args.seed, reward=COMPARE_REWARD,
                         episode_minutes=args.minutes)
    return agents, days, home_seeds, layout, cells


def _preflight(agents: list[str], cell) -> None:
    """Build every agent once on a 2-minute env of the first cell (missing weights, a failing
    constructor) so that no error waits until the base case has run."""
    from gridhvac_env.agents.registry import make_agent
    from gridhvac_env.evaluation import make_env

    kw = cell.make_kwargs() | {"episode_minutes": 2}
    env = make_env(cell.env_id, **kw)
    try:
        for a in agents:
            make_agent(a, env)
    finally:
        env.close()


def _run(args: argparse.Namespace) -> int:
    from gridhvac_env.baselines.compare import aggregate, format_table, run_comparison
    from gridhvac_env.outputs import OutputClaim, json_text

    agents, days, home_seeds, layout, cells = _plan(args)
    runner = runner_from_args(args, progress=not args.quiet)
    claim = OutputClaim(args.out, overwrite=args.overwrite).claim()    # refused before any run
    try:
        _preflight(agents, cells[0])
        t0 = time.perf_counter()
        per_cell, first = run_comparison(agents, cells, keep_first_timeseries=not args.no_figures,
                                         runner=runner)
        result = aggregate(per_cell)
        n_cells = len(days) * len(home_seeds)
        result["config"] = {
            "agents": agents, "env_ids": list(per_cell), "days": days, "home_seeds": home_seeds,
            "seed": args.seed, "layout": layout,
            "fast": bool(args.fast), "episode_minutes": args.minutes, "cells_per_env": n_cells,
            "reward": cells[0].reward, "wall_time_s": round(time.perf_counter() - t0, 1),
            "runner": {"mode": runner.mode, "address": runner.ray},
        }
        note = (" (--fast: one day, one home seed: no confidence interval)" if args.fast
                else f" = {len(days)} day(s) x {len(home_seeds)} home seed(s)")
        text = format_table(result, n_cells, note)
        with claim as tmp:
            (tmp / "compare.json").write_text(json_text(result, indent=1))
            (tmp / "table.txt").write_text(text.lstrip("\n") + "\n")
            n_fig = 0
            if not args.no_figures:
                from gridhvac_env.baselines.figures import save_comparison_figures

                n_fig = len(save_comparison_figures(first, tmp / "figures", base_agent=BASE_AGENT))
    except BaseException:
        claim.abort()
        raise
    print(text)
    print(f"\nwrote {claim.path / 'compare.json'}, table.txt" + (f" and {n_fig} figures in "
          f"{claim.path / 'figures'}" if not args.no_figures else ""))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    days = " ".join(PAIRED_EVALUATION_DAYS)
    p = sub.add_parser(
        "compare",
        help="agents vs the deadband base case on paired days x home seeds, with 95 %% CIs",
        description=(
            "Run agents x scenarios (no-sync and sync) x paired cells (held-out days "
            f"{days} x home seeds {' '.join(map(str, PAIRED_HOME_SEEDS))}, reset seed "
            f"{PAIRED_RESET_SEED}); every agent runs the same cells as the deadband base case. "
            "Prints, per metric, the mean over cells and the mean paired change against the "
            "base case on the same cell with its 95 % confidence interval (Student t over "
            "cells): net energy, PV export, self-consumption, VFI (and its share in tap "
            "minutes), tap changes, over/under-voltage node and bus events, comfort above and "
            "below the band, HVAC energy, switching synchrony, the DPC objective and wall time, "
            "next to the paper's published changes. Writes OUT/compare.json ({env_id: {agent: "
            "{metric: mean}}}, paired {env_id: {agent: {metric: {mean_pct, ci95_pct, n, "
            "mean_diff, ci95_diff}}}}, per_cell, paper_reference, config), OUT/table.txt and "
            "OUT/figures/*.png (first cell), atomically; an existing OUT needs --overwrite. "
            "--fast: one cell per scenario (07-15, home seed 0), no CI. --ray distributes the "
            "cells (agent x scenario x day x home seed) over a Ray cluster with the same results; "
            "a cell that fails every attempt is named and the run exits with an error."),
    )
    p.add_argument("--agents", nargs="+", default=None,
                   help=f"agents (built-in or module:Class); default {' '.join(DEFAULT_AGENTS)}; "
                        "add mpc for the oracle (minutes per paper day); deadband is always added")
    p.add_argument("--days", type=int, default=None,
                   help=f"first N days of {days} (default: all {len(PAIRED_EVALUATION_DAYS)})")
    p.add_argument("--day", nargs="+", default=None, help="explicit days 'MM-DD' (overrides --days)")
    p.add_argument("--home-seeds", type=int, nargs="+", default=None,
                   help=f"home (population) seeds (default: {' '.join(map(str, PAIRED_HOME_SEEDS))})")
    p.add_argument("--layout", default="paper", choices=LAYOUTS, help="home layout (default: paper)")
    p.add_argument("--seed", type=int, default=PAIRED_RESET_SEED,
                   help=f"reset seed of every cell (default: {PAIRED_RESET_SEED})")
    p.add_argument("--fast", action="store_true",
                   help="one cell per scenario (07-15, home seed 0), paper layout: no CI")
    p.add_argument("--minutes", type=int, default=None,
                   help="simulate only the first M minutes of each day (smoke tests; the "
                        "comparison needs whole days)")
    p.add_argument("--out", default="runs/compare", help="output folder (default: runs/compare)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    add_runner_arguments(p)
    p.set_defaults(func=_run)
