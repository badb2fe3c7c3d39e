"""Zenoh's TLS transport: the daemon's and the client's certificates, checked before Zenoh sees
them, and the Zenoh configuration keys they become.

The daemon (``api.zenoh.tls``: :class:`ZenohTLS`) listens on ``tls/`` (or ``quic/``) endpoints
with its certificate and key, trusts one CA, and with ``mtls`` (the default) accepts only a peer
that presents a certificate that CA signed. A client (:class:`ClientTLS`) trusts the CA that
signed the daemon's certificate and, for mTLS, presents its own. Both map onto Zenoh 1.x's
``transport/link/tls`` keys (:func:`tls_session_json`), checked against eclipse-zenoh 1.10.2 by
opening sessions (tests/daemon/test_zenoh_tls.py):

- ``root_ca_certificate``: the CA file; without it Zenoh would trust the public web's roots;
- ``listen_certificate`` / ``listen_private_key``: what the daemon's listener presents;
- ``connect_certificate`` / ``connect_private_key``: what a session presents when *it* connects
  (the daemon to a peer, a client to the daemon) — sent only when ``enable_mtls`` is true;
- ``enable_mtls``: the listener requires a client certificate signed by the CA, and a connecting
  session presents its own; one flag for both roles;
- ``verify_name_on_connect`` (left at Zenoh's default, true): a connecting session checks that
  the certificate it is shown names the host it dialled (its subjectAltName).

Zenoh reports a bad certificate only as "Unable to connect" (client) or a refused listener
(daemon), so :func:`check_server_tls` finds the usual mistakes first with the standard
library's ``ssl``: a file missing, unreadable or not PEM, an encrypted key, a key that is not
the certificate's, a certificate the CA did not sign (or expired, or not for TLS servers /
clients), and one without a subjectAltName — a TLS handshake between two in-memory ends.
"""

from __future__ import annotations

import json
import re
import ssl
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "NO_SUCH_FILE",
    "SECURE_PROTOCOLS",
    "ClientTLS",
    "TLSFileError",
    "ZenohTLS",
    "check_client_tls",
    "check_server_tls",
    "tls_session_json",
]

SECURE_PROTOCOLS = ("tls", "quic")
"""Endpoint protocols whose links are TLS (QUIC carries TLS 1.3 and takes the same keys)."""

_CERTIFICATE = re.compile(r"-----BEGIN CERTIFICATE-----")
_PRIVATE_KEY = re.compile(r"-----BEGIN (?:RSA |EC )?PRIVATE KEY-----")
_ENCRYPTED = re.compile(r"-----BEGIN ENCRYPTED PRIVATE KEY-----|Proc-Type: 4,ENCRYPTED")
_HANDSHAKE_ROUNDS = 8

NO_SUCH_FILE = "does not exist"
"""The problem of a TLS file that is not there."""


class TLSFileError(ValueError):
    """A TLS file (or the pair it forms with the others) will not do.

    Attributes:
        field: which setting: ``ca``, ``cert`` or ``key``.
        path: the file.
        problem: what is wrong and what to do.
    """

    def __init__(self, field: str, path: str, problem: str) -> None:
        self.field = field
        self.path = path
        self.problem = problem
        super().__init__(f"{field} {path} {problem}")


@dataclass(frozen=True)
class ZenohTLS:
    """The daemon's TLS settings (``api.zenoh.tls``).

    Attributes:
        ca: the CA certificate file (PEM) that signed the daemon's and its peers' certificates.
        cert: the daemon's certificate (PEM; its subjectAltName names the hosts peers dial).
        key: the certificate's private key (PEM, unencrypted; keep it mode 600).
        mtls: whether a peer must present a certificate ``ca`` signed (and whether the daemon
            presents its own when it connects to a peer).
    """

    ca: str
    cert: str
    key: str
    mtls: bool = True


@dataclass(frozen=True)
class ClientTLS:
    """A client's TLS settings (``Client.over_zenoh(..., tls=ClientTLS(ca, cert, key))``).

    Attributes:
        ca: the CA certificate file (PEM) that signed the daemon's certificate.
        cert: the client's certificate (PEM), which a daemon with ``mtls`` requires; None: none.
        key: its private key (PEM, unencrypted); given exactly when ``cert`` is.
    """

    ca: str
    cert: str | None = None
    key: str | None = None

    def __post_init__(self) -> None:
        if (self.cert is None) != (self.key is None):
            raise ValueError(
                "ClientTLS: give both cert and key (the client certificate mTLS asks for) or "
                f"neither (got cert={self.cert!r}, key={self.key!r})"
            )


