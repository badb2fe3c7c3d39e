"""A supply dip, on the real drivers and the simulated servos, in virtual time: e-stop, the
servos' latched input-voltage error, and the way back with ``Reset`` (docs/operations.md
"Faults").

The oracle is the simulator's side: each servo's supply, its latched Hardware Error Status,
its Torque Enable, and the Reboot instructions it received (counted at the servo, not from the
daemon's log).  The servos are XL330s: Shutdown (63) = 53 includes the input-voltage bit, and
the bit stays latched until a reboot (PROTOCOL.md 3.3).
"""

from __future__ import annotations

from concurrent.futures import Future
from typing import Any

import numpy as np
import pytest

from motiond.daemon.control_loop import ControlLoop, JointStatus, LoopPhase
from motiond.daemon.loop_service import LoopService
from motiond.daemon.runner import StopFlag
from motiond.daemon.service import CommandOutcome, Goto, Reset
from motiond.sim_backend.faults import Fault, FaultKind
from motiond.sim_backend.servo import SimServo
from tests.daemon.rig_support import load
from tests.daemon.sim_support import SimRig, without_feedforward

START = {1: 0.2, 2: -0.3, 3: 0.4, 4: 0.1}  # shaft angles at power-up [rad]
IDS = (1, 2, 3, 4)
DIP_AT = 40  # the tick the supply drops
LOW = 3.0  # [V] below luxo.yaml's voltage.shutdown_below (3.5 V), above the XL330's brown-out


def count_reboots(servo: SimServo, into: list[float]) -> None:
    """Record the simulated time of every reboot ``servo`` performs (its own method wrapped:
    the servo is the oracle of what reached it)."""
    reboot = servo.reboot

    def counted(t: float) -> None:
        into.append(t)
        reboot(t)

    servo.reboot = counted  # type: ignore[method-assign]


@pytest.mark.parametrize(
    ("kind", "dip"),
    [(FaultKind.VOLTAGE, 2.0), (FaultKind.BROWNOUT, 0.05)],
    ids=["voltage-2s", "brownout-50ms"],
)
def test_a_supply_dip_estops_and_reset_brings_the_rig_back_once_the_supply_is(
    kind: FaultKind, dip: float
) -> None:
    sim = SimRig(without_feedforward(load("luxo")), START)
    stop = StopFlag()
    seen: dict[str, Any] = {"during": None, "after": None}
    reboots: dict[int, list[float]] = {i: [] for i in IDS}
    estops_after_reset: list[int] = []
    refusals: list[str] = []
    back: dict[str, float] = {}

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        line = sim.lines["main"]
        t = loop.state.time
        if loop.state.tick_count == 1:
            for i in IDS:
                count_reboots(line.servo(i), reboots[i])
        if loop.state.tick_count == DIP_AT:
            line.faults.add(Fault(kind, at=t, until=t + dip, voltage=LOW))
        supply_low = line.servo(1).firmware.supply < 4.0
        if supply_low:
            back.pop("at", None)
        elif loop.state.tick_count > DIP_AT and "at" not in back:
            back["at"] = t  # the simulated supply is back (end of the dip)
        if kind is FaultKind.VOLTAGE and loop.state.tick_count == DIP_AT + 100:
            assert supply_low
            seen["during"] = service.submit(Reset())  # the supply still low: refused
        # Reset as an impatient user does: every tick from the moment the supply is back
        # until one is accepted — while the servos still hold their latched input-voltage bit
        # and before the daemon has read the supply again.
        pending = seen["after"]
        if isinstance(pending, Future) and pending.done() and "reset_tick" not in seen:
            outcome: CommandOutcome = pending.result()
            if outcome.accepted:
                seen["reset_tick"] = outcome.tick
            else:
                refusals.append(outcome.reason)
                pending = seen["after"] = None
        if "at" in back and pending is None and len(refusals) < 200:
            seen["after"] = service.submit(Reset())
        reset = "reset_tick" in seen
        if (
            reset
            and loop.state.tick_count > seen["reset_tick"]
            and loop.state.phase is LoopPhase.ESTOP
        ):
            estops_after_reset.append(loop.state.tick_count)
        all_ok = loop.state.phase is LoopPhase.RUNNING and bool(
            np.all(loop.state.status == JointStatus.OK)
        )
        if reset and seen.get("ok_at") is None and all_ok:
            seen["ok_at"] = t
            seen["goto"] = service.submit(Goto({"shoulder": 0.3, "elbow": 0.5}, duration=1.0))
        if seen.get("ok_at") is not None and t > seen["ok_at"] + 1.5 and "end" not in seen:
            seen["end"] = {
                "state": loop.state.phase.value,
                "status": [JointStatus(int(s)).name for s in loop.state.status],
                "torque": [line.servo(i).torque_on for i in IDS],
                "errors": [line.servo(i).firmware.hardware_error for i in IDS],
                "shoulder": sim.shaft("shoulder"),
                "elbow": sim.shaft("elbow"),
            }
            stop.request("done")
        if t > 20.0 and not stop.reason:
            stop.request("timed out")

    result = sim.run(on_tick, stop)
    assert result.code == 0, result.reason
    assert sim.service is not None
    _, log = sim.service.events_since(0)
    assert result.reason == "done", [(e.tick, e.kind, dict(e.data)) for e in log]

    # the dip e-stopped the rig (voltage fault) and cut every servo's torque
    assert any(e.kind == "fault" and e.data["fault"] == "voltage" for e in log)
    assert any(e.kind == "state" and e.data["state"] == "estop" for e in log)
    if kind is FaultKind.VOLTAGE:
        during = seen["during"]
        assert isinstance(during, Future)
        refused: CommandOutcome = during.result(timeout=0)
        assert not refused.accepted
        assert "3.00 V" in refused.reason, refused.reason
        assert "restore" in refused.reason, refused.reason
    after = seen["after"]
    assert isinstance(after, Future)
    assert after.result(timeout=0).accepted
    # refused only until the daemon has read the supply since it came back, saying what it
    # knows: no reading since the e-stop (a brown-out's silent servos), or the last reading —
    # taken during the dip, when the 5 Hz health read last came before the supply's return
    assert len(refusals) < 100, refusals  # within 0.5 s: the health read runs at 5 Hz
    for r in refusals:
        assert r.startswith("no servo has reported its supply since") or (
            r.startswith(f"the supply reads {LOW:.2f} V") and "restore" in r
        ), r

    # no servo was rebooted into the low supply: one reboot each, after the supply was back
    assert "at" in back
    for i in IDS:
        assert len(reboots[i]) == 1, (i, reboots[i])
        assert reboots[i][0] >= back["at"], (i, reboots[i], back["at"])
    # a reset never e-stops the rig again from the servos' latched bits
    assert estops_after_reset == []
    end = seen["end"]
    assert end["state"] == "running"
    assert end["status"] == ["OK"] * 4
    assert end["torque"] == [True] * 4  # the simulator's Torque Enable
    assert end["errors"] == [0] * 4  # and its Hardware Error Status
    goto = seen["goto"]
    assert isinstance(goto, Future)
    assert goto.result(timeout=0).accepted
    assert end["shoulder"] == pytest.approx(0.3, abs=0.03)
    assert end["elbow"] == pytest.approx(0.5, abs=0.03)


