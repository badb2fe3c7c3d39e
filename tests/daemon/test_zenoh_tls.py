"""Zenoh over TLS with mutual authentication: the settings of ``api.zenoh.tls`` and
``ClientTLS`` as eclipse-zenoh 1.10.2 takes them, checked by opening real sessions on 127.0.0.1.

- Sessions (fast): a daemon-like peer session with :func:`open_session` and its
  ``transport/link/tls`` keys, for ``tls/`` and ``quic/``; who gets an answer and who gets no
  session. The oracle is Zenoh itself: a plain queryable answers or it does not.
- The real ``motiond --sim`` with ``api.zenoh`` on ``tls/127.0.0.1:<port>`` and mTLS: the
  Python client and ``motionctl`` with the CA and a client certificate get the Unix socket's
  answers; without a client certificate, with one from another CA, or trusting another CA,
  :class:`DaemonNotRunning` carrying Zenoh's "Unable to connect" (all Zenoh says of a refused
  handshake).

Certificates: tests/daemon/zenoh_tls_support.py (trustme).
"""

from __future__ import annotations

import io
import re
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from motiond.daemon import motionctl
from motiond.daemon.client import Client, ClientTLS, CommandRejected, DaemonNotRunning, Unauthorized
from motiond.daemon.zenoh_tls import TLSFileError, ZenohTLS
from tests.daemon.zenoh_support import ANSWER, TOKEN, Daemon, zenoh_daemon
from tests.daemon.zenoh_tls_support import Pki, make_pki

zenoh = pytest.importorskip("zenoh", reason="the zenoh extra is not installed (motiond[zenoh])")
pytest.importorskip("trustme", reason="trustme (the test extra) makes the test certificates")