def tls_session_json(tls: ZenohTLS | ClientTLS) -> dict[str, str]:
    """Zenoh configuration keys (``transport/link/tls/...``) and their JSON5 values for ``tls``.

    The daemon (:class:`ZenohTLS`) presents its certificate both as a listener and when it
    connects to a peer; a client presents one only when it has one (then ``enable_mtls``).
    """
    base = "transport/link/tls/"
    out = {base + "root_ca_certificate": json.dumps(tls.ca)}
    if isinstance(tls, ZenohTLS):
        out[base + "listen_certificate"] = json.dumps(tls.cert)
        out[base + "listen_private_key"] = json.dumps(tls.key)
        out[base + "connect_certificate"] = json.dumps(tls.cert)
        out[base + "connect_private_key"] = json.dumps(tls.key)
        out[base + "enable_mtls"] = json.dumps(tls.mtls)
    elif tls.cert is not None and tls.key is not None:
        out[base + "connect_certificate"] = json.dumps(tls.cert)
        out[base + "connect_private_key"] = json.dumps(tls.key)
        out[base + "enable_mtls"] = "true"
    return out


def _read(field: str, path: str) -> str:
    """The text of ``path``; TLSFileError when it is missing, unreadable or not text."""
    p = Path(path)
    if not p.exists():
        raise TLSFileError(field, path, NO_SUCH_FILE)
    if not p.is_file():
        raise TLSFileError(field, path, "is not a file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise TLSFileError(
            field, path, f"cannot be read ({exc.strerror}); check its mode"
        ) from None
    try:
        return data.decode("ascii")
    except UnicodeDecodeError:
        raise TLSFileError(
            field,
            path,
            "is not PEM text (DER? convert it: openssl x509 -inform der -in F -out F.pem)",
        ) from None


def _certificate_text(field: str, path: str) -> None:
    if not _CERTIFICATE.search(_read(field, path)):
        raise TLSFileError(field, path, "holds no PEM certificate (-----BEGIN CERTIFICATE-----)")


def _key_text(path: str) -> None:
    text = _read("key", path)
    if _ENCRYPTED.search(text):
        raise TLSFileError(
            "key",
            path,
            "is encrypted and Zenoh cannot ask for its passphrase; store it decrypted "
            "(openssl pkey -in KEY -out KEY.plain) with mode 600",
        )
    if not _PRIVATE_KEY.search(text):
        raise TLSFileError("key", path, "holds no PEM private key (-----BEGIN PRIVATE KEY-----)")


def _server_context(tls: ZenohTLS) -> ssl.SSLContext:
    """A server context presenting ``tls.cert`` (TLSFileError: the pair does not load)."""
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    try:
        context.load_cert_chain(tls.cert, tls.key)
    except ssl.SSLError as exc:
        if "KEY_VALUES_MISMATCH" in str(exc) or "key values mismatch" in str(exc):
            raise TLSFileError(
                "key", tls.key, f"is not the private key of the certificate {tls.cert}"
            ) from None
        raise TLSFileError(
            "cert", tls.cert, f"does not load with its key {tls.key}: {exc}"
        ) from None
    return context


def _client_context(tls: ZenohTLS, present: bool) -> ssl.SSLContext:
    """A client context trusting ``tls.ca`` (and presenting ``tls.cert`` when ``present``)."""
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    context.check_hostname = False  # the names are the peers' business (verify_name_on_connect)
    try:
        context.load_verify_locations(cafile=tls.ca)
    except ssl.SSLError as exc:
        raise TLSFileError("ca", tls.ca, f"is not a CA certificate that loads: {exc}") from None
    if present:
        context.load_cert_chain(tls.cert, tls.key)
    return context


class _EndFailed(Exception):
    """One end of the in-memory handshake failed: ``end`` (``server``/``client``), ``error``."""

    def __init__(self, end: str, error: ssl.SSLError) -> None:
        super().__init__(end, error)
        self.end = end
        self.error = error


