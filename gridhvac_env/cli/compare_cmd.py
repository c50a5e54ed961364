"""`gridhvac compare`: agents vs the references (deadband, dithered) on paired cells (days × home
seeds); ``--challenge``: every built-in controller on both scenarios and layouts, with the verdicts."""

from __future__ import annotations

import argparse
import time

from gridhvac_env.cli.runner_args import add_runner_arguments, runner_from_args
from gridhvac_env.provenance import library_versions
from gridhvac_env.days import DEFAULT_DAY, PAIRED_EVALUATION_DAYS
from gridhvac_env.evaluation import BASE_AGENT, PAIRED_HOME_SEEDS, PAIRED_RESET_SEED, REFERENCE_AGENTS
from gridhvac_env.grid.inverters import INVERTER_CONTROLS
from gridhvac_env.scenarios import LAYOUTS, SCENARIOS

FEEDERS: tuple[str, ...] = tuple(dict.fromkeys(s.feeder for s in SCENARIOS.values()))
"""Feeders of the scenario table (``--feeder`` choices)."""

DEFAULT_AGENTS = ("deadband", "dpc", "ppo")
FAST_AGENTS = ("deadband", "dpc", "ppo")


def _plan(args: argparse.Namespace) -> tuple[list[str], list[str], list[int], list[str], list, tuple[str, str],
                                            dict[str, list[tuple[str, str]]]]:
    """Validate every argument (before any output exists): agents, days, home seeds, layouts,
    cells, the feeder's (no-sync, sync) scenarios (of the first ``--inverter-control``) and
    ``{mode: [(env id without, env id with)]}`` for every mode but ``none`` when ``none`` is
    asked too. The references (deadband, dithered) are always run, first."""
    from gridhvac_env.agents.registry import resolve_agent_class
    from gridhvac_env.baselines.compare import COMPARE_REWARD, comparison_order, inverter_scenarios, scenario_env_ids
    from gridhvac_env.sim.core import check_episode_window
    from gridhvac_env.days import parse_day
    from gridhvac_env.evaluation import paired_cells
    from gridhvac_env.sim.core import check_episode_window

    modes = list(dict.fromkeys(args.inverter_control))
    plans = {m: inverter_scenarios(args.feeder, m) for m in modes}
    scenarios = plans[modes[0]][0]
    if args.challenge and len(modes) > 1:
        raise ValueError("--challenge runs one --inverter-control at a time")
    if args.challenge:
        from gridhvac_env.baselines.challenge import LAYOUTS as CHALLENGE_LAYOUTS
        from gridhvac_env.leaderboard.tracks import builtin_controllers

        if args.fast or args.layout is not None:
            raise ValueError("--challenge runs both layouts on the paired cells; drop --fast/--layout")
        requested = args.agents or builtin_controllers()
        layouts = list(CHALLENGE_LAYOUTS)
    else:
        requested = args.agents or (FAST_AGENTS if args.fast else DEFAULT_AGENTS)
        layouts = ["paper" if args.fast or args.layout is None else args.layout]
    agents = comparison_order(requested, REFERENCE_AGENTS)
    for a in agents:
        resolve_agent_class(a)                  # ValueError naming an unknown agent
    if args.fast:
        if args.day or args.days is not None or args.home_seeds is not None:
            raise ValueError("--fast runs one cell per scenario (day 07-15, home seed 0); drop "
                             "--day/--days/--home-seeds or --fast")
        days, home_seeds = [DEFAULT_DAY], [PAIRED_HOME_SEEDS[0]]
    else:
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
    if args.minutes is not None or args.start_minute:
        check_episode_window(args.start_minute, args.minutes)
    cells, env_ids, owner = [], {}, {}
    for mode, (pair, env_kwargs) in plans.items():
        env_ids[mode] = [e for layout in layouts for e in scenario_env_ids(layout, pair)]
        for e in env_ids[mode]:
            if e in owner:
                raise ValueError(f"--inverter-control {owner[e]} and {mode} both run {e} (a mode without "
                                 "scenario rows runs the unity-power-factor ids with that inverter_control): "
                                 "run it in a compare of its own")
            owner[e] = mode
        cells += paired_cells(env_ids[mode], days, home_seeds, args.seed, reward=COMPARE_REWARD,
                              start_minute=args.start_minute, episode_minutes=args.minutes, env_kwargs=env_kwargs)
    pairs = ({m: list(zip(env_ids["none"], env_ids[m])) for m in modes if m != "none"} if "none" in modes else {})
    return agents, days, home_seeds, layouts, cells, scenarios, pairs


