"""``motiond rigs`` and ``motiond where``: the bundled rig configs."""

from __future__ import annotations

import argparse
import sys

from motiond.daemon.rigs import ConfigNotFound, bundled_configs, resolve_config

__all__ = ["register"]


def _rigs(args: argparse.Namespace) -> int:
    for name, path in bundled_configs().items():
        print(f"{name}\t{path}")
    return 0


def _where(args: argparse.Namespace) -> int:
    try:
        print(resolve_config(args.config))
    except ConfigNotFound as exc:
        print(f"motiond: {exc}", file=sys.stderr)
        return 2
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``rigs`` and ``where`` to the ``motiond`` command line."""
    sub.add_parser("rigs", help="list the bundled rig configs").set_defaults(handler=_rigs)
    where = sub.add_parser("where", help="print the file a config name or path resolves to")
    where.add_argument("config", help="path to a rig YAML, or the name of a bundled rig")
    where.set_defaults(handler=_where)
