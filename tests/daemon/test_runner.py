"""Every exit path of the daemon stops the rig safely, within the configured bound."""

from __future__ import annotations

import dataclasses
import signal

import numpy as np
import pytest

from motiond.daemon.control_loop import ControlLoop
from motiond.daemon.hardware import ServoBus
from motiond.daemon.loop_service import LoopService
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.runner import RunResult, StopFlag, handle_signals, run
from motiond.daemon.service import Goto, RequestRejected
from motiond.daemon.startup import StartupError
from motiond.sim_backend.clock import VirtualClock
from tests.daemon.ideal_bus import IdealServoBus
from tests.daemon.rig_support import ideal_buses, load


class Harness:
    def __init__(self, rig: RigConfig | str = "luxo") -> None:
        self.rig = load(rig) if isinstance(rig, str) else rig
        self.clock = VirtualClock()
        self.buses = ideal_buses(self.rig, self.clock)
        self.stop = StopFlag()
        self.service: LoopService | None = None
        self.stop_requested_at = float("nan")

    def make(self, name: str) -> ServoBus:
        return self.buses[name]

    def run(self, on_tick: object) -> RunResult:
        def ready(service: LoopService, loop: ControlLoop) -> None:
            self.service = service

        return run(
            self.rig,
            self.make,
            self.clock.now,
            self.clock.advance_to,
            self.stop,
            on_ready=ready,
            on_tick=on_tick,  # type: ignore[arg-type]
            announce=lambda text: None,
        )

    def joint(self, name: str) -> float:
        j = self.rig.joints[name]
        assert j.servo is not None
        s = self.rig.servos[j.servo]
        bus = self.buses[s.bus]
        return j.joint_from_servo(float(bus.position[bus.ids.index(s.id)]))


def test_a_stop_request_parks_then_turns_torque_off_in_time() -> None:
    h = Harness()

    def on_tick(loop: ControlLoop) -> None:
        if loop.tick_count == 50:
            h.stop.request("SIGTERM")
            h.stop_requested_at = h.clock.now()

    result = h.run(on_tick)
    assert result.code == 0
    assert result.reason == "SIGTERM"
    for name, q in h.rig.shutdown.park.items():
        assert h.joint(name) == pytest.approx(q, abs=1e-3), name
    bus = h.buses["main"]
    assert not bus.torque_on.any()
    elapsed = h.clock.now() - h.stop_requested_at
    assert h.rig.shutdown.park_duration <= elapsed < h.rig.shutdown.timeout


def test_shutdown_then_hold_keeps_torque_and_disarms_the_bus_watchdog() -> None:
    rig = load("luxo")
    rig = dataclasses.replace(rig, shutdown=dataclasses.replace(rig.shutdown, then="hold"))
    h = Harness(rig)

    def on_tick(loop: ControlLoop) -> None:
        if loop.tick_count == 10:
            h.stop.request("SIGINT")

    h.run(on_tick)
    bus = h.buses["main"]
    assert bus.torque_on.all()
    assert bus.bus_watchdog == 0.0  # else the servos would stop 100 ms after we exit


def test_an_exception_in_a_tick_runs_the_same_shutdown_and_exits_1() -> None:
    h = Harness()

    def boom(q: object, qd: object, qdd: object, out: object) -> None:
        raise ZeroDivisionError("a bug in a controller")

    def on_tick(loop: ControlLoop) -> None:
        if loop.tick_count == 20:
            loop.feedforward_model = boom
        elif loop.tick_count == 21:
            loop.feedforward_model = lambda q, qd, qdd, out: None  # only one bad tick

    result = h.run(on_tick)
    assert result.code == 1
    assert "ZeroDivisionError" in result.reason
    for name, q in h.rig.shutdown.park.items():
        assert h.joint(name) == pytest.approx(q, abs=1e-3), name
    assert not h.buses["main"].torque_on.any()


def test_a_persistent_exception_turns_torque_off_at_once() -> None:
    h = Harness()

    def boom(q: object, qd: object, qdd: object, out: object) -> None:
        raise RuntimeError("always")

    def on_tick(loop: ControlLoop) -> None:
        if loop.tick_count == 20:
            loop.feedforward_model = boom

    result = h.run(on_tick)
    assert result.code == 1
    assert result.ticks <= 22
    assert not h.buses["main"].torque_on.any()


def test_a_second_stop_request_skips_the_park() -> None:
    h = Harness()
    before: list[float] = []

    def on_tick(loop: ControlLoop) -> None:
        if loop.tick_count == 10:
            h.stop.request("SIGINT")
            before.append(h.joint("shoulder"))
        if loop.tick_count == 12:
            h.stop.request("SIGINT")

    result = h.run(on_tick)
    assert result.ticks <= 14
    assert h.joint("shoulder") == pytest.approx(before[0], abs=0.02)  # did not park
    assert not h.buses["main"].torque_on.any()


def test_sigint_and_sigterm_reach_the_stop_flag() -> None:
    flag = StopFlag()
    with handle_signals(flag):
        signal.raise_signal(signal.SIGTERM)
        signal.raise_signal(signal.SIGINT)
    assert flag.reason == "SIGTERM"
    assert flag.count == 2
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_missing_servo_at_startup_leaves_no_torque_on() -> None:
    h = Harness("hand")
    bus: IdealServoBus = h.buses["main"]
    bus.silent.add(17)
    with pytest.raises(StartupError, match="servo ID 17"):
        h.run(lambda loop: None)
    assert not bus.torque_on.any()
    assert not bus.opened


def test_clients_are_answered_and_refused_after_exit() -> None:
    h = Harness()
    answers: list[object] = []

    def on_tick(loop: ControlLoop) -> None:
        assert h.service is not None
        if loop.tick_count == 5:
            answers.append(h.service.submit(Goto({"head": 0.2}, duration=0.2)))
        if loop.tick_count == 100:
            h.stop.request("stop")

    h.run(on_tick)
    assert h.service is not None
    first = answers[0]
    assert first.result(timeout=0).accepted  # type: ignore[attr-defined]
    late = h.service.submit(Goto({"head": 0.1}))
    assert not late.result(timeout=0).accepted
    assert "stopped" in late.result(timeout=0).reason
    with pytest.raises(RequestRejected, match="outside the joint's limits"):
        h.service.submit(Goto({"head": 9.0}))
    with pytest.raises(RequestRejected, match="unknown joint"):
        h.service.submit(Goto({"nose": 0.0}))
    seq, log = h.service.events_since(0)
    assert seq == log[-1].seq
    assert [e.seq for e in log] == sorted(e.seq for e in log)
    assert log[-1].kind == "state"
    assert log[-1].data["state"] == "stopped"
    assert h.service.events_since(seq) == (seq, ())
    snap = h.service.snapshot()
    assert snap["state"] == "stopped"
    with pytest.raises(TypeError):
        snap["state"] = "running"  # type: ignore[index]
    assert np.isfinite(snap["joints"]["head"]["position"])
