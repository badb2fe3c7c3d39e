"""The simulated bus: servos on one half-duplex line, the wire-time model, and its port.

Timing model (both clock kinds): the host's bytes go out back to back at the baud rate
(10 bit-times per byte, 8N1), after any bytes still on the line; a servo acts when the last
byte of a packet has arrived, and its status packet starts after its Return Delay Time; each
received byte reaches the host ``adapter_latency`` later (a USB adapter's latency timer).
With a stepped clock, a read that finds nothing advances the clock by at most ``poll_quantum``
(never past the next byte's arrival), so the SDKs' own timeout loops run unchanged and cost
no real time.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .baud import baud_index, baud_of
from .clock import Clock, VirtualClock
from .dxl1_protocol import handle_packet1
from .dxl2_protocol import handle_packet2
from .faults import FaultInjector
from .port import SimSerial
from .reply import Reply
from .servo import ServoSpec, SimServo

if TYPE_CHECKING:
    from .rig import SimulatedRig

__all__ = ["BYTE_GAP_P1", "BYTE_GAP_P2", "SimSerial", "SimulatedBus"]  # SimSerial: from .port

BYTE_GAP_P2 = 1.5e-3  # [s] a longer gap inside an instruction packet drops it (e-Manual)
BYTE_GAP_P1 = 100e-3  # [s] the same for Protocol 1.0 / Feetech


@dataclass
class _Chunk:
    data: bytes
    first: float  # time the first byte becomes visible to the host [s]
    byte_time: float  # [s]
    taken: int = 0

    def visible(self, now: float) -> int:
        if now < self.first:
            return 0
        return min(len(self.data), int((now - self.first) / self.byte_time + 1e-6) + 1)


class SimulatedBus:
    """Servos on one serial line, and the host's end of it.

    Args:
        servos: The servos: :class:`ServoSpec` values (or ready :class:`SimServo` objects).
        baudrate: Line rate [bit/s]; every servo's Baud Rate item is set to match unless
            ``match_baud`` is False or the servo is fresh from the factory
            (:attr:`ServoSpec.factory`) — then a servo at another rate hears nothing.
        clock: Time source; default a new :class:`VirtualClock`.
        adapter_latency: Delay from a byte's arrival on the line to the host [s]
            (an FTDI latency timer: 1e-3 or 16e-3).
        poll_quantum: Stepped clock only: how far an empty read advances time [s].
        faults: Fault injection plan (default: none).
        match_baud: See ``baudrate``.
    """

    def __init__(
        self,
        servos: Iterable[ServoSpec | SimServo] = (),
        *,
        baudrate: float = 1_000_000,
        clock: Clock | None = None,
        adapter_latency: float = 0.0,
        poll_quantum: float = 50e-6,
        faults: FaultInjector | None = None,
        match_baud: bool = True,
    ) -> None:
        self.clock: Clock = clock if clock is not None else VirtualClock()
        self.baudrate = float(baudrate)
        self.adapter_latency = float(adapter_latency)
        self.poll_quantum = float(poll_quantum)
        self.faults = faults if faults is not None else FaultInjector()
        self.servos: list[SimServo] = []
        self._match_baud = match_baud
        for s in servos:
            self.add(s)
        self._rx: deque[_Chunk] = deque()
        self._parse = bytearray()
        self._need = 1  # buffer length at which the parser next has something to do
        self._last_byte = -math.inf
        self.wire_free = 0.0
        self.packets = 0  # instruction packets received (the "tick" of scheduled faults)
        self._link: dict[int, tuple[int, int, float]] = {}  # id(servo) -> version, protocol, rate
        self.rig: SimulatedRig | None = None  # set by SimulatedRig: the physics behind the servos
        self.port = SimSerial(self)

    # -- servos ----------------------------------------------------------------------------
    def add(self, servo: ServoSpec | SimServo) -> SimServo:
        """Put a servo on the bus (a :class:`ServoSpec` is built into a :class:`SimServo`)."""
        s = servo if isinstance(servo, SimServo) else SimServo(servo)
        if self._match_baud and not s.factory:  # a factory servo keeps its factory rate
            index = baud_index(s.family, self.baudrate)
            highest = s.info.table.item(s.names.baud).maximum
            if index is not None and highest is not None and index > highest:
                index = None
            if index is None:
                raise ValueError(
                    f"servo {s.id} ({s.info.name}) cannot run at {self.baudrate:.0f} bit/s"
                )
            s.table.set(s.names.baud, index)
            s.persist_eeprom()  # a configured rig: the rate survives reboots
        if s.firmware.power_on is None:  # powered on now: its cycles run from the clock's time
            s.firmware.power_on_at(self.clock.now())
        self.servos.append(s)
        return s

    def servo(self, servo_id: int) -> SimServo:
        """The (first) servo with ID ``servo_id``."""
        for s in self.servos:
            if s.id == servo_id:
                return s
        raise KeyError(f"no servo with ID {servo_id} on this bus (IDs: {self.ids()})")

    def servo_in_slot(self, slot: int) -> SimServo:
        """The servo put on the bus for rig place ``slot`` (:attr:`SimServo.slot`: its ID
        unless it came fresh from the factory, whatever ID it answers to now)."""
        for s in self.servos:
            if s.slot == slot:
                return s
        slots = [s.slot for s in self.servos]
        raise KeyError(f"no servo for rig ID {slot} on this bus (rig IDs: {slots})")

    def ids(self) -> list[int]:
        """The IDs on the bus, in order of addition."""
        return [s.id for s in self.servos]

    # -- time ------------------------------------------------------------------------------
    @property
    def byte_time(self) -> float:
        """Time one byte occupies the line [s] (10 bit-times)."""
        return 10.0 / self.baudrate

    def run_until(self, t: float) -> None:
        """Advance every servo's firmware (and fault schedule) to time ``t`` [s]; the control
        tables then show the present values."""
        self._advance(t)
        for s in self.servos:
            s.firmware.publish()

    def _advance(self, t: float) -> None:
        self.faults.apply_scheduled(self, t)
        if self.rig is not None:
            self.rig.update(t)
        for s in self.servos:
            s.firmware.update(t)

    def step(self, dt: float) -> None:
        """Stepped clock: let ``dt`` [s] pass on the clock and in every servo."""
        self.clock.advance(dt)
        self.run_until(self.clock.now())

    # -- the line, host → servos -----------------------------------------------------------
    def host_write(self, data: bytes) -> None:
        """Bytes from the host: they go on the line now (or after bytes still being sent)."""
        bt = self.byte_time
        start = max(self.clock.now(), self.wire_free)
        buf = self._parse
        # The bytes of one write follow each other at the byte time: only the first can come
        # after a gap long enough to drop a partial packet (unless the baud rate is so low
        # that a byte time nears the shortest gap limit: then every byte is checked).
        check_every = bt > 0.5 * min(BYTE_GAP_P1, BYTE_GAP_P2)
        for k, byte in enumerate(data):
            arrival = start + (k + 1) * bt
            if buf and (k == 0 or check_every) and arrival - self._last_byte > self._gap_limit():
                buf.clear()  # byte-to-byte gap too long: the partial packet is dropped
                self._need = 1
            buf.append(byte)
            self._last_byte = arrival
            if len(buf) >= self._need:  # shorter, the parser would only wait
                self._need = self._try_parse(arrival)
        self.wire_free = start + len(data) * bt

    def _gap_limit(self) -> float:
        if len(self._parse) >= 4 and self._parse[:4] == b"\xff\xff\xfd\x00":
            return BYTE_GAP_P2
        return BYTE_GAP_P1

    def _try_parse(self, t: float) -> int:
        """Dispatch the complete packets at the head of the buffer; return the buffer length
        at which parsing can next do anything (until then each new byte only waits)."""
        buf = self._parse
        while True:
            start = buf.find(b"\xff\xff")
            if start < 0:
                if buf[-1:] != b"\xff":
                    buf.clear()
                return len(buf) + 1
            if start:
                del buf[:start]
            if len(buf) < 4:
                return 4
            if buf[2] == 0xFF:  # FF FF FF ...: the header starts one byte later
                del buf[:1]
                continue
            if buf[2] == 0xFD and buf[3] == 0x00:
                if len(buf) < 7:
                    return 7
                total = 7 + (buf[5] | (buf[6] << 8))
                if total < 10:
                    del buf[:2]
                    continue
                if len(buf) < total:
                    return total
                packet = bytes(buf[:total])
                del buf[:total]
                self._dispatch(packet, 2, t)
            else:
                total = 4 + buf[3]
                if buf[3] < 2:
                    del buf[:2]
                    continue
                if len(buf) < total:
                    return total
                packet = bytes(buf[:total])
                del buf[:total]
                self._dispatch(packet, 1, t)

    def _listeners(self, protocol: int, t: float) -> list[SimServo]:
        out = []
        link = self._link
        faults = self.faults
        for s in self.servos:
            if not s.answering(t) or (faults.any_active() and faults.is_silent(self, s.id, t)):
                continue
            version = s.table.version
            known = link.get(id(s))
            if known is None or known[0] != version:  # protocol and rate: per table change
                known = link[id(s)] = (
                    version,
                    s.protocol,
                    baud_of(s.family, s.table.get(s.names.baud)),
                )
            _, servo_protocol, rate = known
            if protocol == 2 and servo_protocol != 2:
                continue
            if protocol == 1 and servo_protocol == 2:
                continue
            if abs(rate - self.baudrate) > 0.03 * self.baudrate:
                continue
            out.append(s)
        return out

    def _dispatch(self, packet: bytes, protocol: int, t: float) -> None:
        self.packets += 1
        self._advance(t)  # the present values are published lazily, when a servo is read
        servos = self._listeners(protocol, t)
        if protocol == 2:
            replies = handle_packet2(packet, servos, t)
        else:
            replies = handle_packet1(packet, servos, t)
        replies = self.faults.transform(self, _collide(replies), t)
        self._schedule(replies, t)

    def _schedule(self, replies: Sequence[Reply], t: float) -> None:
        bt = self.byte_time
        cursor = t
        for r in replies:
            cursor += r.gap
            if r.data:
                self._rx.append(_Chunk(r.data, cursor + bt + self.adapter_latency, bt))
            cursor += len(r.data) * bt

    def inject(self, data: bytes, t: float | None = None) -> None:
        """Put ``data`` on the line from the servo side at ``t`` [s] (default: now)."""
        when = self.clock.now() if t is None else t
        self._rx.append(_Chunk(bytes(data), when + self.byte_time + self.adapter_latency,
                               self.byte_time))  # fmt: skip

    # -- the line, servos → host -----------------------------------------------------------
    def visible(self) -> int:
        """Bytes that have reached the host by now."""
        now = self.clock.now()
        total = 0
        for chunk in self._rx:
            n = chunk.visible(now) - chunk.taken
            if n <= 0:
                break
            total += n
            if chunk.taken + n < len(chunk.data):
                break
        return total

    def next_arrival(self, count: int = 1) -> float | None:
        """When ``count`` more bytes than taken so far have reached the host [s] (or the last
        byte on its way, if fewer are coming), or ``None`` when nothing is on its way."""
        last = None
        for chunk in self._rx:
            left = len(chunk.data) - chunk.taken
            if left <= 0:
                continue
            if count <= left:
                return chunk.first + (chunk.taken + count - 1) * chunk.byte_time
            count -= left
            last = chunk.first + (len(chunk.data) - 1) * chunk.byte_time
        return last

    def host_read(self, n: int) -> bytes:
        """Take up to ``n`` visible bytes."""
        return self.host_read_until(self.clock.now(), n)

    def host_read_until(self, now: float, n: int) -> bytes:
        """Take up to ``n`` bytes that have reached the host by time ``now`` [s]."""
        out = bytearray()
        while self._rx and len(out) < n:
            chunk = self._rx[0]
            available = chunk.visible(now) - chunk.taken
            if available <= 0:
                break
            k = min(available, n - len(out))
            out += chunk.data[chunk.taken : chunk.taken + k]
            chunk.taken += k
            if chunk.taken == len(chunk.data):
                self._rx.popleft()
            else:
                break
        return bytes(out)

    def discard_input(self) -> None:
        """Drop every byte that has reached the host (bytes still on the line stay)."""
        now = self.clock.now()
        while self._rx:
            chunk = self._rx[0]
            seen = chunk.visible(now)
            if seen >= len(chunk.data):
                self._rx.popleft()
                continue
            chunk.taken = max(chunk.taken, seen)
            break


def _collide(replies: list[Reply]) -> list[Reply]:
    """Two servos answering with one ID talk at once: the line carries the AND of both."""
    seen: dict[int, int] = {}
    out: list[Reply] = []
    for r in replies:
        if r.kind == "status" and r.servo_id in seen and r.servo_id != 0xFE:
            first = out[seen[r.servo_id]]
            a, b = first.data, r.data
            n = max(len(a), len(b))
            merged = bytes(
                (a[i] if i < len(a) else 0xFF) & (b[i] if i < len(b) else 0xFF) for i in range(n)
            )
            out[seen[r.servo_id]] = Reply(r.servo_id, merged, min(first.gap, r.gap))
            continue
        seen[r.servo_id] = len(out)
        out.append(r)
    return out
