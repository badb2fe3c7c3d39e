"""``api.zenoh`` in a rig config: off by default, loopback only when on, every mistake refused at
its file:line, and refused with the install command where the extra is missing; the query ↔ HTTP
request mapping of the bridge; the LAN rule (plain text beyond loopback only with
``plaintext_lan: true``) and the ``tls:`` certificates, each mistake at its line (the oracle for
the certificates: OpenSSL's own verdict, certificates made by trustme and by the openssl
command)."""

from __future__ import annotations

import datetime
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from motiond.controllers.config_source import ConfigError
from motiond.daemon.api.zenoh_bridge import COMMAND_PATHS, BadQuery, request_of
from motiond.daemon.rig_loader import load_rig
from motiond.daemon.zenoh_config import (
    DEFAULT_PORT,
    INSTALL_HINT,
    ZenohConfig,
    endpoint_problem,
    is_loopback_endpoint,
    security_problem,
    session_config_json,
)
from motiond.daemon.zenoh_tls import TLSFileError, ZenohTLS, check_server_tls
from tests.daemon.zenoh_support import LUXO, luxo_with_api
from tests.daemon.zenoh_tls_support import Pki, make_pki

_with_api = luxo_with_api


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_off_without_the_section() -> None:
    assert load_rig(LUXO, "luxo.yaml").api.zenoh is None


def test_an_empty_section_is_on_and_loopback_only() -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    rig = load_rig(_with_api("api:\n  zenoh: {}\n"), "luxo.yaml")
    assert rig.api.zenoh == ZenohConfig()
    assert rig.api.zenoh.listen == (f"tcp/127.0.0.1:{DEFAULT_PORT}",)
    assert rig.api.zenoh.connect == ()
    assert not rig.api.zenoh.lan()


def test_enabled_false_is_off() -> None:
    rig = load_rig(_with_api("api:\n  zenoh: {enabled: false}\n"), "luxo.yaml")
    assert rig.api.zenoh is None


def test_lan_only_by_explicit_endpoints() -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    api = (
        "api:\n  zenoh:\n    listen: [tcp/192.168.1.20:7447]\n    connect: [tcp/pi.local:7447]\n"
        "    plaintext_lan: true\n"
    )
    cfg = load_rig(_with_api(api), "luxo.yaml").api.zenoh
    assert cfg is not None
    assert cfg.listen == ("tcp/192.168.1.20:7447",)
    assert cfg.connect == ("tcp/pi.local:7447",)
    assert cfg.lan()
    assert ZenohConfig(listen=("tcp/[::1]:7447", "tcp/localhost:7000")).lan() is False


@pytest.mark.parametrize(
    ("api", "needle", "words"),
    [
        ("api:\n  zenoh:\n    lisen: [tcp/127.0.0.1:7447]\n", "lisen", "did you mean 'listen'"),
        ("api:\n  zenoh:\n    listen: [tcp/127.0.0.1]\n", "listen", "not an endpoint"),
        ("api:\n  zenoh:\n    listen: [ws/127.0.0.1:7447]\n", "listen", "protocol must be"),
        ("api:\n  zenoh:\n    listen: [tcp/127.0.0.1:70000]\n", "listen", "port must be"),
        ("api:\n  zenoh:\n    listen: tcp/127.0.0.1:7447\n", "listen", "must be a list"),
        ("api:\n  zenoh:\n    listen: []\n", "listen", "nowhere to listen"),
        ("api:\n  zenoh:\n    command_timeout: -1 s\n", "command_timeout", "must be > 0"),
        ("api:\n  zenoh:\n    max_queries: 0\n", "max_queries", "within [1, 1024]"),
        ("api:\n  zenoh: [tcp/127.0.0.1:7447]\n", "zenoh", "must be a mapping"),
    ],
)
def test_mistakes_are_refused_at_their_line(api: str, needle: str, words: str) -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    text = _with_api(api)
    with pytest.raises(ConfigError, match=re.escape(words)) as info:
        load_rig(text, "luxo.yaml")
    assert words in info.value.problem
    assert info.value.file == "luxo.yaml"
    assert info.value.line == _line_of(text, needle)


def test_without_the_extra_the_config_is_refused_with_the_install_command(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "zenoh", None)  # as where eclipse-zenoh is not installed
    text = _with_api("api:\n  zenoh: {}\n")
    with pytest.raises(ConfigError, match=re.escape(INSTALL_HINT)) as info:
        load_rig(text, "luxo.yaml")
    assert INSTALL_HINT in info.value.problem
    assert info.value.line == _line_of(text, "zenoh")


