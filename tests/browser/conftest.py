"""Fixtures of the browser tests: one Chromium per module, one ``motiond --config luxo --sim
--dashboard`` per module (start-up costs seconds of real time; each test leaves the rig healthy
or says what it changed), a fresh browser context (no cookie, no cache) per test.

Without ``/usr/bin/chromium`` the tests skip with the command that installs it — except in CI
(``$CI`` set: .ci/run installs it), where a missing browser is a failure, never a silent skip.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, field

import pytest
from playwright.sync_api import Browser, BrowserContext, Page, Request, sync_playwright

from tests.browser.support import (
    CHROMIUM,
    CHROMIUM_ARGS,
    DashboardDaemon,
    chromium_missing,
    dashboard_daemon,
)

PAGE_TIMEOUT = 60_000  # [ms] for the page and its first telemetry, on a loaded 2-core host
POLL_MS = 100  # [ms] between two checks of a page condition: playwright's default checks on
# animation frames, which a busy host's software-WebGL page may produce a few times a minute


@pytest.fixture(scope="module")
def chromium() -> Iterator[Browser]:
    """Debian's Chromium, headless, on a fresh temporary profile (playwright's launch).

    Per module, not per session: playwright's sync API runs an asyncio event loop in the main
    thread for as long as it is open, and every later test calling ``asyncio.run`` would fail
    ("cannot be called from a running event loop")."""
    missing = chromium_missing()
    if missing is not None:
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the browser tests: {missing}")
        pytest.skip(missing)
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM, args=list(CHROMIUM_ARGS), headless=True
        )
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture(scope="module")
def dashboard(
    chromium: Browser, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[DashboardDaemon]:
    """``motiond --config luxo --sim --dashboard``, ready, with the URL it printed."""
    with dashboard_daemon(tmp_path_factory.mktemp("dashboard")) as d:
        yield d


@dataclass
class Tab:
    """A page in a context of its own, with every request it (or a worker) sent."""

    context: BrowserContext
    page: Page
    requests: list[str] = field(default_factory=list)
    console: list[str] = field(default_factory=list)

    def open(self, dashboard: DashboardDaemon) -> None:
        """Open the printed URL and wait until the page drew a telemetry frame."""
        self.page.goto(dashboard.url, wait_until="load", timeout=PAGE_TIMEOUT)
        self.page.wait_for_function(
            "() => window.motiondDashboard && window.motiondDashboard.framesDrawn > 0",
            timeout=PAGE_TIMEOUT,
            polling=POLL_MS,
        )


@pytest.fixture
def tab(chromium: Browser) -> Iterator[Tab]:
    """A fresh context (no cookies) and page, requests and console messages recorded."""
    context = chromium.new_context(viewport={"width": 1280, "height": 900})
    context.set_default_timeout(PAGE_TIMEOUT)
    page = context.new_page()
    t = Tab(context, page)

    def on_request(request: Request) -> None:
        t.requests.append(request.url)

    context.on("request", on_request)
    page.on("console", lambda message: t.console.append(f"{message.type}: {message.text}"))
    try:
        yield t
    finally:
        context.close()
