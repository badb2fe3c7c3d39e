"""The fixed-rate tick scheduler: absolute deadlines on an injected monotonic clock.

Tick ``k`` is released at ``t0 + k·period`` — computed from the tick index, never by adding
periods to the last wake-up — so sleep overshoot does not accumulate (no drift).  A tick that
overruns past one or more later deadlines does not trigger a burst of catch-up ticks: those
deadlines are counted as *missed* and the next release is the first deadline still ahead, so the
loop stays phase-locked to ``t0``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Release", "TickScheduler"]


@dataclass(frozen=True)
class Release:
    """One tick's release.

    Attributes:
        index: the deadline index ``k`` (counts missed deadlines too).
        scheduled: the scheduled release time ``t0 + k·period`` [s].
        actual: when the tick actually started [s].
        missed: deadlines missed since the previous release (0 normally): 1 when the previous
            tick overran this release, more when whole periods were skipped.
    """

    index: int
    scheduled: float
    actual: float
    missed: int

    @property
    def lateness(self) -> float:
        """Release jitter: ``actual − scheduled`` [s] (≥ 0 with a well-behaved sleep)."""
        return self.actual - self.scheduled


class TickScheduler:
    """Releases ticks at a fixed rate.

    Args:
        period: tick period [s] (> 0).
        now: the monotonic clock [s].
        sleep_until: blocks until the clock reads at least its argument [s]; in stepped tests it
            advances a virtual clock.
        start: time of tick 0 [s]; default: ``now()`` at the first :meth:`wait`.
    """

    def __init__(
        self,
        period: float,
        now: Callable[[], float],
        sleep_until: Callable[[float], None],
        start: float | None = None,
    ) -> None:
        if not (period > 0.0 and math.isfinite(period)):
            raise ValueError(f"period must be a finite number > 0 s (got {period!r})")
        self.period = period
        self._now = now
        self._sleep_until = sleep_until
        self._t0 = start
        self._next = 0

    @property
    def origin(self) -> float | None:
        """Time of tick 0 [s] (None before the first release)."""
        return self._t0

    def wait(self) -> Release:
        """Block until the next deadline and return its release."""
        if self._t0 is None:
            self._t0 = self._now()
        k = self._next
        deadline = self._t0 + k * self.period
        t = self._now()
        missed = 0
        if t > deadline:
            # The previous tick overran this release: a deadline miss.  Within one period the
            # tick starts late at once; further behind, the passed deadlines are skipped and the
            # tick waits for the first one still ahead (no burst of catch-up ticks).
            missed = 1
            if t > deadline + self.period:
                ahead = math.floor((t - self._t0) / self.period) + 1
                missed = ahead - k
                k = ahead
                deadline = self._t0 + k * self.period
        if t < deadline:
            self._sleep_until(deadline)
            t = self._now()
        self._next = k + 1
        return Release(k, deadline, t, missed)