def _preflight(agents: list[str], cells: list) -> None:
    """Build every agent once on a 2-minute env of the first cell of each layout (missing
    weights, a failing constructor) so that no error waits until the references have run."""
    from gridhvac_env.agents.registry import make_agent
    from gridhvac_env.evaluation import make_env
    from gridhvac_env.scenarios import get_variant

    firsts = {}
    for cell in cells:
        firsts.setdefault(get_variant(cell.env_id).layout, cell)
    for cell in firsts.values():
        env = make_env(cell.env_id, **(cell.make_kwargs() | {"episode_minutes": 2}))
        try:
            for a in agents:
                make_agent(a, env)
        finally:
            env.close()


def _run(args: argparse.Namespace) -> int:
    from gridhvac_env.baselines.compare import aggregate, format_table, inverter_paired, run_comparison
    from gridhvac_env.evaluation.outputs import OutputClaim, json_text

    agents, days, home_seeds, layouts, cells, scenarios, pairs = _plan(args)
    runner = runner_from_args(args, progress=not args.quiet)
    claim = OutputClaim(args.out, overwrite=args.overwrite).claim()    # refused before any run
    figures = not args.no_figures
    try:
        _preflight(agents, cells)
        t0 = time.perf_counter()
        per_cell, first = run_comparison(agents, cells, keep_first_timeseries=figures and not args.challenge,
                                         runner=runner)
        result = aggregate(per_cell)
        if pairs:
            result["inverter_paired"] = inverter_paired(per_cell, pairs)
        n_cells = len(days) * len(home_seeds)
        result["config"] = {
            "agents": agents, "references": [r for r in REFERENCE_AGENTS if r in agents],
            "feeder": args.feeder, "scenarios": list(scenarios), "env_ids": list(per_cell), "days": days, "home_seeds": home_seeds,
            "seed": args.seed, "layouts": layouts, "challenge": bool(args.challenge),
            "inverter_control": list(dict.fromkeys(args.inverter_control)),
            "fast": bool(args.fast), "start_minute": args.start_minute, "episode_minutes": args.minutes, "cells_per_env": n_cells,
            "reward": cells[0].reward, "wall_time_s": round(time.perf_counter() - t0, 1),
            "runner": {"mode": runner.mode, "address": runner.ray},
            "versions": library_versions(),
        }
        note = (" (--fast: one day, one home seed: no confidence interval)" if args.fast
                else f" = {len(days)} day(s) x {len(home_seeds)} home seed(s)")
        text = format_table(result, n_cells, note)
        shown = text
        if args.challenge:
            from gridhvac_env.baselines.challenge import LAYOUTS as CHALLENGE_LAYOUTS
            from gridhvac_env.baselines.challenge import challenge_markdown, format_challenge, group_env_ids, verdicts
            from gridhvac_env.leaderboard.tracks import track_of

            result["challenge"] = verdicts(result["paired"], agents, {a: track_of(a) for a in agents},
                                           groups=group_env_ids(scenarios, CHALLENGE_LAYOUTS), scenarios=scenarios,
                                           per_cell=result["per_cell"])
            shown = format_challenge(result)
        with claim as tmp:
            (tmp / "compare.json").write_text(json_text(result, indent=1))
            (tmp / "table.txt").write_text(text.lstrip("\n") + "\n")
            written = ["compare.json", "table.txt"]
            if pairs:
                from gridhvac_env.baselines.compare import format_inverter_table

                (tmp / "inverters.md").write_text(format_inverter_table(result) + "\n")
                written.append("inverters.md")
            if args.challenge:
                (tmp / "challenge.txt").write_text(shown.lstrip("\n") + "\n")
                (tmp / "challenge.md").write_text(challenge_markdown(result))
                written += ["challenge.txt", "challenge.md"]
            n_fig = 0
            if figures:
                from gridhvac_env.baselines import figures as fig

                if args.challenge:
                    n_fig = len(fig.save_challenge_figure(result, tmp / "figures"))
                else:
                    n_fig = len(fig.save_comparison_figures(first, tmp / "figures", base_agent=BASE_AGENT))
    except BaseException:
        claim.abort()
        raise
    if args.json:
        print(json_text(result, indent=1).rstrip("\n"))
        return 0
    print(shown if args.challenge else summary_text(result, note))
    written[1] += " (every metric, vs each reference)"
    print(f"\nwrote {claim.path / 'compare.json'}, {', '.join(written[1:])}" + (
        f" and {n_fig} figure(s) in {claim.path / 'figures'}" if figures else ""))
    return 0


