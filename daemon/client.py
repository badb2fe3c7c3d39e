"""A small Python client for a running motiond (HTTP over its Unix socket, WebSocket streams).

Example::

    from motiond.daemon.client import Client, CommandRejected

    with Client() as rig:                       # the one daemon running on this machine
        rig.goto({"shoulder": 0.4}, duration=1.0)
        try:
            rig.event("nod")
        except CommandRejected as exc:
            print("not now:", exc.reason)
        with rig.telemetry(rate=20) as stream:
            for status in stream:               # typed: motiond.daemon.telemetry.Status
                print(status.tick, status.joints["shoulder"].position)

Every read returns the typed replies of :mod:`motiond.daemon.telemetry` (the models the daemon
serves, so the OpenAPI schema describes them too). Every error the daemon answers becomes a
typed exception carrying its ``reason`` (and the request
``field`` at fault); a daemon that is not there raises :class:`DaemonNotRunning`, naming the
socket or URL that was tried and how to start one.
"""

from __future__ import annotations

import json
import os
import re
import socket
import time
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Generic, Literal, Protocol, TypeVar
from urllib.parse import urlencode, urlsplit

import httpcore
import httpx
from httpcore._backends.sync import SyncStream
from pydantic import BaseModel, ValidationError
from websockets.exceptions import ConnectionClosed, InvalidStatus, WebSocketException
from websockets.sync.client import connect, unix_connect

from motiond.daemon.api.models import COMMAND_ROUTES
from motiond.daemon.api.paths import runtime_dirs, socket_name
from motiond.daemon.behaviour_live import BehaviourLive
from motiond.daemon.kinds import DEFAULT_GOTO_PROFILE, GotoProfile
from motiond.daemon.service import DEFAULT_TEACH_TOLERANCE, EventLogEntry
from motiond.daemon.telemetry import (
    EsmReply,
    FaultsReply,
    JointEntry,
    JointsReply,
    LogResponse,
    MotionRecord,
    OutcomeResponse,
    RigInfoResponse,
    Status,
)
from motiond.daemon.zenoh_tls import ClientTLS

if TYPE_CHECKING:
    from motiond.daemon.zenoh_client import ZenohLink

__all__ = [
    "ApiError",
    "Client",
    "ClientError",
    "ClientTLS",
    "ClipNotTaught",
    "CommandRejected",
    "DaemonNotRunning",
    "InvalidRequest",
    "LoopTimeout",
    "NoAnswer",
    "NotFound",
    "Stream",
    "StreamClosed",
    "TaughtClip",
    "Unauthorized",
    "Unavailable",
    "UnexpectedReply",
    "find_socket",
]

T = TypeVar("T")
M = TypeVar("M", bound=BaseModel)

START_HINT = (
    "start it with `motiond --config <rig>.yaml` (add --sim to run on the simulated bus), or "
    "point at a running one with --socket PATH, --url URL or $MOTIOND_SOCKET"
)


# --- errors -----------------------------------------------------------------------------------


class ClientError(Exception):
    """Base of every error this client raises."""


class DaemonNotRunning(ClientError):
    """No motiond answers where the client looked.

    Attributes:
        target: the socket path or URL that was tried (or the folders searched).
        cause: what the operating system said.
    """

    def __init__(self, target: str, cause: str) -> None:
        self.target = target
        self.cause = cause
        super().__init__(f"no motiond is answering on {target} ({cause}); {START_HINT}")


class NoAnswer(ClientError):
    """The daemon accepted the connection but did not answer in time."""


class ApiError(ClientError):
    """The daemon answered with an error.

    Attributes:
        status: HTTP status code.
        error: the daemon's error code (``invalid_request``, ``rejected``, …).
        field: the request field at fault, or ``""``.
        reason: what is wrong and what to do, as the daemon said it.
        tick: the loop tick that decided (for rejections), or None.
    """

    def __init__(
        self, status: int, error: str, reason: str, field: str = "", tick: int | None = None
    ) -> None:
        self.status = status
        self.error = error
        self.field = field
        self.reason = reason
        self.tick = tick
        super().__init__(f"{field}: {reason}" if field else reason)


