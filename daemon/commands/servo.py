"""``motiond servo CONFIG read|write|table|reboot JOINT|ID [ITEM [VALUE]]``: a servo inspector
(Dynamixel Wizard on the command line), through the drivers and the vendor SDKs.

* ``table JOINT``: the servo model's control table — name, address, size, EEPROM or RAM,
  access, unit and raw range (:mod:`motiond.drivers.inspector`); needs no bus.
* ``read JOINT [ITEM]``: one item (or every item) read from the servo, raw and in SI.
* ``write JOINT ITEM VALUE``: VALUE raw (``512``, ``0x200``) or with a unit (``30deg``,
  ``1.2A``, ``100ms``); refused for an unknown item (the nearest names given), a read-only item,
  a value out of range, and an EEPROM item while the servo's torque is on (turn it off first:
  ``write JOINT torque_enable 0``); Feetech's Lock is opened around an EEPROM write. Read back.
* ``reboot JOINT``: the Reboot instruction (torque comes back off).

JOINT is a joint's name or a servo ID (``--bus`` when IDs repeat across buses). ``--json``
prints the result as JSON. It refuses to run while a daemon answers on the rig's API socket
(the daemon owns the bus) and locks the port like the daemon. Exit 0: done; 1: refused (what
and why); 2: a config it cannot use; 3: the bus or servo failed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from motiond import drivers
from motiond.controllers.config_source import ConfigError
from motiond.daemon.rig_config import RigConfig
from motiond.drivers.calibration import write_eeprom
from motiond.drivers.inspector import ItemInfo, find_item, item_table, raw_from_text
from motiond.drivers.names import TORQUE_ENABLE
from motiond.drivers.startup import RegisterWrite

__all__ = ["EXIT_BAD_CONFIG", "EXIT_BUS", "EXIT_OK", "EXIT_REFUSED", "main", "register"]

EXIT_OK, EXIT_REFUSED, EXIT_BAD_CONFIG, EXIT_BUS = 0, 1, 2, 3


class Refused(Exception):
    """What the inspector will not do, and why."""


def _target(rig: RigConfig, text: str, bus: str | None) -> tuple[str, int, str]:
    """(bus, servo ID, joint) for a joint name or a servo ID."""
    if text in rig.joints:
        j = rig.joints[text]
        if j.servo is None:
            raise Refused(f"joint {text} is virtual: no servo drives it")
        s = rig.servos[j.servo]
        return s.bus, s.id, text
    if not text.isdigit():
        names = ", ".join(j.name for j in rig.actuated())
        raise Refused(f"no joint {text!r} in {rig.file} (joints: {names}; or give a servo ID)")
    sid = int(text)
    found = [
        (s.bus, s.id, j.name)
        for j in rig.actuated()
        for s in (rig.servos[j.servo or ""],)
        if s.id == sid and (bus is None or s.bus == bus)
    ]
    if not found:
        raise Refused(f"no servo with ID {sid} in {rig.file}" + (f" on bus {bus}" if bus else ""))
    if len(found) > 1:
        raise Refused(f"servo ID {sid} is on buses {', '.join(f[0] for f in found)}: add --bus")
    return found[0]


def _row(info: ItemInfo, raw: int | None = None) -> dict[str, object]:
    row: dict[str, object] = {
        "item": info.name,
        "address": info.address,
        "size": info.size,
        "area": "EEPROM" if info.eeprom else "RAM",
        "access": "RW" if info.writable else "R",
        "unit": info.unit or None,
        "per_raw": info.per_raw,
        "range": [info.low, info.high],
    }
    if raw is not None:
        row["raw"] = raw
        row["value"] = info.si(raw)
    return row


def _line(row: dict[str, object]) -> str:
    unit = row["unit"] or ""
    text = (
        f"{row['item']:<28} {row['address']:>4} {row['size']:>2}  {row['area']:<6} "
        f"{row['access']:<2}  {str(row['range'][0]) + '..' + str(row['range'][1]):<24}"  # type: ignore[index]
    )
    if "raw" in row:
        value = row["value"]
        text += f" = {row['raw']}" + (f" ({value:.6g} {unit})" if value is not None else "")
    elif unit:
        text += f" [{unit}, {row['per_raw']:.6g} per raw]"
    return text


def _model(rig: RigConfig, bus: str, sid: int) -> drivers.ModelSpec:
    from motiond.daemon.driver_bus import driver_bus_config

    cfg = driver_bus_config(rig, bus)
    servo = next(s for s in cfg.servos if s.servo_id == sid)
    model = drivers.model_by_name(servo.model)
    if model is None:
        raise Refused(f"the drivers do not know model {servo.model!r}")
    return model


def inspect(rig: RigConfig, args: argparse.Namespace, make_bus: object) -> list[dict[str, object]]:
    """Do what ``args`` ask on ``rig``'s servo; the rows to print.

    Raises:
        Refused: what will not be done and why.
        DriverError: the bus or servo failed.
    """
    bus_name, sid, joint = _target(rig, args.target, args.bus)
    model = _model(rig, bus_name, sid)
    if args.action == "table":
        return [_row(i) for i in item_table(model)]
    assert callable(make_bus)
    bus: drivers.ServoBus = make_bus(bus_name)
    bus.open()
    try:
        bus.ping(sid)
        if args.action == "reboot":
            bus.reboot(sid)
            return [{"rebooted": sid, "joint": joint, "bus": bus_name}]
        if args.action == "read":
            infos = [find_item(model, args.item)] if args.item else item_table(model)
            return [_row(i, bus.read_register(sid, i.name)) for i in infos]
        if args.item is None or args.value is None:
            raise Refused(
                "write needs an ITEM and a VALUE (e.g. write shoulder goal_position 30deg)"
            )
        info = find_item(model, args.item)
        if not info.writable:
            raise Refused(f"{info.name} is read-only")
        raw = raw_from_text(info, args.value)
        if info.eeprom:
            if bus.read_register(sid, TORQUE_ENABLE):
                raise Refused(
                    f"{info.name} is in EEPROM and servo ID {sid} ({joint}) has torque on: "
                    f"EEPROM is written with torque off — `motiond servo {args.config} write "
                    f"{args.target} torque_enable 0` first (the joint goes limp)"
                )
            write_eeprom(bus, sid, [RegisterWrite(info.name, raw, "motiond servo write")])
        else:
            bus.write_register(sid, info.name, raw)
        return [_row(info, bus.read_register(sid, info.name))]
    finally:
        bus.close(torque_off=False)


def _run(args: argparse.Namespace) -> int:
    from motiond.daemon.api import default_socket_path
    from motiond.daemon.commands.torque_off import daemon_answering
    from motiond.daemon.driver_bus import driver_bus_config
    from motiond.daemon.rig_loader import load_rig_file
    from motiond.daemon.rigs import ConfigNotFound, resolve_config
    from motiond.daemon.serial_lock import open_locked

    try:
        rig = load_rig_file(resolve_config(args.config))
    except (ConfigError, ConfigNotFound) as exc:
        print(f"motiond servo: {exc}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    if args.action != "table":
        sim = [n for n, b in rig.buses.items() if b.backend == "sim"]
        api = Path(rig.api.socket) if rig.api.socket else default_socket_path(rig.name)
        if sim:
            print(f"motiond servo: bus {', '.join(sim)} is simulated (backend: sim): point its "
                  "port: at a `motiond sim` pty to inspect simulated servos",
                  file=sys.stderr)  # fmt: skip
            return EXIT_BAD_CONFIG
        if daemon_answering(api):
            print(f"motiond servo: a motiond answers on {api}: it owns the bus; stop it first "
                  f"(`motionctl --socket {api} stop`)", file=sys.stderr)  # fmt: skip
            return EXIT_REFUSED

    def make_bus(name: str) -> drivers.ServoBus:
        return drivers.ServoBus(driver_bus_config(rig, name), serial_factory=open_locked)

    try:
        rows = inspect(rig, args, make_bus)
    except Refused as exc:
        print(f"motiond servo: refused: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    except (drivers.UnknownRegister, drivers.ConfigurationError) as exc:
        print(f"motiond servo: refused: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    except drivers.DriverError as exc:
        print(f"motiond servo: {exc}", file=sys.stderr)
        return EXIT_BUS
    if args.json:
        print(json.dumps(rows if len(rows) != 1 or args.action == "table" else rows[0], indent=2))
    elif args.action == "reboot":
        print(f"servo ID {rows[0]['rebooted']} ({rows[0]['joint']}) rebooted: torque is off")
    else:
        for row in rows:
            print(_line(row))
    return EXIT_OK


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``servo`` to the ``motiond`` command line."""
    p = sub.add_parser(
        "servo",
        help="inspect a servo: read, write, list its control table, reboot",
        description=(
            "read|write|table|reboot JOINT|ID [ITEM [VALUE]]: the control table's names, units "
            "and ranges; VALUE raw or with a unit (30deg, 1.2A, 100ms). Refuses EEPROM writes "
            "with torque on, values out of range, unknown items (the nearest names given). "
            "Exit 0 done, 1 refused, 2 bad config, 3 bus failed."
        ),
    )
    p.add_argument("config", help="rig YAML path or bundled rig name")
    p.add_argument("action", choices=("read", "write", "table", "reboot"))
    p.add_argument("target", metavar="JOINT|ID", help="a joint's name or a servo ID")
    p.add_argument("item", nargs="?", help="control-table item (any spelling: goal_position)")
    p.add_argument("value", nargs="?", help="write: the value, raw or with a unit")
    p.add_argument("--bus", help="the bus, when a servo ID is on several")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(handler=_run)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m motiond.daemon.commands.servo CONFIG ACTION JOINT``: ``motiond servo``."""
    parser = argparse.ArgumentParser(prog="motiond")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["servo", *(sys.argv[1:] if argv is None else argv)])
    code: int = args.handler(args)
    return code


if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess in the tests
    sys.exit(main())
