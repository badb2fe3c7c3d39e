"""A real ``motiond --sim`` on Luxo with ``api.zenoh`` on 127.0.0.1 (a free port, scouting off)
and its Unix socket, for tests/daemon/test_zenoh.py and tests/bench/bench_zenoh.py.

:func:`zenoh_daemon` returns once the daemon told our ``$NOTIFY_SOCKET`` READY=1 (as it tells
systemd), and stops it with SIGTERM (park, torque off) on leaving.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from motiond.daemon.client import Client

__all__ = [
    "ANSWER",
    "LUXO",
    "TOKEN",
    "Daemon",
    "DaemonFailed",
    "luxo_with_api",
    "raw_session",
    "zenoh_daemon",
]

TOKEN = "zenoh-test-token-0123456789"
"""The daemon's API token ($MOTIOND_TOKEN)."""
READY_TIMEOUT = 90.0
"""Longest wait for the daemon's READY=1 [s] (a loaded CI host starts it slowly)."""
ANSWER = 15.0
"""Longest wait for anything the daemon is to answer or publish [s]."""

LUXO = (Path(__file__).parents[2] / "configs" / "luxo.yaml").read_text()


def luxo_with_api(api: str) -> str:
    """Luxo's config with its ``api:`` section replaced by ``api`` (YAML lines)."""
    text, n = re.subn(r"^api:\n(?:[ #].*\n)*", api, LUXO, flags=re.M)
    if n != 1:
        raise AssertionError("configs/luxo.yaml has no api: section to replace")
    return text


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class Daemon:
    """The running daemon.

    Attributes:
        proc: its process.
        socket: its Unix socket.
        endpoint: its Zenoh endpoint, ``tcp/127.0.0.1:<port>``.
        output: its stdout and stderr lines so far.
    """

    proc: subprocess.Popen[str]
    socket: Path
    endpoint: str
    output: list[str]

    def unix(self) -> Client:
        """A client over the Unix socket."""
        return Client(self.socket, timeout=ANSWER)

    def zenoh(self, token: str | None = TOKEN) -> Client:
        """A client over Zenoh (``token`` None: ``$MOTIOND_TOKEN``, if set)."""
        return Client.over_zenoh("luxo", self.endpoint, token=token, timeout=ANSWER)


class DaemonFailed(RuntimeError):
    """The daemon did not come up (its output says why)."""


@contextlib.contextmanager
def zenoh_daemon(listen: str = "tcp/127.0.0.1:{port}", zenoh: str = "") -> Iterator[Daemon]:
    """``motiond --config <luxo with api.zenoh> --sim``, ready; stopped on leaving.

    Args:
        listen: the endpoint, ``{port}`` a free port (``tls/127.0.0.1:{port}``).
        zenoh: more lines of ``api.zenoh`` (indented four spaces: ``    tls: {...}\\n``).
    """
    tmp = Path(tempfile.mkdtemp(prefix="mdz", dir="/tmp"))
    port = _free_port()
    sock = tmp / "luxo.sock"
    config = tmp / "luxo.yaml"
    endpoint = listen.format(port=port)
    api = f"api:\n  socket: {sock}\n  zenoh:\n    listen: [{endpoint}]\n{zenoh}"
    config.write_text(luxo_with_api(api))
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp / "notify"))
    notify.settimeout(0.5)
    env = {
        **os.environ,
        "MOTIOND_TOKEN": TOKEN,
        "NOTIFY_SOCKET": str(tmp / "notify"),
        "PYTHONUNBUFFERED": "1",
    }
    command = [sys.executable, "-m", "motiond.daemon.cli", "--config", str(config), "--sim"]
    proc = subprocess.Popen(
        [*command, "--status-every", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    output: list[str] = []

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            output.append(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + READY_TIMEOUT
        try:
            while True:
                try:
                    if "READY=1" in notify.recv(4096).decode().split("\n"):
                        break
                except TimeoutError:
                    if proc.poll() is None and time.monotonic() < deadline:
                        continue
                    raise DaemonFailed(
                        f"motiond did not send READY=1 ({proc.poll()}):\n{''.join(output)}"
                    ) from None
        finally:
            notify.close()
        yield Daemon(proc, sock, endpoint, output)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        reader.join(5)
        if proc.stdout is not None:
            proc.stdout.close()
        shutil.rmtree(tmp, ignore_errors=True)


def raw_session(endpoint: str) -> Any:
    """A plain Zenoh client session to ``endpoint`` (no motiond code), scouting off."""
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(config)
