"""The daemon end to end on the real drivers and the simulated servos, in virtual time."""

from __future__ import annotations

from concurrent.futures import Future

import pytest

from motiond.daemon.control_loop import ControlLoop, JointStatus
from motiond.daemon.loop_service import LoopService
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.runner import StopFlag
from motiond.daemon.service import CommandOutcome, Goto
from motiond.sim_backend.faults import Fault, FaultKind
from tests.daemon.rig_support import load
from tests.daemon.sim_support import SimRig, without_feedforward

START = {1: 0.2, 2: -0.3, 3: 0.4, 4: 0.1}  # shaft angles at power-up [rad]


def servos_only() -> RigConfig:
    """Luxo's four servos without the lamp (``SimRig`` without physics: nothing to lift), so
    with feedforward off — its gravity offsets τ/K would move servos that carry no load.
    The tests below that use it are about faults, watchdogs and exit paths, not tracking."""
    return without_feedforward(load("luxo"))


def test_luxo_comes_up_without_a_jolt_and_does_a_goto() -> None:
    # Servos only, from arbitrary shaft angles (a physics rig starts at its homes): there is no
    # gravity to compensate, so feedforward is off — its offsets would move the servos.  Arming
    # under gravity with feedforward: test_luxo_under_gravity_arms_at_its_present_pose_….
    sim = SimRig(servos_only(), START)
    stop = StopFlag()
    first: dict[str, float] = {}
    answers: list[Future[CommandOutcome]] = []

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        if loop.state.tick_count == 1:
            first.update({n: sim.shaft(n) for n in loop.state.names})
        if loop.state.tick_count == 100:
            for n in loop.state.names:  # 0.5 s with torque on, nothing asked: nothing moved
                assert sim.shaft(n) == pytest.approx(first[n], abs=2e-3), n
            answers.append(service.submit(Goto({"shoulder": 0.6}, duration=1.0)))
        if loop.state.tick_count == 400:
            stop.request("test done")

    sim.run(on_tick, stop)
    elbow = load("luxo").joints["elbow"]
    assert first["elbow"] == pytest.approx(elbow.joint_from_servo(0.4), abs=2e-3)
    assert answers[0].result(timeout=0).accepted
    assert sim.loop is not None
    assert sim.loop.state.q[sim.loop.state.names.index("shoulder")] != pytest.approx(-0.3, abs=0.1)


def test_sigkill_leaves_the_servos_to_their_bus_watchdog() -> None:
    # A killed daemon sends nothing more (no exit path runs): the XL330s' Bus Watchdog
    # (100 ms, armed at start-up) must stop the motion in progress.
    sim = SimRig(servos_only(), START)
    loop, scheduler = sim.bring_up()
    future: Future[CommandOutcome] = Future()
    loop.take_commands = lambda: [(Goto({"base_yaw": 2.0}, duration=1.0), future)]
    loop.tick(scheduler.wait())
    loop.take_commands = list
    assert future.result(timeout=0).accepted
    for _ in range(60):  # 0.3 s into the 1 s move: the servo is moving fast
        loop.tick(scheduler.wait())
    line = sim.lines["main"]
    servo = line.servo(1).firmware
    assert abs(servo.velocity) > 1.0
    tripped_before: bool = servo.watchdog_tripped
    assert not tripped_before
    killed_at = sim.clock.now()
    sim.clock.advance_to(killed_at + 0.5)
    line.run_until(sim.clock.now())
    tripped_after: bool = servo.watchdog_tripped
    assert tripped_after
    assert abs(servo.velocity) < 0.05
    stopped_at = servo.position
    sim.clock.advance_to(killed_at + 1.5)
    line.run_until(sim.clock.now())
    assert servo.position == pytest.approx(stopped_at, abs=1e-3)  # it stays stopped
    assert load("luxo").joints["base_yaw"].joint_from_servo(servo.position) < 1.5  # short of 2


