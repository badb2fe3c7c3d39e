"""daemon/zenoh_links.py on two real Zenoh sessions in this process (127.0.0.1, scouting off).

The ``arm`` part sends on its linked channel ``reaching``; the ``lamp`` part hears it as its
client event ``arm_reaching`` with origin ``peer:arm``. Oracles: the messages as sent (value,
run, seq), the design's rules (dedupe by (run, seq), capacity, MAC with the stdlib's ``hmac``
computed here independently, a peer not Up is not heard), and the peer facts the monitor's own
tests pin down. Every wait is on the thing awaited, with a generous deadline.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import socket
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

pytest.importorskip(
    "zenoh", reason="the Zenoh extra is not installed (pip install 'motiond[zenoh]')"
)

from motiond.controllers.esm import ClientEvent, PeerJoined, PeerLost
from motiond.daemon.zenoh_links import (
    SEND_QUEUE,
    Inbound,
    NetworkLinks,
    Note,
    Wiring,
    link_key,
    mac_of,
)
from motiond.daemon.zenoh_server import open_session

NET = "pair"
HASH = "0f" * 32
WAIT = 20.0
"""Longest wait for anything to arrive [s] (a loaded host)."""


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def arm_wiring(peer_lost: float = 0.5) -> Wiring:
    return Wiring(NET, HASH, "arm", peer_lost, ("lamp",), (), {"reaching": "lamp"})


def lamp_wiring(capacity: int = 4, digest: str = HASH, peer_lost: float = 0.5) -> Wiring:
    inbound = (Inbound("arm", "reaching", "arm_reaching", capacity),)
    return Wiring(NET, digest, "lamp", peer_lost, ("arm",), inbound, {})


class Taker:
    """Collects what a part's loop would take, tick after tick."""

    def __init__(self, links: NetworkLinks) -> None:
        self.links = links
        self.inputs: list[tuple[Any, str]] = []
        self.notes: list[Note] = []

    def until(self, what: Callable[[Taker], bool], timeout: float = WAIT) -> None:
        deadline = time.monotonic() + timeout
        while not what(self):
            if time.monotonic() > deadline:
                raise AssertionError(
                    f"not within {timeout} s; inputs {self.inputs}, notes {self.notes}, "
                    f"counts {self.links.counts}"
                )
            inputs, notes = self.links.take()
            self.inputs += inputs
            self.notes += notes
            time.sleep(0.005)  # a 200 Hz loop's tick

    def events(self) -> list[tuple[Any, str]]:
        return [(i, o) for i, o in self.inputs if isinstance(i, ClientEvent)]

    def kinds(self, kind: str) -> list[dict[str, Any]]:
        return [d for k, d in self.notes if k == kind]


@pytest.fixture
def sessions() -> Iterator[tuple[Any, Any]]:
    a_port, b_port = _port(), _port()
    a = open_session("peer", (f"tcp/127.0.0.1:{a_port}",))
    b = open_session("peer", (f"tcp/127.0.0.1:{b_port}",), (f"tcp/127.0.0.1:{a_port}",))
    try:
        yield a, b
    finally:
        b.close()
        a.close()


def started(links: NetworkLinks, stack: list[NetworkLinks]) -> NetworkLinks:
    links.start()
    stack.append(links)
    return links


@pytest.fixture
def stack() -> Iterator[list[NetworkLinks]]:
    parts: list[NetworkLinks] = []
    yield parts
    for p in parts:
        p.stop()


def test_a_send_arrives_once_as_the_receivers_client_event_with_its_origin(
    sessions: tuple[Any, Any], stack: list[NetworkLinks]
) -> None:
    a, b = sessions
    arm = started(NetworkLinks(a, arm_wiring(), "run-arm-1", None), stack)
    lamp = Taker(started(NetworkLinks(b, lamp_wiring(), "run-lamp-1", None), stack))
    lamp.until(lambda t: any(isinstance(i, PeerJoined) for i, _ in t.inputs))
    assert (PeerJoined("arm"), "peer:arm") in lamp.inputs
    (joined,) = [d for d in lamp.kinds("peer") if d["event"] == "joined"]
    assert joined["run"] == "run-arm-1"
    note = arm.send("reaching", "yes")
    assert note == (
        "link",
        {"sent": "arm.reaching", "to": "lamp", "value": "yes", "run": "run-arm-1", "seq": 1},
    )
    assert arm.send("not_linked", 1) is None  # the caller logs it as before (notify)
    arm.send("reaching", 3)
    lamp.until(lambda t: len(t.events()) == 2)
    assert lamp.events() == [
        (ClientEvent("arm_reaching", "yes"), "peer:arm"),
        (ClientEvent("arm_reaching", 3), "peer:arm"),
    ]
    received = lamp.kinds("link")
    assert [(d["received"], d["value"], d["run"], d["seq"]) for d in received] == [
        ("arm.reaching", "yes", "run-arm-1", 1),
        ("arm.reaching", 3, "run-arm-1", 2),
    ]
    assert lamp.links.view()["arm"].state.value == "up"


