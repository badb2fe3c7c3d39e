"""``motiond calibration show|export|import CONFIG [FILE]``: the rig's calibration file.

* ``show``: where the file is, when it was written and how old it is, each joint's offset,
  direction, range, Homing Offset and servo (``--json``); exit 1 when the rig has none.
* ``export [FILE]``: the file's contents (validated) to FILE, or to standard output.
* ``import FILE``: FILE validated — its YAML and keys (at their line), that it is this rig's,
  that each joint's servo (bus, ID, model) and gear ratio are the config's, that each range
  holds the joint's home and park pose — and written over the rig's file atomically (the
  previous version kept as ``.prev``).

Exit 0: done; 1: no calibration to show or export; 2: a config or file it refuses.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from motiond.controllers.config_source import ConfigError
from motiond.daemon.calibration_file import (
    Calibration,
    dump_calibration,
    parse_calibration,
    previous_path,
    read_calibration,
    write_atomically,
)
from motiond.daemon.config_file import read_config_file
from motiond.daemon.rig_calibration import calibration_path, with_calibration
from motiond.daemon.rig_config import RigConfig

__all__ = ["EXIT_BAD", "EXIT_NONE", "EXIT_OK", "describe", "main", "register"]

EXIT_OK, EXIT_NONE, EXIT_BAD = 0, 1, 2


def _age(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.0f} days"


def describe(rig: RigConfig, cal: Calibration, path: Path, now: float) -> dict[str, object]:
    """What ``show --json`` prints."""
    stat = path.stat()
    prev = previous_path(path)
    return {
        "rig": rig.name,
        "file": str(path),
        "named_in_config": rig.calibration is not None,
        "written": cal.written,
        "method": cal.method,
        "age_s": max(0.0, now - stat.st_mtime),
        "previous": str(prev) if prev.exists() else None,
        "joints": {
            n: {
                "offset": j.offset,
                "direction": j.direction,
                "gear_ratio": j.gear_ratio,
                "range": [j.lower, j.upper],
                "homing_offset": j.homing_offset,
                "servo": {
                    "bus": j.servo.bus,
                    "id": j.servo.id,
                    "model": j.servo.model,
                    "port": j.servo.port,
                    "by_id": j.servo.by_id,
                },
            }
            for n, j in cal.joints.items()
        },
        "uncalibrated": [j.name for j in rig.actuated() if j.name not in cal.joints],
    }


def _show(rig: RigConfig, cal: Calibration, path: Path, as_json: bool) -> None:
    info = describe(rig, cal, path, time.time())
    if as_json:
        print(json.dumps(info, indent=2))
        return
    named = "named by the config" if rig.calibration is not None else "the rig's default path"
    print(f"calibration of {rig.name}: {path} ({named})")
    print(
        f"written {cal.written} by {cal.method}, {_age(float(info['age_s']))} ago"  # type: ignore[arg-type]
        + (f"; previous version: {info['previous']}" if info["previous"] else "")
    )
    for n, j in cal.joints.items():
        homing = f", Homing Offset {j.homing_offset}" if j.homing_offset is not None else ""
        print(
            f"  {n}: offset {math.degrees(j.offset):+.2f}°, direction {j.direction:+d}, range "
            f"{math.degrees(j.lower):+.1f}° .. {math.degrees(j.upper):+.1f}°{homing} — servo ID "
            f"{j.servo.id} ({j.servo.model}) on bus {j.servo.bus}, {j.servo.by_id or j.servo.port}"
        )
    missing = info["uncalibrated"]
    if missing:
        print(f"  not calibrated (the config's values): {', '.join(missing)}")  # type: ignore[arg-type]


def _run(args: argparse.Namespace) -> int:
    from motiond.daemon.rig_loader import load_rig_file
    from motiond.daemon.rigs import ConfigNotFound, resolve_config

    try:
        rig = load_rig_file(resolve_config(args.config))
    except (ConfigError, ConfigNotFound) as exc:
        print(f"motiond calibration: {exc}", file=sys.stderr)
        return EXIT_BAD
    path = calibration_path(rig)
    if args.action == "import":
        return _import(rig, path, args.file)
    if not path.exists():
        print(
            f"motiond calibration: rig {rig.name} has no calibration at {path}; make one with "
            f"`motiond calibrate {args.config}`",
            file=sys.stderr,
        )
        return EXIT_NONE
    try:
        cal = read_calibration(path)
    except ConfigError as exc:
        print(f"motiond calibration: {exc}", file=sys.stderr)
        return EXIT_BAD
    if args.action == "show":
        _show(rig, cal, path, args.json)
        return EXIT_OK
    text = dump_calibration(cal)
    if args.file in (None, "-"):
        sys.stdout.write(text)
    else:
        write_atomically(Path(args.file), text)
        print(f"calibration of {rig.name} exported to {args.file}", file=sys.stderr)
    return EXIT_OK


def _import(rig: RigConfig, path: Path, file: str | None) -> int:
    if file is None:
        print("motiond calibration import: give the FILE to import", file=sys.stderr)
        return EXIT_BAD
    try:
        text = sys.stdin.read() if file == "-" else read_config_file(file)
        cal = parse_calibration(text, "<stdin>" if file == "-" else file)
        with_calibration(rig, cal)  # identity, gear ratios, ranges against the config
    except ConfigError as exc:
        print(f"motiond calibration import: refused: {exc}", file=sys.stderr)
        return EXIT_BAD
    try:
        kept = write_atomically(path, dump_calibration(cal))
    except OSError as exc:
        print(
            f"motiond calibration import: cannot write {path}: {exc}; the present file, if "
            "any, is intact",
            file=sys.stderr,
        )
        return EXIT_BAD
    also = f" (the previous one kept as {kept})" if kept is not None else ""
    print(f"calibration of {rig.name} imported from {file} to {path}{also}")
    return EXIT_OK


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``calibration`` to the ``motiond`` command line."""
    p = sub.add_parser(
        "calibration",
        help="show, export or import a rig's calibration file",
        description=(
            "show: where the rig's calibration file is, its age and values; export [FILE]: "
            "its contents to FILE or stdout; import FILE: validate FILE against the config "
            "(keys, this rig, each joint's servo and gear ratio, ranges) and write it over the "
            "rig's file atomically, the previous kept as .prev. Exit 0 done, 1 no calibration, "
            "2 refused."
        ),
    )
    p.add_argument("action", choices=("show", "export", "import"))
    p.add_argument("config", help="rig YAML path or bundled rig name (the daemon's --config)")
    p.add_argument("file", nargs="?", help="export: where to (default stdout); import: from")
    p.add_argument("--json", action="store_true", help="show: as JSON")
    p.set_defaults(handler=_run)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m motiond.daemon.commands.calibration ACTION CONFIG``: ``motiond calibration``."""
    parser = argparse.ArgumentParser(prog="motiond")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["calibration", *(sys.argv[1:] if argv is None else argv)])
    code: int = args.handler(args)
    return code


if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess in the tests
    sys.exit(main())
