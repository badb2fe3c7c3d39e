"""``api.zenoh``: where the daemon's Zenoh session listens and connects, and its key schema.

Off unless the config has an ``api.zenoh`` section. On, it is a Zenoh *peer* that listens on
``tcp/127.0.0.1:7447`` only, with multicast scouting and gossip off: nothing on the LAN can find
or reach it until the config names ``listen:`` or ``connect:`` endpoints of its own. Reading
(state, telemetry, events, the API's GET verbs) is open to who can connect; every command needs
the rig's API token (:mod:`motiond.daemon.api.zenoh_bridge`). An endpoint beyond loopback must
be ``tls/`` (or ``quic/``) with the certificates of ``api.zenoh.tls``
(:mod:`motiond.daemon.zenoh_tls`), unless ``plaintext_lan: true`` accepts plain text there
explicitly. docs/zenoh.md tells the whole of it.

This module imports no Zenoh: a config can be checked (``motiond check-config``) where the extra
is not installed, and is refused there with the command that installs it.
"""

from __future__ import annotations

import ipaddress
import json
import re
from dataclasses import dataclass
from typing import Any

from motiond.daemon.zenoh_tls import SECURE_PROTOCOLS, ClientTLS, ZenohTLS, tls_session_json

__all__ = [
    "DEFAULT_PORT",
    "INSTALL_HINT",
    "KEY_ROOT",
    "ZenohConfig",
    "endpoint_problem",
    "is_loopback_endpoint",
    "is_secure_endpoint",
    "key_chunk_problem",
    "rig_key",
    "security_problem",
    "session_config_json",
    "zenoh_missing",
]

DEFAULT_PORT = 7447
"""Zenoh's customary port; the default listen endpoint is ``tcp/127.0.0.1:7447``."""

KEY_ROOT = "motiond"
"""Every key of a daemon lies under ``motiond/<rig>/``."""

INSTALL_HINT = "pip install 'motiond[zenoh]'"
"""What installs the Zenoh extra."""

_PROTOCOLS = ("tcp", "tls", "quic", "udp")
_ENDPOINT = re.compile(
    r"^(?P<proto>[a-z]+)/(?P<host>\[[0-9A-Fa-f:.]+\]|[^/:\[\]#?]+):(?P<port>\d+)$"
)
_KEY_CHUNK_FORBIDDEN = re.compile(r"[/*$?#\s]")


@dataclass(frozen=True)
class ZenohConfig:
    """The daemon's Zenoh session (``api.zenoh``).

    Attributes:
        listen: endpoints the session listens on (``tcp/127.0.0.1:7447``); only loopback ones
            unless the config lists others.
        connect: endpoints of peers or routers it connects to (none by default).
        command_timeout: longest wait for the loop's decision on a command query [s] (as the
            HTTP API's 504).
        max_queries: most queries answered at once; one more is answered 503.
        tls: the certificates of the ``tls/`` and ``quic/`` endpoints (``api.zenoh.tls``), or
            None (the config has none: every endpoint is then plain ``tcp/``/``udp/``).
        plaintext_lan: plain-text endpoints beyond loopback accepted explicitly (a warning at
            every start); without it the config is refused at such an endpoint.
    """

    listen: tuple[str, ...] = (f"tcp/127.0.0.1:{DEFAULT_PORT}",)
    connect: tuple[str, ...] = ()
    command_timeout: float = 2.0
    max_queries: int = 32
    tls: ZenohTLS | None = None
    plaintext_lan: bool = False

    def lan(self) -> bool:
        """Whether the session can be reached beyond this machine (an endpoint not loopback)."""
        return bool(self.connect) or not all(is_loopback_endpoint(e) for e in self.listen)

    def plaintext_lan_endpoints(self) -> tuple[str, ...]:
        """The endpoints beyond loopback whose links are not TLS (the token would cross in
        clear)."""
        return tuple(
            e
            for e in (*self.listen, *self.connect)
            if not is_loopback_endpoint(e) and not is_secure_endpoint(e)
        )

    def start_warning(self) -> str | None:
        """What the daemon warns at every start about this session's security, or None."""
        plain = self.plaintext_lan_endpoints()
        if not plain:
            return None
        return (
            f"api.zenoh: plain text on the LAN at {', '.join(plain)} (plaintext_lan: true): the "
            "API token and the network key cross the network in clear and anyone on it can "
            "read the rig; use tls/ endpoints with api.zenoh.tls certificates (docs/zenoh.md)"
        )


def endpoint_problem(endpoint: object) -> str | None:
    """Why ``endpoint`` is not a Zenoh endpoint this daemon takes (None: it is one).

    Accepted: ``<tcp|tls|quic|udp>/<host>:<port>``, the host a name, an IPv4 address or an IPv6
    address in brackets, the port 1–65535 (``tcp/127.0.0.1:7447``, ``tls/[::1]:7447``).
    """
    if not isinstance(endpoint, str):
        return f"must be an endpoint like tcp/127.0.0.1:{DEFAULT_PORT} (got {endpoint!r})"
    match = _ENDPOINT.match(endpoint)
    if match is None:
        return (
            f"{endpoint!r} is not an endpoint like tcp/127.0.0.1:{DEFAULT_PORT} "
            "(protocol/host:port; an IPv6 host in brackets)"
        )
    if match["proto"] not in _PROTOCOLS:
        return f"{endpoint!r}: protocol must be one of {', '.join(_PROTOCOLS)}"
    port = int(match["port"])
    if not 1 <= port <= 65535:
        return f"{endpoint!r}: port must be within 1–65535"
    return None