class InvalidRequest(ApiError):
    """The request was malformed, too large or unsafe (400/413/422); nothing changed."""


class CommandRejected(ApiError):
    """The control loop refused the command in its present state (409); nothing changed."""


class LoopTimeout(ApiError):
    """The loop did not decide in time (504); the command may still take effect."""


class Unauthorized(ApiError):
    """The bearer token is missing or wrong (401)."""


class NotFound(ApiError):
    """No such endpoint or method (404/405): a client newer than the daemon?"""


class Unavailable(ApiError):
    """The control loop is not taking commands (503)."""


class StreamClosed(ClientError):
    """The daemon closed a stream (code 1012: it is stopping).

    Attributes:
        code: WebSocket close code, or None if the connection just dropped.
        reason: the close reason.
    """

    def __init__(self, code: int | None, reason: str) -> None:
        self.code = code
        self.reason = reason
        super().__init__(f"the daemon closed the stream ({code}{': ' + reason if reason else ''})")


_BY_STATUS: dict[int, type[ApiError]] = {
    400: InvalidRequest,
    401: Unauthorized,
    404: NotFound,
    405: NotFound,
    409: CommandRejected,
    413: InvalidRequest,
    422: InvalidRequest,
    503: Unavailable,
    504: LoopTimeout,
}


def _error(status: int, body: Any) -> ApiError:
    if not isinstance(body, Mapping):
        body = {"error": "http_error", "reason": str(body)[:500] or f"HTTP {status}"}
    cls = _BY_STATUS.get(status, ApiError)
    tick = body.get("tick")
    return cls(
        status,
        str(body.get("error", "http_error")),
        str(body.get("reason", f"HTTP {status}")),
        str(body.get("field", "")),
        tick if isinstance(tick, int) else None,
    )


class _ClosingBackend(httpcore.SyncBackend):
    """httpcore 1.0's Unix-socket connect leaks the socket when the connect fails (no daemon):
    this one closes it."""

    def connect_unix_socket(
        self,
        path: str,
        timeout: float | None = None,
        socket_options: Iterable[Any] | None = None,
    ) -> httpcore.NetworkStream:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            for option in socket_options or ():
                sock.setsockopt(*option)
            sock.settimeout(timeout)
            sock.connect(path)
        except TimeoutError as exc:
            sock.close()
            raise httpcore.ConnectTimeout(exc) from exc
        except OSError as exc:
            sock.close()
            raise httpcore.ConnectError(exc) from exc
        return SyncStream(sock)


# --- finding the daemon -----------------------------------------------------------------------


def find_socket(rig: str | None = None, env: Mapping[str, str] | None = None) -> Path:
    """The socket of the daemon to talk to.

    ``$MOTIOND_SOCKET`` if set; else ``<rig>.sock`` in the first runtime folder that has it
    (``$XDG_RUNTIME_DIR/motiond``, ``/run/motiond``); else the only ``*.sock`` in them.

    Raises:
        DaemonNotRunning: no socket was found (naming the folders searched).
        ClientError: several daemons run and none was chosen.
    """
    environ = os.environ if env is None else env
    if environ.get("MOTIOND_SOCKET"):
        return Path(environ["MOTIOND_SOCKET"])
    dirs = runtime_dirs(environ)
    if rig is not None:
        # A user session may talk to a system service: take the folder where it exists.
        candidates = [d / socket_name(rig) for d in dirs]
        return next((c for c in candidates if c.exists()), candidates[0])
    found = sorted({p for d in dirs if d.is_dir() for p in d.glob("*.sock")})
    if len(found) == 1:
        return found[0]
    if not found:
        where = " or ".join(f"{d}/*.sock" for d in dirs)
        raise DaemonNotRunning(where, "no socket there")
    names = ", ".join(str(p) for p in found)
    raise ClientError(f"several motiond sockets were found ({names}); choose one with --socket")


# --- streams ----------------------------------------------------------------------------------


class _Messages(Protocol):
    """Where a stream's messages come from: a WebSocket connection, or Zenoh subscriptions
    (:class:`motiond.daemon.zenoh_client.ZenohStream`)."""

    def recv(self, timeout: float | None = None) -> str | bytes: ...

    def close(self) -> None: ...