@pytest.mark.parametrize(
    ("endpoint", "ok", "loopback"),
    [
        ("tcp/127.0.0.1:7447", True, True),
        ("tcp/127.3.0.1:7447", True, True),
        ("tls/[::1]:7447", True, True),
        ("tcp/localhost:7447", True, True),
        ("quic/192.168.0.2:7447", True, False),
        ("tcp/0.0.0.0:7447", True, False),
        ("tcp/[::]:7447", True, False),
        ("tcp/pi.local:7447", True, False),
        ("tcp/127.0.0.1:0", False, True),
        ("127.0.0.1:7447", False, False),
        ("tcp/127.0.0.1:7447#iface=eth0", False, False),
    ],
)
def test_endpoints(endpoint: str, ok: bool, loopback: bool) -> None:
    assert (endpoint_problem(endpoint) is None) is ok
    assert is_loopback_endpoint(endpoint) is loopback


def test_queries_map_to_the_http_requests() -> None:
    params = "since=3;kind=transition;kind=fault"
    get = request_of("motiond/luxo", "motiond/luxo/v1/log", params, None, None, None)
    assert (get.method, get.path, get.query, get.body) == (
        "GET",
        "/v1/log",
        b"since=3&kind=transition&kind=fault",
        b"",
    )
    assert get.content_type is None
    assert get.authorization is None
    post = request_of(
        "motiond/luxo",
        "motiond/luxo/v1/event",
        "",
        b'{"label": "nod"}',
        "application/json",
        b'{"authorization": "Bearer abc"}',
    )
    assert (post.method, post.path, post.body, post.authorization) == (
        "POST",
        "/v1/event",
        b'{"label": "nod"}',
        b"Bearer abc",
    )
    assert "/v1/teach/stop" in COMMAND_PATHS
    assert "/v1/status" not in COMMAND_PATHS
    assert request_of("motiond/luxo", "motiond/luxo/v1/hold", "", b"{}", None, None).content_type
    for key, attachment in [
        ("motiond/luxo/v1/*", None),
        ("motiond/luxo/**", None),
        ("motiond/lamp/v1/status", None),
        ("motiond/luxo/v1/status", b"Bearer abc"),  # not a JSON object
    ]:
        with pytest.raises(BadQuery, match='"error"') as info:
            request_of("motiond/luxo", key, "", None, None, attachment)
        assert info.value.answer.status == 422


def test_a_taken_port_is_refused_naming_it() -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    import socket

    from motiond.daemon.zenoh_server import ZenohStartError, open_session

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        with pytest.raises(ZenohStartError, match=re.escape(endpoint)) as info:
            open_session("peer", (endpoint,))
    assert endpoint in str(info.value)
    assert "api.zenoh.listen" in str(info.value)


# --- TLS and the LAN rule (api.zenoh.tls, plaintext_lan) ---------------------------------------


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Pki:
    pytest.importorskip("trustme", reason="trustme (the test extra) makes the test certificates")
    return make_pki(tmp_path_factory.mktemp("zenoh-config") / "certs")


def _tls_rig(pki: Pki, zenoh: str) -> tuple[str, str]:
    """(config text, its file name) for a Luxo in ``pki``'s parent folder with ``api.zenoh``
    given as its lines (``zenoh``, indented four spaces)."""
    return luxo_with_api(f"api:\n  zenoh:\n{zenoh}"), str(pki.folder.parent / "luxo.yaml")


_TLS = "    tls: {ca: certs/ca.pem, cert: certs/daemon.pem, key: certs/daemon.key}\n"


def test_tls_files_are_relative_to_the_config_and_mtls_is_the_default(pki: Pki) -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    text, file = _tls_rig(pki, "    listen: [tls/127.0.0.1:7447]\n" + _TLS)
    cfg = load_rig(text, file).api.zenoh
    assert cfg is not None
    assert cfg.tls == ZenohTLS(str(pki.ca), str(pki.daemon_cert), str(pki.daemon_key), True)
    assert cfg.plaintext_lan is False
    assert cfg.start_warning() is None
    keys = session_config_json("peer", cfg.listen, cfg.connect, cfg.tls)
    assert json.loads(keys["transport/link/tls/root_ca_certificate"]) == str(pki.ca)
    assert json.loads(keys["transport/link/tls/listen_certificate"]) == str(pki.daemon_cert)
    assert json.loads(keys["transport/link/tls/connect_private_key"]) == str(pki.daemon_key)
    assert keys["transport/link/tls/enable_mtls"] == "true"
    off = _TLS.replace("}", ", mtls: false}")
    text, file = _tls_rig(pki, "    listen: [tls/192.168.1.20:7447]\n" + off)
    lan = load_rig(text, file).api.zenoh
    assert lan is not None
    assert lan.tls is not None
    assert lan.tls.mtls is False
    assert lan.lan()
    assert lan.plaintext_lan_endpoints() == ()


