"""The fault stage's edges the seed-24 mutation run (tests/bench/mutation_run.py) found
unchecked: a stale fault stays open while its servo stays silent (loop_faults.py:193); a host
stall again before the re-arm is a host stall again, and the re-arm waits ``reboot.settle``
from the latest clear (:241–243), and a cable pulled as its trips are cleared is a lost port
(:241 ``is not``); the host-stall message gives the configured Bus Watchdog in
ms (:271); ``Reset`` after an input-voltage e-stop waits for a supply reading taken since
(:287); a servo waiting for its supply rejoins only on a health reading taken since (:394),
waits on while that reading is still low (:397), and is rebooted at once when another error
bit comes up (:400); a non-finite reference is held at the last finite goal and cleared at the
next tick (:458, :501); a port found again during an e-stop with ``then: torque_off`` leaves
its joints limp (:555); a servo's own Bus Watchdog trip is named in its fault (:568); the
reboot budget counts the reboots within ``reboot.window`` of now, late in a run too (:326); a
servo missing a few reads within ``stale_after`` is not stale (:173); one low supply reading
does not stop the rig, most do (:286); a servo rebooted during an e-stop with ``then:
torque_off`` comes back limp (:530); a host stall during one servo's reboot is not reported
as one for servos that were rebooted (:242 ``<=``).  (Line
numbers of commit f07573f.)  Seed 26 (commit 26a655b): two of luxo's four servos resetting
(torque off, unasked) within 1 s are half of them — a brown-out, e-stop; 1.5 s apart they are
each their own reset (:208); a host stall on buses of two servos each is a host stall, no
reboot (:236); a lost port is retried at the very tick ``port_retry`` after it was lost (:542);
a servo already waiting for its supply is not counted again in the brown-out count (:149); a
failed reboot is a ``servo_error`` cleared when the joint is next armed (loop_servos.py:64).
Paths the fault stage's fast set never ran (seed 26): a supply out of range while parking
turns torque off at once (:306-310); a stale tick during the park does not cancel it (:180);
a lost second bus is reopened while the first runs on (:547-548); a non-finite measurement
is a stale ``non_finite`` fault naming its servo and bus (:178-187, :432-445); a non-finite
feedforward names its cause, raised once while it lasts (:482-492, :499) — the last two are
also in tests/daemon/test_nan_guard.py, which is outside this stage's fast set.  And: a lost
bus's retry leaves another bus's limp (``off``) joints alone (:547, ``off`` > ``lost``); two
resets exactly 1 s apart are within the brown-out window (:207 ``<=``).  Wave 3: a host
stall past ``stale_after`` makes a silent servo's joint stale only once two reads in a row
missed it (:179 ``>= STALE_READS``, :62); a servo rebooted once its supply is back says so,
with the reading, in its fault (:342 at seed 28); the one servo of a bus tripping its Bus
Watchdog is its own hardware error, not a host stall (:236).

Oracles: docs/operations.md's fault table — "``fault_cleared`` and back to ``ok`` when fresh
data arrives"; a host stall's joints "re-arm at their present pose once a health reading
after ``reboot.settle`` shows the trip gone", a stall again before that re-arm being handled
the same way, never as the servos' hardware error; "Reset after a supply dip" — refused
"until a servo has reported its supply since"; a servo waiting for its supply acts on "a
health reading taken since" only; a non-finite command "never sent … ``fault_cleared`` at the
first tick whose command is finite".  The servos are the ideal bus (tests/daemon/ideal_bus.py;
with the drivers' alert path where error bits come with state reads) or, for the host stall,
the real drivers on the simulated servos (their own reboot counts and Bus Watchdog; for the
resets, the simulator's brown-out below the servo's logic reset level).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from motiond.daemon.control_loop import ControlLoop, JointStatus, LoopPhase
from motiond.daemon.loop_service import LoopService
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_loader import load_rig
from motiond.daemon.runner import StopFlag
from motiond.daemon.scheduler import TickScheduler
from motiond.daemon.service import EStop, Reset, Shutdown, Torque
from motiond.drivers import DriverError
from motiond.sim_backend.faults import Fault, FaultKind
from tests.daemon import rig_support
from tests.daemon.rig_support import Running, load, start
from tests.daemon.sim_support import SimRig, without_feedforward
from tests.daemon.test_brownout import RESET_LEVEL
from tests.daemon.test_brownout import run as run_sim
from tests.daemon.test_mutants_fault_stage import _AlertingBus
from tests.daemon.test_nan_guard import Rig, _start_nan_motion
from tests.daemon.test_supply_recovery import IDS, START, count_reboots

FloatArray = npt.NDArray[np.float64]
INPUT_VOLTAGE = 0x01  # Hardware Error Status bit 0: input voltage (latched until a reboot)
WATCHDOG_TRIPPED = 0x100  # the drivers' finding: the servo's Bus Watchdog expired
TORQUE_LOST = 0x200  # the drivers' finding: back from a silence with torque off, unasked


def logged(run: Running) -> list[tuple[int, str, dict[str, Any]]]:
    """The loop's events from now on: (tick, kind, data)."""
    out: list[tuple[int, str, dict[str, Any]]] = []

    def keep(tick: int, t: float, kind: str, data: Any) -> int:
        out.append((tick, kind, dict(data)))
        return 0

    run.loop.log_event = keep
    return out


def servo_of(run: Running, joint: str) -> tuple[int, int, int]:
    """Joint ``joint``'s loop index, its servo's index on bus ``main`` and its servo ID."""
    j = run.rig.joints[joint]
    assert j.servo is not None
    sid = run.rig.servos[j.servo].id
    return run.loop.state.names.index(joint), run.buses["main"].ids.index(sid), sid


def counting_reboots(
    sim: SimRig, buses: dict[str, tuple[int, ...]] | None = None
) -> tuple[dict[int, list[float]], Callable[[ControlLoop], None]]:
    """The simulated servos' own reboot times per servo ID (``buses``: the IDs on each bus,
    luxo's four on ``main`` by default) — the servos are the oracle of what reached them — and
    the hook an ``on_tick`` calls first: it starts the count at tick 1 (the lines exist once
    the runner has opened the buses)."""
    on = buses or {"main": IDS}
    reboots: dict[int, list[float]] = {i: [] for ids in on.values() for i in ids}

    def count(loop: ControlLoop) -> None:
        if loop.state.tick_count == 1:
            for bus, ids in on.items():
                for i in ids:
                    count_reboots(sim.lines[bus].servo(i), reboots[i])

    return reboots, count


def test_a_stale_fault_stays_open_while_its_servo_stays_silent() -> None:
    run = start("luxo")
    run.run_for(0.2)
    log = logged(run)
    s = run.loop.state
    i, _, sid = servo_of(run, "elbow")
    bus = run.buses["main"]
    bus.silent.add(sid)
    for _ in range(round(0.4 * run.rig.loop.rate)):  # silent for 0.4 s: stale, and stays so
        run.step()
        assert not [d for _, kind, d in log if kind == "fault_cleared"], log
    assert s.status[i] == JointStatus.STALE
    [(stale_tick, fault)] = [(k, d) for k, kind, d in log if kind == "fault"]
    assert (fault["joint"], fault["fault"]) == ("elbow", "stale")
    bus.silent.discard(sid)
    back = s.tick_count
    run.run_for(0.1)
    assert s.status[i] == JointStatus.OK
    cleared = [(k, d) for k, kind, d in log if kind == "fault_cleared"]
    assert cleared == [(back, {"joint": "elbow", "fault": "stale"})], log
    assert stale_tick < back


