"""The ``motiond`` command: the daemon and its offline tools.

Sub-commands live in :mod:`motiond.daemon.commands`, one module each, discovered at start-up.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Callable, Sequence
from importlib import metadata

from motiond.daemon import commands, exit_codes
from motiond.daemon.commands.run import add_run_arguments, run_daemon

__all__ = ["build_parser", "main"]

Handler = Callable[[argparse.Namespace], int]

OFFLINE_TOOLS = frozenset({"check", "check-config", "diagram", "trace"})
"""Commands whose exit codes are those of :mod:`motiond.daemon.exit_codes`: an exception in
them is an internal error (exit 70, one line, the traceback in a file), never a traceback."""


def _version() -> str:
    try:
        return metadata.version("motiond")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from an uninstalled tree
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``motiond``, with every sub-command of :mod:`commands`."""
    parser = argparse.ArgumentParser(
        prog="motiond",
        description="Real-time motion control for Dynamixel and Feetech servo rigs.",
    )
    parser.add_argument("--version", action="version", version=f"motiond {_version()}")
    # ``motiond --config luxo.yaml [--sim]`` with no sub-command runs the daemon (``motiond run``).
    add_run_arguments(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``motiond`` with ``argv`` (default: the process arguments); return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None and getattr(args, "config", None) is not None:
        handler = run_daemon
    if handler is None:
        parser.print_help()
        return 2
    command = getattr(args, "command", None)
    if command not in OFFLINE_TOOLS:
        return handler(args)
    try:
        return handler(args)
    except BrokenPipeError:  # `motiond check … | head`: the reader has all it wanted
        exit_codes.quiet_stdout()
        return exit_codes.BROKEN_PIPE
    except Exception as exc:
        return exit_codes.report_internal_error(exc, str(command))
    except RecursionError as exc:  # pragma: no cover - a RecursionError is an Exception
        return exit_codes.report_internal_error(exc, str(command))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
