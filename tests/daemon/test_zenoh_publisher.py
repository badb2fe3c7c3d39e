"""Event-log entries go out over Zenoh the moment the loop logs them (issue 19 point 1): the
publisher is woken by :meth:`LoopService.add_log_listener`, not by the next telemetry publish.

The oracle is what a plain Zenoh subscriber (no motiond code) receives: with the publisher's
safety poll set to an hour and no snapshot ever published, an entry arrives only if the log
listener woke the publisher.
"""

from __future__ import annotations

import json
import queue
import socket
from collections.abc import Iterator
from typing import Any

import pytest

from motiond.daemon.loop_service import LoopService
from motiond.daemon.service import JointInfo, RigInfo
from tests.daemon.zenoh_support import ANSWER, raw_session

zenoh = pytest.importorskip("zenoh", reason="the zenoh extra is not installed (motiond[zenoh])")

INFO = RigInfo("mailbox", 200.0, (JointInfo("a", -1.0, 1.0, 2.0),))
HOUR = 3600.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def test_log_listeners_are_told_each_entry_until_removed() -> None:
    service = LoopService(INFO, lambda fmt: "")
    told: list[int] = []
    remove = service.add_log_listener(lambda: told.append(service.events_since(0)[0]))
    published: list[int] = []
    service.add_publish_listener(lambda: published.append(1))
    first = service.log(1, 0.005, "transition", {"machine": "lamp"})
    second = service.log(2, 0.010, "rejected", {"label": "nod"})
    assert told == [first, second]  # each listener call sees its entry already in the log
    assert published == []  # logging is not publishing
    remove()
    service.log(3, 0.015, "transition", {"machine": "lamp"})
    assert told == [first, second]


@pytest.fixture
def sessions() -> Iterator[tuple[Any, Any]]:
    from motiond.daemon.zenoh_server import open_session

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    daemon = open_session("peer", (endpoint,))
    try:
        subscriber = raw_session(endpoint)
        try:
            yield daemon, subscriber
        finally:
            subscriber.close()
    finally:
        daemon.close()


def test_an_entry_is_published_when_logged_not_at_the_next_telemetry(
    sessions: tuple[Any, Any],
) -> None:
    from motiond.daemon.zenoh_publisher import ZenohPublisher

    daemon, subscriber = sessions
    service = LoopService(INFO, lambda fmt: "")
    received: queue.Queue[dict[str, Any]] = queue.Queue()
    sub = subscriber.declare_subscriber(
        "motiond/mailbox/events/**", lambda s: received.put(json.loads(s.payload.to_bytes()))
    )
    publisher = ZenohPublisher(daemon, service, "mailbox", "0123456789abcdef", 5.0, poll=HOUR)
    assert publisher.poll == HOUR
    publisher.start()
    try:
        # No snapshot is ever published and the poll is an hour: only the log listener wakes it.
        # The first entries may go out before the subscription reaches the daemon's session, so
        # log until one arrives (each is a new entry, none is lost once the route exists).
        seqs = []
        body: dict[str, Any] | None = None
        for i in range(int(ANSWER / 0.25)):
            seqs.append(service.log(i, 0.005 * i, "transition", {"machine": "lamp", "i": i}))
            try:
                body = received.get(timeout=0.25)
                break
            except queue.Empty:
                continue
        assert body is not None, "no event publication within the answer timeout"
        assert body["type"] == "event"
        assert body["kind"] == "transition"
        assert body["seq"] in seqs
        assert body["data"]["i"] == seqs.index(body["seq"])
        # From now on every entry arrives, in order, each woken by its own log call.
        for i in range(5):
            seq = service.log(100 + i, 1.0 + i, "rejected", {"label": "nod", "i": i})
            while (got := received.get(timeout=ANSWER))["seq"] < seq:
                pass
            assert (got["seq"], got["kind"], got["data"]["i"]) == (seq, "rejected", i)
        assert publisher.published["telemetry"] == 0
    finally:
        publisher.stop()
        sub.undeclare()


def test_the_default_poll_is_only_a_safety_net_when_the_service_tells_each_entry(
    sessions: tuple[Any, Any],
) -> None:
    from motiond.daemon.zenoh_publisher import EVENT_POLL, SAFETY_POLL, ZenohPublisher

    daemon, _ = sessions

    class PublishOnly:  # a service that tells publishes but not log entries
        def __init__(self, inner: LoopService) -> None:
            self.inner = inner

        def add_publish_listener(self, listener: Any) -> Any:
            return self.inner.add_publish_listener(listener)

        def __getattr__(self, name: str) -> Any:
            if name == "add_log_listener":
                raise AttributeError(name)
            return getattr(self.inner, name)

    service = LoopService(INFO, lambda fmt: "")
    assert ZenohPublisher(daemon, service, "mailbox", "0" * 16, 5.0).poll == SAFETY_POLL
    older = PublishOnly(service)
    assert ZenohPublisher(daemon, older, "mailbox", "0" * 16, 5.0).poll == EVENT_POLL
