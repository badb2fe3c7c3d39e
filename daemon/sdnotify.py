"""The systemd notification protocol (``sd_notify(3)``), with the standard library only.

A service started with ``Type=notify`` tells systemd that it is ready, that it is still alive
(the watchdog) and that it is stopping by sending short ``KEY=VALUE`` datagrams to the socket
named in ``$NOTIFY_SOCKET``. The socket is a filesystem path (``/run/systemd/notify``), an
abstract-namespace name written with a leading ``@``, or (systemd ≥ 253, in VMs) a vsock
address ``vsock:CID:PORT``.

Without ``$NOTIFY_SOCKET`` (not started by systemd) every call is a no-op that returns False, so
the daemon can call these unconditionally. A failed send is never an exception either: losing a
notification must not bring the rig down; the caller learns it from the return value.

Example::

    from motiond.daemon import sdnotify

    period = sdnotify.watchdog_period()  # [s], None when systemd does not watch us
    sdnotify.ready()                     # once the servos are up and the loop runs
    ...                                  # the loop calls sdnotify.watchdog() every period / 2
    sdnotify.stopping()
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping

__all__ = [
    "notify",
    "ready",
    "reloading",
    "status",
    "stopping",
    "watchdog",
    "watchdog_period",
]


def _address(spec: str) -> tuple[int, str | bytes | tuple[int, int]] | None:
    """The socket family and address that ``$NOTIFY_SOCKET`` names, or None if unusable."""
    if spec.startswith("@"):
        # Abstract namespace: the leading "@" stands for the NUL byte.
        return socket.AF_UNIX, b"\0" + spec[1:].encode()
    if spec.startswith("/"):
        return socket.AF_UNIX, spec
    if spec.startswith("vsock:") and hasattr(socket, "AF_VSOCK"):
        parts = spec.split(":")
        if len(parts) == 3 and parts[1].isdigit() and parts[2].isdigit():
            return socket.AF_VSOCK, (int(parts[1]), int(parts[2]))
    return None


def notify(state: str, env: Mapping[str, str] | None = None) -> bool:
    """Send ``state`` (newline-separated ``KEY=VALUE`` assignments) to systemd.

    Args:
        state: e.g. ``"READY=1"``, ``"WATCHDOG=1"``, ``"STATUS=running at 200 Hz"``.
        env: the environment to read ``NOTIFY_SOCKET`` from (default: ``os.environ``).

    Returns:
        True if the datagram was sent; False when there is no notify socket, it cannot be
        reached, or ``state`` is empty.
    """
    environ = os.environ if env is None else env
    spec = environ.get("NOTIFY_SOCKET", "")
    if not spec or not state:
        return False
    target = _address(spec)
    if target is None:
        return False
    family, address = target
    try:
        with socket.socket(family, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as sock:
            sock.connect(address)
            payload = state.encode()
            return sock.send(payload) == len(payload)
    except OSError:
        return False


def ready(env: Mapping[str, str] | None = None) -> bool:
    """Tell systemd that start-up is complete (``READY=1``) and give it our PID."""
    return notify(f"READY=1\nMAINPID={os.getpid()}", env)


def watchdog(env: Mapping[str, str] | None = None) -> bool:
    """Feed the watchdog (``WATCHDOG=1``); call it at least every :func:`watchdog_period`."""
    return notify("WATCHDOG=1", env)


def stopping(env: Mapping[str, str] | None = None) -> bool:
    """Tell systemd that the service is shutting down (``STOPPING=1``)."""
    return notify("STOPPING=1", env)


def reloading(env: Mapping[str, str] | None = None) -> bool:
    """Tell systemd that the service is reloading its configuration (``RELOADING=1``)."""
    return notify("RELOADING=1", env)


def status(text: str, env: Mapping[str, str] | None = None) -> bool:
    """Set the one-line status ``systemctl status`` shows (``STATUS=...``).

    Newlines in ``text`` would start new assignments, so they are replaced by spaces.
    """
    line = " ".join(text.splitlines())
    return notify(f"STATUS={line}", env)


def watchdog_period(env: Mapping[str, str] | None = None) -> float | None:
    """The watchdog timeout systemd enforces on this process [s], or None if there is none.

    Read from ``$WATCHDOG_USEC`` [µs]; when ``$WATCHDOG_PID`` is set and is not this process
    (the variables were inherited by a child), there is no watchdog for us. The caller should
    feed the watchdog at least twice per period (``sd_watchdog_enabled(3)``).
    """
    environ = os.environ if env is None else env
    usec = environ.get("WATCHDOG_USEC", "")
    if not usec.isdigit() or int(usec) == 0:
        return None
    pid = environ.get("WATCHDOG_PID", "")
    if pid and (not pid.isdigit() or int(pid) != os.getpid()):
        return None
    return int(usec) / 1e6