def test_a_silent_servo_is_held_others_keep_working() -> None:
    # Servos only, feedforward off: this checks the exit path's park pose to 0.03 rad, and
    # under gravity without feedforward Luxo's position-mode XL330 shoulder sags ~0.06 rad
    # there (0.07 N·m to hold even with its spring, against a stiffness K ≈ 1.2 N·m/rad).
    sim = SimRig(servos_only(), START)
    stop = StopFlag()
    seen: list[int] = []

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        t = loop.state.time
        if loop.state.tick_count == 10:
            sim.lines["main"].faults.add(Fault(FaultKind.SILENT, servo_id=4, at=t, until=t + 0.5))
        if loop.state.tick_count == 40:
            seen.append(int(loop.state.status[loop.state.names.index("head")]))
            service.submit(Goto({"shoulder": 0.5}, duration=0.5))
        if loop.state.tick_count == 300:
            seen.append(int(loop.state.status[loop.state.names.index("head")]))
            shoulder.append(sim.shaft("shoulder"))
            stop.request("done")

    shoulder: list[float] = []
    result = sim.run(on_tick, stop)
    assert seen == [JointStatus.STALE, JointStatus.OK]
    assert shoulder[0] == pytest.approx(0.5, abs=0.02)  # moved while the head was silent
    assert result.code == 0
    # and the exit path parked it (luxo.yaml: shoulder -30°) before torque off
    assert sim.shaft("shoulder") == pytest.approx(-0.5236, abs=0.03)
    assert not sim.lines["main"].servo(2).torque_on


def test_a_hardware_error_is_rebooted_and_rearmed_on_the_simulator() -> None:
    sim = SimRig(servos_only(), START)
    stop = StopFlag()
    status: list[int] = []

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        t = loop.state.time
        if loop.state.tick_count == 10:
            sim.lines["main"].faults.add(Fault(FaultKind.HARDWARE_ERROR, servo_id=3, at=t))
        if loop.state.tick_count == 400:
            status.append(int(loop.state.status[loop.state.names.index("elbow")]))
            status.append(int(sim.lines["main"].servo(3).torque_on))
            # What the reboot reset in RAM is back: the Bus Watchdog (20 ms units) and the
            # health read's Indirect Address map (else it reads 0 V, 0 °C as if measured).
            servo = sim.lines["main"].servo(3)
            watchdog.append(int(servo.table.get("Bus Watchdog")))
            health.append((float(loop.state.voltage[2]), float(loop.state.temperature[2])))
            stop.request("done")

    watchdog: list[int] = []
    health: list[tuple[float, float]] = []
    sim.run(on_tick, stop)
    assert status == [JointStatus.OK, 1]
    assert watchdog == [round(sim.rig.watchdog.bus_watchdog / 0.02)]
    assert health[0][0] == pytest.approx(sim.lines["main"].servo(3).firmware.supply, abs=0.1)
    assert health[0][1] > 5.0
    assert sim.service is not None
    _, log = sim.service.events_since(0)
    kinds = [(e.kind, e.data.get("fault")) for e in log]
    assert ("fault", "hardware_error") in kinds
    assert ("fault_cleared", "hardware_error") in kinds


def test_an_unplugged_port_is_retried_and_the_rig_rearmed() -> None:
    sim = SimRig(servos_only(), START)
    stop = StopFlag()
    status: list[list[int]] = []

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        t = loop.state.time
        if loop.state.tick_count == 10:
            sim.lines["main"].faults.add(Fault(FaultKind.UNPLUG, at=t, until=t + 1.0))
        if loop.state.tick_count in (100, 500):
            status.append([int(s) for s in loop.state.status])
        if loop.state.tick_count == 500:
            stop.request("done")

    result = sim.run(on_tick, stop)
    assert status[0] == [JointStatus.LOST] * 4
    assert status[1] == [JointStatus.OK] * 4
    assert result.code == 0


def test_luxo_under_gravity_arms_at_its_present_pose_and_falls_when_torque_goes_off() -> None:
    sim = SimRig(load("luxo"), physics=True)
    stop = StopFlag()
    at_torque_on: list[tuple[int, int]] = []

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        if loop.state.tick_count == 1:
            for sid in (1, 2, 3, 4):
                table = sim.lines["main"].servo(sid).table
                at_torque_on.append((table.get("Goal Position"), table.get("Present Position")))
        if loop.state.tick_count == 100:
            stop.request("done")

    result = sim.run(on_tick, stop)
    assert result.code == 0
    # the goal written before torque-on is the present pose (within the lamp's motion in the
    # few ms between that write and the read here: a handful of encoder ticks, not a leap)
    for goal, present in at_torque_on:
        assert abs(goal - present) < 40, (goal, present)  # 40 ticks = 3.5°
    # after the exit path the servos are limp: the simulated lamp falls under gravity (the
    # shade, which no spring carries: at the park pose the shoulder's spring balances the arm)
    line = sim.lines["main"]
    before = sim.shaft("head")
    sim.clock.advance(1.0)
    line.run_until(sim.clock.now())
    assert not any(line.servo(sid).torque_on for sid in (1, 2, 3, 4))
    assert abs(sim.shaft("head") - before) > 0.05


