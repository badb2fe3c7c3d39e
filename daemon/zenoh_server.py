"""The daemon's Zenoh session: the API's verbs as queryables and its publications.

:class:`ZenohServer` opens a Zenoh *peer* session as ``api.zenoh`` says (loopback only by
default, multicast scouting and gossip always off; ``tls/`` links with ``api.zenoh.tls``'s
certificates, mTLS unless ``mtls: false``), answers ``motiond/<rig>/v1/**`` with the Unix
socket's application (:mod:`motiond.daemon.api.zenoh_bridge`) and publishes telemetry, status,
the event log and a liveliness token (:mod:`motiond.daemon.zenoh_publisher`). Zenoh's own threads,
the bridge's event loop and the publisher's thread all run beside the control loop: the tick only
hands a snapshot over. docs/zenoh.md describes keys, configuration and security.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import secrets
from types import TracebackType
from typing import Any

from motiond.daemon.api.server import ApiSettings, listener_apps
from motiond.daemon.api.zenoh_bridge import ZenohApi
from motiond.daemon.service import RigService
from motiond.daemon.zenoh_config import (
    INSTALL_HINT,
    ZenohConfig,
    is_secure_endpoint,
    key_chunk_problem,
    rig_key,
    session_config_json,
)
from motiond.daemon.zenoh_publisher import ZenohPublisher
from motiond.daemon.zenoh_tls import ClientTLS, ZenohTLS

__all__ = ["ZenohServer", "ZenohStartError", "open_session"]

_log = logging.getLogger(__name__)

_TLS_HINT = (
    "over TLS this is also what a refused handshake looks like: check that the CA you trust "
    "signed the daemon's certificate, that its subjectAltName names the host you dial, and "
    "(mTLS) that you present a certificate the daemon's CA signed"
)


class ZenohStartError(RuntimeError):
    """The Zenoh session could not start (the message says why and what to do)."""


def open_session(
    mode: str,
    listen: tuple[str, ...] = (),
    connect: tuple[str, ...] = (),
    tls: ZenohTLS | ClientTLS | None = None,
) -> Any:
    """A Zenoh session in ``mode`` (``peer``, ``client``) on these endpoints, scouting off, with
    ``tls``'s certificates for its ``tls/``/``quic/`` links.

    Raises:
        ZenohStartError: Zenoh is not installed, or refused the endpoints (e.g. a port in use,
            or — a client's — a TLS handshake the daemon refused: Zenoh says no more than
            "Unable to connect").
    """
    try:
        import zenoh
    except ImportError as exc:
        raise ZenohStartError(f"Zenoh is not installed ({exc}); {INSTALL_HINT}") from None
    config = zenoh.Config()
    for key, value in session_config_json(mode, listen, connect, tls).items():
        config.insert_json5(key, value)
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        where = ", ".join((*listen, *connect))
        hint = (
            "is another motiond (or a Zenoh router) using the port? choose another in "
            "api.zenoh.listen"
            if listen
            else "is motiond running with api.zenoh, listening on that endpoint?"
        )
        if not listen and any(is_secure_endpoint(e) for e in connect):
            hint = f"{hint} ({_TLS_HINT})"
        raise ZenohStartError(f"cannot open the Zenoh session on {where}: {exc}; {hint}") from None


class ZenohServer:
    """The daemon's Zenoh session over ``service``.

    Example::

        with ZenohServer(service, "luxo", ZenohConfig(), settings, token=token, status_rate=5):
            ...  # queries on motiond/luxo/v1/** are answered; telemetry is published

    Args:
        service: the control loop's seam.
        rig: the rig's name (the keys' second chunk).
        config: ``api.zenoh``.
        settings: the API's settings (the Unix socket's application stack is built from them).
        token: the API token commands must carry (``$<api.token_env>``), or None: commands are
            refused.
        token_env: the token's variable, named in refusals.
        status_rate: how often ``motiond/<rig>/status`` is published [Hz].
    """

    def __init__(
        self,
        service: RigService,
        rig: str,
        config: ZenohConfig,
        settings: ApiSettings,
        *,
        token: str | None,
        token_env: str = "MOTIOND_TOKEN",
        status_rate: float = 5.0,
    ) -> None:
        problem = key_chunk_problem(rig)
        if problem is not None:
            raise ZenohStartError(problem)
        self.service = service
        self.rig = rig
        self.config = config
        self.settings = settings
        self.token = token
        self.token_env = token_env
        self.status_rate = status_rate
        self.run_id = secrets.token_hex(8)
        """This run's id, in every sample's attachment."""
        self.session: Any = None
        self._bridge: ZenohApi | None = None
        self._queryable: Any = None
        self.publisher: ZenohPublisher | None = None

    @property
    def prefix(self) -> str:
        """``motiond/<rig>``."""
        return rig_key(self.rig)

    def start(self) -> None:
        """Open the session, declare the queryable and start publishing.

        Raises:
            ZenohStartError: the session could not open (the endpoint is taken, …).
        """
        if self.session is not None:
            raise RuntimeError("the Zenoh server is already running")
        settings = dataclasses.replace(self.settings, command_timeout=self.config.command_timeout)
        app, _ = listener_apps(self.service, settings)
        warning = self.config.start_warning()
        if warning is not None:
            _log.warning("%s", warning)
        self.session = open_session(
            "peer", self.config.listen, self.config.connect, self.config.tls
        )
        try:
            bridge = ZenohApi(
                app,
                self.prefix,
                self.token,
                token_env=self.token_env,
                max_queries=self.config.max_queries,
            )
            bridge.start()
            self._bridge = bridge
            self._queryable = self.session.declare_queryable(bridge.key, bridge.on_query)
            self.publisher = ZenohPublisher(
                self.session, self.service, self.rig, self.run_id, self.status_rate
            )
            self.publisher.start()
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        """Stop publishing and answering, close the session (peers see ``alive`` go)."""
        if self.publisher is not None:
            self.publisher.stop()
            self.publisher = None
        if self._queryable is not None:
            with contextlib.suppress(Exception):
                self._queryable.undeclare()
            self._queryable = None
        if self._bridge is not None:
            self._bridge.stop()
            self._bridge = None
        if self.session is not None:
            with contextlib.suppress(Exception):
                self.session.close()
            self.session = None

    def __enter__(self) -> ZenohServer:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