REFUSED = "Unable to connect"
"""What Zenoh says when a client session's TLS handshake fails (either side refusing)."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Pki:
    return make_pki(tmp_path_factory.mktemp("zenoh-tls") / "certs")


def _server_tls(pki: Pki, mtls: bool = True) -> ZenohTLS:
    return ZenohTLS(str(pki.ca), str(pki.daemon_cert), str(pki.daemon_key), mtls)


def _client(pki: Pki) -> ClientTLS:
    return ClientTLS(str(pki.ca), str(pki.client_cert), str(pki.client_key))


class _Served:
    """A peer session listening on ``endpoint`` with a queryable ``t1/answer``."""

    def __init__(self, endpoint: str, tls: ZenohTLS) -> None:
        from motiond.daemon.zenoh_server import open_session

        self.endpoint = endpoint
        self.session = open_session("peer", (endpoint,), tls=tls)
        self.queryable = self.session.declare_queryable(
            "t1/answer", lambda query: query.reply("t1/answer", b"answered")
        )

    def close(self) -> None:
        self.queryable.undeclare()
        self.session.close()


@pytest.fixture(params=["tls", "quic"])
def served(request: pytest.FixtureRequest, pki: Pki) -> Iterator[_Served]:
    served = _Served(f"{request.param}/127.0.0.1:{_free_port()}", _server_tls(pki))
    try:
        yield served
    finally:
        served.close()


def _ask(endpoint: str, tls: ClientTLS | None) -> list[str]:
    """The answers a client session (motiond's own: open_session) gets to ``t1/answer``."""
    from motiond.daemon.zenoh_server import open_session

    session = open_session("client", connect=(endpoint,), tls=tls)
    try:
        replies = list(session.get("t1/answer", timeout=ANSWER))
        return [r.ok.payload.to_string() if r.ok is not None else "error" for r in replies]
    finally:
        session.close()


def test_mtls_answers_a_client_with_a_certificate_of_the_ca(served: _Served, pki: Pki) -> None:
    assert _ask(served.endpoint, _client(pki)) == ["answered"]


def test_mtls_refuses_a_client_without_or_with_a_foreign_certificate(
    served: _Served, pki: Pki
) -> None:
    from motiond.daemon.zenoh_server import ZenohStartError

    ca = str(pki.ca)
    for name, tls in [
        ("no client certificate", ClientTLS(ca)),
        ("another CA's certificate", ClientTLS(ca, str(pki.stranger_cert), str(pki.stranger_key))),
        (
            "trusting another CA",
            ClientTLS(str(pki.other_ca), str(pki.client_cert), str(pki.client_key)),
        ),
    ]:
        with pytest.raises(ZenohStartError, match=REFUSED) as info:
            _ask(served.endpoint, tls)
        message = str(info.value)
        assert served.endpoint in message, name
        assert "refused handshake" in message, name  # the hint: what to check


def test_without_mtls_any_client_trusting_the_ca_is_answered(pki: Pki) -> None:
    from motiond.daemon.zenoh_server import ZenohStartError

    served = _Served(f"tls/127.0.0.1:{_free_port()}", _server_tls(pki, mtls=False))
    try:
        assert _ask(served.endpoint, ClientTLS(str(pki.ca))) == ["answered"]
        stranger = ClientTLS(str(pki.ca), str(pki.stranger_cert), str(pki.stranger_key))
        assert _ask(served.endpoint, stranger) == ["answered"]  # nobody asks for it
        with pytest.raises(ZenohStartError, match=REFUSED):  # the daemon's cert is still checked
            _ask(served.endpoint, ClientTLS(str(pki.other_ca)))
    finally:
        served.close()


def test_a_client_refuses_a_daemon_certificate_that_does_not_name_the_host_it_dialled(
    pki: Pki,
) -> None:
    """Zenoh's verify_name_on_connect (left at its default): the certificate is the CA's, but
    for pi.local, and the client dialled 127.0.0.1."""
    from motiond.daemon.zenoh_server import ZenohStartError

    misnamed = ZenohTLS(str(pki.ca), str(pki.misnamed_cert), str(pki.misnamed_key), mtls=False)
    served = _Served(f"tls/127.0.0.1:{_free_port()}", misnamed)
    try:
        with pytest.raises(ZenohStartError, match=REFUSED):
            _ask(served.endpoint, ClientTLS(str(pki.ca)))
    finally:
        served.close()


def test_a_plain_tcp_client_gets_nothing_from_a_tls_listener(pki: Pki) -> None:
    from motiond.daemon.zenoh_server import ZenohStartError

    port = _free_port()
    served = _Served(f"tls/127.0.0.1:{port}", _server_tls(pki))
    try:
        with pytest.raises(ZenohStartError, match=REFUSED):
            _ask(f"tcp/127.0.0.1:{port}", None)
    finally:
        served.close()


def _peer_answers(listener: _Served, tls: ZenohTLS, within: float) -> list[str]:
    """What a second peer session (a daemon dialling another, as network parts do) connected
    to ``listener`` with ``tls`` gets to ``t1/answer`` within ``within`` [s]: a peer session
    opens even when its link is refused and keeps trying, so ask until answered."""
    from motiond.daemon.zenoh_server import open_session

    session = open_session("peer", connect=(listener.endpoint,), tls=tls)
    try:
        deadline = time.monotonic() + within
        while True:
            answers = [
                r.ok.payload.to_string()
                for r in session.get("t1/answer", timeout=1.0)
                if r.ok is not None
            ]
            if answers or time.monotonic() > deadline:
                return answers
            time.sleep(0.1)  # the next link attempt (Zenoh retries on its own schedule)
    finally:
        session.close()


def test_peers_with_certificates_of_the_ca_link_and_a_stranger_does_not(pki: Pki) -> None:
    listener = _Served(f"tls/127.0.0.1:{_free_port()}", _server_tls(pki))
    try:
        assert _peer_answers(listener, _server_tls(pki), ANSWER) == ["answered"]
        stranger = ZenohTLS(str(pki.ca), str(pki.stranger_cert), str(pki.stranger_key))
        # A refused link stays refused: 3 s is many retries, none of them answered.
        assert _peer_answers(listener, stranger, 3.0) == []
    finally:
        listener.close()


def test_client_tls_is_checked_before_zenoh(pki: Pki, tmp_path: Path) -> None:
    endpoint = f"tls/127.0.0.1:{_free_port()}"
    with pytest.raises(ValueError, match=re.escape("give tls=ClientTLS(ca, cert, key)")):
        Client.over_zenoh("luxo", endpoint)
    with pytest.raises(ValueError, match="is not a TLS endpoint"):
        Client.over_zenoh("luxo", "tcp/127.0.0.1:7447", tls=ClientTLS(str(pki.ca)))
    with pytest.raises(ValueError, match="give both cert and key"):
        ClientTLS(str(pki.ca), str(pki.client_cert))
    with pytest.raises(TLSFileError, match="does not exist") as info:
        Client.over_zenoh("luxo", endpoint, tls=ClientTLS(str(tmp_path / "ca.pem")))
    assert info.value.field == "ca"
    mismatched = ClientTLS(str(pki.ca), str(pki.client_cert), str(pki.stranger_key))
    with pytest.raises(TLSFileError, match="is not the private key") as info:
        Client.over_zenoh("luxo", endpoint, tls=mismatched)
    assert info.value.field == "key"


# --- the real daemon over TLS ------------------------------------------------------------------


@pytest.fixture(scope="module")
def daemon(pki: Pki) -> Iterator[Daemon]:
    tls = f"    tls: {{ca: {pki.ca}, cert: {pki.daemon_cert}, key: {pki.daemon_key}}}\n"
    with zenoh_daemon("tls/127.0.0.1:{port}", tls) as running:
        yield running


def _over_tls(daemon: Daemon, tls: ClientTLS, token: str | None = TOKEN) -> Client:
    return Client.over_zenoh("luxo", daemon.endpoint, token=token, timeout=ANSWER, tls=tls)


def test_the_daemon_answers_over_mtls_as_over_its_socket(daemon: Daemon, pki: Pki) -> None:
    with daemon.unix() as unix, _over_tls(daemon, _client(pki)) as z:
        assert z.info() == unix.info()
        before = unix.status().tick
        assert z.status().tick >= before
        # A command crosses TLS with the token and reaches the loop: the lamp is Idle, so "rest"
        # is refused by the behaviour, as over the socket.
        with pytest.raises(CommandRejected, match=r"\S") as over_tls:
            z.event("rest")
        with pytest.raises(CommandRejected, match=r"\S") as over_socket:
            unix.event("rest")
        assert over_tls.value.reason == over_socket.value.reason
    with (
        _over_tls(daemon, _client(pki), token="wrong") as z,
        pytest.raises(Unauthorized, match=r"bearer token"),
    ):
        z.event("rest")  # TLS authenticates the link; the token still guards every command
    assert any(f"Zenoh on {daemon.endpoint}" in line for line in daemon.output)


def test_the_daemon_refuses_clients_without_a_certificate_of_its_ca(
    daemon: Daemon, pki: Pki
) -> None:
    ca = str(pki.ca)
    for name, tls in [
        ("no client certificate", ClientTLS(ca)),
        ("another CA's certificate", ClientTLS(ca, str(pki.stranger_cert), str(pki.stranger_key))),
        (
            "trusting another CA",
            ClientTLS(str(pki.other_ca), str(pki.client_cert), str(pki.client_key)),
        ),
    ]:
        with pytest.raises(DaemonNotRunning, match=REFUSED) as info:
            _over_tls(daemon, tls)
        assert daemon.endpoint in info.value.target, name
        assert REFUSED in info.value.cause, name
    assert daemon.proc.poll() is None  # refused handshakes do not disturb the daemon
    with daemon.unix() as unix:
        assert unix.status().tick >= 0


def _motionctl(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    return motionctl.main(list(argv), out), out.getvalue()


def test_motionctl_reaches_the_daemon_over_mtls(
    daemon: Daemon, pki: Pki, capsys: pytest.CaptureFixture[str]
) -> None:
    files = ["--zenoh-ca", str(pki.ca), "--zenoh-cert", str(pki.client_cert)]
    files += ["--zenoh-key", str(pki.client_key)]
    code, out = _motionctl("--zenoh", daemon.endpoint, "--rig", "luxo", *files, "--json", "info")
    assert code == 0, capsys.readouterr().err
    with daemon.unix() as unix:
        assert f'"{unix.info().name}"' in out
    with pytest.raises(SystemExit, match=r"^2$") as exit_info:  # a tls/ endpoint, no CA: usage
        _motionctl("--zenoh", daemon.endpoint, "--rig", "luxo", "info")
    assert exit_info.value.code == 2
    assert "give tls=ClientTLS" in capsys.readouterr().err
    code, _ = _motionctl(
        "--zenoh", daemon.endpoint, "--rig", "luxo", "--zenoh-ca", str(pki.ca), "info"
    )
    assert code == motionctl.EXIT_NO_DAEMON  # no client certificate: mTLS refuses the link
    assert REFUSED in capsys.readouterr().err


def test_plain_text_on_the_lan_is_warned_at_every_start(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """``plaintext_lan: true`` accepted: the start warns before the session opens (here the
    session is refused at once, so that nothing listens beyond loopback in a test)."""
    from motiond.daemon import zenoh_server
    from motiond.daemon.api.server import ApiSettings
    from motiond.daemon.loop_service import LoopService
    from motiond.daemon.service import JointInfo, RigInfo
    from motiond.daemon.zenoh_config import ZenohConfig

    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise zenoh_server.ZenohStartError("not opened in this test")

    monkeypatch.setattr(zenoh_server, "open_session", refuse)
    service = LoopService(RigInfo("luxo", 200.0, (JointInfo("a", -1.0, 1.0, 2.0),)), lambda f: "")
    for config, warned in [
        (ZenohConfig(listen=("tcp/0.0.0.0:7447",), plaintext_lan=True), True),
        (ZenohConfig(), False),
    ]:
        caplog.clear()
        server = zenoh_server.ZenohServer(service, "luxo", config, ApiSettings(None), token=None)
        with (
            caplog.at_level("WARNING", logger="motiond.daemon.zenoh_server"),
            pytest.raises(zenoh_server.ZenohStartError, match="not opened"),
        ):
            server.start()
        messages = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
        if warned:
            assert len(messages) == 1
            assert "plain text on the LAN at tcp/0.0.0.0:7447" in messages[0]
            assert "in clear" in messages[0]
        else:
            assert messages == []
