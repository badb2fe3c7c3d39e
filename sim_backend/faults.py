"""Faults on demand: scheduled (at a time or an instruction-packet count, for one servo ID)
or random with a seed, applied by the bus to what servos send and to the port itself.

Kinds (:class:`FaultKind`): a silent servo, a late reply (after the host timed out), a
corrupted CRC/checksum, a truncated packet, a stray status packet, hardware error bits
(overload, overheat, input voltage, encoder, electrical shock), a Bus Watchdog trip, a
duplicate ID, a wrong model number or firmware version, an unplugged port, a supply voltage
change and a brown-out.
"""

from __future__ import annotations

import enum
import math
import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import serial

from .dxl1_packet import status_packet1
from .dxl2_packet import status_packet
from .reply import Reply

if TYPE_CHECKING:
    from .bus import SimulatedBus

__all__ = ["Fault", "FaultInjector", "FaultKind", "PortUnplugged"]


class PortUnplugged(serial.SerialException):  # type: ignore[misc]
    """The simulated adapter is unplugged (what pyserial raises when a device vanishes)."""


class FaultKind(enum.Enum):
    """What goes wrong."""

    SILENT = "silent"  # the servo does not answer while active
    LATE = "late"  # replies come ``delay`` [s] later than they should
    CORRUPT = "corrupt"  # the last byte (CRC / checksum) of each reply is flipped
    TRUNCATE = "truncate"  # the last ``count`` bytes of each reply are lost
    STRAY_STATUS = "stray_status"  # an unsolicited status packet precedes the next reply
    HARDWARE_ERROR = "hardware_error"  # latch ``bits`` in Hardware Error Status
    WATCHDOG_TRIP = "watchdog_trip"  # the Bus Watchdog trips now
    DUPLICATE_ID = "duplicate_id"  # servo ``source`` takes the ID ``servo_id``
    WRONG_MODEL = "wrong_model"  # Model Number / firmware read ``model_number`` / ``firmware``
    UNPLUG = "unplug"  # the port raises on every call while active
    VOLTAGE = "voltage"  # the supply is ``voltage`` [V] while active
    BROWNOUT = "brownout"  # the supply dips to ``voltage`` [V]; servos below brown-out reset


ONE_SHOT = {
    FaultKind.HARDWARE_ERROR,
    FaultKind.WATCHDOG_TRIP,
    FaultKind.DUPLICATE_ID,
    FaultKind.WRONG_MODEL,
    FaultKind.STRAY_STATUS,
}


@dataclass(frozen=True)
class Fault:
    """One fault.

    Attributes:
        kind: What goes wrong.
        servo_id: The servo it hits (``None``: every servo; ignored by ``UNPLUG``).
        at: Start time [s] on the bus clock.
        until: End time [s] (``None``: never ends; one-shot kinds ignore it).
        at_packet: Start at this instruction-packet count instead of ``at`` (``None``: use ``at``).
        packets: End after this many packets from the start (``None``: use ``until``).
        delay: ``LATE``: extra delay [s].
        count: ``TRUNCATE``: bytes lost; ``STRAY_STATUS``: how many stray packets.
        bits: ``HARDWARE_ERROR``: Hardware Error Status bits (0x01 voltage, 0x04 overheat,
            0x08 encoder, 0x10 electrical shock, 0x20 overload).
        source: ``DUPLICATE_ID``: the ID of the servo that changes its ID.
        model_number: ``WRONG_MODEL``: the model number to report.
        firmware: ``WRONG_MODEL``: the firmware version to report.
        voltage: ``VOLTAGE`` / ``BROWNOUT``: the supply [V].
    """

    kind: FaultKind
    servo_id: int | None = None
    at: float = 0.0
    until: float | None = None
    at_packet: int | None = None
    packets: int | None = None
    delay: float = 0.05
    count: int = 1
    bits: int = 0x20
    source: int | None = None
    model_number: int | None = None
    firmware: int | None = None
    voltage: float = 0.0


@dataclass
class _Active:
    fault: Fault
    start_packet: int = -1
    start_time: float = math.inf
    done: bool = False
    applied: bool = False
    restore: dict[int, float] = field(default_factory=dict)


