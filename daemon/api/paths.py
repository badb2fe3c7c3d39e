"""Where a motiond API listens by default (light: the client imports it, not the server)."""

from __future__ import annotations

import ipaddress
import os
import re
from collections.abc import Mapping
from pathlib import Path

__all__ = ["default_socket_path", "is_loopback", "runtime_dirs", "socket_name"]


def runtime_dirs(env: Mapping[str, str] | None = None) -> list[Path]:
    """The folders that hold motiond's sockets, most specific first:
    ``$XDG_RUNTIME_DIR/motiond`` (a user session, when set) and ``/run/motiond`` (a service)."""
    environ = os.environ if env is None else env
    runtime = environ.get("XDG_RUNTIME_DIR", "")
    dirs = [Path(runtime) / "motiond"] if runtime.startswith("/") else []
    return [*dirs, Path("/run/motiond")]


def default_socket_path(rig: str, env: Mapping[str, str] | None = None) -> Path:
    """Where the API of rig ``rig`` listens by default.

    ``$XDG_RUNTIME_DIR/motiond/<rig>.sock`` when the variable is set (a user session), else
    ``/run/motiond/<rig>.sock`` (a system service with ``RuntimeDirectory=motiond``). Characters
    other than letters, digits, ``.``, ``_`` and ``-`` in the name become ``_``.
    """
    return runtime_dirs(env)[0] / socket_name(rig)


def socket_name(rig: str) -> str:
    """The socket file name of rig ``rig`` (``luxo.sock``)."""
    return (re.sub(r"[^A-Za-z0-9._-]", "_", rig) or "motiond") + ".sock"


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (``127.0.0.0/8``, ``::1``, ``localhost``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False
