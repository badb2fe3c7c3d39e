"""The dashboard in a real browser (issue 16, "Tests"): headless Chromium against the real
``motiond --config luxo --sim --dashboard``, opened at the URL the daemon printed.

Oracles independent of the page: the daemon's own API on its Unix socket (status, event log),
the requests the browser sent (playwright's record), and the pixels of screenshots (Pillow).
The page is driven only through the DOM contract of docs/dashboard.md.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import pytest
from playwright.sync_api import Page, Response

from motiond.daemon.client import Client
from tests.browser.conftest import PAGE_TIMEOUT, POLL_MS, Tab
from tests.browser.support import DashboardDaemon, OtherOrigin, difference, pixels, variance

pytestmark = [pytest.mark.browser, pytest.mark.flaky(reruns=1)]

T = TypeVar("T")
WAIT = 30.0  # [s] for the rig or the page to show something, on a loaded 2-core host


def wait_for(what: str, probe: Callable[[], T | bool | None], timeout: float = WAIT) -> T:
    """Poll ``probe`` (every 50 ms) until it returns a true value; that value."""
    end = time.monotonic() + timeout
    last: object = None
    while True:
        last = probe()
        if last:
            return last  # type: ignore[return-value]
        if time.monotonic() > end:
            raise AssertionError(f"{what}: not within {timeout:g} s (last: {last!r})")
        time.sleep(0.05)


def status(dashboard: DashboardDaemon) -> dict[str, Any]:
    """``GET /v1/status`` on the daemon's Unix socket (not through the page)."""
    with Client(dashboard.daemon.socket, timeout=10.0) as c:
        return c.status().model_dump(mode="json")


def log_since(dashboard: DashboardDaemon, seq: int) -> list[dict[str, Any]]:
    """The daemon's event log entries after ``seq``."""
    with Client(dashboard.daemon.socket, timeout=10.0) as c:
        entries: list[dict[str, Any]] = c.log(since=seq).model_dump(mode="json")["entries"]
        return entries


def last_seq(dashboard: DashboardDaemon) -> int:
    with Client(dashboard.daemon.socket, timeout=10.0) as c:
        return int(c.log().seq)


def stats(page: Page) -> dict[str, Any]:
    """``window.motiondDashboard`` now."""
    value: dict[str, Any] = page.evaluate("() => ({...window.motiondDashboard})")
    return value


def later_tick(page: Page, ticks: int) -> None:
    """Wait until the page has shown telemetry ``ticks`` loop ticks newer than now."""
    start = stats(page)["lastTick"]
    page.wait_for_function(
        f"() => window.motiondDashboard.lastTick >= {start + ticks}",
        timeout=PAGE_TIMEOUT,
        polling=POLL_MS,
    )


def wait_drawn(tab: Tab) -> None:
    """Until the 3-D view has drawn the rig (its URDF loaded) at least once."""
    tab.page.wait_for_function(
        "() => window.motiondDashboard.firstPaintMs !== null", timeout=PAGE_TIMEOUT, polling=POLL_MS
    )


def wait_css(page: Page, selector: str) -> None:
    """Until ``document.querySelector(selector)`` finds something (the browser's own CSS
    engine: playwright's does not match classes of SVG elements)."""
    page.wait_for_function(
        "(s) => document.querySelector(s) !== null",
        arg=selector,
        timeout=PAGE_TIMEOUT,
        polling=POLL_MS,
    )


def count_css(page: Page, selector: str) -> int:
    """How many elements ``document.querySelectorAll(selector)`` finds."""
    n: int = page.evaluate("(s) => document.querySelectorAll(s).length", selector)
    return n


def shot(page: Page, selector: str) -> bytes:
    """A screenshot of the page clipped to ``selector``'s box (an element screenshot waits for
    the element to be still over animation frames: minutes on a loaded host at a few fps)."""
    box = page.locator(selector).bounding_box()
    assert box is not None, f"{selector} is not shown"
    # Whole-page coordinates: a part below the viewport is taken too (a message bar that
    # appears pushes the plots down; a viewport clip would cut them short).
    scroll = page.evaluate("() => [window.scrollX, window.scrollY]")
    box = {**box, "x": box["x"] + scroll[0], "y": box["y"] + scroll[1]}
    return page.screenshot(clip=box, full_page=True)


