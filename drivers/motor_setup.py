"""Set up one new servo: find it alone on the bus at whatever baud, protocol and ID it has, check
its model, write the rig's ID and baud rate to its EEPROM (torque off) and verify them
(``motiond setup-motors``).

Finding it: first where a servo fresh from the box or one already set up answers — the rig's ID
at the rig's baud rate and the model's factory ID 1 at its factory rate (Dynamixel X: 57 600
bit/s; AX-12A and Feetech: 1 Mbps; MX on Protocol 1.0: 57 600), with every ID asked at those
rates so that a second motor on the bus is seen — then, only if nothing answered there, every
baud rate of each protocol the vendor's servos speak.  Dynamixel 2.0 has a Broadcast Ping (one
packet, every servo answers in ID order); Protocol 1.0 and Feetech have none, so each of their
254 IDs is pinged at each rate (:func:`full_search_seconds` says how long the full search takes:
about 7 s for Feetech, 14 s for Dynamixel).  IDs 1 and the rig's are pinged patiently
(:data:`PATIENT_TIMEOUT`), the others quickly.  Two servos with one ID — two
boxes fresh from the factory, both ID 1 — answer the same request at once: a reply corrupt three
times over is read as that, never as noise (two of one model answer a ping with the same bytes,
so each servo found is also asked its Present Position, which differs between them).

Writing (the vendors' order): Torque Enable 0 first (Dynamixel refuses EEPROM writes while
torque is on: e-Manual, "EEPROM area"); Feetech: Lock 0 before and Lock 1 after (with Lock 1 an
STS keeps EEPROM writes only until power-off: Feetech STS memory table, PROTOCOL.md §4.3); the
ID, whose status packet comes from the new ID (so it is not waited for); the Baud Rate, answered
at the old rate; then the servo is pinged at the new ID and rate and both items are read back.

All packets go through the vendors' SDKs, as in :mod:`.scan` (whose port opening and model
lookup this module uses).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .errors import BusTimeout, ConfigurationError, CorruptPacket, DriverError
from .family import family_of
from .models import ModelSpec, Protocol
from .names import BAUD_RATE, LOCK, PRESENT_POSITION, SERVO_ID, TORQUE_ENABLE
from .ports import Clock, SerialLike
from .scan import DEFAULT_BAUDS, FoundServo, model_of_reply, open_scan_wire
from .wire import Wire

__all__ = [
    "MotorTarget",
    "SetupRefused",
    "SetupResult",
    "baud_register_value",
    "factory_bauds",
    "find_motor",
    "full_search_seconds",
    "set_up_motor",
]

PING_TIMEOUT = 0.002  # [s] beyond a ping's wire time and the longest return delay (as scan)
PATIENT_TIMEOUT = 0.05  # [s] the same for the IDs a servo most likely has (1, the rig's)
BAUD_SWITCH_SETTLE = 0.01  # [s] for the status packet of a Baud Rate write, at the old rate
SETTLE_READS = 3  # reads of a servo at its new ID or rate before it counts as not answering
COLLISION_TRIES = 3  # corrupt answers in a row to one ping that mean two servos share an ID
ID_RANGE = {Protocol.DYNAMIXEL_2: range(253), Protocol.DYNAMIXEL_1: range(254),
            Protocol.FEETECH: range(254)}  # fmt: skip
"""IDs a servo can have (0xFE is the broadcast ID; Protocol 2.0 also reserves 253)."""

DXL2_BAUD_VALUE = {9600: 0, 57_600: 1, 115_200: 2, 1_000_000: 3, 2_000_000: 4, 3_000_000: 5,
                   4_000_000: 6, 4_500_000: 7}  # fmt: skip
"""Dynamixel X Baud Rate (8) values (e-Manual, XL330/XL430 control tables; PROTOCOL.md §3)."""

FEETECH_BAUD_VALUE = {1_000_000: 0, 500_000: 1, 250_000: 2, 128_000: 3, 115_200: 4}
"""Feetech STS/SCS Baud Rate (6) values both Feetech's memory table and LeRobot's agree on;
values 5–7 mean 76 800/57 600/38 400 in one and 57 600/38 400/19 200 in the other
(PROTOCOL.md §4.3), so they are refused rather than guessed."""


class SetupRefused(DriverError):
    """Set-up stopped before writing anything (or, for a failed verification, said what the
    servo holds now).

    Attributes:
        found: The servos that answered (empty when none did).
    """

    def __init__(
        self, message: str, *, bus: str = "", servo_id: int | None = None,
        found: Sequence[FoundServo] = (),
    ) -> None:  # fmt: skip
        super().__init__(message, bus=bus, servo_id=servo_id)
        self.found = tuple(found)


@dataclass(frozen=True)
class MotorTarget:
    """What the rig config wants one servo to be.

    Attributes:
        joint: The joint (or servo) name, for messages.
        model: The configured model.
        servo_id: The ID it must get.
        baud: The bus's baud rate [bit/s].
    """

    joint: str
    model: ModelSpec
    servo_id: int
    baud: int

    @property
    def protocol(self) -> Protocol:
        """The protocol the bus speaks (the model's)."""
        return self.model.protocol


@dataclass(frozen=True)
class SetupResult:
    """What set-up did to one servo.

    Attributes:
        target: What it was to become.
        found: Where it answered before.
        changed: The items written (``"ID"``, ``"Baud Rate"``); empty when it was set up
            already.
    """

    target: MotorTarget
    found: FoundServo
    changed: tuple[str, ...]


def baud_register_value(model: ModelSpec, baud: int) -> int:
    """The Baud Rate item value that selects ``baud`` [bit/s] on ``model``.

    Raises:
        ConfigurationError: The model cannot run at that rate, or its documents disagree on
            the value (Feetech below 115 200): what to choose instead.
    """
    highest = model.capabilities.max_baud
    if highest is not None and baud > highest:
        raise ConfigurationError(
            f"{model.name} runs at most {highest} bit/s; the bus asks {baud}: lower buses.*.baud"
        )
    if model.protocol is Protocol.DYNAMIXEL_2:
        table = DXL2_BAUD_VALUE
    elif model.protocol is Protocol.FEETECH:
        table = FEETECH_BAUD_VALUE
    else:  # Protocol 1.0: rate = 2 Mbps / (value + 1), within 3 % (AX-12A e-Manual)
        value = round(2_000_000 / baud) - 1
        if 1 <= value <= 254 and abs(2_000_000 / (value + 1) - baud) <= 0.03 * baud:
            return value
        raise ConfigurationError(
            f"{model.name}: {baud} bit/s is not 2 Mbps / (n + 1) within 3 %; choose 1000000, "
            "500000, 400000, 250000, 200000, 115200 or 57600"
        )
    if baud not in table:
        disagree = (
            "that its documents agree on (Feetech's table and LeRobot's differ below 115200); "
            if model.protocol is Protocol.FEETECH
            else ""
        )
        raise ConfigurationError(
            f"{model.name}: {baud} bit/s is not a Baud Rate it has {disagree}choose one of "
            + ", ".join(str(b) for b in sorted(table))
        )
    return table[baud]


def factory_bauds(model: ModelSpec) -> tuple[int, ...]:
    """The baud rates a new servo of ``model`` ships at [bit/s] (its factory ID is 1)."""
    if model.protocol is Protocol.DYNAMIXEL_2:
        return (57_600,)  # every X series (PROTOCOL.md §3.1)
    if model.protocol is Protocol.DYNAMIXEL_1:
        return (1_000_000, 57_600)  # AX-12A: 1 Mbps; MX with Protocol 1.0: 57 600
    return (1_000_000,)  # Feetech STS/SCS ("default baud rate 1 Mbps … address 1")


def _search_protocols(model: ModelSpec) -> tuple[Protocol, ...]:
    """The protocols a servo of this vendor may be speaking (an X set to Protocol 1.0)."""
    if model.protocol is Protocol.FEETECH:
        return (Protocol.FEETECH,)
    return (model.protocol, *(p for p in (Protocol.DYNAMIXEL_2, Protocol.DYNAMIXEL_1)
                              if p is not model.protocol))  # fmt: skip


def _ping_seconds(protocol: Protocol, baud: int) -> float:
    """The longest one unanswered ping costs [s]: its wire time both ways (10 + 14 bytes on
    2.0, 6 + 6 on 1.0/Feetech at 10 bits each), the longest Return Delay Time (508 µs) and
    the wait beyond them."""
    nbytes = 24 if protocol is Protocol.DYNAMIXEL_2 else 12
    return nbytes * 10 / baud + 508e-6 + PING_TIMEOUT


def full_search_seconds(model: ModelSpec) -> float:
    """How long the full search for a servo of ``model``'s vendor takes at most [s]: at every
    rate of each protocol, IDs 1 and the rig's pinged patiently, then every ID where there is
    no Broadcast Ping, one Broadcast Ping on Protocol 2.0 (its wait: 3 ms per ID and 14 bytes
    per ID at the rate, as the SDK waits)."""
    total = 0.0
    for protocol in _search_protocols(model):
        for baud in DEFAULT_BAUDS[protocol]:
            total += 2 * (
                _ping_seconds(protocol, baud) - PING_TIMEOUT + PATIENT_TIMEOUT
            )  # 1, rig's
            if protocol is Protocol.DYNAMIXEL_2:
                total += 14 * 253 * 10 / baud + 3e-3 * 253 + 0.016
            else:
                total += len(ID_RANGE[protocol]) * _ping_seconds(protocol, baud)
    return total


class _Line:
    """The port, opened once, at one protocol and baud rate at a time."""

    def __init__(self, port: str, serial: SerialLike, clock: Clock) -> None:
        self.port = port
        self.serial = serial
        self.clock = clock
        self._wire: Wire | None = None
        self._at: tuple[Protocol, int, float] | None = None

    def wire(self, protocol: Protocol, baud: int, timeout: float = PING_TIMEOUT) -> Wire:
        if self._wire is None or self._at != (protocol, baud, timeout):
            self._wire = open_scan_wire(
                self.port, protocol, baud, self.serial, None, self.clock, timeout
            )
            self._at = (protocol, baud, timeout)
        return self._wire


def _ping(
    line: _Line, protocol: Protocol, baud: int, sid: int, timeout: float = PING_TIMEOUT
) -> FoundServo | str | None:
    """One ping: the servo, None (silence), or ``"collision"`` (corrupt every time)."""
    wire = line.wire(protocol, baud, timeout)
    for _ in range(COLLISION_TRIES):
        try:
            r = wire.ping(sid)
        except BusTimeout:
            return None
        except CorruptPacket:
            continue
        m = model_of_reply(protocol, r.model_number, r.model_bytes, r.firmware)
        if m is not None and _twins(wire, m, sid):
            return "collision"
        number = m.number if m is not None else r.model_number
        return FoundServo(sid, protocol, baud, number, m.name if m else "", r.firmware)
    return "collision"


def _twins(wire: Wire, model: ModelSpec, sid: int) -> bool:
    """Whether two servos answer as ``sid``: two of one model fresh from the box answer a ping
    with the same bytes (the line then carries one valid packet), but not their shaft angles —
    a read of Present Position corrupt every time is two servos talking at once.  (Two whose
    encoders read the very same value are not told apart.)"""
    reg = model.table.get(PRESENT_POSITION)
    if reg is None:
        return False
    for _ in range(COLLISION_TRIES):
        try:
            wire.read(sid, reg.address, reg.size)
        except CorruptPacket:
            continue
        except BusTimeout:
            return False
        return False
    return True


def _sweep(line: _Line, protocol: Protocol, baud: int, ids: Sequence[int],
           collisions: list[tuple[int, int]],
           timeout: float = PING_TIMEOUT) -> list[FoundServo]:  # fmt: skip
    found = []
    for sid in ids:
        got = _ping(line, protocol, baud, sid, timeout)
        if got == "collision":
            collisions.append((sid, baud))
        elif isinstance(got, FoundServo):
            found.append(got)
    return found


def _broadcast(
    line: _Line, baud: int, likely: Sequence[int], collisions: list[tuple[int, int]]
) -> list[FoundServo]:
    """Protocol 2.0: one Broadcast Ping (the SDK's: it waits 3 ms per ID for the answers),
    then each ID it heard, and the ``likely`` ones, pinged alone (two servos with one ID —
    two fresh from the box — corrupt each other's answer to the broadcast too)."""
    wire = line.wire(Protocol.DYNAMIXEL_2, baud, PATIENT_TIMEOUT)
    wire.port.discard_input()
    heard, _ = wire.ph.broadcastPing(wire.port)
    wire.port.is_using = False
    wire.suspect()
    ids = sorted(set(heard) | set(likely))
    return _sweep(line, Protocol.DYNAMIXEL_2, baud, ids, collisions, PATIENT_TIMEOUT)


def _search(
    line: _Line, protocol: Protocol, baud: int, likely: Sequence[int],
    collisions: list[tuple[int, int]],
) -> list[FoundServo]:  # fmt: skip
    """Every servo at one protocol and rate: the ``likely`` IDs pinged patiently (a host or
    adapter that is slow to pass a reply does not lose the servo), the others swept."""
    if protocol is Protocol.DYNAMIXEL_2:
        return _broadcast(line, baud, likely, collisions)
    found = _sweep(line, protocol, baud, likely, collisions, PATIENT_TIMEOUT)
    rest = [i for i in ID_RANGE[protocol] if i not in likely]
    return found + _sweep(line, protocol, baud, rest, collisions)


def _where(f: FoundServo) -> str:
    model = f.model or f"model number {f.model_number}"
    return f"ID {f.servo_id} at {f.baud} bit/s ({f.protocol.value}, {model})"


def find_motor(
    port: str,
    target: MotorTarget,
    serial: SerialLike,
    *,
    clock: Clock = time.monotonic,
    full: bool = False,
    say: Callable[[str], None] = lambda _: None,
) -> FoundServo:
    """The one servo on the line, wherever it answers (module docstring).

    Args:
        port: The port's name (messages).
        target: What it is to become (its model picks the factory defaults and protocols).
        serial: The opened line (pyserial or the simulator's).
        clock: Monotonic clock [s].
        full: Search every rate even when the quick search found a servo (to see a second
            motor at an unusual rate).
        say: Where progress lines go (the full search says how long it takes).

    Raises:
        SetupRefused: No servo, or more than one (named; nothing is written).
    """
    line = _Line(port, serial, clock)
    collisions: list[tuple[int, int]] = []
    found: list[FoundServo] = []
    bauds = dict.fromkeys((target.baud, *factory_bauds(target.model)))  # in order, once each
    quick = [(target.protocol, b) for b in bauds]
    likely = sorted({1, target.servo_id})
    for protocol, baud in quick:
        found += _search(line, protocol, baud, likely, collisions)
    if full or not (found or collisions):
        seconds = full_search_seconds(target.model)
        say(f"searching every baud rate and ID (at most {seconds:.0f} s) …")
        for protocol in _search_protocols(target.model):
            for baud in DEFAULT_BAUDS[protocol]:
                if (protocol, baud) in quick:
                    continue
                found += _search(line, protocol, baud, [1], collisions)
    if collisions or len(found) > 1:
        parts = [_where(f) for f in found]
        parts += [f"more than one as ID {sid} at {baud} bit/s (their replies collide)"
                  for sid, baud in collisions]  # fmt: skip
        raise SetupRefused(
            f"more than one motor answers: {'; '.join(parts)}. Connect only the "
            f"{target.joint} servo and try again; nothing was written",
            bus=port, found=found,
        )  # fmt: skip
    if not found:
        raise SetupRefused(
            f"no servo answered (the {target.joint} servo: {target.model.name}; tried every ID "
            "at every baud rate): check its cable (the bus connector, not a sensor port), "
            "that the servo supply is on (its LED flashes once at power-up) and, on a "
            "half-duplex board, the direction jumper",
            bus=port,
        )
    return found[0]


def check_model(found: FoundServo, target: MotorTarget, port: str) -> None:
    """Refuse a servo of another model (or speaking another protocol) than the config's.

    Raises:
        SetupRefused: Naming the joint, the model expected and the model found.
    """
    if found.protocol is not target.protocol:
        raise SetupRefused(
            f"{target.joint}: the servo answers on {found.protocol.value} but the bus speaks "
            f"{target.protocol.value} ({_where(found)}): set its Protocol Type to "
            f"{target.protocol.value} with Dynamixel Wizard 2.0, or fix the bus's protocol in "
            "the config; nothing was written",
            bus=port, servo_id=found.servo_id, found=[found],
        )  # fmt: skip
    if found.model_number != target.model.number:
        shown = found.model or f"model number {found.model_number} (not in the catalogue)"
        raise SetupRefused(
            f"{target.joint}: the config says {target.model.name} but the servo connected is "
            f"{shown}, {_where(found)}: connect the {target.joint} servo, or fix the joint's "
            "servo model in the config; nothing was written",
            bus=port, servo_id=found.servo_id, found=[found],
        )  # fmt: skip


def _write(wire: Wire, model: ModelSpec, sid: int, item: str, value: int) -> None:
    reg = model.table[item]
    error = wire.write(sid, reg.address, reg.encode(value, model.table.order))
    refused = family_of(model.protocol).rejection(error)
    if refused is not None:
        raise SetupRefused(f"the servo refused writing {item} = {value}: {refused[1]}",
                           bus=wire.name, servo_id=sid)  # fmt: skip


def _read_settled(wire: Wire, model: ModelSpec, sid: int) -> None:
    """The first read at a new ID or rate: a servo applying its new Baud Rate (and a host
    adapter re-clocking) may miss the first request or two, so up to :data:`SETTLE_READS`."""
    for attempt in range(SETTLE_READS):
        try:
            _read(wire, model, sid, SERVO_ID)
            return
        except (BusTimeout, CorruptPacket):
            if attempt == SETTLE_READS - 1:
                raise


def _read(wire: Wire, model: ModelSpec, sid: int, item: str) -> int:
    reg = model.table[item]
    return reg.decode(wire.read(sid, reg.address, reg.size).data, model.table.order)


def set_up_motor(
    port: str,
    target: MotorTarget,
    serial: SerialLike,
    *,
    clock: Clock = time.monotonic,
    full: bool = False,
    say: Callable[[str], None] = lambda _: None,
) -> SetupResult:
    """Find the one servo on the line, check its model, give it the target ID and baud rate
    (EEPROM, torque off) and verify both at the new rate (module docstring).

    Raises:
        SetupRefused: No servo, several, another model, a refused write, or a servo that does
            not answer at its new ID and rate (what it holds then is said).
        ConfigurationError: The target rate is not one the model has.
    """
    value = baud_register_value(target.model, target.baud)
    found = find_motor(port, target, serial, clock=clock, full=full, say=say)
    check_model(found, target, port)
    if found.servo_id == target.servo_id and found.baud == target.baud:
        return SetupResult(target, found, ())
    model = target.model
    line = _Line(port, serial, clock)
    wire = line.wire(found.protocol, found.baud, PATIENT_TIMEOUT)
    sid = found.servo_id
    changed: list[str] = []
    try:
        _write(wire, model, sid, TORQUE_ENABLE, 0)
        if model.protocol is Protocol.FEETECH:
            _write(wire, model, sid, LOCK, 0)
        elif (model.protocol is Protocol.DYNAMIXEL_1 and LOCK in model.table
              and _read(wire, model, sid, LOCK)):  # fmt: skip
            raise SetupRefused(
                "its Lock is 1: the EEPROM stays read-only until power-off; cut its power, "
                "restore it and run set-up again", bus=port, servo_id=sid)  # fmt: skip
        if sid != target.servo_id:
            reg = model.table[SERVO_ID]
            # The status packet comes from the new ID, which the SDK would not take: not waited.
            wire.write_no_reply(sid, reg.address, reg.encode(target.servo_id, model.table.order))
            changed.append(SERVO_ID)
            sid = target.servo_id
            _read_settled(wire, model, sid)  # (a read first lets that status packet pass)
        if found.baud != target.baud:
            reg = model.table[BAUD_RATE]
            wire.write_no_reply(sid, reg.address, reg.encode(value, model.table.order))
            changed.append(BAUD_RATE)
            # Its status packet comes at the old rate (if at all): let it pass before switching.
            wire.port.drain_until(wire.port.now() + BAUD_SWITCH_SETTLE)
            wire = line.wire(found.protocol, target.baud, PATIENT_TIMEOUT)
        _read_settled(wire, model, sid)
        wire.ping(sid)
        if model.protocol is Protocol.FEETECH:
            _write(wire, model, sid, LOCK, 1)
        got_id, got_baud = _read(wire, model, sid, SERVO_ID), _read(wire, model, sid, BAUD_RATE)
    except (BusTimeout, CorruptPacket) as exc:
        raise SetupRefused(
            f"{target.joint}: wrote {', '.join(changed) or 'nothing yet'},"
            f" but it does not answer as ID {target.servo_id} at {target.baud} bit/s ({exc}); "
            "run set-up again for this joint (it finds the servo wherever it is now)",
            bus=port, servo_id=target.servo_id,
        ) from exc  # fmt: skip
    if (got_id, got_baud) != (target.servo_id, value):
        raise SetupRefused(
            f"{target.joint}: reads back ID {got_id}, Baud Rate {got_baud} (expected "
            f"{target.servo_id}, {value}); run set-up again for this joint",
            bus=port, servo_id=target.servo_id,
        )  # fmt: skip
    return SetupResult(target, found, tuple(changed))