@pytest.mark.parametrize(
    ("kind", "reaction"),
    [
        (FaultKind.SILENT, {"stale"}),
        (FaultKind.LATE, {"stale"}),  # a late reply spoils the group read: every joint stale
        (FaultKind.CORRUPT, {"stale"}),
        (FaultKind.TRUNCATE, {"stale"}),
        (FaultKind.STRAY_STATUS, set()),  # the drivers drop it: nothing to react to
        (FaultKind.HARDWARE_ERROR, {"hardware_error"}),  # rebooted and re-armed
        (FaultKind.WATCHDOG_TRIP, {"hardware_error"}),  # likewise
    ],
)
def test_fault_matrix_on_the_head_during_a_motion(kind: FaultKind, reaction: set[str]) -> None:
    """Each fault kind on one servo during a motion: the daemon stays up, the other joints
    take and reach a new goal once the fault is over (a late or corrupted reply can spoil the
    whole group read, which holds every joint for those ticks), the faulted joint ends
    healthy or reported.  Under gravity, with the rig's feedforward (a rebooted head drops
    while its torque is off and is re-armed where it lies)."""
    sim = SimRig(load("luxo"), physics=True)
    stop = StopFlag()
    seen: dict[str, object] = {}

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        t = loop.state.time
        if loop.state.tick_count == 10:
            service.submit(Goto({"shoulder": 0.5, "elbow": -0.5}, duration=1.0))
        if loop.state.tick_count == 40:
            until = None if kind in (FaultKind.HARDWARE_ERROR, FaultKind.WATCHDOG_TRIP) else t + 0.3
            sim.lines["main"].faults.add(Fault(kind, servo_id=4, at=t, until=until))
        if loop.state.tick_count == 200:  # after the fault window: the other joints work
            seen["second"] = service.submit(Goto({"shoulder": 0.5, "elbow": -0.5}, duration=1.0))
        if loop.state.tick_count == 500:
            seen["shoulder"] = sim.shaft("shoulder")
            seen["elbow"] = sim.shaft("elbow")
            seen["head"] = JointStatus(int(loop.state.status[loop.state.names.index("head")])).name
            seen["state"] = loop.state.phase.value
            stop.request("done")

    result = sim.run(on_tick, stop)
    assert result.code == 0, result.reason
    assert seen["state"] == "running"
    second = seen["second"]
    assert isinstance(second, Future)
    assert second.result(timeout=0).accepted
    assert seen["shoulder"] == pytest.approx(0.5, abs=0.03)
    assert seen["elbow"] == pytest.approx(-0.5, abs=0.03)
    assert sim.service is not None
    _, log = sim.service.events_since(0)
    raised = {e.data["fault"] for e in log if e.kind == "fault" and e.data.get("joint") == "head"}
    cleared = {
        e.data["fault"] for e in log if e.kind == "fault_cleared" and e.data.get("joint") == "head"
    }
    # At least the documented reaction; a silent servo that the drivers took out of the group
    # may also trip its Bus Watchdog meanwhile, which is then found and cleared by a reboot.
    assert reaction <= raised <= reaction | {"hardware_error"}
    assert cleared == raised  # every reaction ends with the joint healthy again
    assert seen["head"] == "OK"


