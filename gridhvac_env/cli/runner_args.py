"""The options that say how a command runs its cells: serially here, or on Ray (docs/scale.md)."""

from __future__ import annotations

import argparse

from gridhvac_env.evaluation import CellRunner


def add_runner_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--ray [ADDRESS]``, ``--ray-cpus``, ``--retries``, ``--cell-timeout`` and ``--jsonl``
    to `parser`."""
    g = parser.add_argument_group("running the cells (docs/scale.md)")
    g.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="distribute the cells over Ray: bare --ray starts a local cluster on this "
                        "machine, --ray ADDRESS joins a running one (e.g. auto, ray://head:10001); "
                        "needs the [ray] extra (pip install 'gridhvac-env[ray]'). Results are the "
                        "serial run's, bit for bit")
    g.add_argument("--ray-cpus", type=int, default=None, metavar="N",
                   help="CPUs of the local Ray cluster (default: every core)")
    g.add_argument("--retries", type=int, default=1, metavar="N",
                   help="on Ray, further attempts of a failed cell before it is reported by name and "
                        "the run fails (default: 1; a serial run stops at the first failure)")
    g.add_argument("--cell-timeout", type=float, default=None, metavar="SECONDS",
                   help="fail a cell (one episode) that runs longer than this many seconds, by name; "
                        "it then counts as any failed cell (serial: the run stops; Ray: its worker "
                        "is killed and the cell retried per --retries). Default: no limit")
    g.add_argument("--jsonl", default=None, metavar="PATH",
                   help="append the run's events (run and cell started / finished / failed, wall "
                        "time, attempt) to this JSON-lines file")


def runner_from_args(args: argparse.Namespace, progress: bool) -> CellRunner:
    """The validated :class:`CellRunner` of the options (ValueError before any output)."""
    return CellRunner(ray=args.ray, ray_cpus=args.ray_cpus, retries=args.retries, jsonl=args.jsonl,
                      progress=progress, cell_timeout_s=args.cell_timeout).check()
