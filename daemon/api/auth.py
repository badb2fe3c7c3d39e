"""Bearer-token check for TCP listeners, request-size and -time limits: plain ASGI middlewares.

The Unix socket is protected by its file mode (0660: the daemon's user and group); a TCP port is
open to every local user, or to the network, so there every request must carry
``Authorization: Bearer <token>``. The comparison takes the same time whatever the token, so it
cannot be guessed byte by byte from response times.
"""

from __future__ import annotations

import asyncio
import hmac

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from motiond.daemon.api.errors import send_error

__all__ = [
    "BODY_LIMIT",
    "MIN_TOKEN_LENGTH",
    "BearerTokenMiddleware",
    "BodyLimitMiddleware",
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


class BearerTokenMiddleware:
    """Refuse every HTTP request and WebSocket without the right bearer token.

    Args:
        app: the application to protect.
        token: the shared secret (≥ :data:`MIN_TOKEN_LENGTH` characters).
    """

    def __init__(self, app: ASGIApp, token: str) -> None:
        if len(token) < MIN_TOKEN_LENGTH:
            raise ValueError(f"the API token must have at least {MIN_TOKEN_LENGTH} characters")
        self.app = app
        self._token = token.encode()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        header = dict(scope.get("headers", ())).get(b"authorization")
        if token_matches(header, self._token):
            await self.app(scope, receive, send)
            return
        reason = (
            "missing bearer token: send 'Authorization: Bearer <token>'"
            if header is None
            else "wrong bearer token"
        )
        if scope["type"] == "websocket":
            # Closing before accepting makes the server answer the handshake with HTTP 403.
            await send({"type": "websocket.close", "code": 1008, "reason": reason})
            return
        await send_error(send, 401, "unauthorized", reason)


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