def canvas(page: Page) -> bytes:
    return shot(page, "#view3d canvas")


def plot(page: Page) -> bytes:
    return shot(page, "#plot-joints")


def series_colour(page: Page, label: str) -> tuple[int, int, int]:
    """The colour of the joint plot's series whose legend starts with ``label`` (its marker)."""
    css: str | None = page.evaluate(
        """(label) => {
             for (const row of document.querySelectorAll('#plot-joints .u-series')) {
               if (row.textContent.trim().startsWith(label))
                 return getComputedStyle(row.querySelector('.u-marker')).borderColor;
             }
             return null;
           }""",
        label,
    )
    assert css is not None, f"no series {label!r} in the joint plot's legend"
    r, g, b = (int(x) for x in css[css.index("(") + 1 : css.index(")")].split(",")[:3])
    return r, g, b


def rows_of(png: bytes, colour: tuple[int, int, int], tol: int = 40) -> int:
    """How many pixel rows of a screenshot hold ``colour`` (within ``tol`` per channel): a flat
    line of that colour covers a couple of rows wherever the time axis has scrolled to; a line
    that moved from one value to another covers every row between them."""
    rgb = pixels(png)
    near = (np.abs(rgb - np.array(colour, dtype=float)) <= tol).all(axis=2)
    return int(near.any(axis=1).sum())


def test_the_page_loads_with_no_request_leaving_the_machine(
    dashboard: DashboardDaemon, tab: Tab
) -> None:
    tab.open(dashboard)
    wait_drawn(tab)
    later_tick(tab.page, 100)  # the telemetry stream runs
    assert tab.requests[0] == dashboard.url  # the printed URL, then the page without the token
    assert "token=" not in tab.page.url
    assert tab.page.url == dashboard.page_url
    local = (dashboard.origin + "/", dashboard.origin.replace("http", "ws", 1) + "/")
    foreign = [u for u in tab.requests if not u.startswith((*local, "data:", "blob:"))]
    assert foreign == [], foreign
    # Scripts, styles, the URDF and the live stream all came from the daemon.
    assert any(u.endswith(".js") for u in tab.requests)
    assert any("/v1/urdf" in u for u in tab.requests)
    assert tab.page.locator("#connection").inner_text(), "the link state is shown"
    errors = [m for m in tab.console if m.startswith("error")]
    assert errors == [], errors


def test_the_3d_view_is_not_blank(dashboard: DashboardDaemon, tab: Tab) -> None:
    tab.open(dashboard)
    wait_drawn(tab)
    later_tick(tab.page, 20)
    shot = canvas(tab.page)
    rgb = pixels(shot)
    assert rgb.shape[0] > 100
    assert rgb.shape[1] > 100
    background = np.median(rgb.reshape(-1, 3), axis=0)
    drawn = float((np.abs(rgb - background).max(axis=2) > 24).mean())
    # The lamp's links cover some of the view, the background the rest.
    assert 0.005 < drawn < 0.95, drawn
    assert variance(shot) > 20.0


