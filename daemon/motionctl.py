"""The ``motionctl`` command: the client of a running motiond."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib import metadata

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``motionctl`` (sub-commands register here)."""
    try:
        version = metadata.version("motiond")
    except metadata.PackageNotFoundError:  # pragma: no cover
        version = "unknown"
    parser = argparse.ArgumentParser(prog="motionctl", description="Talk to a running motiond.")
    parser.add_argument("--version", action="version", version=f"motionctl {version}")
    parser.add_subparsers(dest="command", metavar="COMMAND")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``motionctl`` with ``argv``; return the exit code."""
    parser = build_parser()
    parser.parse_args(argv)
    parser.print_help()
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
