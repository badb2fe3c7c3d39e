"""The Python client's Zenoh transport: the same :class:`~motiond.daemon.client.Client` over
Zenoh instead of the Unix socket (``Client.over_zenoh("luxo", "tcp/127.0.0.1:7447")``).

Requests: :class:`ZenohTransport` is an ``httpx`` transport that sends each request as a query on
``motiond/<rig>/v1/<path>`` (the key schema of :mod:`motiond.daemon.api.zenoh_bridge`) and reads
the reply back as the HTTP response — so every ``Client`` method, typed reply and error is the
one the Unix socket gives, by the same code.

Streams: :class:`ZenohStream` subscribes to the daemon's publications
(:mod:`motiond.daemon.zenoh_publisher`) and yields the WebSocket streams' messages: telemetry
thinned to the rate asked for by the senders' stamps, event-log entries filtered as each stream
filters them (kinds, motion ids), ``since`` served first from ``GET /v1/log`` and then from the
publications without a duplicate (by ``seq``). The stream ends (:class:`StreamClosed`) when the
daemon's liveliness token goes.
"""

from __future__ import annotations

import collections
import json
import math
import queue
import time
from collections.abc import Mapping
from typing import Any

import httpx

from motiond.daemon.api.streams import MAX_RATE_HZ, MIN_RATE_HZ
from motiond.daemon.api.zenoh_bridge import parse_answer_attachment
from motiond.daemon.kinds import FAULT_LOG_KINDS
from motiond.daemon.zenoh_config import endpoint_problem, is_secure_endpoint, rig_key
from motiond.daemon.zenoh_server import ZenohStartError, open_session
from motiond.daemon.zenoh_tls import ClientTLS, check_client_tls

__all__ = ["ZenohLink", "ZenohStream", "ZenohTransport"]

_KINDS: dict[str, frozenset[str] | None] = {
    "/v1/stream/events": None,
    "/v1/stream/transitions": frozenset({"transition"}),
    "/v1/stream/behaviour": frozenset({"transition", "rejected", "dropped"}),
    "/v1/stream/faults": FAULT_LOG_KINDS,
    "/v1/stream/motions": frozenset({"motion"}),
}
_CLOSED = object()


class ZenohLink:
    """One client session to a rig's daemon over Zenoh.

    Args:
        rig: the rig's name (``motiond/<rig>/…``).
        endpoint: the daemon's (or a router's) endpoint, ``tcp/127.0.0.1:7447``.
        timeout: longest wait for an answer [s].
        tls: for a ``tls/`` (or ``quic/``) endpoint: the CA that signed the daemon's certificate
            and, for a daemon with mTLS, the client's certificate and key.

    Raises:
        ZenohStartError: Zenoh is not installed, the endpoint is malformed or unreachable (over
            TLS also: the daemon refused the handshake, or its certificate is not trusted).
        ValueError: ``tls`` given for a plain endpoint or missing for a TLS one.
        TLSFileError: a TLS file is missing, not PEM, or the key is not the certificate's.
    """

    def __init__(
        self, rig: str, endpoint: str, timeout: float, tls: ClientTLS | None = None
    ) -> None:
        problem = endpoint_problem(endpoint)
        if problem is not None:
            raise ZenohStartError(problem)
        if is_secure_endpoint(endpoint) and tls is None:
            raise ValueError(
                f"{endpoint} is a TLS endpoint: give tls=ClientTLS(ca, cert, key) (motionctl: "
                "--zenoh-ca, --zenoh-cert, --zenoh-key), the CA that signed the daemon's "
                "certificate and, for mTLS, a client certificate it signed"
            )
        if tls is not None and not is_secure_endpoint(endpoint):
            raise ValueError(
                f"tls= is given but {endpoint} is not a TLS endpoint; dial tls/<host>:<port>"
            )
        if tls is not None:
            check_client_tls(tls)
        self.rig = rig
        self.endpoint = endpoint
        self.prefix = rig_key(rig)
        self.timeout = timeout
        self.session = open_session("client", connect=(endpoint,), tls=tls)

    def close(self) -> None:
        """Close the session (and every stream on it)."""
        try:
            self.session.close()
        except Exception:  # already closed
            return

    def stream(self, path: str, params: Mapping[str, Any]) -> ZenohStream:
        """The stream at WebSocket ``path`` with its query ``params``, over publications."""
        return ZenohStream(self, path, params)


