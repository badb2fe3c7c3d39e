"""``motiond calibrate CONFIG``: per joint the zero (offset), direction and range, moved by hand
with torque off, written to the rig's calibration file (atomically, the previous kept as
``.prev``) — and with ``--write-servo`` to the servo's Homing Offset.

Each step is a prompt ("move the shoulder to its zero pose, then press Enter"); Present Position
is sampled while the person moves the joint (:mod:`motiond.daemon.calibrate_flow`). The answers
are lines on standard input, so a script (or a test) runs it without a terminal: one line per
step, ``y`` to a question (or ``--yes``), ``--json`` for the result. ``--joint NAME`` calibrates
some joints and keeps the file's others. ``--guided`` finds the ranges with torque on under a
low cap instead (:func:`~motiond.daemon.calibrate_flow.guided_range`). Exit 0: written; 1:
aborted (nothing written); 2: a config or file it cannot use; 3: a bus or servo it could not
work with.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Callable, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import IO

from motiond import drivers
from motiond.controllers.config_source import ConfigError
from motiond.daemon.calibrate_flow import CalibrationAborted, Operator, calibrate_by_hand
from motiond.daemon.calibration_file import (
    CalibratedJoint,
    Calibration,
    dump_calibration,
    read_calibration,
    write_atomically,
)
from motiond.daemon.rig_calibration import calibration_path
from motiond.daemon.rig_config import RigConfig

__all__ = [
    "EXIT_ABORTED",
    "EXIT_BAD_CONFIG",
    "EXIT_BUS",
    "EXIT_WRITTEN",
    "StreamOperator",
    "calibrate_rig",
    "main",
    "register",
]

EXIT_WRITTEN, EXIT_ABORTED, EXIT_BAD_CONFIG, EXIT_BUS = 0, 1, 2, 3
SAMPLE_PERIOD = 0.02  # [s] between Present Position reads while the person moves a joint

MakeBus = Callable[[str], drivers.ServoBus]


class StreamOperator:
    """The person at a terminal, or a script: prompts to ``out``, answers are lines of ``inp``
    (Enter: done; ``y``/``yes``: agreed). End of input aborts."""

    def __init__(self, inp: IO[str], out: IO[str], *, yes: bool = False) -> None:
        self.inp, self.out, self.yes = inp, out, yes

    def say(self, text: str) -> None:
        print(text, file=self.out, flush=True)

    def _line(self, what: str) -> str:
        line = self.inp.readline()
        if not line:
            raise CalibrationAborted(f"no answer on standard input to {what!r}")
        return line.strip()

    def confirm(self, question: str) -> bool:
        if self.yes:
            self.say(f"{question} yes (--yes)")
            return True
        print(f"{question} [y/N] ", end="", file=self.out, flush=True)
        return self._line(question).lower() in ("y", "yes")

    def wait(self, prompt: str, sample: Callable[[], None]) -> None:
        print(f"{prompt} ", end="", file=self.out, flush=True)
        answered = threading.Event()
        got: list[str | BaseException] = []

        def read() -> None:
            try:
                got.append(self._line(prompt))
            except BaseException as exc:  # handed to the sampling thread
                got.append(exc)
            answered.set()

        threading.Thread(target=read, name="calibrate-stdin", daemon=True).start()
        while not answered.wait(SAMPLE_PERIOD):
            sample()
        sample()
        print(file=self.out, flush=True)
        if isinstance(got[0], BaseException):
            raise got[0]


def _existing(path: Path, rig: RigConfig) -> Calibration | None:
    """The rig's present calibration, if there is a readable one for this rig."""
    if not path.exists():
        return None
    try:
        cal = read_calibration(path)
    except ConfigError:
        return None
    return cal if cal.rig == rig.name else None


