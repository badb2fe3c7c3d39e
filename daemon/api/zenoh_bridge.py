"""The API's verbs as Zenoh queryables: each query on ``motiond/<rig>/v1/<path>`` is answered by
the very application the Unix socket serves (:func:`~motiond.daemon.api.server.listener_apps`:
browser guard, body limits, the FastAPI app over the one :class:`RigService`), called in process.

So a query gets exactly the HTTP API's answer — the same validation against the rig, the same
``submit()`` to the loop, the same outcome or error body — and there is no second
implementation to drift. The mapping:

- the key's part after ``motiond/<rig>/`` is the path: ``motiond/luxo/v1/status`` is
  ``/v1/status``, ``motiond/luxo/v1/motions/3`` is ``/v1/motions/3``;
- the method is ``POST`` for the command paths
  (:data:`~motiond.daemon.api.models.COMMAND_ROUTES`: ``event``, ``goto``, ``hold``, …), else
  ``GET``;
- the selector's parameters are the query string, ``;`` for ``&``
  (``motiond/luxo/v1/log?since=3;kind=transition``);
- the query's payload is the request body (JSON; the encoding, when the querier gives one, is
  its ``Content-Type``, else ``application/json``);
- the query's attachment, when present, is a JSON object; its ``authorization`` member is the
  HTTP header's value (``"Bearer <token>"``);
- the reply's payload is the response body (its encoding the response's ``Content-Type``) and
  its attachment the JSON object ``{"status": <HTTP status>}``: every answer, errors too, is a
  reply (``Query.reply_err`` carries no attachment for the status).

Reading is open to whoever can reach the session. Every command needs the rig's API token (the
value of ``$<api.token_env>``), compared in constant time
(:func:`~motiond.daemon.api.auth.token_matches`) before the application sees the query: a
daemon started without one answers every command 401, saying how to set it. The token is the
same secret as the HTTP API's, so one credential serves both, per query (no session state to
steal), and the check is the one the HTTP API already has; Zenoh's own user/password
authentication secures *links*, not queries, and would need a second secret store — on a LAN,
run the session over ``tls/`` endpoints so that the token is not sent in clear.

Queries arrive on Zenoh's threads; each is handed to an asyncio loop on a thread of this bridge
(never the control loop's), at most ``max_queries`` at once (one more is answered 503).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from starlette.types import ASGIApp, Message

from motiond.daemon.api.auth import token_matches
from motiond.daemon.api.errors import ApiError
from motiond.daemon.api.guard import UNIX_SOCKET_HOST
from motiond.daemon.api.models import COMMAND_ROUTES

__all__ = [
    "COMMAND_PATHS",
    "Answer",
    "BridgeRequest",
    "ZenohApi",
    "answer_attachment",
    "call_app",
    "parse_answer_attachment",
    "request_of",
]

_log = logging.getLogger(__name__)

COMMAND_PATHS = frozenset(route.path for route in COMMAND_ROUTES)
"""The paths answered as ``POST``: the API's commands."""

_STREAM_PREFIX = "/v1/stream/"


@dataclass(frozen=True)
class BridgeRequest:
    """One query read as the HTTP request it stands for.

    Attributes:
        method: ``GET`` or ``POST``.
        path: ``/v1/…``.
        query: the query string (``since=3&kind=transition``), bytes.
        body: the request body.
        content_type: the body's media type, or None without a body.
        authorization: the ``Authorization`` value the query carried, or None.
    """

    method: str
    path: str
    query: bytes
    body: bytes
    content_type: str | None
    authorization: bytes | None


@dataclass(frozen=True)
class Answer:
    """An HTTP answer, to be sent back as a reply.

    Attributes:
        status: HTTP status code.
        body: the response body.
        content_type: its media type.
    """

    status: int
    body: bytes
    content_type: str

    @classmethod
    def error(cls, status: int, error: str, reason: str, field: str = "") -> Answer:
        """The API's error body ``{error, field, reason}`` with ``status``."""
        body = json.dumps(ApiError(status, error, reason, field).body()).encode()
        return cls(status, body, "application/json")


class BadQuery(ValueError):
    """A query that cannot stand for an HTTP request (its answer says why)."""

    def __init__(self, answer: Answer) -> None:
        super().__init__(answer.body.decode())
        self.answer = answer


def answer_attachment(status: int) -> bytes:
    """The reply's attachment: ``{"status": <status>}``."""
    return json.dumps({"status": status}, separators=(",", ":")).encode()


