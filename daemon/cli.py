"""The ``motiond`` command: the daemon and its offline tools."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib import metadata

from motiond.daemon.rigs import ConfigNotFound, bundled_configs, resolve_config

__all__ = ["build_parser", "main"]


def _version() -> str:
    try:
        return metadata.version("motiond")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from an uninstalled tree
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``motiond`` (sub-commands register here)."""
    parser = argparse.ArgumentParser(
        prog="motiond",
        description="Real-time motion control for Dynamixel and Feetech servo rigs.",
    )
    parser.add_argument("--version", action="version", version=f"motiond {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.add_parser("rigs", help="list the bundled rig configs")
    where = sub.add_parser("where", help="print the file a config name or path resolves to")
    where.add_argument("config", help="path to a rig YAML, or the name of a bundled rig")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``motiond`` with ``argv`` (default: the process arguments); return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "rigs":
        for name, path in bundled_configs().items():
            print(f"{name}\t{path}")
        return 0
    if args.command == "where":
        try:
            print(resolve_config(args.config))
        except ConfigNotFound as exc:
            print(f"motiond: {exc}", file=sys.stderr)
            return 2
        return 0
    parser.print_help()
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