def test_a_goto_moves_the_joint_plot_and_the_3d_view(dashboard: DashboardDaemon, tab: Tab) -> None:
    tab.open(dashboard)
    wait_drawn(tab)
    before = status(dashboard)
    assert before["state"] == "running", before["state"]
    present = before["joints"]["shoulder"]["position"]
    goal = -0.9 if present > 0 else 0.9
    # Still: two pictures a second of loop time apart (the control: what changes by itself),
    # once the layout has settled (the view re-aims when its panel is resized).
    later_tick(tab.page, 600)
    view_still, plot_still = canvas(tab.page), plot(tab.page)
    later_tick(tab.page, 200)
    view_before, plot_before = canvas(tab.page), plot(tab.page)
    tick_before = stats(tab.page)["lastTick"]
    view_noise = difference(view_still, view_before)
    plot_noise = difference(plot_still, plot_before)

    slider = tab.page.locator('input[type=range][data-joint="shoulder"]')
    slider.evaluate(
        """(el, v) => { el.value = String(v);
                        el.dispatchEvent(new Event('input', {bubbles: true}));
                        el.dispatchEvent(new Event('change', {bubbles: true})); }""",
        goal,
    )
    tab.page.locator("#goto-duration").fill("0.5")
    tab.page.locator("#goto-send").click()

    # The rig moved (the daemon says so on its own socket) …
    def arrived() -> dict[str, Any] | None:
        now = status(dashboard)
        return now if abs(now["joints"]["shoulder"]["position"] - goal) < 0.05 else None

    moved = wait_for("the shoulder at the slider's goal", arrived)
    # … and the page has shown telemetry from after that.
    tab.page.wait_for_function(
        f"() => window.motiondDashboard.lastTick >= {moved['tick']}",
        timeout=PAGE_TIMEOUT,
        polling=POLL_MS,
    )
    later_tick(tab.page, 100)
    assert stats(tab.page)["lastTick"] > tick_before
    view_after, plot_after = canvas(tab.page), plot(tab.page)
    view_change = difference(view_before, view_after)
    plot_change = difference(plot_before, plot_after)
    assert view_change > max(0.002, 3 * view_noise), (view_change, view_noise)
    # The plot's pixels change by themselves as the time axis scrolls (its labels and grid), so
    # the shoulder's own line is looked at: still it covers the same rows, moved it spans the
    # rows between its old and new value (about a third of the plot's height for 1.8 rad).
    red = series_colour(tab.page, "shoulder present")
    still_rows, before_rows, after_rows = (
        rows_of(p, red) for p in (plot_still, plot_before, plot_after)
    )
    assert after_rows >= before_rows + 10 + 3 * abs(before_rows - still_rows), (
        still_rows, before_rows, after_rows, plot_change, plot_noise
    )  # fmt: skip
    # Leave the rig where it was.
    with Client(dashboard.daemon.socket, timeout=10.0) as c:
        c.goto({"shoulder": present}, duration=0.5)


WATCH_ACTIVE = """() => {
  window.__active = [];
  const seen = () => document.querySelectorAll('svg[data-machine] [data-state].active')
    .forEach((el) => window.__active.push(
      [el.closest('svg[data-machine]').dataset.machine, el.dataset.state]));
  seen();
  new MutationObserver(seen).observe(document.body,
    {subtree: true, attributes: true, attributeFilter: ['class'], childList: true});
}"""


def test_an_event_button_highlights_its_transition(dashboard: DashboardDaemon, tab: Tab) -> None:
    if status(dashboard)["esm"]["states"].get("lamp") == "Looking":  # a failed first try
        with Client(dashboard.daemon.socket, timeout=10.0) as c:
            c.event("rest")
        wait_for("Idle", lambda: status(dashboard)["esm"]["states"]["lamp"] == "Idle")
    tab.open(dashboard)
    page = tab.page
    wait_css(page, 'svg[data-machine] [data-state="Idle"].active')
    seq = last_seq(dashboard)
    page.evaluate(WATCH_ACTIVE)
    page.locator('button[data-event="look"]').click()

    # A transition's entry (a refused event's has data-machine="").
    selector = '#transition-log li[data-target="Looking"]:not([data-machine=""])'
    wait_css(page, selector)
    entry = page.locator(selector).first
    machine = entry.get_attribute("data-machine")
    assert entry.get_attribute("data-source") == "Idle"
    assert "look" in (entry.get_attribute("data-label") or ""), entry.get_attribute("data-label")
    # Highlighted (the observer's record: the lamp may leave Looking at once — the look's
    # target out of reach is a failed(head), back to Idle).
    page.wait_for_function(
        "(m) => window.__active.some(([a, s]) => a === m && s === 'Looking')",
        arg=machine,
        timeout=PAGE_TIMEOUT,
        polling=POLL_MS,
    )
    # The daemon took the same transition (its own log, not the page).
    moves = [e for e in log_since(dashboard, seq) if e["kind"] == "transition"]
    assert any(e["data"]["states"].get(machine) == "Looking" for e in moves), moves

    if status(dashboard)["esm"]["states"][machine] == "Looking":
        page.locator('button[data-event="rest"]').click()
    wait_css(page, f'svg[data-machine="{machine}"] [data-state="Idle"].active')
    assert count_css(page, f'svg[data-machine="{machine}"] [data-state].active') == 1
    wait_for("the lamp back in Idle", lambda: status(dashboard)["esm"]["states"][machine] == "Idle")


