"""The behaviour live in the daemon: the bounded history of transitions and refused inputs, the
``transition`` log entries the streams carry, ``GET /v1/esm/live`` and ``motionctl esm`` —
against the engine's own trace (a fresh engine replaying the inputs the loop fed it)."""

from __future__ import annotations

import asyncio
import io
from typing import Any

import httpx
import pytest

from motiond.controllers.esm import Engine, Input, TickResult
from motiond.daemon import motionctl
from motiond.daemon.api import ApiServer
from motiond.daemon.api.server import ApiSettings, listener_apps
from motiond.daemon.behaviour_live import BehaviourHistory, BehaviourLive, describe_input
from motiond.daemon.client import Client
from motiond.daemon.service import SendEvent
from tests.daemon.lockstep_daemon import LockstepDaemon, LockstepService
from tests.daemon.test_api_support import short_tmp


class Recorded:
    """Luxo in lockstep, its history attached as the daemon attaches it, and every input and
    result of its engine's steps (the real engine runs; this only keeps what went through)."""

    def __init__(self) -> None:
        self.daemon = LockstepDaemon()
        history = self.daemon.loop.network.history
        assert history is not None
        self.history: BehaviourHistory = history
        engine = self.daemon.loop.network.engine
        assert engine is not None
        self.engine = engine
        self.steps: list[tuple[list[Input], TickResult]] = []
        real = engine.step

        def step(inputs: Any = ()) -> TickResult:
            batch = list(inputs)
            result = real(batch)
            self.steps.append((batch, result))
            return result

        engine.step = step  # type: ignore[method-assign]
        self.service = LockstepService(self.daemon)

    def send(self, label: str) -> tuple[bool, str]:
        outcome = self.service.submit(SendEvent(label)).result(timeout=0)
        return outcome.accepted, outcome.reason


@pytest.fixture
def luxo() -> Recorded:
    return Recorded()


def drive(r: Recorded) -> None:
    assert r.send("nod")[0]
    r.daemon.step(400)  # the nod ends: finished(nod)
    assert not r.send("rest")[0]  # only taken while Looking: rejected, with the reason
    assert r.send("hop")[0]
    r.daemon.step(30)
    assert r.send("stop")[0]
    r.daemon.step(50)


def test_the_history_is_the_engines_trace(luxo: Recorded) -> None:
    drive(luxo)
    assert len(luxo.steps) > 400
    # the oracle: a fresh engine fed the same inputs gives the same results, and its records
    replay = Engine(luxo.engine.network)
    for _ in range(luxo.steps[0][1].tick - 1):  # the ticks before the spy (no inputs)
        assert replay.step().quiet
    expected = []
    refused = []
    for inputs, result in luxo.steps:
        again = replay.step(inputs)
        assert again.snapshot.memory == result.snapshot.memory
        expected += [
            (x.tick, x.machine, x.source, x.target, x.label, x.reason, x.where)
            for x in replay.transitions(again)
        ]
        refused += [
            (again.tick, "rejected", describe_input(x.input), x.reason) for x in again.rejected
        ]
        refused += [
            (again.tick, "dropped", describe_input(x.input), x.reason) for x in again.dropped
        ]
    kept = luxo.history.transitions()
    got = [(e.tick, e.machine, e.source, e.target, e.label, e.reason, e.where) for e in kept]
    assert got == expected
    assert [e.seq for e in kept] == list(range(1, len(kept) + 1))
    assert ("Nodding", "Idle") in {(e.source, e.target) for e in kept}
    assert [(e.tick, e.kind, e.input, e.reason) for e in luxo.history.refused()] == refused
    assert any(x[2] == "rest" for x in refused)


def test_the_transition_log_entries_carry_the_records(luxo: Recorded) -> None:
    drive(luxo)
    _, entries = luxo.daemon.mailbox.events_since(0)
    logged = [d for e in entries if e.kind == "transition" for d in e.data["transitions"]]
    kept = luxo.history.transitions()
    assert logged == [e.model_dump(exclude={"time"}) for e in kept]
    for e in entries:
        if e.kind == "transition":
            moved = {d["machine"]: d["target"] for d in e.data["transitions"]}
            assert moved.items() <= e.data["states"].items()  # each machine's last move


