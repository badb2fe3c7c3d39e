"""What a web browser could make of the API, refused: foreign origins, foreign hosts, non-JSON.

A page open in the user's browser can send requests to ``http://127.0.0.1:<port>``: "simple"
cross-site POSTs (``text/plain``, a form) without any preflight, WebSocket handshakes to any
origin, and — by DNS rebinding, a name of its own that resolves to 127.0.0.1 — whole
same-origin sessions. Browsers always say where a request comes from (``Origin``) and which name
it was sent to (``Host``), and cannot send ``Content-Type: application/json`` cross-site without
a preflight this API never answers. So :class:`BrowserGuardMiddleware` refuses, before the
application sees anything:

- a ``Host`` that is not a name the daemon listens on (421 ``wrong_host``: DNS rebinding). On
  TCP these are ``localhost``, ``127.0.0.1``, ``[::1]`` and the configured ``api.host``, with any
  port; on the Unix socket also any single-label name (no dot: ``motiond``, ``m``), the
  placeholders clients put in their URLs there — a rebinding page needs a name that public DNS
  resolves, which has a dot;
- a WebSocket handshake, or a state-changing request (every method but GET, HEAD, OPTIONS), with
  an ``Origin`` that is neither the daemon's own (``http://`` + the ``Host`` it was sent to: its
  ``/docs`` page) nor in the configured allow-list (403 ``forbidden_origin``; a WebSocket is
  closed with code 1008 before it is accepted, so no data is sent);
- a state-changing request whose ``Content-Type`` is not ``application/json`` (415
  ``unsupported_media_type``), body or no body.

Clients that are not browsers (motionctl, the Python client, curl) send no ``Origin`` and pass.
"""

from __future__ import annotations

from collections.abc import Iterable

from starlette.types import ASGIApp, Receive, Scope, Send

from motiond.daemon.api.errors import send_error

__all__ = ["LOCAL_HOSTS", "SAFE_METHODS", "UNIX_SOCKET_HOST", "BrowserGuardMiddleware", "host_name"]

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
"""Methods that change nothing (every endpoint of this API that acts is a POST)."""

UNIX_SOCKET_HOST = "motiond"
"""The placeholder host the Python client and motionctl put in URLs on the Unix socket."""

LOCAL_HOSTS = frozenset({"localhost", "127.0.0.1", "::1", UNIX_SOCKET_HOST})
"""Names every listener answers to (``localhost`` covers a port forwarded with socat or ssh)."""


def host_name(value: str) -> str:
    """The name of a ``Host`` header or an origin's authority, without port, lower case.

    ``"[::1]:8765"`` → ``"::1"``, ``"Example.org:80"`` → ``"example.org"``, ``"motiond"`` →
    ``"motiond"``.
    """
    value = value.strip().lower()
    if value.startswith("["):
        end = value.find("]")
        return value[1:end] if end > 0 else value
    if value.count(":") == 1:
        return value.partition(":")[0]
    return value


class BrowserGuardMiddleware:
    """Refuse requests a browser was tricked into sending (see the module docstring).

    Args:
        app: the application to protect.
        hosts: extra names this listener answers to (the configured ``api.host``), beyond
            :data:`LOCAL_HOSTS`.
        allow_origins: origins (``scheme://host[:port]``) whose pages may use the API, beyond the
            daemon's own; ``api.allow_origins`` in the rig config.
        single_label: also answer to any name without a dot (the Unix socket).
    """

    def __init__(
        self,
        app: ASGIApp,
        *,
        hosts: Iterable[str] = (),
        allow_origins: Iterable[str] = (),
        single_label: bool = False,
    ) -> None:
        self.app = app
        self.single_label = single_label
        self.hosts = LOCAL_HOSTS | {host_name(h) for h in hosts}
        self.allow_origins = frozenset(o.rstrip("/").lower() for o in allow_origins)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers", ()))
        host = headers.get(b"host", b"").decode("latin-1")
        refusal: tuple[int, str, str] | None = None
        name = host_name(host)
        if not (
            name in self.hosts
            or (self.single_label and name and "." not in name and ":" not in name)
        ):
            refusal = (
                421,
                "wrong_host",
                f"this daemon does not answer to the host {host!r} (DNS rebinding?): send "
                f"requests to {', '.join(sorted(self.hosts))}"
                + (" or a name without a dot" if self.single_label else ""),
            )
        else:
            acts = kind == "websocket" or scope.get("method", "GET") not in SAFE_METHODS
            origin = headers.get(b"origin")
            if acts and origin is not None:
                given = origin.decode("latin-1").rstrip("/").lower()
                if given != f"http://{host.lower()}" and given not in self.allow_origins:
                    refusal = (
                        403,
                        "forbidden_origin",
                        f"requests from pages of {given!r} are refused: only the daemon's own "
                        "pages and clients that send no Origin may act or open streams; add "
                        "the origin to api.allow_origins in the rig config to trust it",
                    )
            if refusal is None and acts and kind == "http":
                media = headers.get(b"content-type", b"").partition(b";")[0].strip().lower()
                if media != b"application/json":
                    refusal = (
                        415,
                        "unsupported_media_type",
                        "requests that act must be sent with 'Content-Type: application/json' "
                        f"(got {media.decode('latin-1') or 'none'!r}); a command without "
                        "parameters takes the body {}",
                    )
        if refusal is None:
            await self.app(scope, receive, send)
        elif kind == "websocket":
            # Closing before accepting makes the server answer the handshake with HTTP 403.
            await send({"type": "websocket.close", "code": 1008, "reason": refusal[2][:120]})
        else:
            await send_error(send, *refusal)
