"""Time budgets for bus transactions: wire time + return delays + the bus's ``timeout``.

The SDKs wait ``tx_time_per_byte · bytes + 2 · 16 + 2`` ms for every status packet (≈ 34 ms,
PROTOCOL.md §7.4).  motiond waits for what the wire physically needs (the request's and the
replies' bytes at the baud rate), one Return Delay Time per status packet, plus the bus's
``timeout``: the allowance for the USB adapter's latency timer and host scheduling jitter.

At start-up the servos' Return Delay Time is not known yet (factory default 500 µs on
Dynamixel X, up to 508 µs), so :meth:`TimeoutBudget.at_startup` assumes the largest one until
the configuration has written the configured value.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import ConfigurationError

__all__ = [
    "BITS_PER_BYTE",
    "MAX_RETURN_DELAY",
    "TimeoutBudget",
    "dxl2_tick_time",
    "feetech_tick_time",
]

BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop
MAX_RETURN_DELAY = 508e-6
"""The longest Return Delay Time a servo can be set to [s] (254 × 2 µs; Dynamixel factory
default 250 × 2 µs = 500 µs, e-Manual "Return Delay Time")."""


@dataclass(frozen=True)
class TimeoutBudget:
    """Per-bus timing model.

    Attributes:
        baud: Bus rate [bit/s].
        return_delay: The servos' return delay [s] (paid once per status packet).
        timeout: Allowance per transaction beyond the wire time and the return delays [s]:
            it must cover the adapter's latency timer (1 ms when set right, 16 ms on an
            un-tuned FTDI) and the host's scheduling jitter.
    """

    baud: int
    return_delay: float = 0.0
    timeout: float = 0.004

    def __post_init__(self) -> None:
        if self.baud <= 0:
            raise ConfigurationError(f"baud must be positive (got {self.baud})")
        if self.return_delay < 0 or self.timeout < 0:
            raise ConfigurationError("return_delay and timeout must be ≥ 0 [s]")

    def at_startup(self) -> TimeoutBudget:
        """The budget while the servos' Return Delay Time is unknown (before configuration
        wrote it): each status packet may wait the longest one, :data:`MAX_RETURN_DELAY`."""
        return TimeoutBudget(self.baud, max(self.return_delay, MAX_RETURN_DELAY), self.timeout)

    @property
    def byte_time(self) -> float:
        """Time for one byte on the wire [s]."""
        return BITS_PER_BYTE / self.baud

    def wire_time(self, nbytes: int) -> float:
        """Time for ``nbytes`` on the wire [s]."""
        return nbytes * self.byte_time

    def reply_timeout(self, tx_bytes: int, rx_bytes: int, replies: int = 1) -> float:
        """How long to wait, from handing ``tx_bytes`` to the OS, for ``rx_bytes`` of status in
        ``replies`` packets [s]."""
        return self.wire_time(tx_bytes + rx_bytes) + replies * self.return_delay + self.timeout


def dxl2_tick_time(n: int, baud: int, return_delay: float, *, fast: bool) -> float:
    """Theoretical wire time of one Dynamixel 2.0 tick (PROTOCOL.md §6) [s]: Sync Read of
    126..135 (10 bytes) + Sync Write of Goal Position (4 bytes)."""
    t = 10.0 / baud
    if fast:
        read = (14 + n) + (8 + n * 14)
        rd = return_delay
    else:
        read = (14 + n) + n * 21
        rd = n * return_delay
    write = 14 + 5 * n
    return (read + write) * t + rd


def feetech_tick_time(n: int, baud: int) -> float:
    """Theoretical wire time of one Feetech tick (PROTOCOL.md §6) [s]: Sync Read of 56..70
    (15 bytes) + Sync Write of Goal Position (2 bytes), return delay 0."""
    return ((8 + n) + n * 21 + (8 + 3 * n)) * 10.0 / baud