class Stream(Generic[T]):
    """Messages of one WebSocket stream; iterate, or :meth:`receive` with a timeout.

    Iteration ends when the daemon closes the stream. Use as a context manager (or call
    :meth:`close`) to release the connection.

    Attributes:
        missed: event-log entries the daemon no longer had when this stream asked for them.
    """

    def __init__(self, conn: _Messages, parse: Callable[[dict[str, Any]], T]) -> None:
        self._conn = conn
        self._parse = parse
        self.missed = 0

    def receive(self, timeout: float | None = None) -> T:
        """The next message.

        Args:
            timeout: longest wait [s]; None waits for ever.

        Raises:
            TimeoutError: nothing arrived within ``timeout``.
            StreamClosed: the daemon closed the stream.
            InvalidRequest: the daemon refused the stream's parameters.
        """
        while True:
            try:
                raw = self._conn.recv(timeout=timeout)
            except ConnectionClosed as exc:
                rcvd = exc.rcvd
                raise StreamClosed(
                    None if rcvd is None else rcvd.code, "" if rcvd is None else rcvd.reason
                ) from exc
            message = json.loads(raw)
            kind = message.get("type")
            if kind == "gap":
                self.missed += int(message.get("missed", 0))
                continue
            if kind == "error":
                status = 503 if message.get("error") == "too_many_streams" else 422
                raise _error(status, message)
            return self._parse(message)

    def __iter__(self) -> Iterator[T]:
        return self

    def __next__(self) -> T:
        try:
            return self.receive()
        except StreamClosed:
            raise StopIteration from None

    def close(self) -> None:
        """Close the connection."""
        self._conn.close()

    def __enter__(self) -> Stream[T]:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class UnexpectedReply(ClientError):
    """The daemon answered something this client cannot read (a different motiond version?).

    Attributes:
        what: the endpoint or stream.
    """

    def __init__(self, what: str, cause: str) -> None:
        self.what = what
        super().__init__(
            f"{what} answered in a form this client does not know ({cause}); is motiond the "
            "same version as this client? (motionctl --version, motiond --version)"
        )