def request_of(
    prefix: str,
    key: str,
    parameters: str,
    payload: bytes | None,
    encoding: str | None,
    attachment: bytes | None,
) -> BridgeRequest:
    """The HTTP request a query on ``key`` stands for (see the module docstring).

    Args:
        prefix: the rig's key prefix, ``motiond/<rig>``.
        key: the query's key expression (``motiond/luxo/v1/status``).
        parameters: the selector's parameters (``since=3;kind=transition``).
        payload: the query's payload, or None.
        encoding: the payload's encoding as text (``application/json``), or None.
        attachment: the query's attachment, or None.

    Raises:
        BadQuery: a key with wildcards, an attachment that is not a JSON object.
    """
    if not key.startswith(prefix + "/") or any(c in key for c in "*$"):
        raise BadQuery(
            Answer.error(
                422,
                "invalid_request",
                f"query one concrete key under {prefix}/v1/ (got {key!r}): wildcards would "
                "mean several verbs at once",
                "key",
            )
        )
    path = key[len(prefix) :]
    authorization: bytes | None = None
    if attachment:
        try:
            meta = json.loads(attachment)
        except ValueError:
            meta = None
        if not isinstance(meta, dict):
            raise BadQuery(
                Answer.error(
                    422,
                    "invalid_request",
                    'the attachment must be a JSON object like {"authorization": "Bearer <token>"}',
                    "attachment",
                )
            )
        value = meta.get("authorization")
        if value is not None:
            authorization = str(value).encode()
    method = "POST" if path in COMMAND_PATHS else "GET"
    query = parameters.replace(";", "&").encode()
    if payload is None:
        return BridgeRequest(method, path, query, b"", None, authorization)
    content_type = encoding if encoding and encoding != "zenoh/bytes" else "application/json"
    return BridgeRequest(method, path, query, payload, content_type, authorization)


async def call_app(app: ASGIApp, request: BridgeRequest) -> Answer:
    """``request`` answered by the ASGI ``app`` in process (as the Unix socket would)."""
    headers = [(b"host", UNIX_SOCKET_HOST.encode())]
    if request.content_type is not None:
        headers.append((b"content-type", request.content_type.encode()))
    if request.method == "POST":
        headers.append((b"content-length", str(len(request.body)).encode()))
    scope: dict[str, Any] = {
        "type": "http",
        "asgi": {"version": "3.0", "spec_version": "2.3"},
        "http_version": "1.1",
        "method": request.method,
        "scheme": "http",
        "path": request.path,
        "raw_path": request.path.encode(),
        "root_path": "",
        "query_string": request.query,
        "headers": headers,
        "client": ("zenoh", 0),
        "server": (UNIX_SOCKET_HOST, None),
        "extensions": {},
    }
    sent = False

    async def receive() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": request.body, "more_body": False}
        await asyncio.Event().wait()  # the client never disconnects: wait until cancelled
        raise AssertionError("unreachable")

    status = 500
    content_type = "application/json"
    chunks: list[bytes] = []

    async def send(message: Message) -> None:
        nonlocal status, content_type
        if message["type"] == "http.response.start":
            status = int(message["status"])
            for name, value in message.get("headers", ()):
                if name.lower() == b"content-type":
                    content_type = value.decode("latin-1")
        elif message["type"] == "http.response.body":
            chunks.append(bytes(message.get("body", b"")))

    await app(scope, receive, send)
    return Answer(status, b"".join(chunks), content_type)


