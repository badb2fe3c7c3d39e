"""Token check for TCP listeners (bearer header or a browser's session cookie), request-size and
-time limits: plain ASGI middlewares.

The Unix socket is protected by its file mode (0660: the daemon's user and group); a TCP port is
open to every local user, or to the network, so there every request must carry
``Authorization: Bearer <token>`` — or, from a browser, which cannot add that header to a page
load, the session cookie it got by opening ``…?token=<token>`` once (the URL ``motiond
--dashboard`` prints, as Jupyter does): that page load is answered with a 303 to the same URL
without the token (so it stays out of the history and of ``Referer``) and an ``HttpOnly``,
``SameSite=Strict`` cookie. The cookie is not the token: it is a random nonce signed with a key
made at start-up (HMAC-SHA256), so it dies with the daemon's run and a cookie that leaks gives
no token. Every comparison takes the same time whatever was sent, so neither can be guessed
byte by byte from response times. The browser guard (:mod:`motiond.daemon.api.guard`) still
refuses pages of other origins: a cookie only says who the browser is, never which page asks.
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import secrets

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from motiond.daemon.api.errors import send_error

__all__ = [
    "BODY_LIMIT",
    "MIN_TOKEN_LENGTH",
    "TOKEN_PARAMETER",
    "BearerTokenMiddleware",
    "BodyLimitMiddleware",
    "SessionCookies",
    "session_cookie_name",
    "token_matches",
]

BODY_LIMIT = 64 * 1024
"""Largest request body [bytes]."""

MIN_TOKEN_LENGTH = 16
"""Shortest token accepted [characters]; e.g. ``python -c 'import secrets;
print(secrets.token_urlsafe(32))'`` makes a good one."""


def token_matches(header: bytes | None, token: bytes) -> bool:
    """Whether the ``Authorization`` header value carries ``token`` (constant-time compare)."""
    if header is None:
        return False
    scheme, _, given = header.partition(b" ")
    if scheme.lower() != b"bearer":
        return False
    return hmac.compare_digest(given.strip(), token)


TOKEN_PARAMETER = "token"
"""The query parameter a browser's first page load carries the token in (``?token=…``)."""

_COOKIE_PREFIX = "motiond-session-"


def session_cookie_name(port: int | None) -> str:
    """The session cookie's name for the listener on ``port``: ``motiond-session-8765``.

    Browsers keep cookies per host, not per port, so two daemons on one machine (or a daemon and
    a restarted one on another port) each need a name of their own or they would overwrite each
    other's session.
    """
    return f"{_COOKIE_PREFIX}{port if port is not None else 'tcp'}"


class SessionCookies:
    """Session cookie values: ``<nonce>.<HMAC-SHA256(key, nonce)>`` with a key of this run.

    Stateless (no table of sessions to bound or to lock), one value per browser, every value
    invalid once the daemon restarts even with a configured, lasting token.

    Args:
        key: the signing key (default: 32 random bytes).
    """

    def __init__(self, key: bytes | None = None) -> None:
        self._key = key if key is not None else secrets.token_bytes(32)

    def _mac(self, nonce: bytes) -> bytes:
        return hmac.new(self._key, nonce, hashlib.sha256).hexdigest().encode()

    def issue(self) -> str:
        """A new session value."""
        nonce = secrets.token_hex(16).encode()
        return (nonce + b"." + self._mac(nonce)).decode()

    def valid(self, value: bytes) -> bool:
        """Whether ``value`` is one this instance issued (constant-time compare)."""
        nonce, dot, mac = value.partition(b".")
        if not dot or len(nonce) != 32:
            return False
        return hmac.compare_digest(mac, self._mac(nonce))


def _cookies(header: bytes | None, name: bytes) -> list[bytes]:
    """Every value of cookie ``name`` in a ``Cookie`` header (several with other paths)."""
    if not header:
        return []
    found = []
    for part in header.split(b";"):
        key, eq, value = part.strip().partition(b"=")
        if eq and key == name:
            found.append(value.strip().strip(b'"'))
    return found


def _query_without_token(query: bytes) -> tuple[list[bytes], bytes]:
    """The values of ``token`` in a raw query string, and the query without them."""
    tokens: list[bytes] = []
    kept: list[bytes] = []
    for item in query.split(b"&"):
        key, _, value = item.partition(b"=")
        if key == TOKEN_PARAMETER.encode():
            tokens.append(value)
        elif item:
            kept.append(item)
    return tokens, b"&".join(kept)


def _same_place(scope: Scope, query: bytes) -> bytes:
    """The request's own path (never ``//host``: a redirect there would leave the daemon) with
    ``query``, for a ``Location`` header."""
    raw = scope.get("raw_path") or scope.get("path", "/").encode()
    path = b"/" + bytes(raw).split(b"?", 1)[0].lstrip(b"/")
    return path + (b"?" + query if query else b"")