class FaultInjector:
    """The faults of one bus.

    Args:
        faults: Scheduled faults.
        seed: Seed of the random faults (see :meth:`add_random`).
    """

    def __init__(self, faults: Iterable[Fault] = (), seed: int = 0) -> None:
        self._active: list[_Active] = []
        self._random: list[tuple[FaultKind, float, tuple[int, ...] | None, Fault]] = []
        self.rng = random.Random(seed)
        self.log: list[tuple[float, str]] = []
        for f in faults:
            self.add(f)

    def add(self, fault: Fault) -> None:
        """Schedule ``fault``."""
        self._active.append(_Active(fault))

    def add_random(
        self,
        kind: FaultKind,
        probability: float,
        *,
        ids: Sequence[int] | None = None,
        template: Fault | None = None,
    ) -> None:
        """Hit each reply (of a servo in ``ids``) with ``kind`` with ``probability``.

        Only the per-reply kinds make sense here: SILENT, LATE, CORRUPT, TRUNCATE, STRAY_STATUS.
        """
        if kind not in (
            FaultKind.SILENT,
            FaultKind.LATE,
            FaultKind.CORRUPT,
            FaultKind.TRUNCATE,
            FaultKind.STRAY_STATUS,
        ):
            raise ValueError(f"random faults are per reply; {kind.value!r} is not")
        base = template if template is not None else Fault(kind)
        self._random.append((kind, probability, tuple(ids) if ids else None, base))

    def clear_random(self) -> None:
        """End every random fault added by :meth:`add_random`."""
        self._random.clear()

    # -- lifetime --------------------------------------------------------------------------
    def _live(self, a: _Active, bus: SimulatedBus, t: float) -> bool:
        f = a.fault
        if a.done:
            return False
        if a.start_packet < 0:
            started = bus.packets >= f.at_packet if f.at_packet is not None else t >= f.at
            if not started:
                return False
            a.start_packet = bus.packets
            a.start_time = t
        if f.packets is not None and bus.packets - a.start_packet >= f.packets:
            return False
        return f.until is None or f.packets is not None or t < f.until

    def _matches(self, f: Fault, servo_id: int) -> bool:
        return f.servo_id is None or f.servo_id == servo_id

    def apply_scheduled(self, bus: SimulatedBus, t: float) -> None:
        """Start or end the state-changing faults due by ``t`` [s]."""
        for a in self._active:
            f = a.fault
            live = self._live(a, bus, t)
            if f.kind in ONE_SHOT:
                if live and not a.applied and f.kind is not FaultKind.STRAY_STATUS:
                    a.applied = True
                    a.done = True
                    self._one_shot(bus, f, t)
                continue
            if f.kind in (FaultKind.VOLTAGE, FaultKind.BROWNOUT):
                if live and not a.applied:
                    a.applied = True
                    self._supply(bus, a, t)
                elif a.applied and not live and not a.done:
                    a.done = True
                    end = f.until if f.until is not None and f.packets is None else t
                    self._restore_supply(bus, a, min(t, end))

    def _targets(self, bus: SimulatedBus, f: Fault) -> list[object]:
        return [s for s in bus.servos if self._matches(f, s.id)]

    def _one_shot(self, bus: SimulatedBus, f: Fault, t: float) -> None:
        self.log.append((t, f"{f.kind.value} servo {f.servo_id}"))
        for s in bus.servos:
            if f.kind is FaultKind.DUPLICATE_ID:
                if s.id == f.source and f.servo_id is not None:
                    s.table.set(s.names.id, f.servo_id)
                    break
                continue
            if not self._matches(f, s.id):
                continue
            if f.kind is FaultKind.HARDWARE_ERROR:
                s.firmware.update(t)
                s.firmware.forced_error |= f.bits
                s.firmware.raise_error(f.bits)
            elif f.kind is FaultKind.WATCHDOG_TRIP:
                s.firmware.force_watchdog_trip()
            elif f.kind is FaultKind.WRONG_MODEL:
                if f.model_number is not None:
                    s.table.set(s.names.model_number, f.model_number)
                if f.firmware is not None:
                    s.table.set(s.names.firmware, f.firmware)

    def _supply(self, bus: SimulatedBus, a: _Active, t: float) -> None:
        f = a.fault
        self.log.append((t, f"{f.kind.value} {f.voltage} V servo {f.servo_id}"))
        for s in bus.servos:
            if not self._matches(f, s.id):
                continue
            s.firmware.update(t)
            a.restore[id(s)] = s.firmware.supply
            s.firmware.supply = f.voltage
            if f.kind is FaultKind.BROWNOUT and f.voltage < s.motor.brownout_voltage:
                s.power(False, t)

    def _restore_supply(self, bus: SimulatedBus, a: _Active, t: float) -> None:
        self.log.append((t, f"end of {a.fault.kind.value}"))
        for s in bus.servos:
            if id(s) in a.restore:
                s.firmware.update(t)
                s.firmware.supply = a.restore[id(s)]
                if not s.powered:
                    s.power(True, t)

    # -- per transaction -------------------------------------------------------------------
    def any_active(self) -> bool:
        """True when some fault is active (else none can silence, corrupt or unplug)."""
        return bool(self._active)

    def is_silent(self, bus: SimulatedBus, servo_id: int, t: float) -> bool:
        """True when a SILENT fault keeps ``servo_id`` from hearing or answering at ``t``."""
        return any(
            a.fault.kind is FaultKind.SILENT
            and self._matches(a.fault, servo_id)
            and self._live(a, bus, t)
            for a in self._active
        )

    def unplugged(self, bus: SimulatedBus, t: float) -> bool:
        """True while an UNPLUG fault is active at ``t`` [s]."""
        return any(a.fault.kind is FaultKind.UNPLUG and self._live(a, bus, t) for a in self._active)

    def check_port(self, bus: SimulatedBus, t: float) -> None:
        """Raise :class:`PortUnplugged` while an UNPLUG fault is active."""
        for a in self._active:
            if a.fault.kind is FaultKind.UNPLUG and self._live(a, bus, t):
                raise PortUnplugged(
                    f"simulated adapter unplugged at t = {a.start_time:.6f} s "
                    "(device reports readiness to read but returned no data)"
                )

    def transform(self, bus: SimulatedBus, replies: list[Reply], t: float) -> list[Reply]:
        """Apply the per-reply faults to the replies of one instruction packet."""
        out: list[Reply] = []
        for r in replies:
            rs = [r]
            for a in self._active:
                f = a.fault
                if f.kind in (FaultKind.SILENT, FaultKind.VOLTAGE, FaultKind.BROWNOUT):
                    continue
                if not self._matches(f, r.servo_id) or not self._live(a, bus, t):
                    continue
                rs = [x for y in rs for x in self._apply(f, a, y, bus)]
            for kind, p, ids, base in self._random:
                if ids is not None and r.servo_id not in ids:
                    continue
                if self.rng.random() < p:
                    self.log.append((t, f"random {kind.value} servo {r.servo_id}"))
                    rs = [x for y in rs for x in self._apply(base, None, y, bus)]
            out.extend(rs)
        return out

    def _apply(self, f: Fault, a: _Active | None, r: Reply, bus: SimulatedBus) -> list[Reply]:
        kind = f.kind
        if kind is FaultKind.SILENT:
            return []
        if kind is FaultKind.LATE:
            return [replace(r, gap=r.gap + f.delay)]
        if kind is FaultKind.CORRUPT and r.data:
            return [replace(r, data=r.data[:-1] + bytes([r.data[-1] ^ 0x5A]))]
        if kind is FaultKind.TRUNCATE:
            return [replace(r, data=r.data[: max(0, len(r.data) - f.count)])]
        if kind is FaultKind.STRAY_STATUS:
            if a is not None:
                if a.applied:
                    return [r]
                a.applied = True
                a.done = True
            stray = _stray_packet(bus, r.servo_id)
            return [Reply(r.servo_id, stray, r.gap, kind="stray")] * f.count + [replace(r, gap=0.0)]
        return [r]


def _stray_packet(bus: SimulatedBus, servo_id: int) -> bytes:
    """A well-formed status packet nobody asked for (Present Position-like 4 bytes)."""
    target = 1 if servo_id == 0xFE else servo_id
    p2 = any(s.protocol == 2 for s in bus.servos)
    if p2:
        return status_packet(target, 0, b"\x00\x08\x00\x00")
    return status_packet1(target, 0, b"\x00\x08")
