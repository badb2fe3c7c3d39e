"""Bearer-token check for TCP listeners and a request-size limit, as plain ASGI middlewares.

The Unix socket is protected by its file mode (0660: the daemon's user and group); a TCP port is
open to every local user, or to the network, so there every request must carry
``Authorization: Bearer <token>``. The comparison takes the same time whatever the token, so it
cannot be guessed byte by byte from response times.
"""

from __future__ import annotations

import hmac
import json

from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = ["MIN_TOKEN_LENGTH", "BearerTokenMiddleware", "BodyLimitMiddleware", "token_matches"]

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
        body = json.dumps({"error": "unauthorized", "field": "", "reason": reason}).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 401,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                    (b"www-authenticate", b"Bearer"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})


class BodyLimitMiddleware:
    """Refuse request bodies larger than ``limit`` bytes (413) before anything reads them.

    Every request of this API is a few hundred bytes; a client sending megabytes is broken, and
    buffering it would cost the process (and so the loop) memory and time.
    """

    def __init__(self, app: ASGIApp, limit: int = 64 * 1024) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = dict(scope.get("headers", ())).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.limit):
            reason = f"the request body must be at most {self.limit} bytes (got {length.decode()})"
            body = json.dumps({"error": "too_large", "field": "", "reason": reason}).encode()
            await send(
                {
                    "type": "http.response.start",
                    "status": 413,
                    "headers": [
                        (b"content-type", b"application/json"),
                        (b"content-length", str(len(body)).encode()),
                    ],
                }
            )
            await send({"type": "http.response.body", "body": body})
            return
        received = 0

        async def limited() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.limit:  # chunked and too long: give up on the request
                    return {"type": "http.disconnect"}
            return message

        await self.app(scope, limited, send)
