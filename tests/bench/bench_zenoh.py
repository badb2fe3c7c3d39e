"""What the Zenoh transport costs and gives, on the real ``motiond --sim`` (Luxo, 200 Hz loop,
telemetry at 50 Hz) with ``api.zenoh`` on 127.0.0.1:

- ``event_rtt_ms``: a client event's round trip over Zenoh (``Client.over_zenoh(...).event``:
  query → the API's validation → the loop's next tick decides → reply), p50/p99/max, beside the
  same over the Unix socket (``event_rtt_unix_ms``); the events alternate ``look`` and ``rest``
  (Idle ⇄ Looking), each accepted;
- ``transition_published_ms``: from sending the event to its transition's publication arriving
  on ``motiond/luxo/events/transition`` at a plain Zenoh subscriber;
- ``status_rtt_ms`` / ``status_rtt_unix_ms``: a ``status()`` read's round trip (no loop
  decision: the transport and the API's work alone) over Zenoh and over the socket;
- ``telemetry_hz``: messages a plain subscriber of ``motiond/luxo/telemetry`` receives per
  second (the config's ``telemetry_rate`` is the target), and the ticks between two;
- ``loop_idle`` / ``loop_subscribed`` / ``loop_subscribed_polled`` / ``loop_subscribed_events`` /
  ``loop_subscribed_looking``:
  the loop's own timing (``GET /v1/status``'s ``timing``: release jitter p50/p99/max [ms] over
  its window, deadline misses during the phase) with nobody on Zenoh, with three subscribers
  (telemetry, status, events), with those and a client reading status over Zenoh at 20 Hz, and
  with the subscribers and events (``look``/``rest`` over the socket at 10 Hz: each transition
  wakes the publisher from the middle of a tick), and — its control — with the subscribers and
  the lamp in Looking for the whole phase (``ik.track`` every tick, no events: what the
  tracking costs by itself); each phase outlasts the timing window.

``--tls``: the same over ``tls/127.0.0.1`` with mTLS (certificates made by ``trustme``; the
client and the subscribers present one of the daemon's CA), to see what TLS costs.

Run ``python tests/bench/bench_zenoh.py [--tls]``; prints JSON. Needs
``pip install 'motiond[zenoh]'`` (and trustme for ``--tls``: the test extra).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import itertools

from motiond.daemon.client import Client, ClientTLS
from motiond.daemon.telemetry import Status
from motiond.daemon.zenoh_server import open_session
from tests.daemon.zenoh_support import ANSWER, TOKEN, raw_session, zenoh_daemon
from tests.daemon.zenoh_tls_support import make_pki

EVENTS = 200
STATUS_QUERIES = 200
PHASE_SECONDS = 21.0
"""Each timing phase outlasts the loop's timing window (4096 ticks at 200 Hz: 20.5 s), so its
figures cover that phase alone."""


def _ms(samples: list[float]) -> dict[str, float]:
    ordered = sorted(samples)
    return {
        "p50": round(1000 * statistics.median(ordered), 3),
        "p99": round(1000 * ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))], 3),
        "max": round(1000 * ordered[-1], 3),
        "n": len(ordered),
    }


def _events(client: Client, published: list[float] | None = None, wait: Any = None) -> list[float]:
    """Round trips of EVENTS accepted events (look, rest, look, …) [s]."""
    rtts: list[float] = []
    for i in range(EVENTS):
        label = "look" if i % 2 == 0 else "rest"
        start = time.perf_counter()
        outcome = client.event(label)
        rtts.append(time.perf_counter() - start)
        if not outcome.accepted:
            raise RuntimeError(f"{label} refused: {outcome.reason}")
        if wait is not None and published is not None:
            at = wait(outcome.tick)
            published.append(at - start)
    return rtts


def _queries(client: Client) -> list[float]:
    """Round trips of STATUS_QUERIES ``status()`` reads (no loop decision in them) [s]."""
    rtts: list[float] = []
    for _ in range(STATUS_QUERIES):
        start = time.perf_counter()
        client.status()
        rtts.append(time.perf_counter() - start)
    return rtts


def _timing(status: Status, misses_before: int) -> dict[str, Any]:
    t = status.timing
    return {
        "jitter_ms": t.jitter_ms.model_dump(),
        "deadline_misses": t.deadline_misses - misses_before,
        "achieved_rate_hz": round(t.achieved_rate_hz, 2),
        "window_ticks": t.window,
    }


@contextlib.contextmanager
def _rig(tls: bool) -> Iterator[tuple[Client, Client, Any]]:
    """The daemon's Unix-socket client, a Zenoh client and a plain subscriber session (over
    ``tls/`` with mTLS when ``tls``)."""
    if not tls:
        with zenoh_daemon() as daemon, daemon.unix() as unix, daemon.zenoh() as z:
            raw = raw_session(daemon.endpoint)
            try:
                yield unix, z, raw
            finally:
                raw.close()
        return
    with tempfile.TemporaryDirectory(prefix="mdzb") as folder:
        pki = make_pki(Path(folder) / "certs")
        lines = f"    tls: {{ca: {pki.ca}, cert: {pki.daemon_cert}, key: {pki.daemon_key}}}\n"
        client = ClientTLS(str(pki.ca), str(pki.client_cert), str(pki.client_key))
        with zenoh_daemon("tls/127.0.0.1:{port}", lines) as daemon, daemon.unix() as unix:
            z = Client.over_zenoh("luxo", daemon.endpoint, token=TOKEN, timeout=ANSWER, tls=client)
            raw = open_session("client", connect=(daemon.endpoint,), tls=client)
            try:
                with z:
                    yield unix, z, raw
            finally:
                raw.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tls", action="store_true", help="over tls/ with mTLS")
    args = parser.parse_args()
    result: dict[str, Any] = {"transport": "tls/ (mTLS)" if args.tls else "tcp/"}
    with _rig(args.tls) as (unix, z, raw):
        info = unix.info()
        result["loop_rate_hz"] = info.rate_hz
        # --- the loop with nobody on Zenoh
        misses = unix.status().timing.deadline_misses
        time.sleep(PHASE_SECONDS)
        result["loop_idle"] = _timing(unix.status(), misses)

        # --- event round trips, and the transition's publication
        arrivals: dict[int, float] = {}
        cond = threading.Condition()

        def on_transition(sample: Any) -> None:
            body = json.loads(sample.payload.to_bytes())
            with cond:
                arrivals[int(body["tick"])] = time.perf_counter()
                cond.notify_all()

        def wait(tick: int) -> float:
            with cond:
                if not cond.wait_for(lambda: tick in arrivals, timeout=10.0):
                    raise RuntimeError(f"no transition published for tick {tick}")
                return arrivals[tick]

        sub = raw.declare_subscriber("motiond/luxo/events/transition", on_transition)
        published: list[float] = []
        result["event_rtt_ms"] = _ms(_events(z, published, wait))
        result["transition_published_ms"] = _ms(published)
        sub.undeclare()
        result["event_rtt_unix_ms"] = _ms(_events(unix))
        result["status_rtt_ms"] = _ms(_queries(z))
        result["status_rtt_unix_ms"] = _ms(_queries(unix))

        # --- telemetry rate and the loop while subscribed
        received: list[int] = []
        counts = {"status": 0, "events": 0}

        def on_telemetry(sample: Any) -> None:
            received.append(int(json.loads(sample.payload.to_bytes())["data"]["tick"]))

        def count(kind: str) -> Any:
            def on(sample: Any) -> None:
                counts[kind] += 1

            return on

        subs = [
            raw.declare_subscriber("motiond/luxo/telemetry", on_telemetry),
            raw.declare_subscriber("motiond/luxo/status", count("status")),
            raw.declare_subscriber("motiond/luxo/events/**", count("events")),
        ]
        misses = unix.status().timing.deadline_misses
        start = time.perf_counter()
        time.sleep(PHASE_SECONDS)  # subscribers only: what publishing costs the loop
        result["loop_subscribed"] = _timing(unix.status(), misses)
        misses = unix.status().timing.deadline_misses
        end = time.perf_counter() + PHASE_SECONDS
        while time.perf_counter() < end:  # and a client reading status over Zenoh at 20 Hz
            z.status()
            time.sleep(0.05)
        result["loop_subscribed_polled"] = _timing(unix.status(), misses)
        misses = unix.status().timing.deadline_misses
        end = time.perf_counter() + PHASE_SECONDS
        i = 0
        while time.perf_counter() < end:  # and transitions at 10 Hz: a wake-up per log entry
            unix.event("look" if i % 2 == 0 else "rest")
            i += 1
            time.sleep(0.1)
        result["loop_subscribed_events"] = _timing(unix.status(), misses)
        result["loop_subscribed_events"]["events_sent"] = i
        if i % 2 == 1:  # back to Idle
            time.sleep(0.5)
            unix.event("rest")
        time.sleep(1.0)
        misses = unix.status().timing.deadline_misses
        unix.event("look")  # the control: Looking's tracking (and rest's goto) without events
        time.sleep(PHASE_SECONDS)
        result["loop_subscribed_looking"] = _timing(unix.status(), misses)
        unix.event("rest")
        elapsed = time.perf_counter() - start  # the subscribers' whole time
        for s in subs:
            s.undeclare()
        steps = [b - a for a, b in itertools.pairwise(received)]
        result["telemetry_hz"] = round(len(received) / elapsed, 2)
        result["telemetry_target_hz"] = 50.0
        result["telemetry_ticks_between"] = {
            "median": statistics.median(steps) if steps else None,
            "max": max(steps) if steps else None,
        }
        result["status_hz"] = round(counts["status"] / elapsed, 2)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
