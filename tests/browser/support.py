"""What the browser tests run: the real ``motiond --config luxo --sim --dashboard`` process,
Debian's Chromium driven by playwright, a second web server standing for a page of another
origin, and pixel statistics of screenshots. No tests here.

The daemon is started as a user starts it (tests/journey/support.py's :class:`Daemon`: stdout
to a pipe, ``READY=1`` on our ``$NOTIFY_SOCKET``) and the dashboard's URL is read from what it
printed, the line a user copies. The one change to the bundled config is the API socket, in the
test's own folder (two runs on one machine must not share it).
"""

from __future__ import annotations

import http.server
import io
import os
import re
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray
from PIL import Image

from motiond.daemon.rigs import bundled_configs
from tests.journey.support import READY_TIMEOUT, Daemon

__all__ = [
    "CHROMIUM",
    "CHROMIUM_ARGS",
    "DashboardDaemon",
    "OtherOrigin",
    "chromium_missing",
    "dashboard_daemon",
    "difference",
    "pixels",
    "variance",
]

CHROMIUM = "/usr/bin/chromium"
"""Debian's Chromium (``apt-get install chromium``); playwright's own browser builds are never
downloaded."""

CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",  # as root in CI: Chromium refuses its sandbox there
    "--disable-gpu",  # WebGL still renders, in software (SwiftShader)
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",  # nothing of Google's: every request is the page's
    "--disable-component-update",
    "--disable-sync",
)

_URL = re.compile(r"^Dashboard: (?P<url>http://\S+)$")


def chromium_missing() -> str | None:
    """Why the browser tests cannot run here (None: they can)."""
    if not os.access(CHROMIUM, os.X_OK):
        return (
            f"{CHROMIUM} is missing: install it with "
            "'sudo apt-get install -y --no-install-recommends chromium' (.ci/run does)"
        )
    return None


def luxo_config(tmp: Path) -> Path:
    """The bundled luxo config with its API socket in ``tmp``; returns the written file."""
    data = yaml.safe_load(bundled_configs()["luxo"].read_text(encoding="utf-8"))
    data["api"] = {"socket": str(tmp / "api.sock")}
    path = tmp / "luxo.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@dataclass
class DashboardDaemon:
    """``motiond --config luxo --sim --dashboard``, ready, and the URL it printed."""

    daemon: Daemon
    url: str
    """``http://127.0.0.1:PORT/dashboard/?token=…`` as printed."""

    @property
    def origin(self) -> str:
        """``http://127.0.0.1:PORT``."""
        m = re.match(r"^(http://[^/]+)", self.url)
        assert m is not None, self.url
        return m.group(1)

    @property
    def page_url(self) -> str:
        """The dashboard's address without the token (what a page of another origin knows)."""
        return self.url.split("?", 1)[0]


@contextmanager
def dashboard_daemon(
    tmp: Path, extra: tuple[str, ...] = (), config: Path | None = None
) -> Iterator[DashboardDaemon]:
    """Start the daemon (on ``config``, default the bundled luxo with its socket in ``tmp``),
    wait for ``READY=1`` and its ``Dashboard:`` line; stop it after."""
    config = luxo_config(tmp) if config is None else config
    daemon = Daemon(config, tmp, extra=("--sim", "--dashboard", *extra))
    try:
        daemon.wait_ready(READY_TIMEOUT)
        line = daemon.output[daemon.wait_printed("Dashboard: ", READY_TIMEOUT)]
        m = _URL.match(line)
        assert m is not None, f"not the documented line: {line!r}"
        yield DashboardDaemon(daemon, m["url"])
    finally:
        daemon.close()


class OtherOrigin:
    """A web server on 127.0.0.1 at another port: a page of another origin on this machine
    (same site as the daemon, so the browser sends it the daemon's cookie: the worst case).

    Args:
        html: the page served at ``/``.
    """

    def __init__(self, html: str) -> None:
        body = html.encode()

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "text/html; charset=utf-8")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, format: str, *args: object) -> None:
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/"
        self._thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self) -> OtherOrigin:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.shutdown()
        self.server.server_close()
        self._thread.join(10)


def pixels(png: bytes) -> NDArray[np.float64]:
    """A screenshot's RGB pixels, height × width × 3, in [0, 255] (decoded by Pillow)."""
    with Image.open(io.BytesIO(png)) as image:
        return np.asarray(image.convert("RGB"), dtype=np.float64)


def variance(png: bytes) -> float:
    """The variance of a screenshot's grey levels [(0–255)²]: 0 for a blank canvas."""
    return float(pixels(png).mean(axis=2).var())


def difference(a: bytes, b: bytes, threshold: float = 24.0) -> float:
    """The fraction of pixels of two same-size screenshots whose colour differs by more than
    ``threshold`` (largest channel difference, 0–255): anti-aliasing noise stays below."""
    pa, pb = pixels(a), pixels(b)
    assert pa.shape == pb.shape, (pa.shape, pb.shape)
    return float((np.abs(pa - pb).max(axis=2) > threshold).mean())
