"""The servo actions' port retry, torque-off of a faulted joint and a port lost while every
joint is off: the cases the mutation run (tests/bench/mutation_run.py) found unchecked.

Oracles: docs/configuration.md's ``watchdog.port_retry`` — a lost port is reopened every
``port_retry`` seconds; docs/operations.md — "torque on (goal := present, off joints only;
faulted ones refuse)" and a faulted joint is re-armed by ``Reset`` only, so a torque-off must
not turn a disabled joint into an ``off`` one that the next torque-on would arm; a port that
goes while the rig is torqued off is as lost as one that goes while it runs, and an arm
that meets a lost port leaves its joint lost (loop_servos.py:61, run of seed 23); a torque-on
re-arms the off joints only, so joints already on mid-motion get the very goals they would
without it (loop_servos.py:108, run of seed 24); an e-stop holds stiff with ``shutdown.then:
hold`` and goes limp with ``torque_off`` (:143).  Two paths the loop's fast set never ran
(seed 26, commit 26a655b): a torque-on arms an off joint at the pose it was moved to by hand
(:108-109); a torque-on the servo refuses is a ``servo_error`` that disables the joint until
``Reset`` arms it (:84-85).  Wave 3: an arm that cannot set goal := present (a non-finite
present position) is that joint's ``servo_error`` too, the others armed and the loop running
on (:62, the RuntimeError of goal := present).  Ideal servos in virtual time
(tests/daemon/ideal_bus.py).  A torque-off turns off a joint that is stale at that moment too,
and it stays off when its data returns (:113; the bug this found is fixed).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pytest

from motiond.daemon.control_loop import JointStatus, LoopPhase
from motiond.daemon.service import EStop, Reset, Torque
from motiond.drivers import DriverError
from tests.daemon.rig_support import Running, load, start

FloatArray = npt.NDArray[np.float64]


def faults(run: Running) -> list[dict[str, object]]:
    """The loop's ``fault`` events from now on."""
    out: list[dict[str, object]] = []

    def keep(tick: int, t: float, kind: str, data: object) -> int:
        if kind == "fault":
            out.append(dict(data))  # type: ignore[call-overload]
        return 0

    run.loop.log_event = keep
    return out


@pytest.mark.parametrize("rig", ["luxo", "hand"])
def test_a_lost_port_is_reopened_every_port_retry(rig: str) -> None:
    run = start(rig)
    run.run_for(0.2)
    bus = run.buses["main"]
    attempts: list[float] = []
    real_open = bus.open

    def counted_open() -> None:
        attempts.append(run.clock.now())
        real_open()

    bus.open = counted_open  # type: ignore[method-assign]
    bus.unplugged = True
    lost_at = run.clock.now()
    run.run_for(2.3)
    retry = run.rig.watchdog.port_retry
    period = run.rig.loop.period
    assert np.all(run.loop.state.status == JointStatus.LOST)
    expected = int(2.3 / retry)
    assert expected - 1 <= len(attempts) <= expected + 1, attempts
    assert attempts[0] - lost_at == pytest.approx(retry, abs=2 * period)
    gaps = np.diff(attempts)
    np.testing.assert_allclose(gaps, retry, atol=2 * period)
    bus.unplugged = False
    run.run_for(retry + 0.2)
    assert np.all(run.loop.state.status == JointStatus.OK)  # and re-armed once it is back


def test_a_torque_off_leaves_a_disabled_joint_disabled_and_torque_on_refuses_it() -> None:
    run = start("luxo")
    bus = run.buses["main"]
    s = run.loop.state
    k = s.names.index("elbow")
    bus.temperature[k] = run.rig.safety.temperature_shutdown + 1
    run.run_for(0.5)
    assert s.status[k] == JointStatus.DISABLED
    bus.temperature[k] = 35.0  # cooled down: still disabled until Reset
    run.run_for(0.5)
    assert run.send(Torque(False)).accepted
    assert s.status[k] == JointStatus.DISABLED  # not "off": a fault is not cleared by a torque-off
    others = [i for i in range(len(s.names)) if i != k]
    assert np.all(s.status[others] == JointStatus.OFF)
    refused = run.send(Torque(True))
    assert not refused.accepted
    assert refused.reason == "cannot enable: elbow faulted; reset first"
    assert not bus.torque_on.any()  # nothing armed, the faulted joint least of all