def test_a_repeated_run_and_seq_is_dropped_and_a_new_run_is_heard(
    sessions: tuple[Any, Any], stack: list[NetworkLinks]
) -> None:
    a, b = sessions
    started(NetworkLinks(a, arm_wiring(), "run-arm-1", None), stack)
    lamp = Taker(started(NetworkLinks(b, lamp_wiring(), "run-lamp-1", None), stack))
    lamp.until(lambda t: any(isinstance(i, PeerJoined) for i, _ in t.inputs))
    key = link_key("arm", NET, "reaching")

    def raw(seq: int, value: object, run: str = "run-arm-1") -> None:
        body = {"network": NET, "channel": "reaching", "value": value, "run": run, "seq": seq}
        a.put(key, json.dumps(body).encode(), attachment=b'{"rig":"arm"}')

    raw(1, "first")
    raw(1, "again")  # the same (run, seq): a duplicate
    raw(2, "second")
    raw(2, "late")
    lamp.until(lambda t: len(t.events()) == 2)
    assert [e.value for e, _ in lamp.events()] == ["first", "second"]
    assert lamp.links.counts["duplicates"] == 2
    raw(1, "other run", run="run-other")  # a run the lamp does not hear as Up: dropped, said
    raw(3, "third")
    lamp.until(lambda t: len(t.events()) == 3)
    assert [e.value for e, _ in lamp.events()][-1] == "third"
    (dropped,) = lamp.kinds("dropped")
    assert dropped["origin"] == "peer:arm"
    assert dropped["reason"] == "arm is not up on run run-other (up): its messages are dropped"


def test_with_a_key_a_bad_or_missing_mac_is_dropped_and_said_once(
    sessions: tuple[Any, Any], stack: list[NetworkLinks]
) -> None:
    a, b = sessions
    key = b"the network key"
    started(NetworkLinks(a, arm_wiring(), "run-arm-1", b"another key"), stack)
    lamp = Taker(started(NetworkLinks(b, lamp_wiring(), "run-lamp-1", key), stack))
    lamp.until(lambda t: t.links.counts["bad_mac"] >= 3)  # three heartbeats, all refused
    refused = [d for d in lamp.kinds("peer") if d["event"] == "refused"]
    assert len(refused) == 1
    assert refused[0]["peer"] == "arm"
    assert "a bad MAC" in refused[0]["reason"]
    assert not any(isinstance(i, PeerJoined) for i, _ in lamp.inputs)
    # the MAC is HMAC-SHA256 over the length-prefixed key expression, payload, run, seq
    payload, run, seq = b'{"x":1}', "r", 7
    expected = hmac.new(key, digestmod=hashlib.sha256)
    for part in (b"k/e", payload, run.encode(), b"7"):
        expected.update(len(part).to_bytes(8, "big") + part)
    assert mac_of(key, "k/e", payload, run, seq) == expected.hexdigest()


def test_a_matching_key_is_heard(sessions: tuple[Any, Any], stack: list[NetworkLinks]) -> None:
    a, b = sessions
    key = b"the network key"
    arm = started(NetworkLinks(a, arm_wiring(), "run-arm-1", key), stack)
    lamp = Taker(started(NetworkLinks(b, lamp_wiring(), "run-lamp-1", key), stack))
    lamp.until(lambda t: any(isinstance(i, PeerJoined) for i, _ in t.inputs))
    arm.send("reaching", True)
    lamp.until(lambda t: len(t.events()) == 1)
    assert lamp.events() == [(ClientEvent("arm_reaching", True), "peer:arm")]
    assert lamp.links.counts["bad_mac"] == 0


def test_more_than_capacity_unconsumed_messages_are_dropped_and_logged(
    sessions: tuple[Any, Any], stack: list[NetworkLinks]
) -> None:
    a, b = sessions
    arm = started(NetworkLinks(a, arm_wiring(), "run-arm-1", None), stack)
    lamp_links = started(NetworkLinks(b, lamp_wiring(capacity=2), "run-lamp-1", None), stack)
    lamp = Taker(lamp_links)
    lamp.until(lambda t: any(isinstance(i, PeerJoined) for i, _ in t.inputs))
    deadline = time.monotonic() + WAIT
    for n in range(5):
        arm.send("reaching", n)
    while lamp_links.counts["received"] + lamp_links.counts["dropped"] < 5:  # not taking
        assert time.monotonic() < deadline, lamp_links.counts
        time.sleep(0.01)
    lamp.until(lambda t: len(t.events()) == 2)
    assert [e.value for e, _ in lamp.events()] == [0, 1]  # FIFO: the oldest kept
    dropped = lamp.kinds("dropped")
    assert [d["seq"] for d in dropped] == [3, 4, 5]
    assert "already holds 2 unconsumed messages (its capacity)" in dropped[0]["reason"]