def is_loopback_endpoint(endpoint: str) -> bool:
    """Whether ``endpoint``'s host is a loopback address (``127.0.0.0/8``, ``[::1]``,
    ``localhost``)."""
    match = _ENDPOINT.match(endpoint)
    if match is None:
        return False
    host = match["host"].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def is_secure_endpoint(endpoint: str) -> bool:
    """Whether ``endpoint``'s links are TLS (``tls/``, ``quic/``)."""
    return endpoint.split("/", 1)[0] in SECURE_PROTOCOLS


def key_chunk_problem(name: str) -> str | None:
    """Why ``name`` (a rig's name) cannot be one chunk of a Zenoh key expression, or None."""
    if not name or _KEY_CHUNK_FORBIDDEN.search(name):
        return (
            f"the rig's name {name!r} must be one Zenoh key chunk for api.zenoh "
            "(no '/', '*', '$', '?', '#' or spaces): its keys are motiond/<name>/…"
        )
    return None


def security_problem(
    listen: tuple[str, ...], connect: tuple[str, ...], has_tls: bool, plaintext_lan: bool
) -> tuple[str, int | None, str] | None:
    """The first breach of the LAN rule, as ``(key, item index or None, problem)``, or None.

    The rule: an endpoint beyond loopback is ``tls/`` (or ``quic/``), unless ``plaintext_lan``
    accepts plain text explicitly; a TLS endpoint needs the ``tls:`` certificates; ``tls:``
    needs a TLS endpoint, and ``plaintext_lan`` a plain-text one beyond loopback (a setting that
    does nothing is a mistake, not a permission to keep).
    """
    for key, endpoints in (("listen", listen), ("connect", connect)):
        for i, e in enumerate(endpoints):
            if is_secure_endpoint(e):
                if not has_tls:
                    return (
                        key,
                        i,
                        f"{e} is a TLS endpoint but api.zenoh has no tls: section; give "
                        "tls: {ca: CA.pem, cert: RIG.pem, key: RIG.key} (docs/zenoh.md, Security)",
                    )
            elif not is_loopback_endpoint(e) and not plaintext_lan:
                secure = "tls/" + e.split("/", 1)[1]
                return (
                    key,
                    i,
                    f"{e} is plain text beyond this machine: the API token and the network key "
                    "would cross the LAN in clear; use "
                    f"{secure} with api.zenoh.tls certificates (docs/zenoh.md, Security), or set "
                    "plaintext_lan: true to accept plain text explicitly (then a warning at "
                    "every start)",
                )
    everything = (*listen, *connect)
    if has_tls and not any(is_secure_endpoint(e) for e in everything):
        return (
            "tls",
            None,
            "no listen or connect endpoint is tls/ (or quic/), so the certificates would serve "
            "nothing; make the LAN endpoint tls/<host>:<port> or remove tls:",
        )
    plain = [e for e in everything if not is_secure_endpoint(e) and not is_loopback_endpoint(e)]
    if plaintext_lan and not plain:
        return (
            "plaintext_lan",
            None,
            "no endpoint is plain text beyond loopback, so there is nothing to accept; remove "
            "plaintext_lan: true",
        )
    return None


def rig_key(rig: str, *chunks: str) -> str:
    """The key ``motiond/<rig>/<chunks…>``."""
    return "/".join((KEY_ROOT, rig, *chunks))


def zenoh_missing() -> str | None:
    """Why Zenoh cannot be used here (the extra is not installed), or None when it can."""
    try:
        import zenoh  # noqa: F401
    except ImportError as exc:
        return f"the Zenoh transport is not installed ({exc}); {INSTALL_HINT}"
    return None


def session_config_json(
    mode: str,
    listen: tuple[str, ...] = (),
    connect: tuple[str, ...] = (),
    tls: ZenohTLS | ClientTLS | None = None,
) -> dict[str, Any]:
    """The Zenoh configuration keys this project sets, as (key path, JSON5 value) pairs' dict.

    Multicast scouting and gossip are always off: peers are found only by the endpoints named.

    Args:
        mode: ``peer`` (the daemon) or ``client`` (:class:`~motiond.daemon.client.Client`).
        listen: endpoints to listen on.
        connect: endpoints to connect to.
        tls: the certificates of ``tls/``/``quic/`` links (``transport/link/tls/…``), or None.
    """
    keys = {
        "mode": json.dumps(mode),
        "listen/endpoints": json.dumps(list(listen)),
        "connect/endpoints": json.dumps(list(connect)),
        "scouting/multicast/enabled": "false",
        "scouting/gossip/enabled": "false",
    }
    if tls is not None:
        keys.update(tls_session_json(tls))
    return keys