def test_a_port_lost_while_every_joint_is_off_is_lost_and_retried() -> None:
    run = start("luxo")
    s = run.loop.state
    assert run.send(Torque(False)).accepted
    assert np.all(s.status == JointStatus.OFF)
    log = faults(run)
    bus = run.buses["main"]
    bus.unplugged = True
    run.run_for(0.2)
    assert np.all(s.status == JointStatus.LOST)
    assert [f["fault"] for f in log] == ["port_lost"]
    bus.unplugged = False
    run.run_for(run.rig.watchdog.port_retry + 0.2)
    assert not np.any(s.status == JointStatus.LOST)  # reopened


def test_arming_a_joint_whose_port_is_gone_leaves_it_lost_not_ok() -> None:
    # docs/operations.md: a lost port's joints are "lost" until it is reopened, re-verified
    # and re-armed; an arm that meets the lost port (torque on, between two reads) fails.
    run = start("luxo")
    s = run.loop.state
    assert run.send(Torque(False)).accepted
    log = faults(run)
    bus = run.buses["main"]
    bus.unplugged = True
    k = s.names.index("elbow")
    assert run.loop.servos.arm(k) is False
    assert np.all(s.status == JointStatus.LOST)
    assert [f["fault"] for f in log] == ["port_lost"]
    assert not bus.torque_on.any()


def events(run: Running) -> list[tuple[str, dict[str, object]]]:
    """The loop's events from now on: (kind, data)."""
    out: list[tuple[str, dict[str, object]]] = []

    def keep(tick: int, t: float, kind: str, data: object) -> int:
        out.append((kind, dict(data)))  # type: ignore[call-overload]
        return 0

    run.loop.log_event = keep
    return out


def _goals_with_torque_on_mid_motion(torque_on: bool) -> tuple[list[FloatArray], str]:
    """luxo moving its elbow by 0.3 rad over 1 s; 0.3 s in, a ``Torque(True)`` to every joint
    (all ``ok``) — or an ordinary tick; the goals the bus received, and the command's outcome."""
    run = start("luxo")
    run.run_for(0.2)
    s = run.loop.state
    k = s.names.index("elbow")
    out = run.loop.motions.goto(
        {"elbow": float(s.ref[k]) + 0.3}, 1.0, "minimum_jerk", s.time, "goto", "client"
    )
    assert out.accepted, out.reason
    run.run_for(0.3)
    assert np.all(s.status == JointStatus.OK)
    reason = ""
    if torque_on:
        outcome = run.send(Torque(True))
        assert outcome.accepted
        reason = outcome.reason
    else:
        run.step()
    run.run_for(0.3)
    return run.buses["main"].goal_log, reason


def test_torque_on_leaves_joints_already_on_as_they_are_mid_motion() -> None:
    # docs/operations.md: torque on sets "goal := present" for the off joints only; joints
    # already on — here every one, the elbow 0.3 s into a 1 s move — are not re-armed: the
    # goals the servos receive are those of the same run without the command, write for write.
    with_command, reason = _goals_with_torque_on_mid_motion(True)
    without, _ = _goals_with_torque_on_mid_motion(False)
    assert reason == "torque on"
    assert len(with_command) == len(without)
    for n, (a, b) in enumerate(zip(with_command, without, strict=True)):
        assert np.array_equal(a, b), (n, a, b)


def test_an_estop_with_then_hold_keeps_every_joint_stiff_at_its_present_pose() -> None:
    # docs: EStop is "torque off (or hold, per config) at once"; with shutdown.then: hold the
    # servos keep their torque and hold where they are, the joints stay ok; with torque_off
    # every servo goes limp.
    for then in ("hold", "torque_off"):
        rig = load("luxo")
        run = start(dataclasses.replace(rig, shutdown=dataclasses.replace(rig.shutdown, then=then)))
        run.run_for(0.2)
        s = run.loop.state
        bus = run.buses["main"]
        k = s.names.index("elbow")
        out = run.loop.motions.goto(
            {"elbow": float(s.ref[k]) + 0.3}, 1.0, "minimum_jerk", s.time, "goto", "client"
        )
        assert out.accepted, out.reason
        run.run_for(0.3)
        assert run.send(EStop()).accepted
        at = bus.position.copy()
        run.run_for(0.5)
        assert s.phase is LoopPhase.ESTOP
        if then == "hold":
            assert bus.torque_on.all()
            assert np.all(s.status == JointStatus.OK)
            np.testing.assert_allclose(bus.position, at, atol=0.01)  # held where it was
        else:
            assert not bus.torque_on.any()
            assert np.all(s.status == JointStatus.OFF)