def test_a_plaintext_lan_endpoint_is_accepted_only_explicitly_and_then_warned(pki: Pki) -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    lines = "    listen: [tcp/127.0.0.1:7447, tcp/0.0.0.0:7448]\n    plaintext_lan: true\n"
    cfg = load_rig(*_tls_rig(pki, lines)).api.zenoh
    assert cfg is not None
    assert cfg.plaintext_lan_endpoints() == ("tcp/0.0.0.0:7448",)
    warning = cfg.start_warning()
    assert warning is not None
    assert "tcp/0.0.0.0:7448" in warning
    assert "in clear" in warning
    assert "tcp/127.0.0.1:7447" not in warning


_PLAIN = "is plain text beyond this machine"


@pytest.mark.parametrize(
    ("lines", "needle", "words"),
    [
        # the LAN rule
        ("    listen: [tcp/192.168.1.20:7447]\n", "listen", _PLAIN),
        ("    listen: [tcp/0.0.0.0:7447]\n", "listen", "use tls/0.0.0.0:7447"),
        ("    listen: [udp/192.168.1.20:7447]\n", "listen", _PLAIN),
        ("    connect: [tcp/pi.local:7447]\n", "connect", "API token and the network key"),
        (
            "    listen:\n      - tcp/127.0.0.1:7447\n      - tcp/[fe80::1]:7447\n",
            "[fe80::1]",
            "plaintext_lan: true",
        ),
        ("    listen: [tls/127.0.0.1:7447]\n", "listen", "has no tls: section"),
        ("    connect: [quic/pi.local:7447]\n", "connect", "has no tls: section"),
        ("    listen: [tcp/127.0.0.1:7447]\n" + _TLS, "tls:", "no listen or connect endpoint"),
        ("    listen: [tcp/127.0.0.1:7447]\n    plaintext_lan: true\n", "plaintext_lan", "remove"),
        # the tls: section and its files
        ("    listen: [tls/127.0.0.1:7447]\n    tls: {ca: certs/ca.pem}\n", "tls:", "'cert'"),
        ("    listen: [tls/127.0.0.1:7447]\n" + _TLS.replace("}", ", mTLS: true}"), "tls:", "mtls"),
        (
            "    listen: [tls/127.0.0.1:7447]\n" + _TLS.replace("certs/ca.pem", "certs/nope.pem"),
            "tls:",
            "does not exist",
        ),
        (
            "    listen: [tls/127.0.0.1:7447]\n"
            + _TLS.replace("certs/daemon.pem", "certs/daemon.key"),
            "tls:",
            "holds no PEM certificate",
        ),
        (
            "    listen: [tls/127.0.0.1:7447]\n"
            + _TLS.replace("certs/daemon.key", "certs/client.key"),
            "tls:",
            "is not the private key of the certificate",
        ),
        (
            "    listen: [tls/127.0.0.1:7447]\n"
            + _TLS.replace("daemon.pem", "stranger.pem").replace("daemon.key", "stranger.key"),
            "tls:",
            "is not signed by the CA",
        ),
        (
            "    listen: [tls/127.0.0.1:7447]\n" + _TLS.replace("certs/ca.pem", "certs/daemon.key"),
            "tls:",
            "holds no PEM certificate",
        ),
    ],
)
def test_tls_and_lan_mistakes_are_refused_at_their_line(
    pki: Pki, lines: str, needle: str, words: str
) -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    text, file = _tls_rig(pki, lines)
    with pytest.raises(ConfigError, match=re.escape(words)) as info:
        load_rig(text, file)
    assert info.value.file == file
    assert info.value.line == _line_of(text, needle)