class ZenohTransport(httpx.BaseTransport):
    """``httpx`` requests as Zenoh queries on ``motiond/<rig>/v1/<path>`` (see the module)."""

    def __init__(self, link: ZenohLink) -> None:
        self.link = link

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        link = self.link
        path = request.url.path
        key = link.prefix + path
        query = request.url.query.decode()
        selector = f"{key}?{query.replace('&', ';')}" if query else key
        attachment = None
        authorization = request.headers.get("authorization")
        if authorization is not None:
            attachment = json.dumps({"authorization": authorization}).encode()
        body = request.read()
        payload = body if request.method == "POST" else None
        encoding = request.headers.get("content-type") if payload is not None else None
        try:
            replies = link.session.get(
                selector,
                payload=payload,
                encoding=encoding,
                attachment=attachment,
                timeout=link.timeout,
            )
            reply = next(iter(replies), None)
        except Exception as exc:  # zenoh.ZError: the session closed
            raise httpx.ConnectError(f"the Zenoh session failed: {exc}", request=request) from exc
        if reply is None:
            raise httpx.ConnectError(
                f"nothing answers {key} over Zenoh at {link.endpoint} (is motiond running for "
                f"rig {link.rig!r} with api.zenoh, reachable at that endpoint?)",
                request=request,
            )
        sample = reply.ok
        if sample is None:
            err = reply.err
            text = "" if err is None else err.payload.to_string()
            raise httpx.ReadTimeout(f"no answer over Zenoh: {text}", request=request)
        status = parse_answer_attachment(
            None if sample.attachment is None else sample.attachment.to_bytes()
        )
        if status is None:
            status = 502
        return httpx.Response(
            status,
            headers={"content-type": str(sample.encoding)},
            content=sample.payload.to_bytes(),
            request=request,
        )


def _many(value: Any) -> list[Any]:
    return list(value) if isinstance(value, (list, tuple)) else [value]