def _handshake(server: ssl.SSLObject, client: ssl.SSLObject, pipes: list[ssl.MemoryBIO]) -> None:
    """Run both ends' handshake over memory until each is done.

    Raises:
        _EndFailed: an end refused the other (the server end verifies the client's certificate,
            the client end the server's).
    """
    s_in, s_out, c_in, c_out = pipes
    done = {"server": False, "client": False}
    ends = (("client", client, c_out, s_in), ("server", server, s_out, c_in))
    for _ in range(_HANDSHAKE_ROUNDS):
        for name, end, out, peer in ends:
            if not done[name]:
                try:
                    end.do_handshake()
                    done[name] = True
                except ssl.SSLWantReadError:
                    pass
                except ssl.SSLError as exc:
                    raise _EndFailed(name, exc) from None
            data = out.read()
            if data:
                peer.write(data)
        if all(done.values()):
            return
    raise _EndFailed("client", ssl.SSLError("the in-memory handshake did not finish"))


def _verify_problem(exc: ssl.SSLError, role: str, tls: ZenohTLS) -> str:
    """What a failed verification of ``tls.cert`` in ``role`` means, in words."""
    reason = getattr(exc, "verify_message", "") or str(exc)
    if "issuer" in reason or "self-signed" in reason or "self signed" in reason:
        return f"is not signed by the CA {tls.ca} ({reason}); peers that trust that CA refuse it"
    if "purpose" in reason:
        return (
            f"cannot serve as a TLS {role} certificate ({reason}): its extendedKeyUsage needs "
            f"{'serverAuth' if role == 'server' else 'clientAuth'} (docs/zenoh.md shows how)"
        )
    return f"is refused as a TLS {role} certificate by a peer that trusts {tls.ca}: {reason}"


def check_server_tls(tls: ZenohTLS, client_role: bool) -> tuple[str, ...]:
    """Check the daemon's TLS files as Zenoh will use them; the certificate's subjectAltNames.

    A handshake between two in-memory ends (the standard library's OpenSSL) shows that the
    certificate and key belong together, that ``tls.ca`` signed the certificate, that it is
    valid now and fit for a TLS server — and, when ``client_role`` (mTLS, or the daemon
    connects to peers), for a TLS client too.

    Raises:
        TLSFileError: the first problem, naming the file and what to do.
    """
    _certificate_text("ca", tls.ca)
    _certificate_text("cert", tls.cert)
    _key_text(tls.key)
    server_context = _server_context(tls)
    client_context = _client_context(tls, present=client_role)
    if client_role:
        server_context.verify_mode = ssl.CERT_REQUIRED
        server_context.load_verify_locations(cafile=tls.ca)
    pipes = [ssl.MemoryBIO() for _ in range(4)]
    server = server_context.wrap_bio(pipes[0], pipes[1], server_side=True)
    client = client_context.wrap_bio(pipes[2], pipes[3], server_side=False)
    try:
        _handshake(server, client, pipes)
    except _EndFailed as failed:
        # The client end verifies the certificate as a server's; the server end, as a client's.
        role = "server" if failed.end == "client" else "client"
        if isinstance(failed.error, ssl.SSLCertVerificationError):
            problem = _verify_problem(failed.error, role, tls)
        else:
            problem = f"no TLS handshake with it as a {role} succeeds: {failed.error}"
        raise TLSFileError("cert", tls.cert, problem) from None
    peer = client.getpeercert() or {}
    names = tuple(str(entry[1]) for entry in peer.get("subjectAltName", ()) if len(entry) == 2)
    if not names:
        raise TLSFileError(
            "cert",
            tls.cert,
            "has no subjectAltName: Zenoh checks the host a peer dials against it "
            "(verify_name_on_connect); issue it with subjectAltName=IP:…,DNS:… "
            "(docs/zenoh.md)",
        )
    return names


def check_client_tls(tls: ClientTLS) -> None:
    """Check a client's TLS files: present, PEM, the key the certificate's.

    Raises:
        TLSFileError: the first problem, naming the file.
    """
    _certificate_text("ca", tls.ca)
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    try:
        context.load_verify_locations(cafile=tls.ca)
    except ssl.SSLError as exc:
        raise TLSFileError("ca", tls.ca, f"is not a CA certificate that loads: {exc}") from None
    if tls.cert is not None and tls.key is not None:
        _certificate_text("cert", tls.cert)
        _key_text(tls.key)
        _server_context(ZenohTLS(tls.ca, tls.cert, tls.key))