def test_tls_file_problems_say_which_file(pki: Pki, tmp_path: Path) -> None:
    """The in-memory handshake's findings, each naming the file at fault."""
    encrypted = tmp_path / "encrypted.key"
    encrypted.write_text(
        "-----BEGIN ENCRYPTED PRIVATE KEY-----\nMIIB\n-----END ENCRYPTED PRIVATE KEY-----\n"
    )
    der = tmp_path / "der.pem"
    der.write_bytes(b"\x30\x82\x01\x0a\xff\xfe")
    import trustme

    ca, cert, key = str(pki.ca), str(pki.daemon_cert), str(pki.daemon_key)
    old = trustme.CA()
    old.cert_pem.write_to_path(str(tmp_path / "old-ca.pem"))
    lapsed = old.issue_cert(
        "127.0.0.1", not_after=datetime.datetime(2020, 1, 1, tzinfo=datetime.timezone.utc)
    )
    lapsed.private_key_pem.write_to_path(str(tmp_path / "lapsed.key"))
    lapsed.cert_chain_pems[0].write_to_path(str(tmp_path / "lapsed.pem"))
    expired = ZenohTLS(
        str(tmp_path / "old-ca.pem"), str(tmp_path / "lapsed.pem"), str(tmp_path / "lapsed.key")
    )
    for tls, field, words in [
        (expired, "cert", "certificate has expired"),
        (ZenohTLS(ca, cert, str(encrypted)), "key", "is encrypted"),
        (ZenohTLS(str(der), cert, key), "ca", "is not PEM text"),
        (ZenohTLS(str(tmp_path), cert, key), "ca", "is not a file"),
        (ZenohTLS(str(pki.other_ca), cert, key), "cert", "is not signed by the CA"),
    ]:
        with pytest.raises(TLSFileError, match=re.escape(words)) as info:
            check_server_tls(tls, client_role=True)
        assert info.value.field == field
    assert check_server_tls(ZenohTLS(ca, cert, key), client_role=True) == ("127.0.0.1", "localhost")


def test_a_certificate_unfit_for_a_role_or_without_names_is_refused(tmp_path: Path) -> None:
    """openssl-made certificates (the docs' recipe, varied): serverAuth only is refused when
    the daemon must also present it as a client (mTLS), and one without a subjectAltName
    always (Zenoh verifies the dialled name against it)."""
    openssl = shutil.which("openssl")
    if openssl is None:
        pytest.skip("no openssl command on this host")

    def run(*args: str) -> None:
        subprocess.run([openssl, *args], cwd=tmp_path, check=True, capture_output=True)

    ec = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes")
    run(
        "req", "-x509", *ec, "-days", "30", "-subj", "/CN=ca", "-keyout", "ca.key", "-out", "ca.pem"
    )
    run("req", *ec, "-subj", "/CN=rig", "-keyout", "rig.key", "-out", "rig.csr")
    for name, ext in [
        ("both", "subjectAltName=IP:127.0.0.1\nextendedKeyUsage=serverAuth,clientAuth\n"),
        ("server", "subjectAltName=IP:127.0.0.1\nextendedKeyUsage=serverAuth\n"),
        ("nameless", "extendedKeyUsage=serverAuth,clientAuth\n"),
    ]:
        (tmp_path / f"{name}.ext").write_text(ext)
        run(
            "x509", "-req", "-in", "rig.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-days", "30",
            "-out", f"{name}.pem", "-extfile", f"{name}.ext",
        )  # fmt: skip

    def tls(name: str) -> ZenohTLS:
        return ZenohTLS(
            str(tmp_path / "ca.pem"), str(tmp_path / f"{name}.pem"), str(tmp_path / "rig.key")
        )

    assert check_server_tls(tls("both"), client_role=True) == ("127.0.0.1",)
    assert check_server_tls(tls("server"), client_role=False) == ("127.0.0.1",)
    with pytest.raises(TLSFileError, match="clientAuth"):
        check_server_tls(tls("server"), client_role=True)
    with pytest.raises(TLSFileError, match="has no subjectAltName"):
        check_server_tls(tls("nameless"), client_role=False)


def test_security_problem_names_the_first_breach() -> None:
    lan, loop = "tcp/192.168.1.20:7447", "tcp/127.0.0.1:7447"
    assert security_problem((loop,), (), False, False) is None
    assert security_problem(("tls/192.168.1.20:7447",), (), True, False) is None
    assert security_problem((loop, lan), (), False, True) is None
    breach = security_problem((loop, lan), (), False, False)
    assert breach is not None
    assert breach[:2] == ("listen", 1)
    breach = security_problem((loop,), ("tls/pi.local:7447", lan), True, False)
    assert breach is not None
    assert breach[:2] == ("connect", 1)
