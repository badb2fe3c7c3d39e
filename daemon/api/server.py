"""Serving the API: uvicorn in a thread of its own, on a Unix socket and optionally on TCP.

The server thread runs its own asyncio event loop, so nothing a client does (a slow reader, a
burst of requests) can delay the control loop beyond sharing the interpreter. The Unix socket is
created with mode 0660 before it listens (no window with a wider mode), a stale socket left by a
crashed daemon is replaced, and a live one is never stolen. TCP on a loopback address may carry a
token; any other address must (refused otherwise). :func:`dashboard_url` is the address a
browser opens the dashboard at (``motiond --dashboard`` prints it).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import stat
import threading
import urllib.parse
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import uvicorn
import uvicorn.config
from starlette.types import ASGIApp
from uvicorn.protocols.http.h11_impl import H11Protocol

from motiond.daemon.api.app import create_app
from motiond.daemon.api.auth import MIN_TOKEN_LENGTH, BearerTokenMiddleware, BodyLimitMiddleware
from motiond.daemon.api.guard import BrowserGuardMiddleware
from motiond.daemon.api.paths import default_socket_path, is_loopback
from motiond.daemon.service import RigService

__all__ = [
    "ApiConfigError",
    "ApiServer",
    "ApiSettings",
    "dashboard_url",
    "default_socket_path",
    "is_loopback",
    "listener_apps",
]

_MAX_UDS_PATH = 107  # bytes: sun_path is 108 with the terminating NUL

DASHBOARD_PATH = "/dashboard/"
"""Where the daemon serves its browser dashboard."""

_WILDCARDS = frozenset({"", "0.0.0.0", "::", "[::]"})


def dashboard_url(host: str, port: int, token: str | None) -> str:
    """The URL a browser on this machine opens the dashboard at, the token in its query.

    ``dashboard_url("127.0.0.1", 8765, "abc")`` → ``http://127.0.0.1:8765/dashboard/?token=abc``.
    A wildcard listen address (``0.0.0.0``, ``::``) gives the loopback address: from another
    machine, put the robot's name in its place. The page's first load trades the token for a
    session cookie and drops it from the address bar (:mod:`motiond.daemon.api.auth`).

    Args:
        host: the listen address (``api.host``, or what was bound).
        port: the bound TCP port.
        token: the listener's token, or None (a loopback listener without one).
    """
    name = host.strip()
    if name in _WILDCARDS:
        name = "[::1]" if ":" in name else "127.0.0.1"
    elif ":" in name and not name.startswith("["):
        name = f"[{name}]"
    query = "" if token is None else "?" + urllib.parse.urlencode({"token": token})
    return f"http://{name}:{port}{DASHBOARD_PATH}{query}"


class ApiConfigError(ValueError):
    """The API cannot listen as configured (the message says why and what to do)."""


@dataclass(frozen=True)
class ApiSettings:
    """Where and how the API listens.

    Attributes:
        socket: Unix socket path, or None for no Unix socket.
        host: TCP address, or None for no TCP listener.
        port: TCP port with ``host`` (0: any free port, see :attr:`ApiServer.tcp_address`).
        token: bearer token for the TCP listener; required unless ``host`` is loopback.
        socket_mode: file mode of the Unix socket.
        command_timeout: how long a command waits for the loop's decision [s].
        max_streams: most WebSocket streams open at once, per listener.
        allow_origins: origins whose pages may act and open streams, beyond the daemon's own
            (``api.allow_origins``; see :mod:`motiond.daemon.api.guard`).
        header_timeout: longest time for a request's headers to arrive [s], from the connection
            or the end of the previous answer; then the connection is closed (slowloris).
        body_timeout: longest time for a request's body to arrive after its headers [s] (408).
        max_connections: most connections open at once, per listener; one more is closed at
            once.
    """

    socket: Path | None
    host: str | None = None
    port: int | None = None
    token: str | None = None
    socket_mode: int = 0o660
    command_timeout: float = 2.0
    max_streams: int = 32
    allow_origins: tuple[str, ...] = ()
    header_timeout: float = 10.0
    body_timeout: float = 10.0
    max_connections: int = 64

    def check(self) -> None:
        """Refuse unsafe or impossible settings.

        Raises:
            ApiConfigError: naming the setting and what to do.
        """
        for name in ("header_timeout", "body_timeout"):
            value = getattr(self, name)
            if not 0 < value <= 3600:
                raise ApiConfigError(f"{name} must be within (0, 3600] s (got {value!r})")
        if self.max_connections < self.max_streams + 1:
            raise ApiConfigError(
                f"max_connections ({self.max_connections}) must exceed max_streams "
                f"({self.max_streams}): streams are connections too"
            )
        if self.socket is None and self.host is None:
            raise ApiConfigError("the API has nowhere to listen: give a socket path or a host")
        if self.socket is not None and len(os.fsencode(self.socket)) > _MAX_UDS_PATH:
            raise ApiConfigError(
                f"socket path {self.socket} is longer than {_MAX_UDS_PATH} bytes, "
                "the limit of a Unix socket address; choose a shorter path"
            )
        if self.token is not None and len(self.token) < MIN_TOKEN_LENGTH:
            raise ApiConfigError(
                f"the API token (the variable api.token_env names, $MOTIOND_TOKEN by default) "
                f"must have at least {MIN_TOKEN_LENGTH} characters; make one with "
                "python -c 'import secrets; print(secrets.token_urlsafe(32))'"
            )
        if self.host is None:
            if self.port is not None:
                raise ApiConfigError("a port was given without a host; set host: 127.0.0.1")
            return
        if self.port is None or not 0 <= self.port <= 65535:
            raise ApiConfigError(f"port must be within 0–65535 (got {self.port!r})")
        if self.token is None and not is_loopback(self.host):
            raise ApiConfigError(
                f"refusing to listen on {self.host}:{self.port} without a token: anyone who can "
                "reach that address could move the rig. Set a token (e.g. in $MOTIOND_TOKEN) or "
                "listen on 127.0.0.1 only"
            )


def _bind_unix(path: Path, mode: int) -> socket.socket:
    """A bound (not yet listening) Unix stream socket at ``path`` with file mode ``mode``."""
    path.parent.mkdir(mode=0o750, parents=True, exist_ok=True)
    if path.exists() or path.is_symlink():
        if not stat.S_ISSOCK(path.lstat().st_mode):
            raise ApiConfigError(f"{path} exists and is not a socket; remove it or choose another")
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(str(path))
        except OSError:
            path.unlink()  # stale: left by a daemon that did not exit cleanly
        else:
            raise ApiConfigError(
                f"another process is serving on {path} (is motiond already running for this "
                "rig?); stop it or choose another socket"
            )
        finally:
            probe.close()
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.bind(str(path))
        # Before listen(): nobody can connect while the mode is still the umask's.
        os.chmod(path, mode)
    except OSError as exc:
        sock.close()
        raise ApiConfigError(f"cannot create the API socket {path}: {exc.strerror}") from exc
    return sock


def _bind_tcp(host: str, port: int) -> socket.socket:
    try:
        family, kind, proto, _, address = socket.getaddrinfo(
            host.strip("[]"), port, type=socket.SOCK_STREAM
        )[0]
        sock = socket.socket(family, kind, proto)
    except OSError as exc:
        raise ApiConfigError(f"cannot listen on {host}:{port}: {exc}") from exc
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
    except OSError as exc:
        sock.close()
        raise ApiConfigError(f"cannot listen on {host}:{port}: {exc.strerror}") from exc
    return sock


class _Server(uvicorn.Server):
    """A uvicorn server that says when it is listening."""

    def __init__(self, config: uvicorn.Config) -> None:
        super().__init__(config)
        self.listening = threading.Event()

    async def startup(self, sockets: list[socket.socket] | None = None) -> None:
        await super().startup(sockets)
        self.listening.set()


# uvicorn ≥ 0.35 drives websockets' Sans-I/O core; older ones only have its deprecated API.
_WS: Literal["websockets-sansio", "websockets"] = (
    "websockets-sansio" if "websockets-sansio" in uvicorn.config.WS_PROTOCOLS else "websockets"
)


class _GuardedH11(H11Protocol):
    """uvicorn's HTTP/1.1 protocol with a header deadline and a connection limit.

    uvicorn has no header timeout: a client that sends half a request line keeps its connection
    forever (its keep-alive timer is cancelled by the first byte). Here every connection must
    complete a request's headers within ``header_timeout`` of connecting or of the end of the
    previous answer, or it is closed; a connection beyond ``max_connections`` is closed at once.
    """

    header_timeout = 10.0
    max_connections = 64
    _deadline: asyncio.TimerHandle | None = None
    _armed_cycle: object = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        if len(self.connections) > self.max_connections:
            transport.close()
            return
        self._arm()

    def _arm(self) -> None:
        self._disarm()
        self._armed_cycle = self.cycle
        self._deadline = self.loop.call_later(self.header_timeout, self._on_deadline)

    def _disarm(self) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
            self._deadline = None

    def _on_deadline(self) -> None:
        self._deadline = None
        # A new request cycle since arming: its headers arrived in time.
        if self.cycle is self._armed_cycle and not self.transport.is_closing():
            self.transport.close()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm()

    def handle_websocket_upgrade(self, event: Any) -> None:
        self._disarm()  # the WebSocket protocol takes the connection over
        super().handle_websocket_upgrade(event)

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)


def _protocol(settings: ApiSettings) -> type[H11Protocol]:
    return type(
        "GuardedH11",
        (_GuardedH11,),
        {"header_timeout": settings.header_timeout, "max_connections": settings.max_connections},
    )


def _config(app: ASGIApp, settings: ApiSettings) -> uvicorn.Config:
    return uvicorn.Config(
        app,
        lifespan="off",
        http=_protocol(settings),
        limit_concurrency=settings.max_connections + 1,  # the limit itself: _GuardedH11
        timeout_keep_alive=5,
        h11_max_incomplete_event_size=16 * 1024,
        ws=_WS,
        log_config=None,  # leave the daemon's logging alone
        log_level="warning",
        access_log=False,
        timeout_graceful_shutdown=2,
    )


def listener_apps(service: RigService, settings: ApiSettings) -> tuple[ASGIApp, ASGIApp]:
    """The application each listener serves: (Unix socket, TCP), over one app for ``service``.

    Outermost first: on TCP the bearer token (when ``settings.token`` is set), then on both the
    browser guard (``Host``, ``Origin``, JSON-only; the Unix socket also answers to names
    without a dot, TCP to :data:`~motiond.daemon.api.guard.LOCAL_HOSTS` and ``settings.host``),
    then the body limits, then the FastAPI app. Tests serve these very stacks in-process.
    """
    inner: ASGIApp = BodyLimitMiddleware(
        create_app(
            service,
            command_timeout=settings.command_timeout,
            max_streams=settings.max_streams,
        ),
        timeout=settings.body_timeout,
    )
    unix: ASGIApp = BrowserGuardMiddleware(
        inner, allow_origins=settings.allow_origins, single_label=True
    )
    hosts = [settings.host] if settings.host is not None else []
    tcp: ASGIApp = BrowserGuardMiddleware(inner, hosts=hosts, allow_origins=settings.allow_origins)
    if settings.token is not None:
        tcp = BearerTokenMiddleware(tcp, settings.token)
    return unix, tcp


class ApiServer:
    """The API served in a background thread.

    Example::

        with ApiServer(loop, ApiSettings(socket=default_socket_path("luxo"))) as api:
            ...  # the daemon runs; clients connect to api.socket_path

    Args:
        service: the control loop.
        settings: where to listen (checked by :meth:`ApiSettings.check` at :meth:`start`).
    """

    def __init__(self, service: RigService, settings: ApiSettings) -> None:
        self.service = service
        self.settings = settings
        self._servers: list[tuple[_Server, socket.socket]] = []
        self._thread: threading.Thread | None = None
        self._failure: BaseException | None = None
        self._socket_inode: tuple[int, int] | None = None
        self.tcp_address: tuple[str, int] | None = None
        """The TCP (host, port) actually bound, once started."""

    @property
    def socket_path(self) -> Path | None:
        """The Unix socket path, or None."""
        return self.settings.socket

    def start(self, timeout: float = 10.0) -> None:
        """Bind, start the server thread and return once every listener accepts connections.

        Args:
            timeout: longest wait for the server to come up [s].

        Raises:
            ApiConfigError: the settings are unsafe, or a socket cannot be bound.
            RuntimeError: the server did not come up in time, or failed.
        """
        if self._thread is not None:
            raise RuntimeError("the API server is already running")
        settings = self.settings
        settings.check()
        app, tcp_app = listener_apps(self.service, settings)
        sockets: list[tuple[ASGIApp, socket.socket]] = []
        try:
            if settings.socket is not None:
                sock = _bind_unix(settings.socket, settings.socket_mode)
                st = settings.socket.stat()
                self._socket_inode = (st.st_dev, st.st_ino)
                sockets.append((app, sock))
            if settings.host is not None and settings.port is not None:
                tcp = _bind_tcp(settings.host, settings.port)
                host, port = tcp.getsockname()[:2]
                self.tcp_address = (str(host), int(port))
                sockets.append((tcp_app, tcp))
        except BaseException:
            for _, s in sockets:
                s.close()
            self._unlink_socket()
            raise
        self._servers = [(_Server(_config(a, settings)), s) for a, s in sockets]
        self._thread = threading.Thread(target=self._run, name="motiond-api", daemon=True)
        self._thread.start()
        for server, _ in self._servers:
            # Set by startup, or by _run when the thread ends (a failed start-up).
            server.listening.wait(timeout)
            if not server.started or self._failure is not None:
                failure = self._failure
                self.stop()
                raise RuntimeError(
                    f"the API server did not start within {timeout:g} s"
                    if failure is None
                    else f"the API server failed to start: {failure!r}"
                )

    def _run(self) -> None:
        async def serve_all() -> None:
            await asyncio.gather(*(server.serve(sockets=[s]) for server, s in self._servers))

        try:
            asyncio.run(serve_all())
        except BaseException as exc:  # reported by start(); the thread must not die loud
            self._failure = exc
        finally:
            for server, _ in self._servers:
                server.listening.set()

    def stop(self, timeout: float = 5.0) -> None:
        """Close every connection and listener and remove the Unix socket.

        Args:
            timeout: longest wait for open connections to finish [s].
        """
        for server, _ in self._servers:
            server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                for server, _ in self._servers:
                    server.force_exit = True
                self._thread.join(timeout)
        for _, s in self._servers:
            s.close()
        self._servers = []
        self._thread = None
        self._unlink_socket()

    def _unlink_socket(self) -> None:
        """Remove our socket file — only if it is still ours (not a successor's)."""
        path = self.settings.socket
        if path is None or self._socket_inode is None:
            return
        with contextlib.suppress(OSError):
            st = path.lstat()
            if (st.st_dev, st.st_ino) == self._socket_inode:
                path.unlink()
        self._socket_inode = None

    def __enter__(self) -> ApiServer:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
