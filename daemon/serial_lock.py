"""One process per serial port: the daemon and ``motiond torque-off`` lock the port they open.

Two programs writing one servo bus fight: each one's goals and torque commands undo the
other's.  :func:`open_locked` opens a port the drivers' way
(:func:`motiond.drivers.ports.open_serial`) and takes an exclusive advisory lock on it
(``flock(LOCK_EX | LOCK_NB)``, what pyserial's ``exclusive=True`` takes too), so a second
``motiond`` on the same port, or ``motiond torque-off`` while the daemon runs, is refused with a
message instead of fighting.  The kernel drops the lock when the process ends, however it ends
(SIGKILL included): a killed daemon never leaves the port locked.
"""

from __future__ import annotations

import fcntl

from motiond import drivers
from motiond.drivers.ports import open_serial

__all__ = ["PortInUse", "open_locked"]


class PortInUse(drivers.PortLost):
    """Another process holds the port's lock (another motiond, or ``motiond torque-off``)."""


def open_locked(port: str, baud: int) -> drivers.SerialLike:
    """Open ``port`` at ``baud`` [bit/s] and lock it for this process.

    Raises:
        PortInUse: another process has it locked (nothing was sent on it).
        PortLost: it cannot be opened (missing, permissions; the drivers' message).
    """
    ser = open_serial(port, baud)
    fileno = getattr(ser, "fileno", None)  # pyserial's Serial has one; SerialLike need not
    if fileno is None:
        return ser
    try:
        fcntl.flock(fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        ser.close()
        raise PortInUse(
            f"{port} is in use by another process that locked it (a running motiond, or "
            "motiond torque-off); stop that one first — motionctl stop, or "
            "systemctl stop motiond"
        ) from None
    except OSError:
        pass  # a device or filesystem without flock: nothing to lock, as before
    return ser