class BearerTokenMiddleware:
    """Refuse every HTTP request and WebSocket without the right bearer token or session cookie.

    A ``GET`` or ``HEAD`` whose query carries ``token=<the token>`` is answered with a 303 to the
    same URL without it, setting the session cookie (see the module docstring); a wrong token
    there is a 401. The token is not used up: a second browser, or the same one after a
    restart, opens the same URL again (it also stays the bearer token of scripts on TCP).

    Args:
        app: the application to protect.
        token: the shared secret (≥ :data:`MIN_TOKEN_LENGTH` characters).
        sessions: the cookie signer (default: a new key).
    """

    def __init__(self, app: ASGIApp, token: str, sessions: SessionCookies | None = None) -> None:
        if len(token) < MIN_TOKEN_LENGTH:
            raise ValueError(f"the API token must have at least {MIN_TOKEN_LENGTH} characters")
        self.app = app
        self._token = token.encode()
        self.sessions = sessions if sessions is not None else SessionCookies()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers", ()))
        server = scope.get("server")
        cookie = session_cookie_name(server[1] if server else None)
        if kind == "http" and scope.get("method") in ("GET", "HEAD"):
            given, rest = _query_without_token(scope.get("query_string", b""))
            if given:
                if any(hmac.compare_digest(t, self._token) for t in given):
                    await self._exchange(send, cookie, _same_place(scope, rest))
                else:
                    await send_error(
                        send,
                        401,
                        "unauthorized",
                        "wrong token in the URL: open the Dashboard URL this run of motiond "
                        "printed (each run makes a new token unless api.token_env sets one)",
                    )
                return
        header = headers.get(b"authorization")
        if token_matches(header, self._token) or any(
            self.sessions.valid(v) for v in _cookies(headers.get(b"cookie"), cookie.encode())
        ):
            await self.app(scope, receive, send)
            return
        reason = (
            "missing bearer token: send 'Authorization: Bearer <token>' (a browser: open the "
            "Dashboard URL motiond printed, with ?token=)"
            if header is None
            else "wrong bearer token"
        )
        if kind == "websocket":
            # Closing before accepting makes the server answer the handshake with HTTP 403.
            await send({"type": "websocket.close", "code": 1008, "reason": reason[:120]})
            return
        await send_error(send, 401, "unauthorized", reason)

    async def _exchange(self, send: Send, cookie: str, location: bytes) -> None:
        """The 303 that trades the URL's token for the session cookie."""
        value = self.sessions.issue()
        await send(
            {
                "type": "http.response.start",
                "status": 303,
                "headers": [
                    (b"location", location),
                    (
                        b"set-cookie",
                        f"{cookie}={value}; Path=/; HttpOnly; SameSite=Strict".encode(),
                    ),
                    (b"cache-control", b"no-store"),
                    (b"referrer-policy", b"no-referrer"),
                    (b"content-length", b"0"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": b""})


class BodyLimitMiddleware:
    """Refuse request bodies larger than ``limit`` bytes (413) or slower than ``timeout`` (408).

    Every request of this API is a few hundred bytes; a client sending megabytes is broken, and
    buffering it would cost the process (and so the loop) memory and time. A declared
    ``Content-Length`` over the limit is refused unread; a chunked body is read up to the limit
    and refused as soon as it passes it. The whole body must arrive within ``timeout`` of the
    request's headers, so a client trickling it cannot hold a connection.

    Args:
        app: the application.
        limit: largest body [bytes].
        timeout: longest time for the whole body to arrive [s].
    """

    def __init__(self, app: ASGIApp, limit: int = BODY_LIMIT, timeout: float = 10.0) -> None:
        self.app = app
        self.limit = limit
        self.timeout = timeout

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = dict(scope.get("headers", ())).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.limit):
            reason = f"the request body must be at most {self.limit} bytes (got {length.decode()})"
            await send_error(send, 413, "too_large", reason)
            return
        chunks: list[bytes] = []
        received = 0

        async def read_body() -> Message | None:
            """The body read whole (None), or the message that ended it early."""
            nonlocal received
            while True:
                message = await receive()
                if message["type"] != "http.request":
                    return message
                chunk = message.get("body", b"")
                received += len(chunk)
                if received > self.limit:
                    return message
                chunks.append(chunk)
                if not message.get("more_body", False):
                    return None

        try:
            early = await asyncio.wait_for(read_body(), self.timeout)
        except asyncio.TimeoutError:
            reason = (
                f"the request body did not arrive within {self.timeout:g} s "
                f"({received} bytes received)"
            )
            await send_error(send, 408, "body_timeout", reason)
            return
        if received > self.limit:
            reason = f"the request body must be at most {self.limit} bytes (got more, chunked)"
            await send_error(send, 413, "too_large", reason)
            return
        replay: list[Message] = (
            [early]
            if early is not None
            else [{"type": "http.request", "body": b"".join(chunks), "more_body": False}]
        )

        async def replayed() -> Message:
            return replay.pop(0) if replay else await receive()

        await self.app(scope, replayed, send)