@pytest.mark.parametrize("kind", [FaultKind.VOLTAGE, FaultKind.BROWNOUT])
def test_a_supply_failure_estops_the_rig(kind: FaultKind) -> None:
    sim = SimRig(servos_only(), START)
    stop = StopFlag()
    seen: dict[str, object] = {}

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        t = loop.state.time
        if loop.state.tick_count == 40:
            sim.lines["main"].faults.add(Fault(kind, at=t, until=t + 0.3, voltage=3.0))
        if loop.state.tick_count == 300:
            seen["state"] = loop.state.phase.value
            seen["torque"] = [sim.lines["main"].servo(i).torque_on for i in (1, 2, 3, 4)]
            stop.request("done")

    result = sim.run(on_tick, stop)
    assert result.code == 0
    assert seen["state"] == "estop"
    assert seen["torque"] == [False] * 4  # luxo: then: torque_off


def test_shutdown_then_hold_leaves_the_servos_holding_with_the_watchdog_disarmed() -> None:
    import dataclasses

    rig = load("luxo")
    rig = dataclasses.replace(rig, shutdown=dataclasses.replace(rig.shutdown, then="hold"))
    # Servos only, feedforward off: the park pose is checked to 0.02 rad; under gravity without
    # feedforward Luxo's XL330 shoulder sags ~0.06 rad there (0.07 N·m at K ≈ 1.2 N·m/rad).
    sim = SimRig(without_feedforward(rig), START)
    stop = StopFlag()

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        if loop.state.tick_count == 20:
            stop.request("SIGTERM")

    assert sim.run(on_tick, stop).code == 0
    line = sim.lines["main"]
    sim.clock.advance(1.0)  # the daemon is gone; a second later …
    line.run_until(sim.clock.now())
    for sid in (1, 2, 3, 4):
        servo = line.servo(sid)
        assert servo.torque_on
        assert servo.table.get("Bus Watchdog") == 0
        assert not servo.firmware.watchdog_tripped
    for name, q in rig.shutdown.park.items():  # … still holding the park pose
        assert sim.shaft(name) == pytest.approx(q, abs=0.02), name


def test_a_slow_api_start_does_not_trip_the_bus_watchdog() -> None:
    # Starting the API server takes real time; it happens before torque-on, so the servos'
    # 100 ms Bus Watchdog never sees a gap between arming and the first tick.
    from motiond.daemon.runner import run

    sim = SimRig(servos_only(), START)
    stop = StopFlag()
    logs: list[LoopService] = []

    def slow_start(service: LoopService) -> None:
        logs.append(service)
        sim.clock.advance(1.5)  # a second and a half to bring the server up

    def on_tick(loop: ControlLoop) -> None:
        if loop.state.tick_count == 100:
            stop.request("done")

    result = run(
        sim.rig,
        sim.make_bus,
        sim.clock.now,
        sim.clock.advance_to,
        stop,
        on_service=slow_start,
        on_tick=on_tick,
        announce=lambda text: None,
    )
    assert result.code == 0
    _, log = logs[0].events_since(0)
    assert not [e for e in log if e.kind == "fault"], [e.data for e in log if e.kind == "fault"]


def test_the_same_delay_after_torque_on_would_trip_it() -> None:
    # The contrast that makes the test above meaningful: 1.5 s of silence after arming.
    from motiond.daemon.runner import run

    sim = SimRig(servos_only(), START)
    stop = StopFlag()
    logs: list[LoopService] = []

    def slow_ready(service: LoopService, loop: ControlLoop) -> None:
        logs.append(service)
        sim.clock.advance(1.5)

    def on_tick(loop: ControlLoop) -> None:
        if loop.state.tick_count == 400:  # cleared and re-armed after reboot.settle (0.1 s)
            stop.request("done")

    run(
        sim.rig,
        sim.make_bus,
        sim.clock.now,
        sim.clock.advance_to,
        stop,
        on_ready=slow_ready,
        on_tick=on_tick,
        announce=lambda text: None,
    )
    _, log = logs[0].events_since(0)
    tripped = [e for e in log if e.kind == "fault" and "Bus Watchdog" in e.data["message"]]
    # every servo stopped itself; the loop saw a host stall (all four at once), cleared their
    # watchdogs and re-armed them — one fault for the bus, no reboot
    [stall] = tripped
    assert stall.data["fault"] == "host_stall"
    assert set(stall.data["joints"]) == {"base_yaw", "shoulder", "elbow", "head"}
    assert {e.data["joint"] for e in log if e.kind == "fault_cleared"} == {
        "base_yaw",
        "shoulder",
        "elbow",
        "head",
    }