class ZenohStream:
    """One of the API's streams over Zenoh publications: ``recv(timeout)`` gives the next
    message as the WebSocket stream would send it (JSON text).

    Args:
        link: the session.
        path: the WebSocket stream's path (``/v1/stream/telemetry``, ``/v1/stream/events``, …).
        params: its query parameters (``rate``; ``since``, ``kind``, ``id``).
    """

    def __init__(self, link: ZenohLink, path: str, params: Mapping[str, Any]) -> None:
        self.link = link
        self._queue: queue.Queue[object] = queue.Queue()
        self._pending: collections.deque[str] = collections.deque()
        self._subscribers: list[Any] = []
        self._last_seq = -1
        self._period = 0.0
        self._due = -math.inf
        self._ids: frozenset[int] | None = None
        self._kinds: frozenset[str] | None = None
        self._telemetry = path == "/v1/stream/telemetry"
        if not self._telemetry and path not in _KINDS:
            raise ValueError(f"no stream {path!r} over Zenoh; streams are {sorted(_KINDS)}")
        if self._telemetry:
            error = self._rate(params.get("rate", 10.0))
            if error is not None:
                self._pending.append(json.dumps(error))
                return
            key = rig_key(link.rig, "telemetry")
        else:
            self._kinds = _KINDS[path]
            kinds = [str(k) for k in _many(params.get("kind") or [])]
            if self._kinds is None and kinds:
                self._kinds = frozenset(kinds)
            ids = [int(i) for i in _many(params.get("id") or [])]
            self._ids = frozenset(ids) if ids else None
            key = rig_key(link.rig, "events", "**")
        session = link.session
        self._subscribers.append(
            session.liveliness().declare_subscriber(rig_key(link.rig, "alive"), self._on_alive)
        )
        self._subscribers.append(session.declare_subscriber(key, self._on_sample))
        since = params.get("since")
        if since is not None and not self._telemetry:
            self._replay(int(since))

    def _rate(self, raw: Any) -> dict[str, Any] | None:
        """The error message the WebSocket stream sends for a bad ``rate``, or None."""
        try:
            rate = float(raw)
        except (TypeError, ValueError):
            reason = f"must be a number of Hz (got {raw!r})"
        else:
            if math.isfinite(rate) and MIN_RATE_HZ <= rate <= MAX_RATE_HZ:
                self._period = 1.0 / rate
                return None
            reason = f"must be within [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] Hz (got {raw})"
        return {"type": "error", "error": "invalid_request", "field": "rate", "reason": reason}

    def _replay(self, since: int) -> None:
        """Entries after ``since`` from the daemon's log, given before the live ones (the
        subscription is already declared: nothing falls between; duplicates go by ``seq``)."""
        with httpx.Client(transport=ZenohTransport(self.link), base_url="http://motiond") as http:
            response = http.get("/v1/log", params={"since": since})
        if response.status_code != 200:  # as the WebSocket stream refuses a bad since
            body = response.json()
            self._pending.append(json.dumps({"type": "error", **body}))
            return
        log = response.json()
        self._last_seq = since
        if log.get("missed"):
            self._pending.append(
                json.dumps({"type": "gap", "since": since, "missed": log["missed"]})
            )
        for entry in log.get("entries", []):
            self._pending.append(json.dumps({"type": "event", **entry}))

    def _on_sample(self, sample: Any) -> None:  # on a Zenoh thread: hand over
        self._queue.put(sample.payload.to_bytes())

    def _on_alive(self, sample: Any) -> None:  # on a Zenoh thread
        if str(sample.kind).endswith("DELETE"):
            self._queue.put(_CLOSED)

    def _wanted(self, message: dict[str, Any]) -> bool:
        """Whether this stream gives ``message`` (and, for an event, mark it given)."""
        kind = message.get("type")
        if kind == "telemetry":
            stamp = float(message.get("data", {}).get("time", 0.0))  # the sender's stamp
            if stamp < self._due - 0.2 * self._period:
                return False
            first = self._due == -math.inf
            self._due = stamp + self._period if first else max(self._due + self._period, stamp)
            return True
        if kind != "event":
            return True  # gap, error
        seq = message.get("seq")
        if isinstance(seq, int):
            if seq <= self._last_seq:
                return False  # given already (the replay and a publication overlap)
            self._last_seq = seq
        if self._kinds is not None and message.get("kind") not in self._kinds:
            return False
        data = message.get("data")
        return self._ids is None or (isinstance(data, dict) and data.get("id") in self._ids)

    def recv(self, timeout: float | None = None) -> str:
        """The next message (JSON text), as the WebSocket stream would send it.

        Raises:
            TimeoutError: nothing within ``timeout`` [s].
            StreamClosed: the daemon's session went away.
        """
        from motiond.daemon.client import StreamClosed

        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            if self._pending:
                item: object = self._pending.popleft()
            else:
                left = None if deadline is None else max(0.0, deadline - time.monotonic())
                try:
                    item = self._queue.get(timeout=left)
                except queue.Empty:
                    raise TimeoutError(f"no message within {timeout:g} s") from None
            if item is _CLOSED:
                self._queue.put(_CLOSED)
                raise StreamClosed(None, "the daemon's Zenoh session ended (motiond stopped?)")
            text = item.decode() if isinstance(item, bytes) else str(item)
            if self._wanted(json.loads(text)):
                return text

    def close(self) -> None:
        """Stop the subscriptions."""
        for sub in self._subscribers:
            try:
                sub.undeclare()
            except Exception:  # the session closed first
                continue
        self._subscribers = []