def _model(model: type[M], data: Any, what: str) -> M:
    """``data`` (decoded JSON) read as ``model``."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "the body"
        raise UnexpectedReply(what, f"{where}: {first['msg']}") from None


def _snapshot(message: dict[str, Any]) -> Status:
    return _model(Status, message.get("data"), "/v1/stream/telemetry")


def _entry(message: dict[str, Any]) -> EventLogEntry:
    return EventLogEntry(
        seq=int(message["seq"]),
        tick=int(message["tick"]),
        time=float(message["time"]),
        kind=str(message["kind"]),
        data=message.get("data", {}),
    )


# --- the client -------------------------------------------------------------------------------


class Client:
    """A connection to one motiond.

    Args:
        socket: the daemon's Unix socket (default: :func:`find_socket`).
        url: ``http://host:port`` of a TCP listener instead of the socket.
        token: bearer token for a TCP listener (default: ``$MOTIOND_TOKEN``).
        rig: rig name, to find its default socket.
        timeout: longest wait for an answer [s] (commands wait for the loop's decision too).
    """

    def __init__(
        self,
        socket: str | os.PathLike[str] | None = None,
        *,
        url: str | None = None,
        token: str | None = None,
        rig: str | None = None,
        timeout: float = 10.0,
    ) -> None:
        headers = {}
        if token is None and url is not None:
            token = os.environ.get("MOTIOND_TOKEN") or None
        if token is not None:
            headers["Authorization"] = f"Bearer {token}"
        self._headers = headers
        self._timeout = timeout
        self.socket: Path | None = None
        self.url: str | None = None
        if url is not None:
            parts = urlsplit(url)
            if parts.scheme not in ("http", "https") or not parts.netloc:
                raise ClientError(f"url must look like http://127.0.0.1:8765 (got {url!r})")
            self.url = url.rstrip("/")
            self.target = self.url
            self._http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout)
        else:
            self.socket = Path(socket) if socket is not None else find_socket(rig)
            self.target = str(self.socket)
            transport = httpx.HTTPTransport(uds=str(self.socket))
            pool = getattr(transport, "_pool", None)
            if pool is not None and hasattr(pool, "_network_backend"):
                pool._network_backend = _ClosingBackend()
            self._http = httpx.Client(
                transport=transport, base_url="http://motiond", headers=headers, timeout=timeout
            )

    _zenoh: ZenohLink | None = None

    @classmethod
    def over_zenoh(
        cls,
        rig: str,
        endpoint: str = "tcp/127.0.0.1:7447",
        *,
        token: str | None = None,
        timeout: float = 10.0,
        tls: ClientTLS | None = None,
    ) -> Client:
        """The same client over Zenoh: requests are queries on ``motiond/<rig>/v1/…``, streams
        subscribe to the daemon's publications (docs/zenoh.md; ``pip install 'motiond[zenoh]'``).

        Args:
            rig: the rig's name.
            endpoint: the daemon's Zenoh endpoint (``api.zenoh.listen``), or a router's.
            token: the rig's API token, which every command needs (default:
                ``$MOTIOND_TOKEN``); reading needs none.
            timeout: longest wait for an answer [s].
            tls: for a ``tls/`` endpoint: ``ClientTLS(ca, cert, key)``, the CA that signed the
                daemon's certificate and (mTLS) this client's certificate and key.

        Raises:
            DaemonNotRunning: the endpoint cannot be reached (or Zenoh is not installed; over
                TLS also: the handshake was refused — Zenoh does not say why).
            ValueError: ``tls`` missing for a TLS endpoint, or given for a plain one.
            TLSFileError: a TLS file is missing or not PEM, or the key is not the certificate's.
        """
        from motiond.daemon.zenoh_client import ZenohLink, ZenohTransport
        from motiond.daemon.zenoh_server import ZenohStartError

        if not token:
            token = os.environ.get("MOTIOND_TOKEN") or None
        self = cls.__new__(cls)
        self._headers = {} if token is None else {"Authorization": f"Bearer {token}"}
        self._timeout = timeout
        self.socket = None
        self.url = None
        self.target = f"Zenoh {endpoint} (motiond/{rig})"
        try:
            link = ZenohLink(rig, endpoint, timeout, tls)
        except ZenohStartError as exc:
            raise DaemonNotRunning(self.target, str(exc)) from None
        self._zenoh = link
        self._http = httpx.Client(
            transport=ZenohTransport(link),
            base_url="http://motiond",
            headers=self._headers,
            timeout=timeout,
        )
        return self

    # --- plumbing ------------------------------------------------------------------------------

    def _request(
        self,
        method: str,
        path: str,
        body: Mapping[str, Any] | None = None,
        params: Mapping[str, Any] | None = None,
    ) -> httpx.Response:
        # Encoded here, not by httpx: a NaN goes out as JSON's NaN literal so that the daemon
        # refuses it naming the field, rather than failing in the client without one.
        content = None if body is None else json.dumps(body).encode()
        headers = None if body is None else {"content-type": "application/json"}
        try:
            response = self._http.request(
                method, path, content=content, params=params, headers=headers
            )
        except httpx.TimeoutException as exc:
            raise NoAnswer(
                f"motiond on {self.target} did not answer within {self._timeout:g} s"
            ) from exc
        except httpx.TransportError as exc:
            raise self._unreachable(exc) from exc
        if response.status_code >= 400:
            try:
                payload: Any = response.json()
            except ValueError:
                payload = response.text
            raise _error(response.status_code, payload)
        return response

    def _unreachable(self, exc: BaseException) -> ClientError:
        cause = re.sub(r"^\[Errno \d+\]\s*", "", str(exc)) or type(exc).__name__
        if "ermission denied" in cause:
            return ClientError(
                f"permission denied on {self.target}: the socket is mode 0660, so join the "
                "daemon's group (e.g. `sudo usermod -aG motiond $USER`, then log in again)"
            )
        return DaemonNotRunning(self.target, cause)

    def _get(self, path: str, model: type[M], **params: Any) -> M:
        clean = {k: v for k, v in params.items() if v is not None}
        response = self._request("GET", path, params=clean)
        try:
            data = response.json()
        except ValueError as exc:
            raise UnexpectedReply(f"GET {path}", f"not JSON: {exc}") from None
        return _model(model, data, f"GET {path}")

    def _command(self, path: str, body: Mapping[str, Any] | None = None) -> OutcomeResponse:
        # Always a JSON body ({} without parameters): the daemon refuses a POST that is not
        # application/json (415), which keeps browsers' cross-site "simple" requests out.
        response = self._request("POST", path, body={} if body is None else body)
        try:
            answer = response.json()
        except ValueError as exc:
            raise UnexpectedReply(f"POST {path}", f"not JSON: {exc}") from None
        return _model(OutcomeResponse, answer, f"POST {path}")

    def _stream(
        self, path: str, params: Mapping[str, Any], parse: Callable[[dict[str, Any]], T]
    ) -> Stream[T]:
        if self._zenoh is not None:
            return Stream(self._zenoh.stream(path, params), parse)
        query = urlencode([(k, x) for k, v in params.items() if v is not None for x in _many(v)])
        suffix = f"{path}?{query}" if query else path
        headers = self._headers or None
        try:
            if self.url is not None:
                base = "ws" + self.url[len("http") :]
                conn = connect(
                    base + suffix, additional_headers=headers, open_timeout=self._timeout
                )
            else:
                conn = unix_connect(
                    str(self.socket),
                    uri="ws://motiond" + suffix,
                    additional_headers=headers,
                    open_timeout=self._timeout,
                )
        except InvalidStatus as exc:
            status = exc.response.status_code
            if status == 403 and self.url is not None:
                raise Unauthorized(401, "unauthorized", "missing or wrong bearer token") from exc
            raise _error(status, exc.response.body.decode(errors="replace")) from exc
        except TimeoutError as exc:
            raise NoAnswer(f"motiond on {self.target} did not open the stream in time") from exc
        except (OSError, WebSocketException) as exc:
            raise self._unreachable(exc) from exc
        conn.__enter__()  # websockets ≥ 17.1 wants the context protocol; Stream closes it
        return Stream(conn, parse)

    # --- reading -------------------------------------------------------------------------------

    def info(self) -> RigInfoResponse:
        """The rig: name, rate [Hz], joints with limits, frames, clips, events."""
        return self._get("/v1/info", RigInfoResponse)

    def status(self) -> Status:
        """The loop's latest snapshot (tick, joints, ESM states, motions, faults, timing,
        torque, e-stop)."""
        return self._get("/v1/status", Status)

    def joints(self) -> dict[str, JointEntry]:
        """Each joint's limits and latest state, by name."""
        return self._get("/v1/joints", JointsReply).joints

    def faults(self) -> FaultsReply:
        """The faults in force (``active``), the recent fault log entries (``recent``) and the
        newest log sequence number (``seq``)."""
        return self._get("/v1/faults", FaultsReply)

    def log(self, since: int | None = None, kinds: Sequence[str] = ()) -> LogResponse:
        """Event-log entries after ``since`` (``seq``, ``missed``, ``entries``)."""
        return self._get("/v1/log", LogResponse, since=since, kind=list(kinds) or None)

    def esm(self) -> EsmReply:
        """The behaviour network's states and variables, and the events it accepts."""
        return self._get("/v1/esm", EsmReply)

    def esm_live(self, last: int = 20) -> BehaviourLive:
        """``GET /v1/esm/live``: the network's states, what each machine waits for, and the
        ``last`` transitions and refused inputs (:class:`ApiError` 404 without a network)."""
        return self._get("/v1/esm/live", BehaviourLive, last=last)

    def behaviour_events(self, since: int | None = None) -> Stream[EventLogEntry]:
        """``/v1/stream/behaviour``: transitions, rejected client events, dropped facts."""
        return self._stream("/v1/stream/behaviour", {"since": since}, _entry)

    def diagram(self, fmt: Literal["mermaid", "dot"] = "mermaid") -> str:
        """The behaviour network drawn as Mermaid or Graphviz dot text."""
        return self._request("GET", "/v1/esm/diagram", params={"format": fmt}).text

    # --- commands ------------------------------------------------------------------------------

    def send(
        self, command: str, body: BaseModel | Mapping[str, Any] | None = None
    ) -> OutcomeResponse:
        """Any command by its name, ``POST /v1/<command>`` (``goto``, ``hold``, … and any the
        daemon adds: :data:`~motiond.daemon.api.models.COMMAND_ROUTES`), with ``body`` (its
        request model, or the same as a mapping; None: no parameters). The methods below are
        this with typed parameters.

        Raises:
            ClientError: no such command in this client's table (naming those there are).
        """
        names = [r.name for r in COMMAND_ROUTES]
        if command not in names:
            raise ClientError(f"no command {command!r}; commands are: {', '.join(names)}")
        if isinstance(body, BaseModel):
            body = body.model_dump()
        return self._command(f"/v1/{command}", body)

    def event(self, label: str, value: float | bool | str | None = None) -> OutcomeResponse:
        """Send a client event into the behaviour network.

        Raises:
            CommandRejected: the network does not accept it in its present states.
        """
        return self._command("/v1/event", {"label": label, "value": value})

    def goto(
        self,
        positions: Mapping[str, float],
        duration: float | None = None,
        profile: GotoProfile = DEFAULT_GOTO_PROFILE,
    ) -> OutcomeResponse:
        """Move joints to ``positions`` [rad, or m for prismatic joints] in ``duration`` [s]."""
        body = {"positions": dict(positions), "duration": duration, "profile": profile}
        return self._command("/v1/goto", body)

    def pose(
        self,
        frame: str,
        position: Sequence[float],
        orientation: Sequence[float] | None = None,
        duration: float | None = None,
    ) -> OutcomeResponse:
        """Move ``frame`` to ``position`` [m] (and unit quaternion ``orientation`` w, x, y, z)."""
        body = {
            "frame": frame,
            "position": list(position),
            "orientation": None if orientation is None else list(orientation),
            "duration": duration,
        }
        return self._command("/v1/pose", body)

    def plan(
        self,
        frame: str,
        position: Sequence[float],
        duration: float | None = None,
        start: bool = True,
        obstacles: Sequence[Mapping[str, Any]] = (),
    ) -> OutcomeResponse:
        """Plan a path of ``frame`` to ``position`` [m] around the rig's obstacles and
        ``obstacles`` (the keys of the config's ``obstacles:``, SI units) — off the loop: the
        answer is ``planning``; follow ``motion_id``.  ``start=False``: plan it and show it
        (its record becomes ``planned``, with the plan's figures) until :meth:`start_plan`."""
        body = {
            "frame": frame,
            "position": list(position),
            "duration": duration,
            "start": start,
            "obstacles": [dict(o) for o in obstacles],
        }
        return self._command("/v1/plan", body)

    def play_text(self, text: str, name: str = "clip.yaml", speed: float = 1.0) -> OutcomeResponse:
        """Play a clip sent as text (``name``'s suffix says YAML or CSV): planned off the loop
        (the answer is ``planning``; follow ``motion_id``), checked like the config's clips."""
        return self._command("/v1/clip", {"text": text, "name": name, "speed": speed})

    def teach(
        self,
        joints: Sequence[str] = (),
        mode: Literal["limp", "compliant"] = "limp",
        rate: float = 50.0,
        limit: float = 120.0,
    ) -> OutcomeResponse:
        """Teach by demonstration: ``joints`` (all when empty) go ``limp`` (torque off) or
        ``compliant`` (floating on the gravity feedforward) and their measured positions are
        recorded at ``rate`` [Hz] for at most ``limit`` [s]; :meth:`teach_stop` ends it.

        Raises:
            CommandRejected: a motion runs on them, a joint is not ok, already teaching, or
                compliant on a rig without kinematics or feedforward.
        """
        body = {"joints": list(joints), "mode": mode, "rate": rate, "limit": limit}
        return self._command("/v1/teach", body)

    def teach_stop(
        self,
        tolerance: float | Mapping[str, float] = DEFAULT_TEACH_TOLERANCE,
        name: str = "taught",
        timeout: float | None = 60.0,
    ) -> TaughtClip:
        """End teaching and wait for the taught clip: its keys within ``tolerance`` [rad or m;
        one, or per joint] of every sample, named ``name``.  The joints re-arm where they are;
        the clip is shown, not played: ``start_plan(clip.motion_id)`` replays it (within
        120 s), or save ``clip.text`` and play the file.

        Raises:
            CommandRejected: not teaching, too few samples, a tolerance for a joint not taught.
            ClipNotTaught: the simplification failed (its reason: a motion too fast to replay,
                one that starts or ends moving).
            TimeoutError: it took longer than ``timeout`` [s].
        """
        body = {
            "tolerance": dict(tolerance) if isinstance(tolerance, Mapping) else tolerance,
            "name": name,
        }
        outcome = self._command("/v1/teach/stop", body)
        motion_id = outcome.motion_id
        if motion_id is None:
            raise UnexpectedReply("/v1/teach/stop", "no motion_id in the answer")
        record = self.wait_motion(motion_id, timeout, until=("planned",))
        if record.status != "planned" or record.plan is None:
            raise ClipNotTaught(motion_id, record.reason or record.status)
        return TaughtClip.of(motion_id, record.plan)

    def start_plan(self, motion_id: int) -> OutcomeResponse:
        """Start a plan that was shown first (its record says ``planned``)."""
        return self._command("/v1/start", {"motion_id": motion_id})

    def play(self, clip: str, speed: float = 1.0, loop: bool = False) -> OutcomeResponse:
        """Play a keyframe clip (``speed`` scales time)."""
        return self._command("/v1/play", {"clip": clip, "speed": speed, "loop": loop})

    def torque(self, enable: bool, joints: Sequence[str] = ()) -> OutcomeResponse:
        """Enable or disable torque on ``joints`` (all when empty)."""
        return self._command("/v1/torque", {"enable": enable, "joints": list(joints)})

    def hold(self) -> OutcomeResponse:
        """Stop every motion and hold the present pose; the daemon keeps running."""
        return self._command("/v1/hold")

    def stop(self) -> OutcomeResponse:
        """Stop the rig and the daemon, like Ctrl+C: the configured park motion, then torque
        off (or hold, per ``shutdown.then``); the daemon exits.  To stop motions only:
        :meth:`hold`."""
        return self._command("/v1/stop")

    def shutdown(self) -> OutcomeResponse:
        """An alias of :meth:`stop` (park, torque off or hold, the daemon exits)."""
        return self.stop()

    def estop(self) -> OutcomeResponse:
        """Emergency stop (torque off, or hold per config) until :meth:`reset`."""
        return self._command("/v1/estop")

    def reset(self) -> OutcomeResponse:
        """Clear an e-stop and latched faults."""
        return self._command("/v1/reset")

    # --- streams -------------------------------------------------------------------------------

    def telemetry(self, rate: float = 10.0) -> Stream[Status]:
        """Snapshots at up to ``rate`` [Hz] (1–200), each new tick once."""
        return self._stream("/v1/stream/telemetry", {"rate": rate}, _snapshot)

    def events(self, kinds: Sequence[str] = (), since: int | None = None) -> Stream[EventLogEntry]:
        """Event-log entries as they come (of ``kinds``, all when empty), after ``since``
        (None: from now on)."""
        return self._stream("/v1/stream/events", {"since": since, "kind": list(kinds)}, _entry)

    def transitions(self, since: int | None = None) -> Stream[EventLogEntry]:
        """ESM transitions as they happen."""
        return self._stream("/v1/stream/transitions", {"since": since}, _entry)

    def fault_events(self, since: int | None = None) -> Stream[EventLogEntry]:
        """Faults raised and cleared as they happen."""
        return self._stream("/v1/stream/faults", {"since": since}, _entry)

    def motion_events(
        self, ids: Sequence[int] = (), since: int | None = None
    ) -> Stream[EventLogEntry]:
        """Motions started, reached, finished, cancelled or failed (only ``ids`` when given),
        after ``since`` (None: from now on)."""
        return self._stream(
            "/v1/stream/motions", {"since": since, "id": [str(i) for i in ids]}, _entry
        )

    # --- motions -------------------------------------------------------------------------------

    def motion(self, motion_id: int) -> MotionRecord:
        """A motion's latest record (``GET /v1/motions/{id}``): ``status``, ``final``,
        ``reason``, ``motion``, ``origin``, ``joints``, ``duration`` [s], ``created``,
        ``updated``.

        Raises:
            NotFound: no such motion (never given, or no longer retained).
        """
        return self._get(f"/v1/motions/{motion_id}", MotionRecord)

    def wait_motion(
        self,
        motion_id: int,
        timeout: float | None = None,
        *,
        until: Collection[str] = ("reached",),
    ) -> MotionRecord:
        """Wait until motion ``motion_id`` has ended (finished, cancelled, failed) — or, for
        Cartesian tracking, which never ends by itself, reached its target; or reached one of
        the statuses ``until`` (``("planned",)``: a plan shown before it runs) — and return its
        record.

        Raises:
            TimeoutError: it had not ended within ``timeout`` [s].
            NotFound: no such motion.
            StreamClosed: the daemon stopped meanwhile.
        """
        record = self.motion(motion_id)
        if record.final or record.status in until:
            return record
        since = record.updated.seq
        deadline = None if timeout is None else time.monotonic() + timeout
        with self.motion_events([motion_id], since=since) as stream:
            while True:
                left = None if deadline is None else max(0.0, deadline - time.monotonic())
                entry = stream.receive(left)
                if entry.data.get("final") or entry.data.get("status") in until:
                    return self.motion(motion_id)

    # --- lifetime ------------------------------------------------------------------------------

    def close(self) -> None:
        """Close the HTTP connection (open streams stay open until closed; over Zenoh the
        session closes, and its streams with it)."""
        self._http.close()
        if self._zenoh is not None:
            self._zenoh.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class ClipNotTaught(ClientError):
    """A taught motion could not be made into a clip (``reason`` says why).

    Attributes:
        motion_id: the clip's motion id.
        reason: the planner's reason.
    """

    def __init__(self, motion_id: int, reason: str) -> None:
        self.motion_id = motion_id
        self.reason = reason
        super().__init__(f"the taught clip (motion {motion_id}) failed: {reason}")