def test_the_history_is_bounded() -> None:
    luxo = Recorded()
    small = BehaviourHistory(luxo.engine.network, size=3)
    luxo.daemon.loop.network.history = small
    for _ in range(4):
        assert luxo.send("nod")[0]
        luxo.daemon.step(400)
    kept = small.transitions()
    assert len(kept) == 3
    assert [e.seq for e in kept] == [6, 7, 8]  # 4 nods x (Idle -> Nodding, Nodding -> Idle)
    assert len(small.refused(0)) == 0
    assert small.view(2).transitions == kept[-2:]


def test_the_live_view_through_the_api(luxo: Recorded) -> None:
    assert luxo.send("nod")[0]
    luxo.daemon.step(5)
    unix, _ = listener_apps(luxo.service, ApiSettings(socket=None, host="127.0.0.1"))

    async def get(last: int) -> httpx.Response:
        transport = httpx.ASGITransport(app=unix)
        async with httpx.AsyncClient(transport=transport, base_url="http://motiond") as client:
            return await client.get("/v1/esm/live", params={"last": last})

    response = asyncio.run(get(5))
    assert response.status_code == 200, response.text
    live = BehaviourLive.model_validate(response.json())
    assert live.states == {"lamp": "Nodding"}
    assert live.tick == luxo.steps[-1][1].tick
    assert [e.label for e in live.transitions] == [
        "Idle -> Nodding on nod: busy := true, motion.play(nod)"
    ]
    assert live.transitions[0].reason == "client event nod"
    triggers = {w.trigger for w in live.waiting}
    assert {"finished(nod)", "failed(nod)", "stop"} <= triggers
    assert all(w.state == "Nodding" for w in live.waiting)
    assert asyncio.run(get(5000)).status_code == 422


def test_motionctl_esm_shows_states_waiting_and_the_last_transitions(luxo: Recorded) -> None:
    assert luxo.send("nod")[0]
    luxo.daemon.step(5)
    assert not luxo.send("rest")[0]
    with short_tmp() as tmp:
        server = ApiServer(luxo.service, ApiSettings(socket=tmp / "rig.sock"))
        server.start()
        try:
            out = io.StringIO()
            code = motionctl.main(
                ["--socket", str(tmp / "rig.sock"), "esm", "--last", "5"], out=out
            )
        finally:
            server.stop()
    text = out.getvalue()
    assert code == 0, text
    lines = text.splitlines()
    assert lines[0] == "states: lamp=Nodding"
    live = luxo.history.view(5)
    assert lines[1] == f"tick {live.tick} ({live.time:.3f} s); waiting for:"
    table = lines[2 : 3 + len(live.waiting)]
    assert table[0].split() == ["MACHINE", "STATE", "TRANSITION", "NEEDS", "WHERE"]
    for row, w in zip(table[1:], live.waiting, strict=True):
        assert row.split()[:2] == ["lamp", "Nodding"]
        assert w.label in row
        assert w.needs in row
        assert row.endswith(w.where.rsplit("/", 1)[-1])
    assert "Idle -> Nodding" in text
    assert "client event nod" in text
    assert "rejected  rest" in text
    assert "'rest' is taken by lamp in Looking" in text
    assert lines[-1].startswith("events: ")


def test_the_behaviour_stream_is_the_engines_trace(luxo: Recorded) -> None:
    drive(luxo)
    replay = Engine(luxo.engine.network)
    for _ in range(luxo.steps[0][1].tick - 1):
        replay.step()
    expected = []
    refused = []
    for inputs, _ in luxo.steps:
        again = replay.step(inputs)
        expected += [
            (x.tick, x.machine, x.source, x.target, x.reason) for x in replay.transitions(again)
        ]
        refused += [describe_input(x.input) for x in (*again.rejected, *again.dropped)]
    _, entries = luxo.daemon.mailbox.events_since(0)
    wanted = [e for e in entries if e.kind in ("transition", "rejected", "dropped")]
    with short_tmp() as tmp:
        server = ApiServer(luxo.service, ApiSettings(socket=tmp / "rig.sock"))
        server.start()
        try:
            with Client(tmp / "rig.sock") as rig, rig.behaviour_events(since=0) as stream:
                got = [stream.receive(timeout=10) for _ in wanted]
        finally:
            server.stop()
    assert [e.seq for e in got] == [e.seq for e in wanted]
    streamed = [
        (d["tick"], d["machine"], d["source"], d["target"], d["reason"])
        for e in got
        if e.kind == "transition"
        for d in e.data["transitions"]
    ]
    assert streamed == expected
    assert [e.data["label"] for e in got if e.kind == "rejected"] == refused == ["rest"]
