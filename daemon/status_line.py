"""The daemon's periodic status: a live line on a terminal, plain lines in a log.

On a terminal one line is redrawn in place (``\\r`` … ``ESC[K``) once a second. Anything else
written meanwhile would be glued onto it, so log records go through :meth:`StatusLine.handler`,
which clears the line, writes the record on its own line and draws the status again below it.
When standard output is not a terminal (a systemd service, a log file) the status is one plain,
time-stamped line every :data:`LOG_PERIOD` seconds: enough to see that the daemon lives and how
it runs, without a log that grows by a line per second forever.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import TextIO

from motiond.daemon.telemetry import Status

__all__ = ["LOG_PERIOD", "TERMINAL_PERIOD", "StatusLine", "status_text"]

TERMINAL_PERIOD = 1.0
"""How often the live line is redrawn on a terminal [s]."""

LOG_PERIOD = 10.0
"""How often a plain status line is written when standard output is not a terminal [s]."""


def status_text(snap: Status, socket: str = "") -> str:
    """One line of state: ESM states, achieved rate, jitter, misses, faults (and, given the
    API ``socket``, the command to send an event)."""
    timing = snap.timing
    states = " ".join(f"{m}={s}" for m, s in (snap.esm.states if snap.esm else {}).items())
    return (
        f"{snap.rig}: {snap.state} {states} | "
        f"{timing.achieved_rate_hz:.1f} Hz, jitter p99 {timing.jitter_ms.p99:.2f} ms, "
        f"{timing.deadline_misses} missed | {len(snap.faults)} fault(s)"
        + (f" | motionctl --socket {socket} event hop" if socket else "")
    )


class StatusLine:
    """The status output of one daemon run.

    Args:
        out: where the status goes (standard output).
        live: redraw one line in place (a terminal) instead of writing plain lines.
        period: seconds between two status lines; 0 for none.
        clock: wall-clock time for the plain lines' time stamps [s since the epoch].
    """

    def __init__(
        self,
        out: TextIO,
        live: bool,
        period: float,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if not period >= 0.0:
            raise ValueError(f"the status period must be >= 0 s (got {period!r})")
        self.out = out
        self.live = live
        self.period = period
        self._clock = clock
        self._lock = threading.RLock()
        self._drawn = ""  # the live line on screen now, "" when none

    def every(self, rate: float) -> int:
        """Ticks between two status lines at loop ``rate`` [Hz]; 0 for never."""
        return max(1, round(self.period * rate)) if self.period > 0.0 else 0

    def show(self, text: str) -> None:
        """Draw ``text`` as the live line, or write it as a plain time-stamped line."""
        with self._lock:
            if self.live:
                self.out.write("\r" + text + "\x1b[K")
                self._drawn = text
            else:
                stamp = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(self._clock()))
                self.out.write(f"{stamp} {text}\n")
            self.out.flush()

    def clear(self) -> None:
        """Take the live line off the screen (before something else is written)."""
        with self._lock:
            if self._drawn:
                self.out.write("\r\x1b[K")
                self.out.flush()

    def redraw(self) -> None:
        """Draw the live line again (after something else was written)."""
        with self._lock:
            if self._drawn:
                self.out.write("\r" + self._drawn + "\x1b[K")
                self.out.flush()

    def end(self) -> None:
        """Leave the live line where it is and go to the next line (the daemon stops)."""
        with self._lock:
            if self._drawn:
                self.out.write("\n")
                self.out.flush()
                self._drawn = ""

    def handler(self, stream: TextIO, fmt: str) -> logging.Handler:
        """A logging handler writing to ``stream`` that never glues a record onto the live
        line: it clears the line, writes the record, and draws the line again."""
        return _AroundStatus(self, stream, fmt)


class _AroundStatus(logging.StreamHandler):  # type: ignore[type-arg]
    def __init__(self, status: StatusLine, stream: TextIO, fmt: str) -> None:
        super().__init__(stream)
        self.status = status
        self.setFormatter(logging.Formatter(fmt))

    def emit(self, record: logging.LogRecord) -> None:
        with self.status._lock:
            self.status.clear()
            super().emit(record)
            self.status.redraw()
