"""The API in front of the loop's real mailbox (:class:`LoopService`), fed by a minimal ticking
loop thread: what the daemon runs, minus the servos."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from websockets.sync.client import unix_connect

from motiond.daemon.api import ApiServer, ApiSettings
from motiond.daemon.client import Client, CommandRejected
from motiond.daemon.loop_service import LoopService
from motiond.daemon.service import CommandOutcome, Goto, JointInfo, RigInfo
from motiond.daemon.telemetry import JointState, Status
from tests.daemon.test_api_support import short_tmp

INFO = RigInfo("mailbox", 1000.0, (JointInfo("a", -1.0, 1.0, 2.0), JointInfo("b", -1.0, 1.0, 2.0)))


def status(tick: int, positions: dict[str, float]) -> Status:
    """A snapshot as the loop publishes it: joints at ``positions`` [rad], at rest, ok."""
    joints = {
        name: JointState(
            position=q,
            velocity=0.0,
            effort=0.0,
            goal=q,
            reference=q,
            feedforward=0.0,
            temperature=None,
            voltage=None,
            age=0.001,
            status="ok",
            derate=1.0,
        )
        for name, q in positions.items()
    }
    return Status(rig="mailbox", tick=tick, time=tick / 1000, state="running", joints=joints)


class Ticker(threading.Thread):
    """A stand-in control loop: each tick takes the queued commands, applies gotos, publishes."""

    def __init__(self, service: LoopService) -> None:
        super().__init__(daemon=True)
        self.service = service
        self.halt = threading.Event()
        self.positions = {"a": 0.0, "b": 0.0}
        self.tick = 0

    def run(self) -> None:
        while not self.halt.wait(0.001):  # the loop's own period: 1 kHz
            self.tick += 1
            for command, future in self.service.take_commands():
                if isinstance(command, Goto):
                    self.positions.update(command.positions)
                    self.service.log(self.tick, self.tick / 1000, "motion", {"motion": "goto"})
                    future.set_result(CommandOutcome(True, "moving", self.tick))
                else:
                    future.set_result(CommandOutcome(False, "only goto here", self.tick))
            self.service.publish(status(self.tick, self.positions))


@pytest.fixture
def loop() -> Iterator[tuple[LoopService, Ticker, ApiServer]]:
    service = LoopService(INFO, lambda fmt: f"{fmt} diagram", log_size=4)
    ticker = Ticker(service)
    ticker.start()
    with short_tmp() as tmp, ApiServer(service, ApiSettings(socket=tmp / "m.sock")) as server:
        yield service, ticker, server
    ticker.halt.set()
    ticker.join(10)


def test_goto_through_the_mailbox(loop: tuple[LoopService, Ticker, ApiServer]) -> None:
    _, ticker, server = loop
    with Client(server.socket_path) as rig:
        outcome = rig.goto({"a": 0.5}, duration=0.2)
        assert outcome.reason == "moving"
        assert ticker.positions["a"] == 0.5
        now = rig.status()  # the service's immutable Status, through JSON and back
        assert now.tick >= outcome.tick
        assert now.joints["a"].position == 0.5
        with pytest.raises(CommandRejected, match="only goto here"):
            rig.stop()
        assert rig.diagram("dot") == "dot diagram"


def test_a_closed_mailbox_rejects_with_its_reason(
    loop: tuple[LoopService, Ticker, ApiServer],
) -> None:
    service, _, server = loop
    service.close("motiond is stopping (SIGTERM): parking")
    assert server.socket_path is not None
    with httpx.Client(transport=httpx.HTTPTransport(uds=str(server.socket_path))) as http:
        r = http.post("http://m/v1/goto", json={"positions": {"b": 0.1}})
    assert r.status_code == 409
    assert r.json()["reason"] == "motiond is stopping (SIGTERM): parking"
    assert service.take_commands() == []


def test_log_stream_and_gap_from_the_mailbox(loop: tuple[LoopService, Ticker, ApiServer]) -> None:
    service, _, server = loop
    for i in range(6):  # the log keeps 4: 1 and 2 are gone
        service.log(i, i / 1000, "fault", {"joint": "a", "n": i})
    assert server.socket_path is not None
    with unix_connect(str(server.socket_path), uri="ws://m/v1/stream/faults?since=0") as ws:
        messages: list[dict[str, Any]] = [json.loads(ws.recv(timeout=10)) for _ in range(5)]
    assert messages[0] == {"type": "gap", "since": 0, "missed": 2}
    assert [m["seq"] for m in messages[1:]] == [3, 4, 5, 6]
    with Client(server.socket_path) as rig:
        log = rig.log(since=1)
        assert log.missed == 1
        assert [e.data["n"] for e in log.entries] == [2, 3, 4, 5]
        with rig.telemetry(rate=200) as stream:
            assert stream.receive(timeout=10).rig == "mailbox"


def test_publish_listeners_are_called_per_publish_and_removable() -> None:
    service = LoopService(INFO, lambda fmt: "")
    calls: list[int] = []
    assert service.snapshot() == Status.starting("mailbox")  # before the loop's first publish
    remove = service.add_publish_listener(lambda: calls.append(service.snapshot().tick))
    service.publish(status(1, {}))
    service.publish(status(2, {}))
    remove()
    service.publish(status(3, {}))
    assert calls == [1, 2]  # after each snapshot was in place; none once removed


def test_telemetry_is_sent_after_a_publish_not_on_a_clock_of_its_own() -> None:
    # No loop thread: the test publishes.  The open stream registers exactly one publish
    # listener (a stream polling on a clock of its own would register none and fail here),
    # its frame carries the published tick, and the listener goes away with the stream.
    service = LoopService(INFO, lambda fmt: "")

    def listeners() -> int:  # read afresh each time (the server thread changes it)
        return len(service._listeners)

    with short_tmp() as tmp, ApiServer(service, ApiSettings(socket=tmp / "t.sock")) as server:
        assert server.socket_path is not None
        with unix_connect(str(server.socket_path), uri="ws://m/v1/stream/telemetry?rate=200") as ws:
            for _ in range(10_000):  # the server registers it once the stream is set up
                if listeners():
                    break
                threading.Event().wait(0.001)
            assert listeners() == 1
            published = status(7, {"a": 0.25})
            service.publish(published)
            frame = json.loads(ws.recv(timeout=10))
            assert frame["type"] == "telemetry"
            assert Status.model_validate(frame["data"]) == published
            assert frame["data"]["joints"]["a"]["position"] == 0.25
        for _ in range(10_000):  # the server notices the close and removes its listener
            if not listeners():
                break
            threading.Event().wait(0.001)
        assert listeners() == 0