def calibrate_rig(
    rig: RigConfig,
    make_bus: MakeBus,
    operator: Operator,
    *,
    joints: Sequence[str] = (),
    write_servo: bool = False,
    yes: bool = False,
    path: Path | None = None,
    now: Callable[[], datetime] = lambda: datetime.now(timezone.utc),
    guided: Callable[[float], None] | None = None,
) -> tuple[Calibration, Path, Path | None]:
    """Calibrate ``joints`` (default: every driven joint) and write the rig's file.

    ``guided``: find the ranges with torque on under a low cap, sleeping with it [s] between
    steps (:func:`~motiond.daemon.calibrate_flow.guided_range`); None: by hand.

    Returns:
        The calibration written, where, and where the previous version was kept (or None).

    Raises:
        CalibrationAborted: declined or not a calibration (nothing written).
        DriverError: a bus or servo failed (nothing written).
        OSError: the file could not be written (the previous one is intact).
    """
    names = list(joints) or [j.name for j in rig.actuated()]
    for name in names:
        if name not in rig.joints or rig.joints[name].servo is None:
            driven = ", ".join(j.name for j in rig.actuated())
            raise CalibrationAborted(f"no driven joint {name!r} in {rig.file}; they are {driven}")
    where = path or calibration_path(rig)
    before = _existing(where, rig)
    measured: dict[str, CalibratedJoint] = {}
    buses: dict[str, drivers.ServoBus] = {}
    try:
        for name in names:
            servo = rig.servos[rig.joints[name].servo or ""]
            if servo.bus not in buses:
                bus = make_bus(servo.bus)
                bus.open()
                buses[servo.bus] = bus
            recorded = (
                before.joints[name].homing_offset if before and name in before.joints else None
            )
            operator.say(f"— {name} —")
            measured[name] = calibrate_by_hand(
                rig, name, buses[servo.bus], operator,
                write_servo=write_servo, recorded_homing_offset=recorded, yes=yes,
                guided=guided,
            )  # fmt: skip
    finally:
        for bus in buses.values():
            bus.close(torque_off=True)
    kept: dict[str, CalibratedJoint] = dict(before.joints) if before is not None else {}
    kept.update(measured)
    order = [j.name for j in rig.actuated() if j.name in kept]
    stamp = now().astimezone(timezone.utc).isoformat(timespec="seconds")
    method = "hand" if guided is None else "guided"
    cal = Calibration(rig.name, stamp, method, {n: kept[n] for n in order}, str(where))
    previous = write_atomically(where, dump_calibration(cal))
    return cal, where, previous


def _report(cal: Calibration, where: Path, previous: Path | None) -> dict[str, object]:
    return {
        "file": str(where),
        "previous": str(previous) if previous is not None else None,
        "rig": cal.rig,
        "written": cal.written,
        "joints": {
            n: {
                "offset": j.offset,
                "direction": j.direction,
                "gear_ratio": j.gear_ratio,
                "range": [j.lower, j.upper],
                "homing_offset": j.homing_offset,
                "servo": {"bus": j.servo.bus, "id": j.servo.id, "model": j.servo.model},
            }
            for n, j in cal.joints.items()
        },
    }