def test_torque_on_re_arms_an_off_joint_at_the_pose_it_was_moved_to() -> None:
    """docs/operations.md: torque on sets "goal := present" for the off joints: a joint turned
    off and moved by hand is armed where it now is, without a jolt back.  The head, limp,
    is pushed 0.4 rad; after ``Torque(True)`` its servo is on, the goals it is sent are that
    new pose, and it stays there; the loop holds it there, ``ok``."""
    # seed 26 (fast-set gap): loop_servos.py:108-109, the arm of an off joint at torque-on
    run = start("luxo")
    run.run_for(0.2)
    s = run.loop.state
    bus = run.buses["main"]
    i = s.names.index("head")
    k = bus.ids.index(run.rig.servos["head"].id)
    assert run.send(Torque(False, ("head",))).accepted
    assert s.status[i] == JointStatus.OFF
    assert not bus.torque_on[k]
    bus.position[k] += 0.4  # moved by hand while limp
    run.run_for(0.1)
    moved = float(bus.position[k])
    writes = len(bus.goal_log)
    outcome = run.send(Torque(True))
    assert (outcome.accepted, outcome.reason) == (True, "torque on")
    assert s.status[i] == JointStatus.OK
    assert bus.torque_on.all()
    run.run_for(0.3)
    assert [g[k] for g in bus.goal_log[writes:]] == [moved] * (len(bus.goal_log) - writes)
    assert float(bus.position[k]) == pytest.approx(moved, abs=1e-9)
    assert s.hold[i] == pytest.approx(run.joint_position("head"), abs=1e-9)


def test_a_torque_on_the_servo_refuses_disables_its_joint_until_reset_arms_it() -> None:
    """docs/operations.md: "a servo operation fails (torque, reboot) | a ``servo_error`` fault
    on that joint, never an exception of the loop …; ``fault_cleared`` when the joint is next
    armed".  The elbow's torque-on fails on the bus: the elbow is disabled (its servo stays
    limp), the other joints are armed; ``Reset`` arms it once the servo takes it."""
    # seed 26 (fast-set gap): loop_servos.py:84-85, a failed arm disables the joint
    run = start("luxo")
    run.run_for(0.2)
    s = run.loop.state
    bus = run.buses["main"]
    i = s.names.index("elbow")
    sid = run.rig.servos["elbow"].id
    k = bus.ids.index(sid)
    assert run.send(Torque(False)).accepted
    real_enable = bus.enable_torque
    refusing = [True]

    def enable_torque(ids: Sequence[int] | None = None) -> None:
        if refusing[0] and ids is not None and sid in ids:
            raise DriverError("Torque Enable did not read back 1", bus="main", servo_id=sid)
        real_enable(ids)

    bus.enable_torque = enable_torque  # type: ignore[method-assign]
    log = events(run)
    assert run.send(Torque(True)).accepted
    assert s.status[i] == JointStatus.DISABLED
    assert not bus.torque_on[k]
    others = [n for n in range(len(s.names)) if n != i]
    assert np.all(s.status[others] == JointStatus.OK)
    assert [(d["joint"], d["fault"]) for kind, d in log if kind == "fault"] == [
        ("elbow", "servo_error")
    ]
    [fault] = [d for kind, d in log if kind == "fault"]
    assert str(fault["message"]).startswith("torque on failed: bus main, servo ID 3: Torque")
    run.run_for(0.2)
    assert s.status[i] == JointStatus.DISABLED  # a fault: no re-arm by itself
    refusing[0] = False
    assert run.send(Reset()).accepted
    run.run_for(0.1)
    assert s.status[i] == JointStatus.OK
    assert bus.torque_on[k]
    assert {"joint": "elbow", "fault": "servo_error"} in [
        d for kind, d in log if kind == "fault_cleared"
    ]