def test_a_stall_again_before_the_re_arm_clears_the_trips_again_and_re_arms_after_it() -> None:
    # docs/operations.md: after a host stall "the joints hold, rebooting, and re-arm at their
    # present pose once a health reading after reboot.settle shows the trip gone"; the host
    # stalling again before that re-arm is a host stall again (trips cleared, no reboot).
    # With a settle of 0.5 s, the second stall 0.2 s after the first: the re-arm comes a
    # settle after the second clear.  The servos' own reboots are counted at the servo.
    settle, gap, freeze = 0.5, 0.2, 0.15  # [s]; freeze > luxo's watchdog.bus_watchdog 0.1 s
    rig = without_feedforward(load("luxo"))
    rig = dataclasses.replace(rig, safety=dataclasses.replace(rig.safety, reboot_settle=settle))
    assert rig.watchdog.bus_watchdog < freeze
    rate = rig.loop.rate
    first = 300
    second = first + round(gap * rate)
    sim = SimRig(rig, START)
    stop = StopFlag()
    reboots, count = counting_reboots(sim)
    rebooting_at_second: list[bool] = []

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        s = loop.state
        count(loop)
        if s.tick_count in (first, second):
            if s.tick_count == second:  # still held from the first stall, not re-armed yet
                rebooting_at_second.extend(s.status == JointStatus.REBOOTING)
            sim.clock.advance(freeze)  # the host froze: nothing goes out
        if s.tick_count == second + round(3 * settle * rate):
            stop.request("done")

    result = sim.run(on_tick, stop)
    assert result.code == 0, result.reason
    assert sim.service is not None
    _, log = sim.service.events_since(0)
    assert rebooting_at_second == [True] * 4
    stalls = [e.tick for e in log if e.kind == "fault" and e.data["fault"] == "host_stall"]
    assert len(stalls) == 2, [(e.tick, e.kind, dict(e.data)) for e in log]
    assert first <= stalls[0] <= first + 2, stalls
    assert second <= stalls[1] <= second + 2, stalls
    others = [dict(e.data) for e in log if e.kind == "fault" and e.data["fault"] != "host_stall"]
    assert not others  # no hardware error, no reboot, nothing disabled
    assert all(not r for r in reboots.values()), reboots
    cleared = [e.tick for e in log if e.kind == "fault_cleared" and e.data["fault"] == "host_stall"]
    assert len(cleared) == 4, cleared
    for tick in cleared:  # a settle after the second stall (not the first), then the next read
        assert stalls[1] + settle * rate <= tick <= stalls[1] + (settle + 0.25) * rate, cleared


@pytest.mark.parametrize(("period", "ms"), [(0.1, "100"), (1.0, "1000"), (2.54, "2540")])
def test_the_host_stall_fault_names_the_bus_watchdog_in_ms(period: float, ms: str) -> None:
    # docs/operations.md: "Frequent stalls: … lengthen watchdog.bus_watchdog" — the fault says
    # how long the servos went without a packet: the configured Bus Watchdog (Dynamixel X:
    # 20 ms units up to 2.54 s), in ms.
    rig = load("luxo")
    rig = dataclasses.replace(rig, watchdog=dataclasses.replace(rig.watchdog, bus_watchdog=period))
    run = start(rig)
    run.run_for(0.1)
    log = logged(run)
    bus = run.buses["main"]
    for sid in bus.ids:
        bus.raise_error(sid, WATCHDOG_TRIPPED)
    run.run_for(1.0 / run.rig.loop.status_rate + 0.05)  # a health read
    [stall] = [d for _, kind, d in log if kind == "fault" and d["fault"] == "host_stall"]
    assert f"tripped its Bus Watchdog ({ms} ms without a packet)" in str(stall["message"])


def alerting(monkeypatch: pytest.MonkeyPatch) -> tuple[Running, _AlertingBus]:
    """luxo on ideal buses with the drivers' alert path (error bits with every state read,
    voltage only with a health read), run 0.3 s: every servo's supply read at 5 V."""
    monkeypatch.setattr(rig_support, "IdealServoBus", _AlertingBus)
    run = start("luxo")
    bus = run.buses["main"]
    assert isinstance(bus, _AlertingBus)
    run.run_for(0.3)
    return run, bus


