"""The `gridhvac` command line.

Each area of the project owns one module here that exposes ``register(subparsers)``;
this file only assembles them and turns user errors into one line. Run ``gridhvac --help``
or ``gridhvac CMD --help``.

User errors (contract of every command module): a command raises ``ValueError`` (or a
subclass) with a message naming the cause, or ``FileNotFoundError`` / ``FileExistsError``;
:func:`main` prints it as the single line ``gridhvac: error: MESSAGE`` on stderr and returns
2, without a traceback. ``--debug`` (anywhere on the line) or ``GRIDHVAC_DEBUG=1`` lets the
exception propagate with its traceback. Argument errors found by argparse get the same
one-line form. A feature whose optional extra is not installed (torch for training and the
batched feeder, ray, ochre, ...) is one line naming the extra (:mod:`gridhvac_env.extras`). Anything else (a bug, an OpenDSS failure) keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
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
    "gridhvac_env.cli.leaderboard_cmd",  # gridhvac leaderboard evaluate|verify|render|schema
    "gridhvac_env.cli.bench_cmd",      # gridhvac bench feeder|homes|env|dpc
    "gridhvac_env.cli.agents_cmd",     # gridhvac agents
    "gridhvac_env.cli.helics_cmd",     # gridhvac helics run
)

USER_ERRORS: tuple[type[BaseException], ...] = (
    ValueError, FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError,
    PermissionError,
)
"""Exceptions :func:`main` reports as one line with exit code 2 (see module docstring)."""

EXIT_USER_ERROR = 2
DEBUG_FLAG = "--debug"
DEBUG_ENV = "GRIDHVAC_DEBUG"


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line, ``gridhvac: error: ...``, exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        command = self.prog.removeprefix("gridhvac").strip()    # "simulate", "leaderboard verify", ...
        where = f"{command}: " if command else ""
        self.exit(EXIT_USER_ERROR, f"gridhvac: error: {where}{_one_line(message)} "
                                   f"(see '{self.prog} --help')\n")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds ``(default: X)`` to an option's help only where the help does not already say
    its default and the default is a value worth showing (not None, False or empty)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if ("default" in text.lower() or default is None or default is False
                or default == argparse.SUPPRESS or default == [] or default == ()):
            return text
        return super()._get_help_string(action)


def _one_line(text: str) -> str:
    return "; ".join(part.strip() for part in str(text).splitlines() if part.strip())


def _error_message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.strerror}: {exc.filename}"
    return _one_line(str(exc)) or type(exc).__name__


def _walk(parser: argparse.ArgumentParser):
    yield parser
    for action in parser._actions:  # noqa: SLF001 - argparse has no public accessor
        if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
            for child in action.choices.values():
                yield from _walk(child)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every available subcommand."""
    parser = _Parser(
        prog="gridhvac",
        description=(
            "GridHVAC: grid-interactive residential HVAC control on the IEEE 34-bus feeder "
            "(OpenDSS). Simulate a day, validate the feeder, train and compare controllers, "
            "and verify leaderboard entries. With no command: `gridhvac simulate` on its "
            "defaults."
        ),
        epilog=(f"Errors are one line on stderr with exit code 2; add {DEBUG_FLAG} anywhere "
                f"(or set {DEBUG_ENV}=1) to see the traceback."),
    )
    parser.add_argument("--version", action="version", version=f"gridhvac {__version__}")
    parser.add_argument(DEBUG_FLAG, action="store_true",
                        help="show the Python traceback of an error instead of one line")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # that area is not built yet
                continue
            raise
        module.register(sub)
    for p in _walk(parser):  # one rule for "(default: ...)" in every command's --help
        if p.formatter_class is argparse.ArgumentDefaultsHelpFormatter:
            p.formatter_class = HelpFormatter
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `gridhvac` console script; returns the process exit code."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    debug = DEBUG_FLAG in args_in or os.environ.get(DEBUG_ENV, "") not in ("", "0")
    args_in = [a for a in args_in if a != DEBUG_FLAG]
    parser = build_parser()
    try:  # argparse exits on bad arguments (code 2): return the code; --help exits as usual
        args = parser.parse_args(args_in)
        if not getattr(args, "func", None):
            if args.command is None:
                # No arguments: run the main job on its defaults.
                if "simulate" not in _subcommands(parser):
                    parser.print_help()
                    return 0
                args = parser.parse_args(["simulate"])
            else:
                parser.parse_args([args.command, "--help"])
                return 0
    except SystemExit as exc:
        if exc.code in (0, None):  # --help, --version
            raise
        return exc.code if isinstance(exc.code, int) else EXIT_USER_ERROR
    try:
        result = args.func(args)
    except USER_ERRORS as exc:
        if debug:
            raise
        print(f"gridhvac: error: {_error_message(exc)}", file=sys.stderr)
        return EXIT_USER_ERROR
    except ModuleNotFoundError as exc:
        from gridhvac_env.extras import EXTRA_OF_MODULE, missing_extra_message

        top = (exc.name or "").split(".")[0]
        if debug or top not in EXTRA_OF_MODULE:
            raise
        message = str(exc) if "extra" in str(exc) else missing_extra_message(top, f"gridhvac {args.command}")
        print(f"gridhvac: error: {_one_line(message)}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        if debug:
            raise
        print("gridhvac: interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


def _subcommands(parser: argparse.ArgumentParser) -> list[str]:
    for action in parser._actions:  # noqa: SLF001 - argparse has no public accessor
        if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
            return list(action.choices)
    return []


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
