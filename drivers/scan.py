"""Find servos on a port: baud rates × protocols × IDs, and a ``doctor`` that checks a bus's
adapter and timing settings (TX echo, adapter latency timer, return delay, baud, firmware,
voltage).

Each ping waits only its wire time, the longest Return Delay Time (servos found by a scan are
often at factory settings: 500 µs) and ``timeout`` (≈2 ms), so a 253-ID sweep costs ≈0.7 s per
baud and protocol instead of the SDK's ≈8.6 s (34 ms per missing ID).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from .adapter import read_latency_timer
from .errors import BusTimeout, CorruptPacket, DriverError
from .family import family_of
from .models import ModelSpec, Protocol, model_by_number
from .names import MIN_VOLTAGE_LIMIT, PRESENT_INPUT_VOLTAGE, RETURN_DELAY_TIME
from .ports import Clock, SerialFactory, SerialLike
from .startup import RETURN_DELAY_UNIT
from .timing import TimeoutBudget
from .wire import Wire

__all__ = [
    "DEFAULT_BAUDS",
    "Finding",
    "FoundServo",
    "adapter_echoes",
    "doctor",
    "echo_finding",
    "model_of_reply",
    "open_scan_wire",
    "scan_port",
]

DEFAULT_BAUDS: dict[Protocol, tuple[int, ...]] = {p: family_of(p).scan_bauds for p in Protocol}
"""Bauds a scan tries per protocol, most likely first (each family's ``scan_bauds``)."""


@dataclass(frozen=True)
class FoundServo:
    """A servo that answered.

    Attributes:
        servo_id: Its ID.
        protocol: The protocol it answered.
        baud: The baud rate it answered at [bit/s].
        model_number: Its model number.
        model: Model name, or ``""`` if the catalogue does not know the number.
        firmware: Firmware version.
    """

    servo_id: int
    protocol: Protocol
    baud: int
    model_number: int
    model: str
    firmware: int


@dataclass(frozen=True)
class Finding:
    """One doctor result.

    Attributes:
        level: ``"ok"``, ``"warning"`` or ``"error"``.
        message: What was found and, unless ``ok``, how to fix it.
    """

    level: str
    message: str


def open_scan_wire(
    port: str,
    protocol: Protocol,
    baud: int,
    serial: SerialLike | None,
    serial_factory: SerialFactory | None,
    clock: Clock,
    timeout: float,
) -> Wire:
    """A wire on ``port`` at ``baud`` for servos whose settings are not known yet (a scan, a
    motor being set up): each reply is awaited for the longest Return Delay Time (the factory
    default is 500 µs) plus ``timeout``.

    Args:
        port: Device path (or a name, with ``serial`` injected).
        protocol: The protocol to speak.
        baud: The baud rate [bit/s].
        serial: An injected pyserial-compatible object (tests, the simulator), or None.
        serial_factory: How to open ``port`` when ``serial`` is None (None: pyserial).
        clock: Monotonic clock [s].
        timeout: Wait per reply beyond its wire time and the longest return delay [s].

    Raises:
        PortLost: The port cannot be opened.
        DriverError: The adapter refuses ``baud``.
    """
    budget = TimeoutBudget(baud, 0.0, timeout).at_startup()
    family = family_of(protocol)
    handler = family.open_port(port, budget, serial=serial, serial_factory=serial_factory,
                               clock=clock)  # fmt: skip
    if not handler.openPort():
        raise DriverError(
            f"baud {baud} cannot be set on the adapter: use a baud rate it supports", bus=port
        )
    return family.make_wire(handler, port)


def model_of_reply(protocol: Protocol, number: int, raw: bytes, firmware: int) -> ModelSpec | None:
    """The catalogue's model for a ping reply, or None when the catalogue does not know it.

    Args:
        protocol: The protocol the servo answered.
        number: The model number as the protocol reads it (little-endian).
        raw: The model number's two bytes as they came (an SCS servo sends them big-endian).
        firmware: The firmware version (some model numbers depend on it).
    """
    m = model_by_number(number, protocol, firmware)
    for alt in family_of(protocol).other_model_numbers(raw):  # SCS: big-endian
        m = m or model_by_number(alt, protocol)
    return m


def scan_port(
    port: str,
    *,
    protocols: Iterable[Protocol] = (Protocol.DYNAMIXEL_2, Protocol.FEETECH),
    bauds: Sequence[int] | None = None,
    ids: Iterable[int] = range(253),
    serial: SerialLike | None = None,
    serial_factory: SerialFactory | None = None,
    clock: Clock = time.monotonic,
    timeout: float = 0.002,
) -> list[FoundServo]:
    """Ping every ID at every baud rate of every protocol; the servos that answered.

    Args:
        port: Device path (or a name, with ``serial`` injected).
        protocols: Protocols to try.
        bauds: Baud rates to try (default: the family's common rates, factory default first).
        ids: IDs to ping.
        serial: An injected pyserial-compatible object (tests, the simulator).
        serial_factory: How to open ``port`` when ``serial`` is None.
        clock: Monotonic clock [s].
        timeout: Wait per ping beyond its wire time and the longest return delay, for the
            adapter's latency timer and host jitter [s].

    Raises:
        PortLost: The port cannot be opened.
    """
    ids = list(ids)
    found: list[FoundServo] = []
    for protocol in protocols:
        for baud in bauds or DEFAULT_BAUDS[protocol]:
            wire = open_scan_wire(port, protocol, baud, serial, serial_factory, clock, timeout)
            try:
                for sid in ids:
                    try:
                        r = wire.ping(sid)
                    except (BusTimeout, CorruptPacket):
                        continue
                    m = model_of_reply(protocol, r.model_number, r.model_bytes, r.firmware)
                    number = m.number if m is not None else r.model_number
                    found.append(
                        FoundServo(sid, protocol, baud, number, m.name if m else "", r.firmware)
                    )
            finally:
                if serial is None:
                    wire.port.closePort()
    return found


def adapter_echoes(wire: Wire) -> bool:
    """Whether the adapter returns its own TX: send a Sync Write that names no servo (nothing
    is written, nothing answers; a status packet never comes from the broadcast ID it is sent
    to) and see whether its own bytes come back."""
    port = wire.port
    return port.echo_seen(lambda: wire.ph.syncWriteTxOnly(port, 0, 1, [], 0))


def echo_finding(bus: str, protocol: Protocol, seen: bool, configured: bool | None) -> Finding:
    """What ``motiond doctor`` says about the TX echo seen (``seen``) on ``bus``, against what
    the bus's config says (``configured``: its ``echo``; None when not known)."""
    hurts = protocol is not Protocol.DYNAMIXEL_2  # 2.0's SDK skips an echo (status 0x55)
    if seen and configured:
        return Finding("ok", f"{bus}: the adapter echoes its TX; `echo: true` strips it")
    if seen:
        cost = ("every read fails without it (the echo of a request looks like the servo's "
                "answer)" if hurts else "without it each echo costs its wire time")  # fmt: skip
        level = "error" if hurts and configured is False else "warning"
        return Finding(level, f"this adapter echoes its TX: set `echo: true` on bus {bus} "
                              f"(buses.<name>.echo in the rig config); {cost}")  # fmt: skip
    if configured:
        return Finding("error", f"bus {bus} is configured `echo: true` but the adapter returned "
                                "no echo of its TX: remove `echo: true` (every transaction "
                                "would fail)")  # fmt: skip
    return Finding("ok", f"{bus}: the adapter does not echo its TX")


def doctor(
    port: str,
    protocol: Protocol,
    baud: int,
    *,
    ids: Iterable[int] = range(253),
    serial: SerialLike | None = None,
    serial_factory: SerialFactory | None = None,
    clock: Clock = time.monotonic,
    sysfs_root: str = "/sys",
    echo: bool | None = None,
) -> list[Finding]:
    """Check what limits a bus's loop rate and health, and say how to fix each problem.

    Args:
        echo: What the bus's config says about a TX echo (``echo: true``/``false``), or None
            when not known: the doctor says what it saw and whether it agrees. The rest of
            the checks strip the echo when one was seen.
    """
    out: list[Finding] = []
    lt = read_latency_timer(port, sysfs_root)
    if lt is None:
        out.append(Finding("ok", f"{port}: not an FTDI adapter (no latency_timer to check)"))
    elif lt.latency > 0.001:
        out.append(Finding("warning", (
            f"{port}: FTDI latency timer {lt.latency * 1e3:.0f} ms caps the loop near "
            f"{1 / (lt.latency + 0.001):.0f} Hz; fix: echo 1 | sudo tee {lt.path} "
            "(persist with the udev rule in docs/drivers.md)")))  # fmt: skip
    else:
        out.append(Finding("ok", f"{port}: FTDI latency timer 1 ms"))
    if family_of(protocol).slow_baud(baud):
        out.append(Finding("warning", (
            f"{baud} bit/s is slow (factory default 57600); set the servos' Baud Rate to "
            "1 Mbps or more (EEPROM, torque off) for a fast loop")))  # fmt: skip
    wire = open_scan_wire(port, protocol, baud, serial, serial_factory, clock, 0.002)
    try:
        seen = adapter_echoes(wire)
        out.append(echo_finding(port, protocol, seen, echo))
        wire.port.echo = seen  # the pings below read the servos' answers, not the echo
        servos = []
        for sid in ids:
            try:
                r = wire.ping(sid)
            except (BusTimeout, CorruptPacket):
                continue
            servos.append(
                (sid, r, model_of_reply(protocol, r.model_number, r.model_bytes, r.firmware))
            )
        if not servos:
            out.append(Finding("error", (
                f"no servo answered on {port} at {baud} bit/s ({protocol.value}); check power, "
                "cable and baud (`motiond scan`)")))  # fmt: skip
        for sid, r, m in servos:
            out.extend(_check_servo(wire, sid, r.firmware, m))
    finally:
        if serial is None:
            wire.port.closePort()
    return out


def _check_servo(wire: Wire, sid: int, firmware: int, m: ModelSpec | None) -> list[Finding]:
    if m is None:
        return [Finding("warning", f"ID {sid}: model not in the catalogue (firmware {firmware})")]
    out = [Finding("ok", f"ID {sid}: {m.name}, firmware {firmware}")]
    t = m.table
    try:
        rdt = t[RETURN_DELAY_TIME]
        raw = rdt.decode(wire.read(sid, rdt.address, rdt.size).data, t.order)
        if raw:
            out.append(Finding("warning", (
                f"ID {sid}: return delay {raw * RETURN_DELAY_UNIT * 1e6:.0f} µs is paid per "
                "status packet; motiond's configure() sets it to 0 "
                "(BusConfig.return_delay)")))  # fmt: skip
        v = t.get(PRESENT_INPUT_VOLTAGE)
        if v is not None:
            volts = v.decode(wire.read(sid, v.address, v.size).data, t.order) * m.voltage_unit
            out.append(Finding("ok", f"ID {sid}: supply {volts:.1f} V"))
            lo = t.get(MIN_VOLTAGE_LIMIT)
            if lo is not None:
                low = lo.decode(wire.read(sid, lo.address, lo.size).data, t.order) * m.voltage_unit
                if volts < low:
                    out.append(Finding("error", (
                        f"ID {sid}: supply {volts:.1f} V is below its limit {low:.1f} V; "
                        "check the power supply")))  # fmt: skip
    except (BusTimeout, CorruptPacket) as exc:
        out.append(Finding("warning", f"ID {sid}: answered ping but not a read ({exc})"))
    if m.capabilities.fast_sync_read_firmware is not None and not m.capabilities.fast_sync_read(
        firmware
    ):
        out.append(Finding("warning", (
            f"ID {sid}: firmware {firmware} has no Fast Sync Read (needs ≥ "
            f"{m.capabilities.fast_sync_read_firmware}); update it with "
            "Dynamixel Wizard")))  # fmt: skip
    return out
