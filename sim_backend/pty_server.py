"""Serve a simulated bus on a pseudo-terminal, so the unmodified SDKs (or any serial tool)
open it by path like ``/dev/ttyUSB0`` (PROTOCOL.md §7.1).

The server keeps its own slave descriptor open (otherwise the master reads EIO whenever the
client closes and re-opens the device, as ``PortHandler.setBaudRate`` does), runs the bus on a
:class:`RealTimeClock`, feeds the host's bytes to the line when they arrive, and writes the
servos' bytes to the master when the wire model says they have arrived. The baud rate the
client sets with termios is applied to the line. With ``bus.port.echo`` set, the client also
reads back every byte it wrote, before the reply (an echoing half-duplex adapter).
"""

from __future__ import annotations

import errno
import os
import select
import termios
import threading
import tty
from collections.abc import Callable
from pathlib import Path

from .bus import SimulatedBus

__all__ = ["PtyServer"]

_SPEEDS = {
    getattr(termios, f"B{rate}"): rate
    for rate in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                 1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)
    if hasattr(termios, f"B{rate}")
}  # fmt: skip
POLL = 0.5e-3  # [s] the longest the loop sleeps while nothing happens


class PtyServer:
    """A pty in front of one simulated bus.

    Args:
        bus: The bus; its clock should be a :class:`~motiond.sim_backend.clock.RealTimeClock`.
        link: Optional path of a symlink to the slave (e.g. ``/tmp/ttySIM0``), kept pointing
            at the current slave across simulated unplugs.
        lock: The lock serialising access to the bus (default: a new one).
        on_replug: Called with the new slave path when an unplugged port comes back.
        on_serve: Called first in the serving thread (e.g. to raise that thread's priority:
            the simulated servos stand in for hardware that a busy host never delays).
    """

    def __init__(
        self,
        bus: SimulatedBus,
        link: str | Path | None = None,
        lock: threading.Lock | None = None,
        on_replug: Callable[[str], None] | None = None,
        on_serve: Callable[[], None] | None = None,
    ) -> None:
        self.bus = bus
        self.on_serve = on_serve
        self.link = Path(link) if link is not None else None
        self.master = -1
        self.slave = -1
        self.path = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        # Hold it to change the bus (faults) while serving; share one between servers whose
        # buses drive one rig.
        self.lock = lock if lock is not None else threading.Lock()
        self.on_replug = on_replug

    def check_link(self) -> None:
        """Refuse a link path that holds something else than an earlier run's pty link.

        ``link`` is replaced by a symlink to the pty and removed at :meth:`stop`: a device
        node, a file or a symlink to a real adapter (a udev ``/dev/serial/by-id/`` name) there
        would be lost.

        Raises:
            FileExistsError: the path holds something that is not a link to a pty.
        """
        link = self.link
        if link is None or not os.path.lexists(link):
            return
        if link.is_symlink():
            target = os.readlink(link)
            if target.startswith("/dev/pts/") or not os.path.exists(link):
                return  # an earlier run's link (or a dangling one): safe to point anew
            what = f"a symlink to {target}"
        else:
            what = "a device node" if link.is_char_device() else "a file or folder"
        raise FileExistsError(
            f"{link} is {what}, not a link this simulator made: it would be replaced by a link "
            "to the pty and removed at exit. Give the bus another port: path (e.g. "
            "/tmp/sim/main) or use --link-dir DIR"
        )

    def open(self) -> str:
        """Create the pty; return the slave's path."""
        self.check_link()
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".tmp")
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(self.path)
            tmp.replace(self.link)
        return self.path

    def close(self) -> None:
        """Close both ends (a client sees the device vanish)."""
        for fd in (self.master, self.slave):
            if fd >= 0:
                os.close(fd)
        self.master = self.slave = -1

    def start(self) -> str:
        """Open the pty and serve it from a background thread; return the slave's path."""
        path = self.open()
        ready = threading.Event()
        self._thread = threading.Thread(
            target=self.serve, args=(ready,), name="motiond-sim-pty", daemon=True
        )
        self._thread.start()
        ready.wait()  # its set-up (``on_serve``) done before the pty is announced
        return path

    def stop(self) -> None:
        """Stop serving and close the pty."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.close()
        link = self.link
        if link is not None and link.is_symlink() and os.readlink(link) == self.path:
            link.unlink()  # ours still: another run may have taken the path meanwhile

    def _unplugged(self) -> bool:
        return self.bus.faults.unplugged(self.bus, self.bus.clock.now())

    def _apply_termios_speed(self) -> None:
        try:
            speed = termios.tcgetattr(self.slave)[5]
        except termios.error:
            return
        rate = _SPEEDS.get(speed)
        if rate is not None and rate != self.bus.baudrate:
            self.bus.baudrate = float(rate)

    def serve(self, ready: threading.Event | None = None) -> None:
        """Serve until :meth:`stop` (runs in the caller's thread; ``ready`` is set once
        ``on_serve`` has run)."""
        if self.on_serve is not None:
            self.on_serve()
        if ready is not None:
            ready.set()
        bus = self.bus
        while not self._stop.is_set():
            with self.lock:
                if self._unplugged():
                    if self.master >= 0:
                        self.close()
                    wait = POLL
                else:
                    if self.master < 0:
                        path = self.open()  # re-plugged: a new device node, the link follows
                        if self.on_replug is not None:
                            self.on_replug(path)
                    self._pump()
                    nxt = bus.next_arrival()
                    now = bus.clock.now()
                    wait = POLL if nxt is None else max(0.0, min(POLL, nxt - now))
            if self.master >= 0:
                select.select([self.master], [], [], wait)
            else:
                self._stop.wait(wait)

    def _pump(self) -> None:
        bus = self.bus
        try:
            data = os.read(self.master, 4096)
        except BlockingIOError:
            data = b""
        except OSError as exc:  # pragma: no cover - the slave is ours, so no EIO expected
            if exc.errno != errno.EIO:
                raise
            data = b""
        # After the read: a client sets the rate before it writes, so the rate read now is the
        # one its bytes were sent at.
        self._apply_termios_speed()
        if data:
            bus.port.transmit(data)  # the adapter's echo (bus.port.echo) and line noise too
        now = bus.clock.now()
        bus.run_until(now)
        # Hand over what arrives within the next poll period now: one wake-up per reply,
        # not one per byte, at the cost of ≤ POLL early delivery.
        out = bus.host_read_until(now + POLL, 1 << 16)
        while out:
            try:
                written = os.write(self.master, out)
            except BlockingIOError:
                select.select([], [self.master], [], POLL)
                continue
            out = out[written:]
