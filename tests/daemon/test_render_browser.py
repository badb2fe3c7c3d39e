"""``motiond render``'s HTML page in a real headless browser (Debian's Chromium, as the dashboard's
browser tests use it), opened from a ``file://`` URL with every host unresolvable and a proxy that
refuses: it still draws the rig in 3-D and the joint plots — it needs nothing from a network.
Skips without /usr/bin/chromium (CI installs it: .ci/run)."""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from motiond.daemon import cli

CHROMIUM = Path("/usr/bin/chromium")

pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium")


def screenshot(page: Path, out: Path, size: tuple[int, int]) -> None:
    """A screenshot of ``page`` after 4 s of the page's (virtual) time, offline."""
    with tempfile.TemporaryDirectory(prefix="mtd-chromium-") as profile:
        subprocess.run(
            [
                str(CHROMIUM),
                "--headless=new",
                "--no-sandbox",
                "--no-first-run",
                f"--user-data-dir={profile}",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--host-resolver-rules=MAP * ~NOTFOUND",  # no name resolves
                "--proxy-server=127.0.0.1:9",  # and nothing goes out another way
                f"--window-size={size[0]},{size[1]}",
                "--virtual-time-budget=4000",
                f"--screenshot={out}",
                page.as_uri(),
            ],
            check=True,
            capture_output=True,
            timeout=180,
            env={**os.environ, "HOME": profile},
        )


def test_the_page_draws_the_rig_offline(tmp_path: Path) -> None:
    page = tmp_path / "jump.html"
    assert cli.main(["render", "luxo", "jump", "-o", str(page)]) == 0
    shot = tmp_path / "shot.png"
    screenshot(page, shot, (1200, 800))
    rgb = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    left, right = slice(0, 600), slice(600, 1200)  # the 3-D view, the plots (wide layout)
    # the 3-D view: the shade (the red tool) and the blue links are drawn
    red = (r > 150) & (g < 80) & (b < 80)
    blue = (b > 90) & (r < 60) & (g < 110) & (b - r > 50)
    assert red[:, left].sum() > 30
    assert blue[:, left].sum() > 200
    assert red[:, right].sum() == 0  # nothing red in the plots: the red is the rig's
    # the plots: coloured lines on white (uPlot drew the joints' positions)
    plot = rgb[100:400, right]
    coloured = (np.ptp(plot, axis=2) > 60).sum()
    assert coloured > 300