SUMMARY_KEYS: tuple[str, ...] = (
    "net_energy_kwh", "vfi_mean", "tap_changes_total", "violations.over.count",
    "violations.under.count", "comfort_hot_deg_h", "comfort_cold_deg_h")
"""The headline rows of compare's summary (rows of ``baselines.compare.TABLE_ROWS``)."""


def summary_text(result: dict, note: str = "") -> str:
    """The headline metrics per env id, one column per agent: the mean over cells and its paired
    change vs the first reference (the deadband base case) ± the 95 % CI half-width."""
    from gridhvac_env.baselines.compare import TABLE_ROWS, paired_text
    from gridhvac_env.evaluation import metric_value

    rows = [r for r in TABLE_ROWS if r[1] in SUMMARY_KEYS]
    refs = list(result.get("paired", {}))
    first = refs[0] if refs else None
    width = 24
    lines = []
    for env_id in result.get("per_cell", {}):
        agents = result[env_id]
        paired = result["paired"][first].get(env_id, {}) if first else {}
        n = result["config"]["cells_per_env"]
        lines.append(f"\n== {env_id}: mean over {n} cell(s){note}; (change vs {first or 'nothing'} "
                     "± 95 % CI) ==")
        lines.append(f"{'metric':<32}" + "".join(f"{a:>{width}}" for a in agents))
        for label, key, fmt, mode in rows:
            cells = []
            for a in agents:
                x = metric_value(agents[a], key)
                text = "n/a" if x is None else fmt.format(x)
                change = paired_text(paired.get(a, {}).get(key), mode, fmt) if a != first else ""
                cells.append(f"{text + (f' ({change})' if change else ''):>{width}}")
            lines.append(f"{label.strip():<32}" + "".join(cells))
    return "\n".join(lines)