def test_a_servo_waiting_for_its_supply_is_not_re_armed_by_a_reopened_port() -> None:
    # docs/operations.md: a servo whose input-voltage bit alone is latched waits, rebooting,
    # for a health reading taken since; a lost port is reopened and its joints re-armed at
    # the present pose — but not this one: its servo keeps the error (a Torque Enable write
    # would not take, PROTOCOL.md 3.3) and it is rebooted first.  The oracle is the servo:
    # the Torque Enable writes and the reboots it receives.
    sim = SimRig(without_feedforward(load("luxo")), START)
    loop, scheduler = sim.bring_up()
    s = loop.state

    def run(ticks: int) -> list[int]:
        seen = []
        for _ in range(ticks):
            loop.tick(scheduler.wait())
            seen.append(int(s.status[i]))
        return seen

    i = int(loop.buses.joint_indices("main")[1])
    run(40)
    line = sim.lines["main"]
    servo = line.servo(2)
    reboots: list[float] = []
    count_reboots(servo, reboots)
    torque_on: list[float] = []  # when Torque Enable = 1 reached the servo
    write = servo.write

    def spy(address: int, data: bytes, t: float) -> Any:
        if address == servo.table.spec.item("Torque Enable").address and data[:1] == b"\x01":
            torque_on.append(t)
        return write(address, data, t)

    servo.write = spy  # type: ignore[method-assign]
    t = sim.clock.now()
    line.faults.add(Fault(FaultKind.HARDWARE_ERROR, servo_id=2, bits=0x01, at=t))
    run(3)
    assert s.status[i] == JointStatus.REBOOTING
    assert s.health[i].waiting_for_supply
    t = sim.clock.now()
    line.faults.add(Fault(FaultKind.UNPLUG, at=t, until=t + 0.3))
    lost = run(round((0.3 + loop.state.rig.watchdog.port_retry) * loop.state.rig.loop.rate))
    assert JointStatus.LOST in lost
    after = run(200)
    assert reboots, "the waiting servo was never rebooted"
    assert len(reboots) == 1
    seen = lost + after
    back = [st for st in seen[seen.index(JointStatus.LOST) :] if st != JointStatus.LOST]
    assert back[0] == JointStatus.REBOOTING, back[:5]  # reopened: still waiting, not ok
    assert [x for x in torque_on if x < reboots[0]] == []  # no torque-on into its shutdown
    assert s.status[i] == JointStatus.OK  # re-armed after its reboot
    assert servo.table.get("Torque Enable") == 1
