"""The ``motiond`` command: the daemon and its offline tools.

Sub-commands live in :mod:`motiond.daemon.commands`, one module each, discovered at start-up.
The offline behaviour tools (:data:`FAST_COMMANDS`) build a parser with their own module only,
so ``motiond check`` imports neither the daemon's API (fastapi, uvicorn) nor the drivers.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Callable, Sequence

from motiond.daemon import commands, exit_codes

__all__ = ["build_parser", "main"]

Handler = Callable[[argparse.Namespace], int]

OFFLINE_TOOLS = frozenset({"check", "check-config", "diagram", "export", "render", "trace", "urdf"})
"""Commands whose exit codes are those of :mod:`motiond.daemon.exit_codes`: an exception in
them is an internal error (exit 70, one line, the traceback in a file), never a traceback."""


FAST_COMMANDS = {"check": "esm", "diagram": "esm", "trace": "esm"}
"""Sub-command → the one module of :mod:`commands` it needs (the others, and the daemon's run
arguments, are not imported for it: start-up in ~0.15 s instead of ~1.5 s)."""


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("motiond")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from an uninstalled tree
        return "unknown"


class _Version(argparse.Action):
    """``--version``, looked up only when asked (importlib.metadata costs ~0.1 s to import)."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: object,
        option_string: str | None = None,
    ) -> None:
        print(f"motiond {_version()}")  # on stdout, as argparse's own version action
        parser.exit()


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``motiond``, with every sub-command of :mod:`commands`.

    Args:
        only: a module of :mod:`commands` (``"esm"``): register just its sub-commands, without
            the daemon's run arguments (the fast path of :data:`FAST_COMMANDS`).
    """
    parser = argparse.ArgumentParser(
        prog="motiond",
        description="Real-time motion control for Dynamixel and Feetech servo rigs.",
    )
    parser.add_argument("--version", action=_Version, nargs=0, help="print the version and exit")
    if only is None:
        from motiond.daemon.commands.run import add_run_arguments

        # ``motiond --config luxo.yaml [--sim]`` with no sub-command runs the daemon.
        add_run_arguments(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    names = (
        [only]
        if only is not None
        else sorted(m.name for m in pkgutil.iter_modules(commands.__path__))
    )
    for name in names:
        module = importlib.import_module(f"{commands.__name__}.{name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``motiond`` with ``argv`` (default: the process arguments); return the exit code."""
    words = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(FAST_COMMANDS.get(words[0]) if words else None)
    args = parser.parse_args(words)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None and getattr(args, "config", None) is not None:
        from motiond.daemon.commands.run import run_daemon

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
