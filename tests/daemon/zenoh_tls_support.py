"""Certificates for the Zenoh TLS tests, made in a folder by ``trustme`` (a test CA library):
the rigs' CA, the daemon's certificate (for 127.0.0.1 and localhost), a client's, a stranger's
from another CA, and one of the rigs' CA for another host.

trustme's leaf certificates carry both serverAuth and clientAuth and a subjectAltName, as the
openssl recipe in docs/zenoh.md makes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["Pki", "make_pki"]


@dataclass(frozen=True)
class Pki:
    """The files (PEM) of one test PKI.

    Attributes:
        folder: where they are.
        ca: the rigs' CA certificate.
        daemon_cert, daemon_key: the daemon's (subjectAltName 127.0.0.1, localhost).
        client_cert, client_key: a client's, signed by ``ca``.
        other_ca: another CA's certificate.
        stranger_cert, stranger_key: a certificate ``other_ca`` signed (for 127.0.0.1).
        misnamed_cert, misnamed_key: one ``ca`` signed for another host (``pi.local`` only).
    """

    folder: Path
    ca: Path
    daemon_cert: Path
    daemon_key: Path
    client_cert: Path
    client_key: Path
    other_ca: Path
    stranger_cert: Path
    stranger_key: Path
    misnamed_cert: Path
    misnamed_key: Path


def make_pki(folder: Path) -> Pki:
    """Write a fresh PKI into ``folder``."""
    import trustme

    folder.mkdir(parents=True, exist_ok=True)
    ca, other = trustme.CA(), trustme.CA()
    ca.cert_pem.write_to_path(str(folder / "ca.pem"))
    other.cert_pem.write_to_path(str(folder / "other-ca.pem"))
    for name, issuer, hosts in [
        ("daemon", ca, ("127.0.0.1", "localhost")),
        ("client", ca, ("motionctl.local",)),
        ("stranger", other, ("127.0.0.1", "localhost")),
        ("misnamed", ca, ("pi.local",)),
    ]:
        leaf = issuer.issue_cert(*hosts)
        leaf.private_key_pem.write_to_path(str(folder / f"{name}.key"))
        leaf.cert_chain_pems[0].write_to_path(str(folder / f"{name}.pem"))
        (folder / f"{name}.key").chmod(0o600)
    return Pki(
        folder,
        folder / "ca.pem",
        folder / "daemon.pem",
        folder / "daemon.key",
        folder / "client.pem",
        folder / "client.key",
        folder / "other-ca.pem",
        folder / "stranger.pem",
        folder / "stranger.key",
        folder / "misnamed.pem",
        folder / "misnamed.key",
    )
