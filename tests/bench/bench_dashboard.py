"""What the browser dashboard costs the control loop, and what the page draws (issue 16,
"Benchmark").

One real ``motiond --config luxo --sim --dashboard`` (200 Hz, SCHED_FIFO where permitted), two
runs of ``--seconds`` each on it, one after the other:

- ``telemetry_client``: one Python client reading the telemetry stream at 50 Hz (what a
  script or ``motionctl watch`` costs) — the reference;
- ``three_dashboards``: three dashboards open in headless Chromium (Debian's, as the browser
  tests drive it), each its own browser context and session, each with the telemetry stream the
  page opens itself.

For each run: the loop's release jitter p50/p99/max [ms] (the loop's own statistics, read on
the Unix socket every few seconds: the median of the windows' p50s, the largest p99 and max)
and the deadline misses during the run; for the dashboards also each page's frames drawn per
second (``window.motiondDashboard.framesDrawn`` over the run: 3-D frames, software WebGL here),
telemetry messages per second shown (``telemetryFrames``) and the time to first paint
(``firstPaintMs``: from navigation to the rig first drawn) [ms]. Luxo plays its ``nod`` clip in
a loop throughout, so the pages have motion to draw.

Run ``python tests/bench/bench_dashboard.py [--seconds 60]``; prints JSON. Needs
/usr/bin/chromium (``apt-get install chromium``) and the test extra (playwright). The browser
shares the host's cores with the daemon: on a 2-core machine the figures measure that sharing
too — compare the two runs, not absolute numbers across hosts.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from playwright.sync_api import sync_playwright

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from motiond.daemon.client import Client
from tests.browser.support import (
    CHROMIUM,
    CHROMIUM_ARGS,
    DashboardDaemon,
    chromium_missing,
    dashboard_daemon,
)

DASHBOARDS = 3
CLIENT_RATE_HZ = 50.0
CLIP = "nod"  # played in a loop during both runs
SAMPLE_EVERY = 5.0  # [s] between two reads of the loop's timing window (4096 ticks ≈ 20 s)


def loop_timing(dashboard: DashboardDaemon) -> dict[str, Any]:
    """The loop's timing statistics now (``GET /v1/status``'s ``timing``)."""
    with Client(dashboard.daemon.socket, timeout=10.0) as c:
        timing: dict[str, Any] = c.status().model_dump(mode="json")["timing"]
        return timing


def measure_loop(dashboard: DashboardDaemon, seconds: float) -> dict[str, Any]:
    """Jitter and misses over ``seconds`` of whatever runs meanwhile."""
    first = loop_timing(dashboard)
    samples = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(min(SAMPLE_EVERY, max(0.0, end - time.monotonic())))
        samples.append(loop_timing(dashboard))
    last = samples[-1]
    return {
        "seconds": seconds,
        "ticks": last["ticks"] - first["ticks"],
        "deadline_misses": last["deadline_misses"] - first["deadline_misses"],
        "jitter_p50_ms": statistics.median(s["jitter_ms"]["p50"] for s in samples),
        "jitter_p99_ms": max(s["jitter_ms"]["p99"] for s in samples),
        "jitter_max_ms": max(s["jitter_ms"]["max"] for s in samples),
        "achieved_rate_hz": statistics.median(s["achieved_rate_hz"] for s in samples),
    }


def with_telemetry_client(dashboard: DashboardDaemon, seconds: float) -> dict[str, Any]:
    """One Python client on the telemetry stream at 50 Hz while the loop is measured."""
    received = [0]
    stop = threading.Event()

    def read() -> None:
        with (
            Client(dashboard.daemon.socket, timeout=10.0) as c,
            c.telemetry(rate=CLIENT_RATE_HZ) as stream,
        ):
            while not stop.is_set():
                stream.receive(timeout=5.0)
                received[0] += 1

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    started = time.monotonic()
    result = measure_loop(dashboard, seconds)
    stop.set()
    reader.join(10)
    result["client_messages_per_s"] = received[0] / (time.monotonic() - started)
    return result


def with_dashboards(dashboard: DashboardDaemon, seconds: float) -> dict[str, Any]:
    """``DASHBOARDS`` pages open (each its own context) while the loop is measured."""
    stats_js = "() => ({...window.motiondDashboard})"
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM, args=list(CHROMIUM_ARGS), headless=True
        )
        try:
            pages = []
            for _ in range(DASHBOARDS):
                context = browser.new_context(viewport={"width": 1280, "height": 900})
                page = context.new_page()
                page.goto(dashboard.url, wait_until="load", timeout=120_000)
                pages.append(page)
            for page in pages:
                page.wait_for_function(
                    "() => window.motiondDashboard && window.motiondDashboard.firstPaintMs "
                    "!== null",
                    timeout=120_000,
                    polling=250,
                )
            first = [page.evaluate(stats_js) for page in pages]
            started = time.monotonic()
            result = measure_loop(dashboard, seconds)
            last = [page.evaluate(stats_js) for page in pages]
            elapsed = time.monotonic() - started
        finally:
            browser.close()
    result["pages"] = [
        {
            "frames_drawn_per_s": (b["framesDrawn"] - a["framesDrawn"]) / elapsed,
            "telemetry_per_s": (b["telemetryFrames"] - a["telemetryFrames"]) / elapsed,
            "first_paint_ms": b["firstPaintMs"],
        }
        for a, b in zip(first, last, strict=True)
    ]
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of each run [s]")
    args = parser.parse_args()
    missing = chromium_missing()
    if missing is not None:
        raise SystemExit(missing)
    with (
        tempfile.TemporaryDirectory(prefix="bench-dashboard-") as tmp,
        dashboard_daemon(Path(tmp)) as dashboard,
    ):
        # The lamp moves throughout (the page draws the 3-D view only when a joint moved).
        with Client(dashboard.daemon.socket, timeout=10.0) as c:
            c.play(CLIP, loop=True)
        client = with_telemetry_client(dashboard, args.seconds)
        pages = with_dashboards(dashboard, args.seconds)
        with Client(dashboard.daemon.socket, timeout=10.0) as c:
            c.hold()
    print(
        json.dumps(
            {
                "rig": f"luxo --sim --dashboard, 200 Hz, clip {CLIP!r} looping",
                "telemetry_client": client,
                "three_dashboards": pages,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