def test_the_loops_send_never_blocks_a_full_queue_drops(
    sessions: tuple[Any, Any],
) -> None:
    a, _ = sessions
    arm = NetworkLinks(a, arm_wiring(), "run-arm-1", None)  # not started: nothing drains
    notes = [arm.send("reaching", n) for n in range(SEND_QUEUE + 1)]
    assert all(n is not None and n[0] == "link" for n in notes[:SEND_QUEUE])
    last = notes[-1]
    assert last is not None
    assert last[0] == "dropped"
    assert f"{SEND_QUEUE} sends already wait" in last[1]["reason"]


def test_a_silent_peer_is_lost_after_peer_lost_and_its_token_going_loses_it_at_once(
    sessions: tuple[Any, Any], stack: list[NetworkLinks]
) -> None:
    a, b = sessions
    arm = NetworkLinks(a, arm_wiring(), "run-arm-1", None)
    arm.start()
    lamp = Taker(started(NetworkLinks(b, lamp_wiring(peer_lost=0.3), "run-lamp-1", None), stack))
    lamp.until(lambda t: any(isinstance(i, PeerJoined) for i, _ in t.inputs))
    arm.stop()  # the heartbeats stop, the session stays
    lamp.until(lambda t: any(isinstance(i, PeerLost) for i, _ in t.inputs))
    (lost,) = [d for d in lamp.kinds("peer") if d["event"] == "lost"]
    assert lost["age"] > 0.3  # never before peer_lost of silence
    assert lost["detected_after"] > 0.3
    assert "no heartbeat for" in lost["reason"]
    # heard again (a new run), then its liveliness token goes: lost at once
    token = a.liveliness().declare_token("motiond/arm/alive")
    arm2 = started(NetworkLinks(a, arm_wiring(), "run-arm-2", None), stack)
    lamp.until(lambda t: sum(isinstance(i, PeerJoined) for i, _ in t.inputs) == 2)
    arm2.stop()
    token.undeclare()
    lamp.until(lambda t: sum(isinstance(i, PeerLost) for i, _ in t.inputs) == 2)
    second = [d for d in lamp.kinds("peer") if d["event"] == "lost"][1]
    assert "liveliness token went" in second["reason"]
    assert second["run"] == "run-arm-2"


def test_a_peer_of_another_hash_is_never_up_and_reported_once(
    sessions: tuple[Any, Any], stack: list[NetworkLinks]
) -> None:
    a, b = sessions
    arm = started(NetworkLinks(a, arm_wiring(), "run-arm-1", None), stack)
    lamp_links = started(NetworkLinks(b, lamp_wiring(digest="ee" * 32), "run-lamp-1", None), stack)
    report = lamp_links.wait_mismatch(WAIT)
    assert report is not None
    assert report.peer == "arm"
    assert f"hash {HASH[:12]}, this part runs network 'pair' hash {'ee' * 6}" in report.reason
    lamp = Taker(lamp_links)
    arm.send("reaching", 1)
    lamp.until(lambda t: bool(t.kinds("dropped")))
    assert lamp.events() == []
    assert "is not up on run run-arm-1 (unknown)" in lamp.kinds("dropped")[0]["reason"]
    assert [d["event"] for d in lamp.kinds("peer")] == ["mismatch"]
    assert not any(isinstance(i, PeerJoined) for i, _ in lamp.inputs)


def test_the_links_thread_takes_the_priority_it_is_given(
    sessions: tuple[Any, Any], stack: list[NetworkLinks]
) -> None:
    a, _ = sessions
    arm = started(NetworkLinks(a, arm_wiring(), "run-arm-1", None), stack)
    thread = arm._thread
    assert thread is not None
    assert thread.native_id is not None
    assert os.sched_getscheduler(thread.native_id) == os.SCHED_OTHER
    try:  # may this process use SCHED_FIFO at all? (a container may refuse it)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except OSError as exc:
        pytest.skip(f"SCHED_FIFO refused here ({exc})")
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    arm.realtime(1)
    deadline = time.monotonic() + WAIT
    while os.sched_getscheduler(thread.native_id) != os.SCHED_FIFO:
        assert time.monotonic() < deadline, "the links' thread did not take SCHED_FIFO"
        time.sleep(0.01)
    assert os.sched_getparam(thread.native_id).sched_priority == 1
