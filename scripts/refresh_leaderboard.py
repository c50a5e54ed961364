"""Re-evaluate the shipped leaderboard entries of every built-in agent, then render the README.

Every built-in agent of the registry (``gridhvac_env.agents.registry.BUILTIN_AGENTS``) gets
``leaderboard/entries/<name>.json``: controllers on both layouts (name = the agent's), built-in
oracles on the ``paper`` layout only (name ``<agent>-oracle``; the MPC oracle's day costs about
100 s there and ten minutes in ``individual``). Agents that land in the registry later are
picked up without a change here. Each entry is what ``gridhvac leaderboard evaluate`` writes;
then the README is rendered as ``gridhvac leaderboard render --readme`` does. With ``--verify`` each
new entry is re-run by ``gridhvac leaderboard verify`` (doubles the cost).

Examples (2 CPUs: about 10 min per controller with --ray; the MPC oracle about an hour)::

    nice python scripts/refresh_leaderboard.py --ray --no-oracles        # every controller
    nice python scripts/refresh_leaderboard.py --ray --agents slotted    # one entry
    nice python scripts/refresh_leaderboard.py --ray --oracles-only      # the MPC oracle (long)
    python scripts/refresh_leaderboard.py --render-only
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def plan(agents: list[str] | None, oracles: bool, controllers: bool) -> list[tuple[str, str, tuple[str, ...]]]:
    """(agent, entry name, layouts) of every entry to evaluate, in registry order."""
    from gridhvac_env.agents.registry import BUILTIN_AGENTS, is_oracle
    from gridhvac_env.leaderboard.suite import SUITE

    names = list(BUILTIN_AGENTS) if agents is None else list(dict.fromkeys(agents))
    unknown = [a for a in names if a not in BUILTIN_AGENTS]
    if unknown:
        raise ValueError(f"not built-in agents: {unknown}; built-in: {', '.join(BUILTIN_AGENTS)}")
    out = []
    for agent in names:
        if is_oracle(agent):
            if oracles:
                out.append((agent, f"{agent}-oracle", ("paper",)))
        elif controllers:
            out.append((agent, agent, tuple(SUITE)))
    return out


def main(argv: list[str] | None = None) -> int:
    from gridhvac_env.leaderboard.render import entries_dir, render

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agents", nargs="+", default=None, help="built-in agents (default: all)")
    ap.add_argument("--no-oracles", action="store_true", help="skip the built-in oracles (MPC)")
    ap.add_argument("--oracles-only", action="store_true", help="only the built-in oracles")
    ap.add_argument("--skip-existing", action="store_true", help="keep entries that already pass the static checks")
    ap.add_argument("--verify", action="store_true", help="re-run each new entry with verify")
    ap.add_argument("--render-only", action="store_true", help="only rewrite leaderboard/README.md")
    ap.add_argument("--entries", type=Path, default=None, help="entries folder (default: the shipped one)")
    ap.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                    help="run the cells on Ray (bare: a local cluster)")
    ap.add_argument("--ray-cpus", type=int, default=None, help="CPUs of the local Ray cluster")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    args = ap.parse_args(argv)

    folder = args.entries or entries_dir()
    if not args.render_only:
        from gridhvac_env.evaluation import CellRunner
        from gridhvac_env.leaderboard.evaluate import evaluate_to_file
        from gridhvac_env.leaderboard.verify import load_entry, static_check, verify_entry

        if args.no_oracles and args.oracles_only:
            raise SystemExit("refresh_leaderboard: --no-oracles and --oracles-only exclude each other")
        todo = plan(args.agents, oracles=not args.no_oracles, controllers=not args.oracles_only)
        runner = CellRunner(ray=args.ray, ray_cpus=args.ray_cpus, progress=not args.quiet).check()
        reference_runs: dict = {}        # each reference cell runs once for all the entries
        for agent, name, layouts in todo:
            path = folder / f"{name}.json"
            if args.skip_existing and path.is_file():
                try:
                    if not static_check(load_entry(path)):
                        print(f"kept {path} (passes the static checks)", flush=True)
                        continue
                except ValueError:
                    pass
            t0 = time.perf_counter()
            entry = evaluate_to_file(agent, path, name=name, layouts=layouts, overwrite=True,
                                     progress=not args.quiet, runner=runner, reference_runs=reference_runs)
            print(f"wrote {path}: track {entry['track']}, ranking score {entry['score']['ranking']:+.2f}, "
                  f"{len(entry['results'])} cells, {time.perf_counter() - t0:.0f} s here "
                  f"(episodes {entry['wall_time_s']:.0f} s)", flush=True)
            if args.verify:
                report = verify_entry(path, progress=not args.quiet, runner=runner)
                print(("OK " if report.ok else "REJECTED ") + f"{path}: " +
                      (f"{report.cells_checked} cells re-run" if report.ok else "; ".join(report.problems[:3])),
                      flush=True)
                if not report.ok:
                    return 1
    readme = render(folder=folder) if args.entries is None else render(out=folder / "README.md", folder=folder)
    print(f"wrote {readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
