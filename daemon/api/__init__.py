"""The HTTP + WebSocket API of a running motiond (OpenAPI at ``/docs``).

:func:`create_app` builds the FastAPI application around any :class:`~motiond.daemon.service.
RigService`; :class:`ApiServer` serves it with uvicorn in a thread of its own (its own event
loop), on a Unix socket by default and optionally on TCP. The server only reads snapshots, submits
commands and reads the event log, so it never blocks the control loop.

The server's names are imported on first use, so that clients (which only need
:func:`default_socket_path`) do not pay for importing FastAPI and uvicorn.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from motiond.daemon.api.paths import default_socket_path, is_loopback, runtime_dirs

if TYPE_CHECKING:
    from motiond.daemon.api.app import create_app
    from motiond.daemon.api.server import ApiConfigError, ApiServer, ApiSettings

__all__ = [
    "ApiConfigError",
    "ApiServer",
    "ApiSettings",
    "create_app",
    "default_socket_path",
    "is_loopback",
    "runtime_dirs",
]


def __getattr__(name: str) -> Any:
    if name == "create_app":
        from motiond.daemon.api import app

        return app.create_app
    if name in ("ApiConfigError", "ApiServer", "ApiSettings"):
        from motiond.daemon.api import server

        return getattr(server, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
