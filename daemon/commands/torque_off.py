"""``motiond torque-off CONFIG``: turn every configured servo's torque off, and say which did.

The fallback for rigs whose servos have no Bus Watchdog (Feetech STS/SCS): after SIGKILL or a
crash of the daemon they hold their last goal with torque on, indefinitely.  This command opens
each bus of the config through the normal drivers (its ``port``, ``baud``, ``protocol`` and
``timeout``), and on each bus

1. pings every configured ID and compares the model that answers with the config (a servo
   that answers as another model is not touched: its Torque Enable may be elsewhere);
2. sends one Sync Write of Torque Enable = 0 to every servo not known to be another model
   (silent ones too: a servo whose replies are lost may still listen);
3. reads Torque Enable back from each; one that still reads 1 gets a write with a status
   reply and a second read.

It prints one line per servo (bus, ID, joint, what it did) and exits 0 when every servo reads
torque off, 1 when any did not confirm (named, with "may still hold torque"), 2 for a config
it cannot use, 3 when it could not run: a daemon answers on the rig's API socket, or another
process has the port locked (the daemon locks its ports: :mod:`motiond.daemon.serial_lock`).
It never fights a running daemon — stop that one (``motionctl stop``) and it turns torque off
itself.  For real buses and ``motiond sim`` pseudo-terminals; simulated buses
(``backend: sim``) have nothing to turn off.  docs/operations.md, "Exits without a Bus
Watchdog"; the systemd unit runs it as ``ExecStopPost=``.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from motiond import drivers
from motiond.controllers.config_source import ConfigError
from motiond.daemon.api import default_socket_path
from motiond.daemon.driver_bus import driver_bus_config
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.rigs import ConfigNotFound, resolve_config
from motiond.daemon.serial_lock import PortInUse, open_locked

__all__ = [
    "EXIT_ALL_OFF",
    "EXIT_BAD_CONFIG",
    "EXIT_CANNOT_RUN",
    "EXIT_NOT_CONFIRMED",
    "ServoResult",
    "daemon_answering",
    "main",
    "register",
    "torque_off",
]

EXIT_ALL_OFF, EXIT_NOT_CONFIRMED, EXIT_BAD_CONFIG, EXIT_CANNOT_RUN = 0, 1, 2, 3

TORQUE_ENABLE = "Torque Enable"

MakeBus = Callable[[str], drivers.ServoBus]


@dataclass(frozen=True)
class ServoResult:
    """What ``torque-off`` did to one configured servo.

    Attributes:
        bus: the config's bus name.
        servo_id: its bus ID.
        joint: the joint it drives.
        model: the configured model.
        off: True when Torque Enable read back 0.
        detail: what happened, for the report line.
        port_in_use: another process holds the bus's port: nothing was sent to it.
    """

    bus: str
    servo_id: int
    joint: str
    model: str
    off: bool
    detail: str
    port_in_use: bool = False

    def line(self) -> str:
        """``main  id 2  shoulder  STS3215  torque off (read back 0)``."""
        state = "torque off" if self.off else "NOT CONFIRMED OFF"
        return (
            f"{self.bus}  id {self.servo_id}  {self.joint}  {self.model}  {state} ({self.detail})"
        )


def _model_number(bus: drivers.ServoBus, servo_id: int, reply: drivers.PingReply) -> int:
    """The model number a ping answered with, in the byte order of the configured model
    (a Feetech ping reads the two bytes of Model; the drivers' start-up reads them the same)."""
    expected = bus.model(servo_id)
    if expected.protocol is drivers.Protocol.FEETECH and len(reply.model_bytes) == 2:
        return int.from_bytes(reply.model_bytes, expected.table.order.value)
    return reply.model_number


def _model_name(protocol: drivers.Protocol, number: int, raw: bytes) -> str:
    """The model a ping answered as, for the message (Feetech SCS models store Model big-endian,
    STS little-endian: either order is tried, as the drivers' start-up does)."""
    numbers = [number]
    if protocol is drivers.Protocol.FEETECH and len(raw) == 2:
        numbers += [int.from_bytes(raw, "little"), int.from_bytes(raw, "big")]
    for n in numbers:
        found = drivers.model_by_number(n, protocol)
        if found is not None:
            return found.name
    return f"model number {number}"


def _read_torque(bus: drivers.ServoBus, servo_id: int) -> int:
    return bus.read_register(servo_id, TORQUE_ENABLE)


def _bus_torque_off(name: str, bus: drivers.ServoBus, joints: Sequence[str]) -> list[ServoResult]:
    """Steps 1–3 of the module docstring on one opened bus."""
    results: dict[int, ServoResult] = {}
    ids = bus.ids
    models = {sid: bus.model(sid).name for sid in ids}
    joint = dict(zip(ids, joints, strict=True))

    def result(sid: int, off: bool, detail: str) -> None:
        results[sid] = ServoResult(name, sid, joint[sid], models[sid], off, detail)

    targets: list[int] = []
    silent: set[int] = set()
    for sid in ids:
        try:
            reply = bus.ping(sid)
        except (drivers.BusTimeout, drivers.CorruptPacket):
            silent.add(sid)
            targets.append(sid)  # it may still listen
            continue
        number = _model_number(bus, sid, reply)
        if number != bus.model(sid).number:
            shown = _model_name(bus.model(sid).protocol, number, reply.model_bytes)
            result(
                sid,
                False,
                f"answers as {shown}, the config says {models[sid]}: not touched; "
                "it may still hold torque — fix the config or the servo's ID",
            )
            continue
        targets.append(sid)
    sync_note = ""
    try:
        bus.sync_write_register(TORQUE_ENABLE, dict.fromkeys(targets, 0))
    except drivers.DriverError as exc:
        sync_note = f"; the Sync Write failed: {exc}"
    for sid in targets:
        try:
            before = _read_torque(bus, sid)
            if before == 0:
                result(sid, True, "read back 0" + sync_note)
                continue
            bus.write_register(sid, TORQUE_ENABLE, 0)
            after = _read_torque(bus, sid)
        except (drivers.BusTimeout, drivers.CorruptPacket) as exc:
            heard = "answered no ping and " if sid in silent else "answered the ping but "
            result(
                sid,
                False,
                f"{heard}no read of Torque Enable ({exc}): it may still hold torque — "
                "check its cable and power, or cut the servo power",
            )
            continue
        except drivers.DriverError as exc:
            result(sid, False, f"{exc}: it may still hold torque")
            continue
        if after == 0:
            result(sid, True, f"read {before}, wrote 0, read back 0")
        else:
            result(
                sid,
                False,
                f"still reads Torque Enable = {after} after writing 0: it may still hold "
                "torque — cut the servo power",
            )
    return [results[sid] for sid in ids]


def torque_off(rig: RigConfig, make_bus: MakeBus) -> list[ServoResult]:
    """Turn torque off on every servo of ``rig``; one result per servo, in the config's order.

    Args:
        rig: the config (its buses must not be ``backend: sim``).
        make_bus: builds each bus (not yet opened) by name.
    """
    out: list[ServoResult] = []
    for name in rig.buses:
        joints = [j.name for j in rig.joints_on(name)]
        bus = make_bus(name)
        try:
            bus.open()
        except drivers.DriverError as exc:
            busy = isinstance(exc, PortInUse)
            what = "" if busy else "; it may still hold torque"
            for sid, j in zip(bus.ids, joints, strict=True):
                model = bus.model(sid).name
                out.append(
                    ServoResult(name, sid, j, model, False, f"not reached: {exc}{what}", busy)
                )
            continue
        try:
            out.extend(_bus_torque_off(name, bus, joints))
        finally:
            bus.port.closePort()  # not bus.close(): it would write every ID, mismatched or not
    return out


def daemon_answering(path: Path, timeout: float = 1.0) -> bool:
    """Whether something accepts connections on the Unix socket at ``path`` (a running
    daemon's API; a socket file left by a killed one refuses them)."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout)
    try:
        s.connect(str(path))
    except (FileNotFoundError, ConnectionRefusedError, NotADirectoryError):
        return False
    except OSError:
        return False  # cannot tell (permissions): the port's lock still guards the bus
    else:
        return True
    finally:
        s.close()


def _run(args: argparse.Namespace) -> int:
    if args.if_failed and os.environ.get("SERVICE_RESULT") == "success":
        print(
            "motiond torque-off: the service stopped cleanly (SERVICE_RESULT=success): the "
            "daemon's own exit parked the rig and turned torque off, or held it per "
            "shutdown.then; nothing to do"
        )
        return EXIT_ALL_OFF
    try:
        rig = load_rig_file(resolve_config(args.config))
    except (ConfigError, ConfigNotFound) as exc:
        print(f"motiond torque-off: {exc}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    simulated = [n for n, b in rig.buses.items() if b.backend == "sim"]
    if simulated:
        print(
            f"motiond torque-off: {rig.file}: bus {', '.join(simulated)} is simulated "
            "(backend: sim): there are no servos to turn off; for a motiond sim pty, set the "
            "bus's port: to the pty and its backend to the servos' family",
            file=sys.stderr,
        )
        return EXIT_BAD_CONFIG
    api = Path(rig.api.socket) if rig.api.socket else default_socket_path(rig.name)
    if daemon_answering(api):
        print(
            f"motiond torque-off: a motiond answers on {api}: it owns the bus; stop it with "
            f"`motionctl --socket {api} stop` (it parks and turns torque off itself), then "
            "run this again if needed",
            file=sys.stderr,
        )
        return EXIT_CANNOT_RUN

    def make_bus(name: str) -> drivers.ServoBus:
        return drivers.ServoBus(driver_bus_config(rig, name), serial_factory=open_locked)

    try:
        results = torque_off(rig, make_bus)
    except drivers.DriverError as exc:  # e.g. a model the drivers do not know
        print(f"motiond torque-off: {rig.file}: {exc}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    for r in results:
        print(r.line())
    failed = [r for r in results if not r.off]
    if any(r.port_in_use for r in failed):
        print(
            "motiond torque-off: another process holds the port; nothing was sent there",
            file=sys.stderr,
        )
        return EXIT_CANNOT_RUN
    if failed:
        names = ", ".join(f"{r.bus} id {r.servo_id} ({r.joint})" for r in failed)
        print(
            f"motiond torque-off: {len(results) - len(failed)} of {len(results)} servos "
            f"confirmed off; not confirmed: {names} — they may still hold torque",
            file=sys.stderr,
        )
        return EXIT_NOT_CONFIRMED
    print(f"motiond torque-off: all {len(results)} servos of {rig.name} read torque off")
    return EXIT_ALL_OFF


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``torque-off`` to the ``motiond`` command line."""
    p = sub.add_parser(
        "torque-off",
        help="turn every servo of a rig config off (after a crash; servos without a watchdog)",
        description=(
            "Open the config's buses, turn every configured servo's torque off (one Sync Write, "
            "then a read-back of each), and report per servo. Exit 0: all off; 1: some servo "
            "did not confirm (it may still hold torque); 2: bad config; 3: a running motiond "
            "owns the bus (stop it with motionctl stop). For servos without a Bus Watchdog "
            "(Feetech STS/SCS) after SIGKILL or a crash; the systemd unit runs it as "
            "ExecStopPost."
        ),
    )
    p.add_argument("config", help="rig YAML path or bundled rig name (the daemon's --config)")
    p.add_argument(
        "--if-failed",
        action="store_true",
        help="do nothing when $SERVICE_RESULT is success (systemd's ExecStopPost after a "
        "clean stop, which already turned torque off or held per shutdown.then)",
    )
    p.set_defaults(handler=_run)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m motiond.daemon.commands.torque_off CONFIG``: ``motiond torque-off CONFIG``."""
    parser = argparse.ArgumentParser(prog="motiond")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["torque-off", *(sys.argv[1:] if argv is None else argv)])
    code: int = args.handler(args)
    return code


if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess in the tests
    sys.exit(main())
