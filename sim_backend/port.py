"""The host's end of a simulated bus: the subset of ``serial.Serial`` the SDKs use."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import TYPE_CHECKING

from .faults import PortUnplugged

if TYPE_CHECKING:
    from .bus import SimulatedBus

__all__ = ["SimSerial"]


class SimSerial:
    """The host's end of a :class:`SimulatedBus`, with the subset of ``serial.Serial`` that
    dynamixel_sdk and scservo_sdk use (PROTOCOL.md §7.3).

    ``read`` never blocks. With a stepped clock, a read that finds nothing new advances the
    clock by at most the bus's ``poll_quantum``, and a ``write`` first waits (the clock jumps)
    until the line has finished sending the host's previous bytes: the port holds one packet
    in flight, so a loop that only writes runs at the wire's rate, not in zero time.

    Attributes:
        echo: The adapter returns its own TX on RX (a half-duplex board whose TX and RX lines
            are tied, as on many DIY and some Feetech boards): every byte the host writes
            comes back, in order, as soon as it is on the wire (plus ``adapter_latency``), so
            always before the servos' reply to it. Off by default (an adapter that suppresses
            its echo, like ROBOTIS' U2D2).
    """

    def __init__(self, bus: SimulatedBus) -> None:
        self.bus = bus
        self.is_open = True
        self.timeout = 0.0
        self.tx_bytes = 0
        self.rx_bytes = 0
        self.written: deque[bytes] = deque(maxlen=64)  # the last writes, for inspection
        self.echo = False
        self._noise: tuple[int, int] | None = None

    @property
    def baudrate(self) -> float:
        """The line rate [bit/s] (setting it changes the bus's rate, as a real port would)."""
        return self.bus.baudrate

    @baudrate.setter
    def baudrate(self, value: float) -> None:
        self.bus.baudrate = float(value)

    def _check(self) -> None:
        if not self.is_open:
            raise PortUnplugged("the simulated port is closed")
        self.bus.faults.check_port(self.bus, self.bus.clock.now())

    def open(self) -> None:
        """Re-open after :meth:`close`."""
        self.is_open = True

    def close(self) -> None:
        """Close the port (the bus and its servos keep running)."""
        self.is_open = False

    def write(self, data: bytes | bytearray | Sequence[int]) -> int:
        """Send ``data``; returns its full length."""
        self._check()
        raw = bytes(data)
        bus = self.bus
        if bus.clock.stepped:
            now = bus.clock.now()
            if bus.wire_free > now:
                # The previous TX still occupies the line: this write waits for it (its own
                # bytes then go out at once and are paid for by the next write or read).
                bus.clock.advance(bus.wire_free - now)
        self.written.append(raw)
        self.transmit(raw)
        self.tx_bytes += len(raw)
        return len(raw)

    def transmit(self, data: bytes) -> None:
        """Put the host's bytes on the line now (or after the bytes still being sent) — with
        the echo of an echoing adapter and a pending :meth:`corrupt_next_tx` applied.  The pty
        server hands its client's bytes over here too, so both ends behave alike."""
        bus = self.bus
        if self._noise is not None and data:
            index, xor = self._noise
            self._noise = None
            k = min(index, len(data) - 1)
            data = data[:k] + bytes([data[k] ^ xor]) + data[k + 1 :]
        if self.echo and data:
            # The echo is the line itself: byte k is back once it has crossed the wire
            # (bus.inject's timing), before any servo can have answered the packet.
            bus.inject(data, max(bus.clock.now(), bus.wire_free))
        bus.host_write(data)

    def corrupt_next_tx(self, index: int, xor: int = 0x01) -> None:
        """Line noise: byte ``index`` of the host's next write (its last byte if the write is
        shorter) reaches the line XOR ``xor`` — the servos hear the corrupted byte, and an
        echoing adapter returns it."""
        if not 0 < xor <= 0xFF or index < 0:
            raise ValueError(
                f"corrupt_next_tx: index must be >= 0 and xor 1..255 (got {index}, {xor})"
            )
        self._noise = (index, xor)

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes that have arrived (possibly none)."""
        self._check()
        bus = self.bus
        data = bus.host_read(size)
        if not data and bus.clock.stepped:
            # Wait, at most one poll quantum, for as many of the wanted bytes as will arrive.
            now = bus.clock.now()
            nxt = bus.next_arrival(size)
            # At least a few of the float's steps at ``now``: past ~10⁷ s 1 ns is below one
            # (3.7e-9 s at 3.2e7 s) and adding it would leave the clock where it is, for ever.
            least = max(1e-9, 4.0 * math.ulp(now))
            step = bus.poll_quantum if nxt is None else min(bus.poll_quantum, max(least, nxt - now))
            bus.clock.advance(step)
            data = bus.host_read(size)
        self.rx_bytes += len(data)
        return data

    @property
    def in_waiting(self) -> int:
        """Bytes ready to read."""
        self._check()
        return self.bus.visible()

    def reset_input_buffer(self) -> None:
        """Discard what has arrived (bytes still on the line arrive later, as on hardware)."""
        self._check()
        self.bus.discard_input()

    def flush(self) -> None:
        """Wait until the bytes written have left (a stepped clock jumps there)."""
        self._check()
        bus = self.bus
        if bus.clock.stepped and bus.wire_free > bus.clock.now():
            bus.clock.advance(bus.wire_free - bus.clock.now())

    def reset_output_buffer(self) -> None:
        """Nothing is buffered on the way out."""