EVIL = """<!doctype html><meta charset="utf-8"><title>another origin</title>
<script>
const target = %(origin)s;
window.results = {};
async function attempt(name, run) {
  try { results[name] = await run(); } catch (err) { results[name] = 'failed: ' + err; }
}
(async () => {
  await attempt('json_post', async () => (await fetch(target + '/v1/estop', {method: 'POST',
    credentials: 'include', headers: {'Content-Type': 'application/json'}, body: '{}'})).status);
  await attempt('simple_post', async () => (await fetch(target + '/v1/goto', {method: 'POST',
    mode: 'no-cors', credentials: 'include', headers: {'Content-Type': 'text/plain'},
    body: '{"positions": {"shoulder": 0.9}}'})).type);
  await attempt('read', async () => (await fetch(target + '/v1/status',
    {credentials: 'include'})).status);
  await attempt('ws', () => new Promise((resolve) => {
    const ws = new WebSocket(target.replace('http', 'ws') + '/v1/stream/telemetry');
    ws.onopen = () => resolve('open');
    ws.onmessage = () => resolve('message');
    ws.onclose = (e) => resolve('closed ' + e.code);
  }));
  results.done = true;
})();
</script>
<iframe id="framed" src=%(page)s width="800" height="600"></iframe>
"""


def test_a_page_of_another_origin_cannot_drive_the_rig(
    dashboard: DashboardDaemon, tab: Tab
) -> None:
    # The worst case: this browser has a live dashboard session (its cookie), and the other
    # page is on this machine (127.0.0.1, another port: same site, so the cookie goes along).
    tab.open(dashboard)
    before = status(dashboard)
    assert before["state"] == "running"
    seq = last_seq(dashboard)
    answers: list[tuple[str, str, int]] = []

    def on_response(response: Response) -> None:
        answers.append((response.request.method, response.url, response.status))

    tab.context.on("response", on_response)
    html = EVIL % {"origin": json.dumps(dashboard.origin), "page": json.dumps(dashboard.page_url)}
    with OtherOrigin(html) as evil:
        other = tab.context.new_page()
        other.goto(evil.url, wait_until="load")
        other.wait_for_function(
            "() => window.results && window.results.done", timeout=PAGE_TIMEOUT, polling=POLL_MS
        )
        results: dict[str, Any] = other.evaluate("() => window.results")
        framed = other.frame_locator("#framed").locator("#estop").count()
        other.close()
    assert str(results["json_post"]).startswith("failed"), results  # no CORS: never sent
    assert str(results["read"]).startswith("failed"), results  # nothing to read either
    assert results["ws"] in ("closed 1006", "closed 1008"), results  # refused in the handshake
    assert framed == 0, "the dashboard must not render inside another origin's page"
    # The one request a page may send blind (no-cors, text/plain) was refused by the daemon.
    posts = [(url, code) for method, url, code in answers if method == "POST"]
    assert (dashboard.origin + "/v1/goto", 403) in posts, answers
    assert not any(code < 400 for _, code in posts), posts
    # The rig did nothing: no e-stop, no motion, no command in its log.
    after = status(dashboard)
    assert (after["state"], after["estop"]) == ("running", False)
    for name, joint in after["joints"].items():
        assert math.isclose(joint["position"], before["joints"][name]["position"], abs_tol=0.02), (
            name
        )
        assert joint["goal"] == pytest.approx(before["joints"][name]["goal"], abs=0.02), name
    kinds = {e["kind"] for e in log_since(dashboard, seq)}
    assert not kinds & {"estop", "command", "motion"}, kinds


def test_estop_stops_the_rig(dashboard: DashboardDaemon, tab: Tab) -> None:
    # Last in the module: it e-stops the daemon (reset afterwards).
    tab.open(dashboard)
    assert status(dashboard)["estop"] is False
    tab.page.locator("#estop").click()
    stopped = wait_for("the daemon e-stopped", lambda: status(dashboard)["estop"] or None)
    assert stopped is True
    assert status(dashboard)["state"] == "estop"
    tab.page.wait_for_function(
        "() => document.getElementById('rig-state').textContent.trim() === 'estop'",
        timeout=PAGE_TIMEOUT,
        polling=POLL_MS,
    )
    assert tab.page.locator("#estop").is_visible()
    with Client(dashboard.daemon.socket, timeout=10.0) as c:
        c.reset()
    wait_for("running again after reset", lambda: status(dashboard)["state"] == "running")