def test_arming_a_joint_whose_present_position_is_not_finite_is_its_fault_not_the_loops() -> None:
    """A torque-on of an off joint whose servo reports a non-finite present position cannot
    set goal := present: the arm fails as that joint's ``servo_error`` (naming the servo and
    the value), the joint is disabled and its servo never gets torque — while the other joints
    are armed and the loop runs on.

    Oracle: docs/operations.md — arming is "goal := present, then torque on" (no jolt), and a
    failed servo operation is that joint's fault, never the loop's."""
    # wave 3 read-through: loop_servos.py:62 'except (DriverError, RuntimeError)' (the
    # RuntimeError of BusGroup.hold_at_present), :84-85
    run = start("luxo")
    run.run_for(0.1)
    s = run.loop.state
    assert run.send(Torque(False)).accepted
    bus = run.buses["main"]
    k = s.names.index("elbow")
    slot = int(list(run.loop.buses.joint_indices("main")).index(k))
    bus.position[slot] = np.nan  # the servo reports a non-finite present position
    run.run_for(0.05)
    assert s.status[k] == JointStatus.OFF
    log = faults(run)
    outcome = run.send(Torque(True))
    assert outcome.accepted, outcome.reason
    [fault] = log
    assert (fault["joint"], fault["fault"]) == ("elbow", "servo_error")
    message = str(fault["message"])
    assert message.startswith(f"torque on failed: servo {bus.ids[slot]} on bus main"), message
    assert "present position is not finite (nan)" in message, message
    assert s.status[k] == JointStatus.DISABLED
    assert not bus.torque_on[slot]
    others = [i for i in range(len(s.names)) if i != k]
    assert [JointStatus(int(s.status[i])) for i in others] == [JointStatus.OK] * len(others)
    assert all(bus.torque_on[j] for j in range(len(bus.ids)) if j != slot)
    run.run_for(0.1)  # the loop runs on
    assert s.phase is LoopPhase.RUNNING


def test_a_torque_off_turns_off_a_joint_that_is_stale_at_that_moment_too() -> None:
    """A ``Torque(False)`` to the whole rig while the elbow's servo is briefly silent (its
    joint ``stale``): the elbow goes limp with the rest — its servo is sent the torque off (a
    servo whose replies are lost may still listen) — and stays ``off`` when its data returns,
    until a torque-on.

    Oracle: docs/operations.md — ``Torque`` turns torque off; its ``motiond torque-off``
    section sends it to silent servos too ("a servo whose replies are lost may still listen"),
    and the loop's own e-stop turns ok and stale joints off alike."""
    # wave 3 read-through: loop_servos.py:113 'if s.status[i] == JointStatus.OK'
    run = start("luxo")
    run.run_for(0.2)
    s = run.loop.state
    bus = run.buses["main"]
    i = s.names.index("elbow")
    slot = int(list(run.loop.buses.joint_indices("main")).index(i))
    bus.silent.add(bus.ids[slot])
    run.run_for(0.1)
    assert s.status[i] == JointStatus.STALE
    assert run.send(Torque(False)).accepted
    bus.silent.clear()
    run.run_for(0.2)
    assert not bus.torque_on.any(), bus.torque_on
    assert np.all(s.status == JointStatus.OFF), s.status


def test_a_rebooted_servo_that_refuses_its_torque_on_is_disabled_not_left_rebooting() -> None:
    """The elbow's servo is rebooted for an overload; once it answers again the loop re-arms
    it, and the torque-on fails on the bus: a ``servo_error``, the joint ``disabled`` (limp,
    waiting for ``Reset``) — not left ``rebooting`` with nothing more to wait for."""
    # seed 29: loop_servos.py:84 'status != LOST' -> '> LOST' (a failed arm from rebooting)
    run = start("luxo")
    run.run_for(0.3)
    s = run.loop.state
    bus = run.buses["main"]
    i = s.names.index("elbow")
    sid = run.rig.servos["elbow"].id
    real_enable = bus.enable_torque

    def enable_torque(ids: Sequence[int] | None = None) -> None:
        if ids is not None and sid in ids:
            raise DriverError("Torque Enable did not read back 1", bus="main", servo_id=sid)
        real_enable(ids)

    bus.enable_torque = enable_torque  # type: ignore[method-assign]
    log = events(run)
    bus.raise_error(sid, 0x20)  # overload, seen at the next health read
    for _ in range(round(0.5 * run.rig.loop.rate)):
        run.step()
        if bus.reboots:
            break
    assert bus.reboots == [sid]
    assert s.status[i] == JointStatus.REBOOTING
    run.run_for(run.rig.safety.reboot_settle + 0.5)  # answering again: the re-arm fails
    assert s.status[i] == JointStatus.DISABLED, s.status
    assert ("elbow", "servo_error") in [(d["joint"], d["fault"]) for k, d in log if k == "fault"]