def _run(args: argparse.Namespace) -> int:
    from motiond.daemon.driver_bus import driver_bus_config
    from motiond.daemon.rig_loader import load_rig_file
    from motiond.daemon.rigs import ConfigNotFound, resolve_config
    from motiond.daemon.serial_lock import open_locked

    try:
        rig = load_rig_file(resolve_config(args.config))
    except (ConfigError, ConfigNotFound) as exc:
        print(f"motiond calibrate: {exc}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    simulated = [n for n, b in rig.buses.items() if b.backend == "sim"]
    if simulated:
        print(
            f"motiond calibrate: {rig.file}: bus {', '.join(simulated)} is simulated (backend: "
            "sim) and has no servos to calibrate; run `motiond sim CONFIG --link-dir DIR` and "
            "set the bus's port: to DIR/<bus>, its backend to the servos' family",
            file=sys.stderr,
        )
        return EXIT_BAD_CONFIG

    def make_bus(name: str) -> drivers.ServoBus:
        return drivers.ServoBus(driver_bus_config(rig, name), serial_factory=open_locked)

    out = sys.stderr if args.json else sys.stdout
    operator = StreamOperator(sys.stdin, out, yes=args.yes)
    try:
        cal, where, previous = calibrate_rig(
            rig, make_bus, operator, joints=args.joint or (), write_servo=args.write_servo,
            yes=args.yes, guided=time.sleep if args.guided else None,
        )  # fmt: skip
    except CalibrationAborted as exc:
        print(f"motiond calibrate: {exc}; nothing written", file=sys.stderr)
        return EXIT_ABORTED
    except drivers.DriverError as exc:
        print(f"motiond calibrate: {exc}; nothing written", file=sys.stderr)
        return EXIT_BUS
    except OSError as exc:
        print(
            f"motiond calibrate: cannot write the calibration file: {exc}; the previous one, "
            "if any, is intact",
            file=sys.stderr,
        )
        return EXIT_BUS
    report = _report(cal, where, previous)
    if args.json:
        print(json.dumps(report, indent=2))
        return EXIT_WRITTEN
    for name in cal.joints:
        j = cal.joints[name]
        print(
            f"{name}: offset {j.offset:+.4f} rad ({_deg(j.offset)}), direction {j.direction:+d}, "
            f"range [{j.lower:+.4f}, {j.upper:+.4f}] ({_deg(j.lower)} .. {_deg(j.upper)})"
            + (f", Homing Offset {j.homing_offset}" if j.homing_offset is not None else "")
        )
    kept = f" (the previous one kept as {previous})" if previous is not None else ""
    print(f"calibration written to {where}{kept}; `motiond --config {args.config}` uses it")
    return EXIT_WRITTEN


def _deg(value: float) -> str:
    return f"{value * 57.29577951308232:+.1f}°"


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``calibrate`` to the ``motiond`` command line."""
    p = sub.add_parser(
        "calibrate",
        help="measure each joint's zero, direction and range by hand; write the calibration",
        description=(
            "Per joint, with its servo's torque off: move it to its zero pose, then a little in "
            "its positive direction, then through its whole range (Enter after each; Present "
            "Position is sampled meanwhile). Written atomically to the rig's calibration file "
            "(calibration: in the config, else $XDG_STATE_HOME/motiond/<rig>.calibration.yaml), "
            "the previous kept as .prev. Answers are lines on standard input: scriptable. Exit "
            "0 written, 1 aborted, 2 bad config, 3 bus or servo failed."
        ),
    )
    p.add_argument("config", help="rig YAML path or bundled rig name (the daemon's --config)")
    p.add_argument(
        "--joint", action="append", help="calibrate this joint (repeat; default: all driven)"
    )
    p.add_argument(
        "--write-servo",
        action="store_true",
        help="also set each servo's Homing Offset so it reads its centre at the joint's zero "
        "(Dynamixel X, Feetech STS; recorded in the file)",
    )
    p.add_argument(
        "--guided",
        action="store_true",
        help="find each range with torque on: small steps under 30%% torque until the servo "
        "stalls at each end (zero and direction still by hand)",
    )
    p.add_argument(
        "--yes",
        action="store_true",
        help="agree to putting another tool's Homing Offset / direction back to the factory's",
    )
    p.add_argument(
        "--json", action="store_true", help="print the result as JSON (prompts to stderr)"
    )
    p.set_defaults(handler=_run)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m motiond.daemon.commands.calibrate CONFIG``: ``motiond calibrate CONFIG``."""
    parser = argparse.ArgumentParser(prog="motiond")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["calibrate", *(sys.argv[1:] if argv is None else argv)])
    code: int = args.handler(args)
    return code


if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess in the tests
    sys.exit(main())
