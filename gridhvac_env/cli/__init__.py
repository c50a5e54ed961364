"""The `gridhvac` command line.

Each area of the project owns one module here that exposes ``register(subparsers)``;
this file only assembles them. Run ``gridhvac --help`` or ``gridhvac CMD --help``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from gridhvac_env._version import __version__

# Modules that add subcommands, in the order they appear in --help.
_COMMAND_MODULES: tuple[str, ...] = (
    "gridhvac_env.cli.simulate_cmd",   # gridhvac simulate
    "gridhvac_env.cli.feeder_cmd",     # gridhvac feeder validate|day
    "gridhvac_env.cli.homes_cmd",      # gridhvac homes day
    "gridhvac_env.cli.dpc_cmd",        # gridhvac dpc data|report
    "gridhvac_env.cli.train_cmd",      # gridhvac train dpc|ppo
    "gridhvac_env.cli.compare_cmd",    # gridhvac compare
    "gridhvac_env.cli.leaderboard_cmd",  # gridhvac leaderboard evaluate|verify|render
    "gridhvac_env.cli.bench_cmd",      # gridhvac bench feeder|homes|env|dpc
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="gridhvac",
        description=(
            "GridHVAC: grid-interactive residential HVAC control on the IEEE 34-bus feeder "
            "(OpenDSS). Simulate a day, validate the feeder, train and compare controllers, "
            "and verify leaderboard entries."
        ),
    )
    parser.add_argument("--version", action="version", version=f"gridhvac {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # that area is not built yet
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `gridhvac` console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        if args.command is None:
            # No arguments: run the main job on its defaults.
            args = parser.parse_args(["simulate"]) if "simulate" in _subcommands(parser) else None
            if args is None:
                parser.print_help()
                return 0
        else:
            parser.parse_args([args.command, "--help"])
            return 0
    result = args.func(args)
    return int(result or 0)


def _subcommands(parser: argparse.ArgumentParser) -> list[str]:
    for action in parser._actions:  # noqa: SLF001 - argparse has no public accessor
        if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
            return list(action.choices)
    return []


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