class ZenohApi:
    """Answers the API's queries over Zenoh with ``app``, on an asyncio loop of its own.

    Args:
        app: the application (the Unix socket's stack, :func:`listener_apps`' first).
        prefix: ``motiond/<rig>``.
        token: the API token commands must carry, or None (every command is refused 401).
        token_env: the variable the token comes from (named in the 401's reason).
        max_queries: most queries answered at once.
    """

    def __init__(
        self,
        app: ASGIApp,
        prefix: str,
        token: str | None,
        *,
        token_env: str = "MOTIOND_TOKEN",
        max_queries: int = 32,
    ) -> None:
        self.app = app
        self.prefix = prefix
        self._token = None if token is None else token.encode()
        self._token_env = token_env
        self._max = max_queries
        self._busy = 0
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None

    @property
    def key(self) -> str:
        """The key expression the queryable serves: ``motiond/<rig>/v1/**``."""
        return f"{self.prefix}/v1/**"

    def start(self) -> None:
        """Start the bridge's event loop thread."""
        if self._thread is not None:
            raise RuntimeError("the Zenoh API bridge is already running")
        loop = asyncio.new_event_loop()
        ready = threading.Event()

        def run() -> None:
            asyncio.set_event_loop(loop)
            loop.call_soon(ready.set)
            loop.run_forever()
            pending = asyncio.all_tasks(loop)
            for task in pending:
                task.cancel()
            if pending:
                loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
            loop.close()

        self._loop = loop
        self._thread = threading.Thread(target=run, name="motiond-zenoh-api", daemon=True)
        self._thread.start()
        ready.wait(5.0)

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the event loop (queries still being answered are cancelled)."""
        loop, thread = self._loop, self._thread
        if loop is None or thread is None:
            return
        with contextlib.suppress(RuntimeError):
            loop.call_soon_threadsafe(loop.stop)
        thread.join(timeout)
        self._loop = None
        self._thread = None

    def authorized(self, request: BridgeRequest) -> Answer | None:
        """None when ``request`` may go on; else the 401 answer (commands without the token)."""
        if request.method != "POST":
            return None
        if self._token is None:
            return Answer.error(
                401,
                "unauthorized",
                "commands over Zenoh need the rig's API token and this daemon has none: start "
                f"it with ${self._token_env} set (python -c 'import secrets; "
                "print(secrets.token_urlsafe(32))' makes one) and give the same token to the "
                "client (Client.over_zenoh(..., token=...))",
            )
        if request.authorization is None:
            return Answer.error(
                401,
                "unauthorized",
                'missing token: commands over Zenoh carry the attachment {"authorization": '
                '"Bearer <token>"} (Client.over_zenoh(..., token=...) or $MOTIOND_TOKEN)',
            )
        if not token_matches(request.authorization, self._token):
            return Answer.error(401, "unauthorized", "wrong bearer token")
        return None

    async def answer(self, request: BridgeRequest) -> Answer:
        """The answer to ``request``: refused without the token, else the application's."""
        refused = self.authorized(request)
        if refused is not None:
            return refused
        if request.path.startswith(_STREAM_PREFIX):
            return Answer.error(
                404,
                "not_found",
                f"streams are publications over Zenoh, not queries: subscribe to "
                f"{self.prefix}/telemetry or {self.prefix}/events/** (docs/zenoh.md)",
            )
        return await call_app(self.app, request)

    def on_query(self, query: Any) -> None:
        """The queryable's callback (on a Zenoh thread): hand ``query`` over and return."""
        loop = self._loop
        if loop is None:
            return
        with self._lock:
            full = self._busy >= self._max
            if not full:
                self._busy += 1
        if full:
            self._reply(
                query,
                Answer.error(
                    503,
                    "unavailable",
                    f"{self._max} queries are being answered already; retry shortly",
                ),
            )
            return
        try:
            asyncio.run_coroutine_threadsafe(self._serve(query), loop)
        except RuntimeError:  # the loop has stopped
            self._done()

    def _done(self) -> None:
        with self._lock:
            self._busy -= 1

    async def _serve(self, query: Any) -> None:
        try:
            try:
                request = request_of(
                    self.prefix,
                    str(query.key_expr),
                    str(query.parameters),
                    None if query.payload is None else query.payload.to_bytes(),
                    None if query.encoding is None else str(query.encoding),
                    None if query.attachment is None else query.attachment.to_bytes(),
                )
            except BadQuery as exc:
                answer = exc.answer
            else:
                answer = await self.answer(request)
            self._reply(query, answer)
        except Exception:  # never kill the bridge's loop; the querier times out
            _log.exception("zenoh: answering a query on %s failed", query.key_expr)
        finally:
            self._done()

    @staticmethod
    def _reply(query: Any, answer: Answer) -> None:
        """Send ``answer`` (a querier that has gone away is not an error of ours)."""
        try:
            query.reply(
                query.key_expr,
                answer.body,
                encoding=answer.content_type,
                attachment=answer_attachment(answer.status),
            )
        except Exception as exc:  # zenoh.ZError: the querier disconnected, the session closed
            _log.info("zenoh: a reply on %s was not delivered: %s", query.key_expr, exc)
        finally:
            with contextlib.suppress(Exception):
                query.drop()


def parse_answer_attachment(attachment: bytes | None) -> int | None:
    """The HTTP status a reply's attachment carries, or None if it carries none."""
    if not attachment:
        return None
    try:
        meta: Mapping[str, Any] | Any = json.loads(attachment)
    except ValueError:
        return None
    status = meta.get("status") if isinstance(meta, Mapping) else None
    return status if isinstance(status, int) else None
