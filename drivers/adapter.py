"""USB-serial adapter checks: the FTDI latency timer (16 ms by default caps a loop at ~60 Hz).

The sysfs root is a parameter so tests can give a directory tree instead of ``/sys``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["LatencyTimer", "latency_warning", "read_latency_timer", "request_low_latency"]


@dataclass(frozen=True)
class LatencyTimer:
    """An FTDI adapter's latency timer.

    Attributes:
        tty: Kernel device name (``ttyUSB0``).
        path: The sysfs file.
        latency: The timer [s].
    """

    tty: str
    path: Path
    latency: float


def _tty_name(port: str) -> str:
    return os.path.basename(os.path.realpath(port)) if port.startswith("/") else port


def read_latency_timer(port: str, sysfs_root: str = "/sys") -> LatencyTimer | None:
    """The latency timer of the FTDI adapter behind ``port``; None if not an FTDI device."""
    tty = _tty_name(port)
    path = Path(sysfs_root) / "bus" / "usb-serial" / "devices" / tty / "latency_timer"
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    try:
        ms = int(text)
    except ValueError:
        return None
    return LatencyTimer(tty, path, ms / 1000.0)


def latency_warning(port: str, sysfs_root: str = "/sys") -> str | None:
    """A warning with the fix when the FTDI latency timer is above 1 ms, else None."""
    lt = read_latency_timer(port, sysfs_root)
    if lt is None or lt.latency <= 0.001:
        return None
    return (
        f"{port}: FTDI latency timer is {lt.latency * 1e3:.0f} ms (every reply waits for it; "
        f"≤ {1 / (lt.latency + 0.001):.0f} ticks/s). Fix now: "
        f"`echo 1 | sudo tee {lt.path}`; persist: udev rule "
        'ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", ATTR{latency_timer}="1"'
    )


def request_low_latency(port: str, sysfs_root: str = "/sys") -> bool:
    """Set the FTDI latency timer to 1 ms if we may write it (root or a udev-granted file).
    True when it now reads 1 ms."""
    lt = read_latency_timer(port, sysfs_root)
    if lt is None:
        return False
    try:
        lt.path.write_text("1\n")
    except OSError:
        return False
    now = read_latency_timer(port, sysfs_root)
    return now is not None and now.latency <= 0.001
