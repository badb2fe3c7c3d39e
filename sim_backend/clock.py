"""Clocks: the virtual (stepped) clock of deterministic tests, and real monotonic time.

Every part of the simulator reads time through a :class:`Clock`, so a test can run the unmodified
vendor SDKs, the wire model and the servo firmware on a :class:`VirtualClock` whose time only
moves when something advances it: the SDKs' own timeouts then run unchanged but cost no real time.
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "RealTimeClock", "VirtualClock"]


@runtime_checkable
class Clock(Protocol):
    """A monotonic clock in seconds."""

    def now(self) -> float:
        """The current time in [s] (monotonic; the origin is arbitrary)."""
        ...

    def advance(self, dt: float) -> None:
        """Let ``dt`` [s] pass (a virtual clock jumps; a real clock waits)."""
        ...

    @property
    def stepped(self) -> bool:
        """True when time moves only by :meth:`advance` (virtual time)."""
        ...


class VirtualClock:
    """Stepped time: ``now()`` changes only through :meth:`advance` or :meth:`advance_to`.

    Args:
        start: The initial time in [s].
    """

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)

    @property
    def stepped(self) -> bool:
        """Always True."""
        return True

    def now(self) -> float:
        """The current virtual time in [s]."""
        return self._now

    def advance(self, dt: float) -> None:
        """Move time forward by ``dt`` [s] (must be ≥ 0)."""
        if not dt >= 0.0:
            raise ValueError(f"a clock only moves forward: dt must be >= 0 s (got {dt!r})")
        self._now += dt

    def advance_to(self, t: float) -> None:
        """Move time forward to ``t`` [s]; a time in the past leaves the clock unchanged."""
        if t > self._now:
            self._now = t

    def now_ms(self) -> float:
        """The current time in [ms], the unit of the SDKs' ``PortHandler.getCurrentTime``."""
        return self._now * 1000.0


class RealTimeClock:
    """Real monotonic time (``time.monotonic``) behind the :class:`Clock` interface."""

    def __init__(self) -> None:
        self._origin = time.monotonic()

    @property
    def stepped(self) -> bool:
        """Always False."""
        return False

    def now(self) -> float:
        """Seconds since this clock was made [s]."""
        return time.monotonic() - self._origin

    def advance(self, dt: float) -> None:
        """Sleep ``dt`` [s] (used only by interactive runs, never by the stepped tests)."""
        if dt > 0.0:
            time.sleep(dt)

    def advance_to(self, t: float) -> None:
        """Sleep until ``now() >= t``."""
        self.advance(t - self.now())

    def now_ms(self) -> float:
        """The current time in [ms]."""
        return self.now() * 1000.0