def test_reset_after_an_input_voltage_estop_waits_for_a_supply_reading_taken_since(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # docs/operations.md "Reset after a supply dip": refused "after a supply e-stop, until a
    # servo has reported its supply since".  Two of luxo's four servos latch their
    # input-voltage bit (seen at once, with the state reads); no health reply arrives since:
    # the last voltages (5 V, inside 3.5–6.2 V) are from before the dip and say nothing now.
    run, bus = alerting(monkeypatch)
    s = run.loop.state
    bus.health_lost = set(bus.ids)
    bus.voltage[:] = 3.0  # the dip, not read yet
    for sid in bus.ids[:2]:
        bus.raise_error(sid, INPUT_VOLTAGE)
    run.step(2)
    assert s.phase is LoopPhase.ESTOP
    since = s.supply_fault_at
    assert np.all(s.status_stamp < since)  # every supply reading is from before the dip
    refused = run.send(Reset())
    assert not refused.accepted
    assert refused.reason.startswith(
        f"no servo has reported its supply since it left 3.5–6.2 V at t = {since:.3f} s"
    ), refused.reason
    assert s.phase is LoopPhase.ESTOP  # nothing changed
    bus.health_lost.clear()  # read again: still low
    run.run_for(0.25)
    low = run.send(Reset())
    assert not low.accepted
    assert low.reason.startswith("the supply reads 3.00 V, outside 3.5–6.2 V"), low.reason
    bus.voltage[:] = 5.0  # the supply is back, and read
    run.run_for(0.25)
    assert run.send(Reset()).accepted
    assert run.loop.state.phase is LoopPhase.RUNNING


def test_a_servo_waiting_for_its_supply_rejoins_only_on_a_health_reading_taken_since(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # docs/operations.md / loop_faults.py: a servo whose input-voltage bit alone is latched
    # waits, rebooting, until it "answers with a health reading taken since" — then it rejoins
    # if the error is gone (power-cycled by the dip: no reboot).  Here the bit goes (the state
    # reads say so) while its health replies are lost: no supply or temperature reading since,
    # so it stays limp and waiting; once one arrives it rejoins, without a reboot.
    run, bus = alerting(monkeypatch)
    s = run.loop.state
    i, k, sid = servo_of(run, "elbow")
    bus.health_lost.add(sid)
    bus.raise_error(sid, INPUT_VOLTAGE)
    run.step(2)
    assert s.status[i] == JointStatus.REBOOTING
    assert s.health[i].waiting_for_supply
    log = logged(run)
    del bus.hardware_error[sid]  # power-cycled by the dip: back without the bit
    run.run_for(0.6)
    assert s.hardware_error[i] == 0  # the state reads show the bit gone ...
    assert s.age[i] <= run.rig.safety.stale_after  # ... from a servo that answers
    assert s.status[i] == JointStatus.REBOOTING
    assert s.health[i].waiting_for_supply
    assert not bus.torque_on[k]  # no health reading since: not re-armed
    assert not [d for _, kind, d in log if kind == "fault_cleared"], log
    bus.health_lost.clear()
    run.run_for(0.3)
    assert s.status[i] == JointStatus.OK
    assert bus.torque_on[k]
    assert bus.reboots == []
    assert [d for _, kind, d in log if kind == "fault_cleared"] == [
        {"joint": "elbow", "fault": "hardware_error"}
    ]


def test_a_joint_held_after_a_non_finite_reference_is_cleared_next_tick_and_moves_again() -> None:
    # docs/operations.md: a non-finite reference is "never sent: … gives that servo its last
    # finite goal …  At that tick the joint holds there", with "fault_cleared at the first
    # tick whose command is finite" — the next one, since the joint holds finitely — and a
    # new motion from the held pose is then accepted and starts without a jump.
    rig = Rig("luxo")
    rig.step(10)
    loop, s = rig.loop, rig.loop.state
    i = s.names.index("elbow")
    bus, k, _ = rig.servo("elbow")
    at_tick = s.tick_count + 4
    _start_nan_motion(rig, ("elbow",), 5 * s.dt - 1e-9, "position")  # NaN from its 5th tick
    rig.step(at_tick - s.tick_count)
    last_finite = float(bus.goals[-1][k])  # the motion's last goal (joint units at the seam)
    rig.step(1)  # the NaN tick: the guard holds the servo at its last finite goal
    [(tick, fault)] = [(t, d) for t, d in rig.entries("fault") if d["fault"] == "non_finite"]
    assert (tick, fault["what"]) == (at_tick, "reference")
    assert bus.goals[-1][k] == last_finite
    assert s.hold[i] == last_finite  # the loop holds where the servo does
    assert s.command[i] == last_finite
    rig.step(1)
    assert rig.entries("fault_cleared") == [
        (at_tick + 1, {"joint": "elbow", "fault": "non_finite"})
    ]
    assert s.ref[i] == last_finite
    assert bus.goals[-1][k] == last_finite
    out = loop.motions.goto(
        {"elbow": last_finite + 0.2}, 1.0, "minimum_jerk", s.time, "goto", "client"
    )
    assert out.accepted, out.reason
    before = len(bus.goals)
    rig.step(50)
    rig.assert_every_write_finite()
    steps = np.diff([last_finite] + [g[k] for g in bus.goals[before:]])
    bound = rig.rig.joints["elbow"].limits.velocity * s.dt
    assert np.all(np.abs(steps) <= bound + 1e-12), steps  # from the held pose, within limits
    assert bus.goals[-1][k] > last_finite + 0.01  # and it moves


def test_a_servo_waiting_for_a_supply_still_low_waits_on_and_is_rebooted_once_it_is_back(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # docs/operations.md: the input-voltage bit alone "stays latched in the servo until a
    # reboot … its reboot waits — no reboot spent — until the servo answers with a health
    # reading taken since, its own supply reading inside the shutdown band".  Health readings
    # since the wait at 3.0 V (below luxo's 3.5 V) with the bit still latched: it waits on —
    # limp, not re-armed, nothing cleared; at 5.0 V it is rebooted once and re-armed.
    run, bus = alerting(monkeypatch)
    s = run.loop.state
    i, k, sid = servo_of(run, "elbow")
    bus.voltage[k] = 3.0  # its own supply dipped (its bus-mates' did not: no e-stop)
    bus.raise_error(sid, INPUT_VOLTAGE)
    run.step(2)
    assert s.health[i].waiting_for_supply
    log = logged(run)
    for _ in range(round(1.0 * run.rig.loop.rate)):  # five health reads at 3.0 V
        run.step()
        assert s.status[i] == JointStatus.REBOOTING
    assert s.status_stamp[i] > s.health[i].supply_wait  # read since it began waiting
    assert s.voltage[i] == 3.0
    assert s.health[i].waiting_for_supply
    assert not bus.torque_on[k]
    assert bus.reboots == []
    assert not [d for _, kind, d in log if kind in ("fault", "fault_cleared")], log
    bus.voltage[k] = 5.0
    run.run_for(0.6)
    assert bus.reboots == [sid]
    assert s.status[i] == JointStatus.OK
    assert bus.torque_on[k]
    assert s.phase is LoopPhase.RUNNING
    # the reboot's fault says why it came now: the servo's own supply reading, back inside
    # seed 28: loop_faults.py:342 'if bits == INPUT_VOLTAGE_ERROR:' -> '<'
    [reboot] = [d for _, kind, d in log if kind == "fault"]
    assert (reboot["joint"], reboot["fault"]) == ("elbow", "hardware_error")
    assert str(reboot["message"]).endswith("(its supply back at 5.00 V); rebooting"), reboot


def test_a_servo_waiting_for_its_supply_is_rebooted_at_once_when_another_error_comes_up(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # loop_faults.py's wait: reboot "if the supply is back in range (or other error bits came
    # up)" — waiting is for the input-voltage bit alone; an overload (0x20) on top of it is
    # a hardware error now, supply low or not (docs/operations.md: rebooted within the budget).
    run, bus = alerting(monkeypatch)
    s = run.loop.state
    i, k, sid = servo_of(run, "elbow")
    bus.voltage[k] = 3.0
    bus.raise_error(sid, INPUT_VOLTAGE)
    run.run_for(0.5)
    assert s.health[i].waiting_for_supply
    assert bus.reboots == []
    log = logged(run)
    bus.raise_error(sid, INPUT_VOLTAGE | 0x20)
    run.step(2)
    assert bus.reboots == [sid]
    [fault] = [d for _, kind, d in log if kind == "fault"]
    assert (fault["joint"], fault["fault"]) == ("elbow", "hardware_error")
    assert str(fault["message"]).startswith("error bits 0x21; rebooting"), fault


def test_a_servo_tripping_its_bus_watchdog_alone_is_named_in_its_fault() -> None:
    # docs/operations.md: one servo's Bus Watchdog trip, its bus-mates fine, is that servo's
    # hardware error (rebooted); the fault says what the drivers found.
    run = start("luxo")
    run.run_for(0.1)
    log = logged(run)
    bus = run.buses["main"]
    _, _, sid = servo_of(run, "shoulder")
    bus.raise_error(sid, WATCHDOG_TRIPPED)
    run.run_for(0.3)
    [fault] = [d for _, kind, d in log if kind == "fault"]
    assert (fault["joint"], fault["fault"]) == ("shoulder", "hardware_error")
    assert fault["message"] == "Bus Watchdog tripped; rebooting", fault
    assert bus.reboots == [sid]


def test_a_port_reopened_during_an_estop_with_then_torque_off_leaves_the_joints_limp() -> None:
    # docs/operations.md: after an e-stop with shutdown.then: torque_off the joints stay limp
    # until Reset; a lost port found again meanwhile is re-verified, but its joints are not
    # re-armed (limp, "off") — a torque-on now would stiffen an e-stopped rig.
    run = start("luxo")
    assert run.rig.shutdown.then == "torque_off"
    run.run_for(0.2)
    s = run.loop.state
    bus = run.buses["main"]
    assert run.send(EStop()).accepted
    assert not bus.torque_on.any()
    bus.unplugged = True
    run.run_for(0.1)
    assert np.all(s.status == JointStatus.LOST)
    bus.unplugged = False
    run.run_for(run.rig.watchdog.port_retry + 0.2)
    assert np.all(s.status == JointStatus.OFF)
    assert not bus.torque_on.any()
    assert s.phase is LoopPhase.ESTOP


def test_a_servo_failing_again_and_again_is_disabled_after_its_reboot_budget_late_in_a_run() -> (
    None
):
    # docs/configuration.md safety.reboot: more than ``attempts`` reboots within ``window``
    # disable the joint (torque off, reset to re-arm).  luxo: 2 within 10 s; the servo's
    # overload will not clear, 5 s into the run (the budget is about the reboots' ages, not
    # about the run's clock).
    run = start("luxo")
    assert (run.rig.safety.reboot_attempts, run.rig.safety.reboot_window) == (2, 10.0)
    run.run_for(5.0)
    log = logged(run)
    i, _, sid = servo_of(run, "elbow")
    bus = run.buses["main"]
    bus.raise_error(sid, 0x20, persistent=True)
    run.run_for(3.0)
    assert bus.reboots == [sid, sid]
    assert run.loop.state.status[i] == JointStatus.DISABLED
    faults = [str(d["message"]) for _, kind, d in log if kind == "fault"]
    assert faults[-1].startswith("error bits 0x20 after 2 reboot(s); joint disabled"), faults


def test_reboots_older_than_the_window_are_forgotten() -> None:
    # The same budget: two reboots early in the run, a third error 12 s later (past the 10 s
    # window of both): rebooted again, not disabled.
    run = start("luxo")
    i, _, sid = servo_of(run, "elbow")
    bus = run.buses["main"]
    run.run_for(0.3)
    for _ in range(2):
        bus.raise_error(sid, 0x20)
        run.run_for(0.4)  # rebooted (the error clears) and re-armed
        assert run.loop.state.status[i] == JointStatus.OK
    assert bus.reboots == [sid, sid]
    run.run_for(12.0)
    bus.raise_error(sid, 0x20)
    run.run_for(0.4)
    assert bus.reboots == [sid, sid, sid]
    assert run.loop.state.status[i] == JointStatus.OK


def test_a_cable_pulled_while_a_second_host_stall_is_cleared_is_a_lost_port_reopened_once() -> None:
    # docs/operations.md: a host stall's trips are cleared on the bus; a port lost meanwhile
    # is "a port_lost fault naming the bus; its joints lost …; reopened every
    # watchdog.port_retry, re-verified and re-armed at the present pose (fault_cleared)".
    # The host stalls twice, 0.2 s apart (the joints still held from the first); the cable
    # comes out (for 0.3 s) just as the second stall's trips are being cleared: the joints are
    # lost — not a host stall of a bus the loop cannot reach — and once the cable is back the
    # port is reopened, the trips cleared by its re-verification, the joints re-armed.
    from motiond import drivers
    from motiond.sim_backend.faults import Fault, FaultKind

    rig = without_feedforward(load("luxo"))
    rig = dataclasses.replace(rig, safety=dataclasses.replace(rig.safety, reboot_settle=0.5))
    rate = rig.loop.rate
    first, second, pulled_for = 300, 340, 0.3
    sim = SimRig(rig, START)
    made: dict[str, drivers.Bus] = {}
    make = sim.make_bus

    def keep(name: str) -> drivers.Bus:
        made[name] = make(name)
        return made[name]

    sim.make_bus = keep  # type: ignore[method-assign]
    stop = StopFlag()
    reboots, count = counting_reboots(sim)

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        s = loop.state
        line = sim.lines["main"]
        count(loop)
        if s.tick_count == second:
            bus = made["main"]
            real = bus.set_bus_watchdog

            def pulled(period: float | None) -> None:
                now = sim.clock.now()  # the cable comes out as the clear goes out
                line.faults.add(Fault(FaultKind.UNPLUG, at=now, until=now + pulled_for))
                bus.set_bus_watchdog = real  # type: ignore[method-assign]
                real(period)

            bus.set_bus_watchdog = pulled  # type: ignore[method-assign]
        if s.tick_count in (first, second):
            sim.clock.advance(0.15)  # the host froze (> luxo's watchdog.bus_watchdog 0.1 s)
        if s.tick_count == second + round(2.0 * rate):
            end.extend(int(x) for x in s.status)  # before the exit sequence turns them off
            stop.request("done")

    end: list[int] = []
    result = sim.run(on_tick, stop)
    assert result.code == 0, result.reason
    assert sim.service is not None
    _, log = sim.service.events_since(0)
    faults = [(e.tick, str(e.data["fault"])) for e in log if e.kind == "fault"]
    assert [f for _, f in faults] == ["host_stall", "port_lost"], faults
    lost_at = faults[1][0]
    assert second <= lost_at <= second + 2
    reopened = [e.tick for e in log if e.kind == "fault_cleared" and e.data.get("bus") == "main"]
    retry = rig.watchdog.port_retry
    assert len(reopened) == 1, reopened
    assert lost_at + pulled_for * rate < reopened[0] <= lost_at + 2 * retry * rate + 2, reopened
    assert all(not r for r in reboots.values()), reboots
    assert end == [JointStatus.OK] * 4
    line = sim.lines["main"]
    assert [line.servo(i).firmware.watchdog_tripped for i in IDS] == [False] * 4


def test_a_servo_missing_a_few_reads_within_stale_after_is_not_stale() -> None:
    # docs/operations.md: a servo is stale when its "data [is] older than safety.stale_after,
    # and missing from two state reads in a row" — both.  luxo reads every 5 ms and allows
    # 25 ms: a servo silent for three reads (15 ms) is no fault, its motion carries on —
    # also while another joint is off (the fault stage then looks at every joint each tick).
    run = start("luxo")
    run.run_for(0.2)
    s = run.loop.state
    assert run.send(Torque(False, ("head",))).accepted
    assert s.status[s.names.index("head")] == JointStatus.OFF
    i, _, sid = servo_of(run, "elbow")
    out = run.loop.motions.goto(
        {"elbow": float(s.ref[i]) + 0.3}, 1.0, "minimum_jerk", s.time, "goto", "client"
    )
    assert out.accepted, out.reason
    run.run_for(0.1)
    log = logged(run)
    bus = run.buses["main"]
    assert 3 * run.rig.loop.period < run.rig.safety.stale_after
    bus.silent.add(sid)
    run.step(3)
    assert run.loop.buses.misses[i] == 3  # three reads in a row without it
    bus.silent.discard(sid)
    run.run_for(0.2)
    assert s.status[i] == JointStatus.OK
    assert not [(k, kind, d) for k, kind, d in log if kind in ("fault", "motion")], log
    assert s.active  # the goto still runs


def test_one_servo_reading_a_low_supply_does_not_stop_the_rig_most_do() -> None:
    # docs/operations.md: the supply is "the median of the readings of the servos that
    # answer" — one odd reading does not stop the rig; three of luxo's four do.
    run = start("luxo")
    run.run_for(0.3)
    log = logged(run)
    s = run.loop.state
    bus = run.buses["main"]
    for joint in s.names:  # each servo alone reading 3.0 V (below 3.5 V)
        _, k, _ = servo_of(run, joint)
        bus.voltage[:] = 5.0
        bus.voltage[k] = 3.0
        run.run_for(0.5)  # health reads
        assert sorted(s.voltage) == [3.0, 5.0, 5.0, 5.0]
        assert s.voltage[s.names.index(joint)] == 3.0
        assert s.phase is LoopPhase.RUNNING, joint
    assert not [d for _, kind, d in log if kind == "fault"], log
    bus.voltage[:] = 3.0
    bus.voltage[0] = 5.0
    run.run_for(0.5)
    assert run.loop.state.phase is LoopPhase.ESTOP
    [fault] = [d for _, kind, d in log if kind == "fault"]
    assert str(fault["message"]) == "supply voltage 3.00 V out of range", fault


def test_a_servo_rebooted_during_an_estop_with_then_torque_off_comes_back_limp() -> None:
    # docs/operations.md: e-stop — "the servos, once rebooted, stay limp until Reset" (luxo:
    # shutdown.then torque_off): an overloaded servo rebooted as the rig is e-stopped answers
    # healthy again, its fault cleared, and stays off.
    run = start("luxo")
    assert run.rig.shutdown.then == "torque_off"
    run.run_for(0.2)
    s = run.loop.state
    i, _, sid = servo_of(run, "elbow")
    bus = run.buses["main"]
    bus.raise_error(sid, 0x20)
    for _ in range(round(0.3 * run.rig.loop.rate)):  # seen on the next health read
        if s.status[i] == JointStatus.REBOOTING:
            break
        run.step()
    log = logged(run)
    assert run.send(EStop()).accepted  # at the next tick, before its re-arm
    assert s.status[i] == JointStatus.REBOOTING
    run.run_for(0.6)  # the settle, then a health reading after it: healthy
    assert bus.reboots == [sid]
    assert s.status[i] == JointStatus.OFF
    assert not bus.torque_on.any()
    assert [d for _, kind, d in log if kind == "fault_cleared"] == [
        {"joint": "elbow", "fault": "hardware_error"}
    ]


def test_a_host_stall_during_one_servos_reboot_reports_what_was_done() -> None:
    # One servo's Bus Watchdog trips alone (its own hardware error: rebooted); the host then
    # freezes during its reboot settle and its bus-mates trip too.  The rebooting servo
    # cannot take the clear, so each trip is handled on its own (loop_faults.py's rule) —
    # and the log must say what was done: no ``host_stall`` fault ("watchdog cleared …, no
    # reboot") for servos that were rebooted, and each joint's ``fault_cleared`` names the
    # fault it raised.  The servos' own reboot counts are the oracle of what reached them.
    rig = without_feedforward(load("luxo"))
    rig = dataclasses.replace(rig, safety=dataclasses.replace(rig.safety, reboot_settle=0.5))
    sim = SimRig(rig, START)
    stop = StopFlag()
    reboots, count = counting_reboots(sim)
    froze: list[int] = []

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        s = loop.state
        line = sim.lines["main"]
        count(loop)
        if s.tick_count == 300:
            line.servo(3).firmware.force_watchdog_trip()  # the elbow's servo, alone
        if not froze and np.any(s.status == JointStatus.REBOOTING):
            froze.append(s.tick_count)
            sim.clock.advance(0.15)  # the host froze (> luxo's watchdog.bus_watchdog 0.1 s)
        if s.tick_count == 900:
            stop.request("done")

    result = sim.run(on_tick, stop)
    assert result.code == 0, result.reason
    assert sim.service is not None
    _, log = sim.service.events_since(0)
    assert froze
    rebooted = {sid for sid, r in reboots.items() if r}
    assert 3 in rebooted
    assert all(len(r) <= 1 for r in reboots.values()), reboots
    stalls = [dict(e.data) for e in log if e.kind == "fault" and e.data["fault"] == "host_stall"]
    sid_of = {n: rig.servos[j.servo].id for n, j in rig.joints.items() if j.servo is not None}
    named = {sid_of[joint] for d in stalls for joint in d["joints"]}
    assert not named & rebooted, (stalls, reboots)  # "no reboot" said of a rebooted servo
    raised: dict[str, set[str]] = {}
    for e in log:
        if e.kind == "fault" and e.data.get("joint"):
            raised.setdefault(str(e.data["joint"]), set()).add(str(e.data["fault"]))
    for d in stalls:
        for joint in d["joints"]:
            raised.setdefault(str(joint), set()).add("host_stall")
    cleared = [dict(e.data) for e in log if e.kind == "fault_cleared" and "joint" in e.data]
    assert cleared, log
    for d in cleared:
        assert d["fault"] in raised[str(d["joint"])], (d, raised)


def _two_servos_reset(apart: float) -> list[tuple[int, str, dict[str, Any]]]:
    """luxo on the real drivers and the simulated servos: the elbow's (3) and the head's (4)
    servos each brown out below their logic's reset level for 50 ms, ``apart`` seconds apart
    (each comes back clean, torque off — the drivers see it as torque lost, unasked); run
    until 2 s after the second.  The event log as (tick, kind, data)."""
    rig = without_feedforward(load("luxo"))
    sim = SimRig(rig, START)
    stop = StopFlag()
    first = 40
    second = first + round(apart * rig.loop.rate)

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        line = sim.lines["main"]
        t = loop.state.time
        for tick, sid in ((first, 3), (second, 4)):
            if loop.state.tick_count == tick:
                line.faults.add(
                    Fault(
                        FaultKind.BROWNOUT, servo_id=sid, at=t, until=t + 0.05, voltage=RESET_LEVEL
                    )
                )
        if loop.state.tick_count == second + round(2.0 * rig.loop.rate):
            stop.request("done")

    return run_sim(sim, on_tick, stop)


def test_two_of_four_servos_resetting_together_is_a_brownout() -> None:
    """Two of luxo's four servos that come back with torque off, unasked, within
    ``BROWNOUT_WINDOW`` (1 s) of each other are half the servos: a brown-out — one ``voltage``
    fault naming both, and an e-stop (docs/operations.md: "Half the servos (≥ 2) doing so
    within 1 s is a brown-out …: a ``voltage`` fault naming them and e-stop")."""
    # seed 26: loop_faults.py:208 'max(2, len(s.joints) // 2)' -> 'max(3, ...)'
    events = _two_servos_reset(0.1)
    volt = [d for _, k, d in events if k == "fault" and d.get("fault") == "voltage"]
    assert len(volt) == 1, events
    message = str(volt[0]["message"])
    assert message.startswith("2 servos reset within 1 s ("), message
    assert "brown-out" in message
    assert [d["reason"] for _, k, d in events if k == "state" and d["state"] == "estop"] == [
        "supply voltage (brown-out)"
    ], events


def test_two_servos_resetting_further_apart_than_the_window_are_each_their_own_fault() -> None:
    """The same two resets 1.5 s apart (past ``BROWNOUT_WINDOW``): each is one servo's reset —
    rebooted and re-armed, no ``voltage`` fault, no e-stop."""
    events = _two_servos_reset(1.5)
    assert not [d for _, k, d in events if k == "fault" and d.get("fault") == "voltage"], events
    assert not [d for _, k, d in events if k == "state" and d["state"] == "estop"], events
    lost = {str(d["joint"]) for _, k, d in events if k == "fault" and "torque" in str(d["message"])}
    assert lost == {"elbow", "head"}, events


def _luxo_on_two_buses() -> RigConfig:
    """luxo with its elbow and head servos (IDs 3, 4) on an adapter of their own, ``second``:
    two buses of two servos each."""
    text = (rig_support.CONFIGS / "luxo.yaml").read_text()
    text = text.replace(
        "servos:\n",
        "  second:\n    backend: dynamixel\n    port: /dev/ttyUSB1\n    baud: 1000000\n"
        "    protocol: 2.0\n    latency: 1 ms\n    timeout: 4 ms\nservos:\n",
        1,
    )
    for servo, bus in (("base_yaw", "main"), ("shoulder", "main"), ("elbow", "second"),
                       ("head", "second")):  # fmt: skip
        text = text.replace(f"  {servo}: {{id: ", f"  {servo}: {{bus: {bus}, id: ", 1)
    rig = load_rig(text, "luxo2.yaml")
    assert [rig.servos[j.servo].id for j in rig.joints_on("second") if j.servo] == [3, 4]
    return rig


def test_a_host_stall_on_buses_of_two_servos_clears_their_trips_without_a_reboot() -> None:
    """The host freezing past the Bus Watchdog trips every servo of each bus; a bus of two
    servos, both tripped, is a host stall too (docs/operations.md: "every servo of a bus (at
    least two) tripped its Bus Watchdog … the host stalled"): one ``host_stall`` fault per bus
    naming its two joints, the trips cleared with no reboot (the simulated servos count
    none), each joint re-armed (``fault_cleared``) — not four hardware errors."""
    # seed 26: loop_faults.py:236 'len(idx) < 2' -> 'len(idx) < 3'
    rig = without_feedforward(_luxo_on_two_buses())
    rig = dataclasses.replace(rig, safety=dataclasses.replace(rig.safety, reboot_settle=0.5))
    assert rig.watchdog.bus_watchdog < 0.15
    sim = SimRig(rig, START)
    stop = StopFlag()
    reboots, count = counting_reboots(sim, {"main": (1, 2), "second": (3, 4)})
    end: list[int] = []

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        s = loop.state
        count(loop)
        if s.tick_count == 300:
            sim.clock.advance(0.15)  # the host froze (> luxo's watchdog.bus_watchdog 0.1 s)
        if s.tick_count == 300 + round(1.5 * rig.loop.rate):
            end.extend(int(x) for x in s.status)
            stop.request("done")

    result = sim.run(on_tick, stop)
    assert result.code == 0, result.reason
    assert sim.service is not None
    _, log = sim.service.events_since(0)
    faults = [dict(e.data) for e in log if e.kind == "fault"]
    stalls = sorted((str(d["bus"]), list(d["joints"])) for d in faults)
    assert stalls == [("main", ["base_yaw", "shoulder"]), ("second", ["elbow", "head"])], faults
    assert all(d["fault"] == "host_stall" for d in faults), faults
    assert all(not r for r in reboots.values()), reboots
    cleared = sorted(
        str(e.data["joint"])
        for e in log
        if e.kind == "fault_cleared" and e.data["fault"] == "host_stall"
    )
    assert cleared == ["base_yaw", "elbow", "head", "shoulder"], cleared
    assert end == [JointStatus.OK] * 4


def test_a_lost_port_is_retried_at_the_first_tick_port_retry_after_it_was_lost() -> None:
    """``watchdog.port_retry`` after the tick that lost the port, the loop reopens it (a
    retry is due when its time has come, docs/operations.md: "reopened every
    watchdog.port_retry").  At 256 Hz (a period of 1/256 s, exact in binary) from t = 1 s, a
    retry of 0.5 s falls exactly on a tick — 128 ticks on — and that is the tick of the
    reopen, not the one after."""
    # seed 26: loop_faults.py:542 't < s.retry_at' -> 't <= s.retry_at'
    rig = load("luxo")
    rig = dataclasses.replace(rig, loop=dataclasses.replace(rig.loop, rate=256.0))
    assert rig.watchdog.port_retry == 0.5
    run = start(rig)
    assert run.clock.now() < 1.0
    run.scheduler = TickScheduler(rig.loop.period, run.clock.now, run.clock.advance_to, 1.0)
    run.run_for(0.2)
    log = logged(run)
    bus = run.buses["main"]
    s = run.loop.state
    bus.unplugged = True
    run.step()
    assert np.all(s.status == JointStatus.LOST)
    [(lost_tick, fault)] = [(k, d) for k, kind, d in log if kind == "fault"]
    assert fault["fault"] == "port_lost"
    bus.unplugged = False  # back at once: the first retry finds it
    run.run_for(1.0)
    reopened = [k for k, kind, d in log if kind == "fault_cleared" and d.get("bus") == "main"]
    assert reopened == [lost_tick + 128], (lost_tick, reopened)
    assert np.all(s.status == JointStatus.OK)


def test_a_servo_already_waiting_for_its_supply_is_not_counted_again_as_a_brownout(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The brown-out count is of *new* input-voltage errors: a servo whose bit is latched and
    handled already (``rebooting``, waiting for its supply) is not counted again
    (docs/operations.md: "half the servos (≥ 2) in input-voltage shutdown at once …; servos
    already rebooting, waiting, disabled or lost are not counted again").  luxo: the elbow's
    own supply dipped (3.0 V) and it waits; 0.5 s later the head latches its bit alone — one
    new error of four, not two: it waits too, is rebooted on its 5 V reading, and the rig runs
    on (no ``voltage`` fault, no e-stop)."""
    # seed 26: loop_faults.py:149 '(... & INPUT_VOLTAGE_ERROR) & ~handled' -> '... << ~handled'
    run, bus = alerting(monkeypatch)
    s = run.loop.state
    i, k, sid = servo_of(run, "elbow")
    bus.voltage[k] = 3.0
    bus.raise_error(sid, INPUT_VOLTAGE)
    run.run_for(0.5)
    assert s.health[i].waiting_for_supply
    log = logged(run)
    h, _, head = servo_of(run, "head")
    bus.raise_error(head, INPUT_VOLTAGE)
    run.step(2)  # the bit comes with the state reads
    assert s.hardware_error[h] == INPUT_VOLTAGE
    assert s.health[h].waiting_for_supply
    run.run_for(0.6)  # its health reading (5 V): rebooted and re-armed
    assert s.phase is LoopPhase.RUNNING
    assert not [d for _, kind, d in log if kind == "fault" and d["fault"] == "voltage"], log
    assert not [d for _, kind, d in log if kind == "state"], log
    assert bus.reboots == [head]
    assert s.status[h] == JointStatus.OK
    assert s.status[i] == JointStatus.REBOOTING  # the elbow waits on at 3.0 V


def test_a_failed_reboot_is_a_servo_error_cleared_when_the_joint_is_next_armed() -> None:
    """docs/operations.md: "a servo operation fails (torque, reboot) | a ``servo_error`` fault
    on that joint …  (a failed reboot counts as a failed attempt and is tried again);
    ``fault_cleared`` when the joint is next armed".  luxo's elbow overloads; its first
    reboot is refused on the bus, the second (after the silent-servo timeout) goes through:
    the joint is re-armed, and both its faults — the ``servo_error`` and the
    ``hardware_error`` — are cleared."""
    # seed 26: loop_servos.py:64 's.health[i].op_failed = True' -> '= False'
    run = start("luxo")
    run.run_for(0.2)
    i, k, sid = servo_of(run, "elbow")
    bus = run.buses["main"]
    real_reboot = bus.reboot
    refused: list[int] = []

    def reboot_once_refused(servo_id: int) -> None:
        if not refused:
            refused.append(servo_id)
            raise DriverError("the reboot got no status packet", bus="main", servo_id=servo_id)
        real_reboot(servo_id)

    bus.reboot = reboot_once_refused  # type: ignore[method-assign]
    log = logged(run)
    bus.raise_error(sid, 0x20)
    run.run_for(2.0)
    assert refused == [sid]
    assert bus.reboots == [sid]  # the second try reached the servo
    faults = [(str(d["fault"]), str(d["message"])) for _, kind, d in log if kind == "fault"]
    assert [f for f, _ in faults] == ["hardware_error", "servo_error", "hardware_error"], faults
    assert faults[1][1].startswith("reboot failed: bus main, servo ID 3: the reboot got no"), faults
    assert run.loop.state.status[i] == JointStatus.OK
    assert bus.torque_on[k]
    cleared = [d for _, kind, d in log if kind == "fault_cleared"]
    assert cleared == [
        {"joint": "elbow", "fault": "servo_error"},
        {"joint": "elbow", "fault": "hardware_error"},
    ], cleared


def test_a_supply_out_of_range_while_parking_turns_torque_off_at_once() -> None:
    """docs/operations.md's fault table: the supply out of the shutdown band → e-stop;
    "during the exit sequence: torque off at once".  luxo parks (1.5 s); 0.3 s in, every
    servo reads 3.0 V (below 3.5 V): at that health read the servos go limp, the sequence
    ends ``stopped`` (``torque off``), the park is not finished."""
    # seed 26 (fast-set gap): loop_faults.py:306-310, a supply fault while parking
    run = start("luxo")
    run.run_for(0.3)
    s = run.loop.state
    bus = run.buses["main"]
    log = logged(run)
    assert run.send(Shutdown()).accepted
    phases = [s.phase]
    run.run_for(0.3)
    assert bus.torque_on.all()
    bus.voltage[:] = 3.0
    for _ in range(round(0.3 * run.rig.loop.rate)):  # until the next health read
        run.step()
        phases.append(s.phase)
        if phases[-1] is not LoopPhase.PARKING:
            break
    assert (phases[0], phases[-1]) == (LoopPhase.PARKING, LoopPhase.STOPPED)
    assert not bus.torque_on.any()
    assert np.all(s.status == JointStatus.OFF)
    [fault] = [d for _, kind, d in log if kind == "fault"]
    assert (fault["fault"], fault["message"]) == ("voltage", "supply voltage 3.00 V out of range")
    assert [d for _, kind, d in log if kind == "state"][-1] == {
        "state": "stopped",
        "reason": "supply voltage out of range during shutdown",
        "outcome": "torque off",
    }
    stopped_at = s.tick_count
    assert stopped_at < run.rig.shutdown.park_duration * run.rig.loop.rate  # park unfinished


def test_a_stale_tick_during_the_park_does_not_cancel_it() -> None:
    """docs/operations.md: the park "moves the joints the loop still drives — ``ok``, or
    ``stale`` for a few ticks …; a stale tick during the park does not cancel it, the joint
    holds and catches up".  The elbow's servo is silent for 50 ms (twice luxo's
    ``stale_after``) 0.3 s into the park: it is ``stale`` (a ``stale`` fault), yet the park
    runs on, every joint reaches its park pose, and the sequence ends ``torque off``."""
    # seed 26 (fast-set gap): loop_faults.py:180 'is not LoopPhase.PARKING'
    run = start("luxo")
    run.run_for(0.3)
    s = run.loop.state
    log = logged(run)
    assert run.send(Shutdown()).accepted
    run.run_for(0.3)
    i, _, sid = servo_of(run, "elbow")
    bus = run.buses["main"]
    bus.silent.add(sid)
    run.run_for(0.05)
    assert s.status[i] == JointStatus.STALE
    bus.silent.discard(sid)
    run.run_for(run.rig.shutdown.park_duration)
    assert s.phase is LoopPhase.STOPPED
    motions = [(d["motion"], d["status"]) for _, kind, d in log if kind == "motion"]
    assert motions == [("park", "started"), ("park", "finished")], motions
    assert [d["fault"] for _, kind, d in log if kind == "fault"] == ["stale"]
    assert [d for _, kind, d in log if kind == "state"][-1]["outcome"] == "torque off"
    for name, goal in run.rig.shutdown.park.items():
        assert run.joint_position(name) == pytest.approx(goal, abs=1e-3), name


def test_a_lost_second_bus_is_reopened_while_the_first_runs_on() -> None:
    """docs/operations.md: a lost port's joints are ``lost``; the port is "reopened every
    watchdog.port_retry, re-verified and re-armed" — that bus's, not the others'.  luxo on two
    buses: the second's cable is out for 0.2 s; the first bus is never reopened, the second
    is, once, and its joints are re-armed."""
    # seed 26 (fast-set gap): loop_faults.py:547-548, a bus not lost is skipped by the retry
    run = start(_luxo_on_two_buses())
    run.run_for(0.2)
    s = run.loop.state
    opened: dict[str, int] = {"main": 0, "second": 0}
    for name, bus in run.buses.items():

        def counted(name: str = name, real: Callable[[], None] = bus.open) -> None:
            opened[name] += 1
            real()

        bus.open = counted  # type: ignore[method-assign]
    log = logged(run)
    run.buses["second"].unplugged = True
    run.run_for(0.2)
    second = run.loop.buses.joint_indices("second")
    assert np.all(s.status[second] == JointStatus.LOST)
    run.buses["second"].unplugged = False
    run.run_for(run.rig.watchdog.port_retry + 0.1)
    assert opened == {"main": 0, "second": 1}
    assert np.all(s.status == JointStatus.OK)
    reopened = [d for _, kind, d in log if kind == "fault_cleared" and "bus" in d]
    assert reopened == [{"bus": "second", "fault": "port_lost"}], reopened


def test_a_non_finite_measurement_is_a_stale_fault_naming_its_servo_and_bus() -> None:
    """docs/operations.md: a non-finite measurement "goes no further: … joint ``stale``,
    motion cancelled (``non-finite measurement on head``), holds its last command — with a
    ``non_finite`` fault (``what: measurement``, the values: ``position nan``);
    ``fault_cleared`` and back to ``ok`` when the servo reports finite values".  The fault
    names where it came from (servo 4 on bus main), and the head's servo is sent the goal
    it had."""
    # seed 26 (fast-set gap): loop_faults.py:178-187, :432-445, the measurement fault
    rig = Rig("luxo")
    rig.step(10)
    s = rig.loop.state
    i = s.names.index("head")
    bus, k, sid = rig.servo("head")
    motion_id = _start_nan_motion(rig, ("head",), math.inf, "position")  # a finite motion
    rig.step(5)
    goal = bus.goals[-1][k]
    bus.nan_position.add(sid)
    at = s.tick_count
    rig.step(10)
    assert s.status[i] == JointStatus.STALE
    assert all(g[k] == goal for g in bus.goals[-9:])  # held at its last command
    [(tick, fault)] = [(t, d) for t, d in rig.entries("fault")]
    assert tick == at
    assert (fault["joint"], fault["fault"]) == ("head", "non_finite")
    assert (fault["what"], fault["source"]) == ("measurement", f"bus main, servo {sid}")
    assert str(fault["message"]).startswith(
        f"non-finite measurement from servo {sid} on bus main (position nan): its data is "
        "treated as stale"
    ), fault["message"]
    ended = [d for _, d in rig.entries("motion") if d["id"] == motion_id and d["final"]]
    assert [(d["status"], d["reason"]) for d in ended] == [
        ("cancelled", "non-finite measurement on head")
    ]
    bus.nan_position.discard(sid)
    back = s.tick_count
    rig.step(3)
    assert s.status[i] == JointStatus.OK
    assert rig.entries("fault_cleared") == [(back, {"joint": "head", "fault": "non_finite"})]


def test_a_non_finite_feedforward_names_its_cause_and_is_raised_once_while_it_lasts() -> None:
    """docs/operations.md: a non-finite command is "never sent": the servo gets its last
    finite goal, the motion driving the joint is cancelled, and one ``non_finite`` fault
    says what was not finite — here the feedforward of the shoulder (luxo-feetech: sent as
    a goal offset τ/K) while every reference is finite, so the cause named is the rig's
    kinematics/payload — raised once for the five bad ticks, ``fault_cleared`` at the first
    finite one."""
    # seed 26 (fast-set gap): loop_faults.py:482-492 (what: feedforward), :499 (an edge)
    rig = Rig("luxo-feetech")
    rig.step(10)
    loop = rig.loop
    s = loop.state
    i = s.names.index("shoulder")
    bad = range(s.tick_count + 20, s.tick_count + 25)

    def model(q: FloatArray, qd: FloatArray, qdd: FloatArray, out: FloatArray) -> None:
        out[:] = 0.01
        if s.tick_count in bad:
            out[i] = math.nan

    loop.feedforward_model = model
    out = loop.motions.goto({"shoulder": float(s.ref[i]) + 0.3}, 1.0, "minimum_jerk", s.time,
                            "goto", "client")  # fmt: skip
    assert out.accepted, out.reason
    rig.step(bad.stop + 3 - s.tick_count)
    rig.assert_every_write_finite()
    faults = rig.entries("fault")
    assert [(t, d["what"]) for t, d in faults] == [(bad.start, "feedforward")], faults
    message = str(faults[0][1]["message"])
    assert message.startswith(
        "non-finite feedforward (feedforward nan (inverse dynamics: check the rig's "
        "kinematics/payload (masses, inertias, gravity))) never sent: servo 2 holds its last "
        "finite goal"
    ), message
    assert faults[0][1]["motion_id"] == out.data["motion_id"]
    assert rig.entries("fault_cleared") == [
        (bad.stop, {"joint": "shoulder", "fault": "non_finite"})
    ]


def test_a_lost_bus_retry_leaves_the_other_buses_limp_joints_alone() -> None:
    """A lost port's retry reopens the buses whose joints are all ``lost``, nothing else: the
    first bus's joints, turned off by a client (``off``: limp on request), stay limp while
    the second bus is lost and reopened — a torque-off is lifted only by a torque-on or
    ``Reset`` (docs/operations.md: torque on sets "goal := present, off joints only")."""
    # seed 26: loop_faults.py:547 'np.all(s.status[idx] == JointStatus.LOST)' -> '>=' (off > lost)
    run = start(_luxo_on_two_buses())
    run.run_for(0.2)
    s = run.loop.state
    main = run.loop.buses.joint_indices("main")
    second = run.loop.buses.joint_indices("second")
    assert run.send(Torque(False, tuple(s.names[i] for i in main))).accepted
    assert np.all(s.status[main] == JointStatus.OFF)
    opened: list[str] = []
    for name, bus in run.buses.items():

        def counted(name: str = name, real: Callable[[], None] = bus.open) -> None:
            opened.append(name)
            real()

        bus.open = counted  # type: ignore[method-assign]
    run.buses["second"].unplugged = True
    run.run_for(0.2)
    assert np.all(s.status[second] == JointStatus.LOST)
    run.buses["second"].unplugged = False
    run.run_for(run.rig.watchdog.port_retry + 0.1)
    assert opened == ["second"]
    assert np.all(s.status[second] == JointStatus.OK)
    assert np.all(s.status[main] == JointStatus.OFF)
    assert not run.buses["main"].torque_on.any()


@pytest.mark.parametrize(("apart", "brownout"), [(256, True), (257, False)])
def test_two_resets_exactly_the_brownout_window_apart_are_a_brownout(
    monkeypatch: pytest.MonkeyPatch, apart: int, brownout: bool
) -> None:
    """docs/operations.md: "Half the servos (≥ 2) [coming back with torque off, unasked]
    within 1 s is a brown-out".  At 256 Hz from t = 1 s (a period of 1/256 s, exact in
    binary), the elbow's and the head's servos report their reset exactly 256 ticks (1 s)
    apart: within 1 s, a brown-out (e-stop); one tick more is not (each is rebooted)."""
    # seed 26: loop_faults.py:207 't - s.torque_lost_at <= BROWNOUT_WINDOW' -> '<'
    monkeypatch.setattr(rig_support, "IdealServoBus", _AlertingBus)  # the bits with each read
    rig = load("luxo")
    rig = dataclasses.replace(rig, loop=dataclasses.replace(rig.loop, rate=256.0))
    run = start(rig)
    assert run.clock.now() < 1.0
    run.scheduler = TickScheduler(rig.loop.period, run.clock.now, run.clock.advance_to, 1.0)
    run.run_for(0.3)
    bus = run.buses["main"]
    s = run.loop.state
    log = logged(run)
    *_, elbow = servo_of(run, "elbow")
    *_, head = servo_of(run, "head")
    bus.raise_error(elbow, TORQUE_LOST)
    run.step(apart)
    bus.raise_error(head, TORQUE_LOST)
    run.step(2)
    seen = [k for k, kind, d in log if kind == "fault" and d.get("fault") == "hardware_error"]
    assert len(seen) == 2, log
    assert seen[1] - seen[0] == apart  # the loop saw them this far apart
    volt = [d for _, kind, d in log if kind == "fault" and d["fault"] == "voltage"]
    assert bool(volt) is brownout, log
    assert (s.phase is LoopPhase.ESTOP) is brownout


@pytest.mark.parametrize(("missed_before", "stale"), [(0, False), (1, True)])
def test_a_host_stall_makes_a_joint_stale_only_with_two_reads_missed(
    missed_before: int, stale: bool
) -> None:
    """The host freezes for 30 ms (past luxo's 25 ms ``stale_after``) while the elbow's servo
    is silent: its data is too old either way, but it is ``stale`` only when the read after
    the freeze is the second in a row without it — one spoiled read is the host's stall, not a
    silent servo.

    Oracle: docs/operations.md — stale is "data older than safety.stale_after, and missing from
    two state reads in a row": both."""
    # wave 3 read-through: loop_faults.py:179 'misses[i] >= STALE_READS' (-> '>'), :62 '2'
    run = start("luxo")
    run.run_for(0.2)
    s = run.loop.state
    i, _, sid = servo_of(run, "elbow")
    bus = run.buses["main"]
    bus.silent.add(sid)
    run.step(missed_before)
    run.clock.advance(0.03)  # the host froze
    run.step()
    assert run.loop.buses.misses[i] == missed_before + 1
    assert s.age[i] > run.rig.safety.stale_after
    assert bool(s.status[i] == JointStatus.STALE) is stale
    bus.silent.discard(sid)
    run.step(2)
    assert s.status[i] == JointStatus.OK


def test_the_one_servo_of_a_bus_tripping_its_bus_watchdog_is_its_own_fault() -> None:
    """luxo's head servo alone on a second adapter trips its Bus Watchdog: one servo is no
    host stall (that takes every servo of a bus, at least two) — it is that servo's hardware
    error, named so, and rebooted.

    Oracle: docs/operations.md's fault table — "every servo of a bus (≥ 2) tripped its Bus
    Watchdog at once … the host stalled"; otherwise "hardware error bits … servo rebooted"."""
    # wave 3 read-through: loop_faults.py:236 'len(idx) < 2' (-> '< 1')
    text = (rig_support.CONFIGS / "luxo.yaml").read_text()
    text = text.replace(
        "servos:\n",
        "  second:\n    backend: dynamixel\n    port: /dev/ttyUSB1\n    baud: 1000000\n"
        "    protocol: 2.0\n    latency: 1 ms\n    timeout: 4 ms\nservos:\n",
        1,
    )
    for servo, bus in (("base_yaw", "main"), ("shoulder", "main"), ("elbow", "main"),
                       ("head", "second")):  # fmt: skip
        text = text.replace(f"  {servo}: {{id: ", f"  {servo}: {{bus: {bus}, id: ", 1)
    run = start(load_rig(text, "luxo-head-apart.yaml"))
    run.run_for(0.1)
    log = logged(run)
    second = run.buses["second"]
    assert second.ids == (4,)
    second.raise_error(4, WATCHDOG_TRIPPED)
    run.run_for(1.0 / run.rig.loop.status_rate + 0.1)  # a health read
    faults = [d for _, kind, d in log if kind == "fault"]
    assert [(d["joint"], d["fault"]) for d in faults] == [("head", "hardware_error")], faults
    assert str(faults[0]["message"]).startswith("Bus Watchdog tripped; rebooting"), faults
    assert second.reboots == [4]