@dataclass(frozen=True)
class TaughtClip:
    """A clip taught by demonstration, as ``POST /v1/teach/stop``'s record shows it.

    Attributes:
        motion_id: its motion id (``Client.start_plan`` replays it).
        text: the clip file (YAML; ``motionctl play FILE`` takes it).
        name: the clip's name.
        joints: the taught joints.
        samples: how many samples were recorded.
        keys: how many keys the clip has.
        rate: the recording rate [Hz].
        duration: the clip's duration [s].
        tolerance: per joint, the tolerance asked for [rad or m].
        max_deviation: per joint, the largest deviation of the clip from the samples [rad or m].
        figures: the record's ``plan`` as the daemon sent it.
    """

    motion_id: int
    text: str
    name: str
    joints: tuple[str, ...]
    samples: int
    keys: int
    rate: float
    duration: float
    tolerance: Mapping[str, float]
    max_deviation: Mapping[str, float]
    figures: Mapping[str, Any]

    @classmethod
    def of(cls, motion_id: int, plan: Mapping[str, Any]) -> TaughtClip:
        """Read from a ``planned`` record's ``plan``."""
        try:
            return cls(
                motion_id=motion_id,
                text=str(plan["text"]),
                name=str(plan["clip"]),
                joints=tuple(str(j) for j in plan["joints"]),
                samples=int(plan["samples"]),
                keys=int(plan["keys"]),
                rate=float(plan["rate"]),
                duration=float(plan["duration"]),
                tolerance={str(k): float(v) for k, v in plan["tolerance"].items()},
                max_deviation={str(k): float(v) for k, v in plan["max_deviation"].items()},
                figures=dict(plan),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise UnexpectedReply(f"/v1/motions/{motion_id}", f"plan: {exc!r}") from None


def _many(value: Any) -> list[Any]:
    return list(value) if isinstance(value, (list, tuple)) else [value]