def register(sub: argparse._SubParsersAction) -> None:
    days = " ".join(PAIRED_EVALUATION_DAYS)
    p = sub.add_parser(
        "compare",
        help="agents vs the deadband and dithered references on paired days x home seeds, with "
             "95 %% CIs; --challenge: the headline challenge",
        description=(
            "Run agents x scenarios (no-sync and sync of --feeder: the paper's IEEE 34 by default, "
            "or IEEE 123, from the scenario table) x paired cells (held-out days "
            f"{days} x home seeds {' '.join(map(str, PAIRED_HOME_SEEDS))}, reset seed "
            f"{PAIRED_RESET_SEED}); every agent runs the same cells as the two references, "
            f"{' and '.join(REFERENCE_AGENTS)} (the plain and the desynchronized thermostat; "
            "always run). Prints the headline metrics (net energy, VFI, tap changes, over/under-"
            "voltage node events, comfort above and below the band): the mean over cells and the "
            "mean paired change against the deadband base case on the same cell with its 95 % "
            "confidence interval (Student t over cells); --json prints compare.json instead. "
            "OUT/table.txt has every metric (also PV export, self-consumption, VFI's share in tap "
            "minutes, bus events, HVAC energy, switching synchrony, the DPC objective and wall "
            "time) against each reference, next to the paper's published changes. "
            "Writes OUT/compare.json ({env_id: {agent: "
            "{metric: mean}}}, paired {reference: {env_id: {agent: {metric: {mean_pct, ci95_pct, "
            "n, mean_diff, ci95_diff}}}}}, per_cell, paper_reference, config), OUT/table.txt and "
            "OUT/figures/*.png (first cell), atomically; an existing OUT needs --overwrite. "
            "--fast: one cell per scenario (07-15, home seed 0), no CI. "
            "--challenge: both scenarios x both layouts (paper, individual) x the paired cells, "
            "every built-in agent except the oracles (or --agents); prints per scenario and "
            "layout the VFI, tap, hot-comfort and net-energy changes vs both references and "
            "which agents meet the targets (baselines/challenge.py); adds compare.json's "
            "'challenge' block, OUT/challenge.txt, OUT/challenge.md and OUT/figures/challenge.png. "
            "--ray distributes the cells (agent x scenario x day x home seed) over a Ray cluster "
            "with the same results; a cell that fails every attempt is named and the run exits "
            "with an error."),
    )
    p.add_argument("--agents", nargs="+", default=None,
                   help=f"agents (built-in or module:Class); default {' '.join(DEFAULT_AGENTS)} "
                        "(--challenge: every built-in agent but the oracles); add mpc for the oracle "
                        f"(minutes per paper day); the references {' and '.join(REFERENCE_AGENTS)} are "
                        "always added")
    p.add_argument("--days", type=int, default=None,
                   help=f"first N days of {days} (default: all {len(PAIRED_EVALUATION_DAYS)})")
    p.add_argument("--day", nargs="+", default=None, help="explicit days 'MM-DD' (overrides --days)")
    p.add_argument("--home-seeds", type=int, nargs="+", default=None,
                   help=f"home (population) seeds (default: {' '.join(map(str, PAIRED_HOME_SEEDS))})")
    p.add_argument("--layout", default=None, choices=LAYOUTS, help="home layout (default: paper)")
    p.add_argument("--feeder", default="ieee34", choices=FEEDERS,
                   help="feeder whose no-sync and sync scenarios are compared (with --challenge too)")
    p.add_argument("--challenge", action="store_true",
                   help="the headline challenge: both layouts, every built-in controller, the "
                        "targets met or missed per agent (use with --ray; ~500 day-episodes)")
    p.add_argument("--seed", type=int, default=PAIRED_RESET_SEED,
                   help=f"reset seed of every cell (default: {PAIRED_RESET_SEED})")
    p.add_argument("--fast", action="store_true",
                   help="one cell per scenario (07-15, home seed 0), paper layout: no CI")
    p.add_argument("--minutes", type=int, default=None,
                   help="simulate only the first M minutes of each day (smoke tests; the "
                        "comparison needs whole days)")
    p.add_argument("--start-minute", type=int, default=0,
                   help="first minute of day simulated (default: 0; with --minutes, for smoke tests)")
    p.add_argument("--out", default="runs/compare", help="output folder (default: runs/compare)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true",
                   help="print compare.json (every metric, the paired statistics, per cell) instead "
                        "of the summary")
    p.add_argument("--inverter-control", nargs="+", default=["none"], choices=INVERTER_CONTROLS,
                   metavar="MODE",
                   help="the PV inverters' control (one or more of "
                        f"{', '.join(INVERTER_CONTROLS)}; default none): volt-var runs the VoltVar ids "
                        "of the scenario table, a mode without rows the unity ids with that "
                        "inverter_control; with none and another mode, compare.json's "
                        "'inverter_paired' gives each agent under the mode against the deadband "
                        "and against itself without it, on the same cells")
    add_runner_arguments(p)
    p.set_defaults(func=_run)
