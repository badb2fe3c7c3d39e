"""The HTTP + WebSocket API of a running motiond (OpenAPI at ``/docs``).

:func:`create_app` builds the FastAPI application around any :class:`~motiond.daemon.service.
RigService`; :class:`ApiServer` serves it with uvicorn in a thread of its own (its own event
loop), on a Unix socket by default and optionally on TCP. The server only reads snapshots, submits
commands and reads the event log, so it never blocks the control loop.
"""

from motiond.daemon.api.app import create_app
from motiond.daemon.api.server import ApiConfigError, ApiServer, ApiSettings, default_socket_path

__all__ = ["ApiConfigError", "ApiServer", "ApiSettings", "create_app", "default_socket_path"]
