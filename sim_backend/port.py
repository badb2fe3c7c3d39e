"""The host's end of a simulated bus: the subset of ``serial.Serial`` the SDKs use."""

from __future__ import annotations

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
    """

    def __init__(self, bus: SimulatedBus) -> None:
        self.bus = bus
        self.is_open = True
        self.timeout = 0.0
        self.tx_bytes = 0
        self.rx_bytes = 0
        self.written: deque[bytes] = deque(maxlen=64)  # the last writes, for inspection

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
        bus.host_write(raw)
        self.tx_bytes += len(raw)
        return len(raw)

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes that have arrived (possibly none)."""
        self._check()
        bus = self.bus
        data = bus.host_read(size)
        if not data and bus.clock.stepped:
            # Wait, at most one poll quantum, for as many of the wanted bytes as will arrive.
            now = bus.clock.now()
            nxt = bus.next_arrival(size)
            step = bus.poll_quantum if nxt is None else min(bus.poll_quantum, max(1e-9, nxt - now))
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
