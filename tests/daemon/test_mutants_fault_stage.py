"""The fault stage's supply band, the case the mutation run (tests/bench/mutation_run.py)
found unchecked: an over-voltage supply is out of range as much as a low one; a servo error
that comes with a drivers' finding names both; the brown-out threshold of servo resets on a rig
of six; joints held after a host stall re-arm only after ``reboot.settle``, late in a run too
(loop_faults.py:262, run of seed 23); a servo waiting for its supply is not rebooted on a health
reading from before the wait, also when a lost port's reopening re-arms its joint (:361); a
servo at exactly the shutdown temperature is disabled, just below it is not (seed 26: :124,
:170; configuration.md "at ``shutdown`` the joint is disabled"); a supply read at exactly
``shutdown_above`` e-stops the rig as one over it does (seed 27: :305); a host stall on a
second bus is one when the first bus is healthy (:237); the health reading that showed an
input-voltage error is not one taken since the wait began (:361; until this test, a re-based
stamp moved forward: fixed in daemon/bus_io.py).  Wave 3: each joint is handled on its own in
the tick its fault is seen — a joint disabled, rebooting or just handled before it in the
loop's order neither delays nor hides another joint's fault (:160, :166, :169, :172
``continue``); a servo waiting for its supply whose bit goes rejoins only on a health reading
taken since the wait began, never on the reading that showed the error (:394; docs/operations.md:
one that "comes back without the bit … rejoins without a reboot", after "a health reading taken
since"); ``Reset`` after an out-of-range supply does not count the out-of-range reading itself
as one taken since (:287; "Reset after a supply dip" is refused "until a servo has reported its
supply since"); a fault's words name the servo's own eight error bits in hex (as the register
reads) and each of the drivers' findings (:570-578); a rebooted servo still silent is given
up on at the very tick 1 s past ``reboot.settle`` (:411, :55 — "still silent 1 s after the
settle time"); a reboot exactly ``reboot.window`` ago is out of the budget (:326); with
``shutdown.then: hold`` a servo rebooted, or a port reopened, during the e-stop is re-armed
holding (:530, :559; ``EStop``: "torque off, or hold with ``shutdown.then: hold``"); half the
servos failing while e-stopped is no second supply e-stop (:150, :208); a servo that answered
once, clean, after its reboot and then fell silent is a failed try, not an input-voltage error
it never reported and a wait for its supply (:416; the bug this found is fixed); ``Reset``
reads the supply of the servos that answer, not a silent one's last reading (seed 28: :286);
a supply read at exactly ``shutdown_below`` e-stops as one under it does (:304).

Oracle: docs/operations.md's fault table and configuration.md's ``safety.voltage`` — the supply
must lie strictly inside ``shutdown_below``..``shutdown_above``; a servo waiting for its supply
is rebooted only once its reading is back inside, and NaN (no reading) is never inside.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from motiond.daemon.control_loop import ControlLoop, JointStatus, LoopPhase
from motiond.daemon.loop_faults import SILENT_AFTER_REBOOT, _what_failed
from motiond.daemon.loop_service import LoopService
from motiond.daemon.runner import StopFlag
from motiond.daemon.scheduler import TickScheduler
from motiond.daemon.service import EStop, Reset
from motiond.drivers import BusState
from tests.daemon import rig_support
from tests.daemon.ideal_bus import IdealServoBus
from tests.daemon.rig_support import Running, load, start
from tests.daemon.sim_support import SimRig, without_feedforward
from tests.daemon.test_supply_recovery import START


@pytest.mark.parametrize("rig", ["luxo", "arm"])
def test_the_supply_band_is_strict_at_both_ends(rig: str) -> None:
    run = start(rig)
    safety = run.rig.safety
    low, high = safety.voltage_low_shutdown, safety.voltage_high_shutdown
    assert low < high
    inside = run.loop.faults.supply_in_range
    assert inside((low + high) / 2)
    assert inside(low + 1e-6)
    assert inside(high - 1e-6)
    assert not inside(low)
    assert not inside(high)
    assert not inside(high + 0.5)  # over-voltage: a reboot would not clear it
    assert not inside(2 * high)
    assert not inside(low - 0.5)
    assert not inside(math.nan)
    assert not inside(math.inf)


TORQUE_LOST = 0x200  # the drivers' finding: back from a silence with torque off, unasked


def fault_events(run: Running) -> list[dict[str, object]]:
    """The loop's ``fault`` events from now on."""
    out: list[dict[str, object]] = []

    def keep(tick: int, t: float, kind: str, data: object) -> int:
        if kind == "fault":
            out.append(dict(data))  # type: ignore[call-overload]
        return 0

    run.loop.log_event = keep
    return out


def test_a_servo_error_with_a_drivers_finding_names_both() -> None:
    run = start("luxo")
    run.run_for(0.1)
    log = fault_events(run)
    bus = run.buses["main"]
    bus.raise_error(bus.ids[1], 0x24 | TORQUE_LOST)  # overload + overheating, and a reset
    run.run_for(0.5)
    (first, *_) = [f for f in log if f["fault"] == "hardware_error"]
    message = str(first["message"])
    assert message.startswith("error bits 0x24, torque off, unasked: the servo reset"), message


def test_a_drivers_finding_alone_names_no_servo_error_bits() -> None:
    # A servo that came back from a silence with torque off reports no error of its own
    # (its Hardware Error Status reads 0): the message names the finding, not "error bits 0x00".
    run = start("luxo")
    run.run_for(0.1)
    log = fault_events(run)
    bus = run.buses["main"]
    bus.raise_error(bus.ids[1], TORQUE_LOST)
    run.run_for(0.5)
    (first, *_) = [f for f in log if f["fault"] == "hardware_error"]
    message = str(first["message"])
    assert message.startswith("torque off, unasked: the servo reset"), message
    assert "error bits" not in message, message


WATCHDOG_TRIPPED = 0x100  # the drivers' finding: the servo's Bus Watchdog expired
OVERLOAD = 0x20  # Hardware Error Status bit 5: overload


def test_watchdog_trips_with_another_error_are_not_a_host_stall() -> None:
    # docs/operations.md: every servo of a bus tripped its Bus Watchdog, "none with another
    # error bit", is a host stall (trips cleared, no reboot); here one servo also reports
    # overheating (0x04): that is its hardware error, and nothing is called a host stall.
    run = start("luxo")
    run.run_for(0.1)
    log = fault_events(run)
    bus = run.buses["main"]
    for sid in bus.ids:
        bus.raise_error(sid, WATCHDOG_TRIPPED | (0x04 if sid == bus.ids[1] else 0))
    run.run_for(0.5)
    assert not [f for f in log if f["fault"] == "host_stall"], log
    hot = [f for f in log if f["fault"] == "hardware_error" and "0x04" in str(f["message"])]
    assert len(hot) == 1, log


@pytest.mark.parametrize(("resets", "brownout"), [(2, False), (3, True)])
def test_resets_of_half_the_servos_of_six_are_a_brownout(resets: int, brownout: bool) -> None:
    # docs/operations.md: half the servos (>= 2) coming back with torque off unasked within
    # 1 s is a brown-out; on the 6-servo arm half is 3 (on luxo's 4 the floor of 2 hides it).
    run = start("arm")
    run.run_for(0.1)
    log = fault_events(run)
    bus = run.buses["main"]
    for sid in bus.ids[:resets]:
        bus.raise_error(sid, TORQUE_LOST)
    run.run_for(0.5)
    voltage = [f for f in log if f["fault"] == "voltage"]
    assert (run.loop.state.phase is LoopPhase.ESTOP) is brownout
    assert len(voltage) == (1 if brownout else 0), voltage
    if brownout:
        assert str(voltage[0]["message"]).startswith("3 servos reset within 1 s")


def _host_stall_cleared(settle: float, at: int) -> tuple[int, list[int], float, list[str]]:
    """luxo on simulated servos (whose trips the clear really clears), its reboot settle
    ``settle`` [s]; the host freezes 150 ms after tick ``at``.  The tick of the host_stall
    fault, the ticks of its fault_cleared events, the loop rate [Hz], and the other faults."""
    rig = without_feedforward(load("luxo"))
    rig = dataclasses.replace(rig, safety=dataclasses.replace(rig.safety, reboot_settle=settle))
    sim = SimRig(rig, START)
    stop = StopFlag()

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        if loop.state.tick_count == at:
            sim.clock.advance(0.15)  # longer than luxo's watchdog.bus_watchdog (0.1 s)
        if loop.state.tick_count == at + round(3 * settle * rig.loop.rate) + 100:
            stop.request("done")

    result = sim.run(on_tick, stop)
    assert result.code == 0, result.reason
    assert sim.service is not None
    _, log = sim.service.events_since(0)
    [stall] = [e.tick for e in log if e.kind == "fault" and e.data["fault"] == "host_stall"]
    cleared = [e.tick for e in log if e.kind == "fault_cleared" and e.data["fault"] == "host_stall"]
    other = [
        str(e.data["fault"]) for e in log if e.kind == "fault" and e.data["fault"] != "host_stall"
    ]
    return stall, cleared, rig.loop.rate, other


def test_joints_held_after_a_host_stall_re_arm_only_after_the_reboot_settle() -> None:
    # docs/operations.md: after a host stall "the joints hold, rebooting, and re-arm at their
    # present pose once a health reading after reboot.settle shows the trip gone".  With a
    # settle of 0.5 s the health readings (every 0.2 s on luxo) come sooner: they must wait.
    # The stall comes 3 s into the run (the loop's clock is the host's monotonic clock: a
    # re-arm time computed from it must not depend on how long the host has been up).
    settle = 0.5
    stall, cleared, rate, other = _host_stall_cleared(settle, at=600)
    assert not other  # no reboot, no servo's own hardware error
    assert len(cleared) == 4, cleared
    for tick in cleared:  # after the stall, ticks are regular
        assert stall + settle * rate <= tick <= stall + (settle + 0.25) * rate, cleared


def test_a_failed_watchdog_clear_on_one_bus_leaves_the_next_bus_stall_handled() -> None:
    # docs/operations.md: a host stall is per bus ("one host_stall fault naming the bus");
    # when clearing one bus's trips fails, "each servo's trip is then handled on its own" —
    # the other bus's stall, in the same tick, is still a host stall.
    from motiond.daemon.rig_loader import load_rig
    from motiond.drivers import ServoRejected
    from tests.daemon.test_two_buses import _two_bus_hand

    run = start(load_rig(_two_bus_hand(), "hand2.yaml"))
    run.run_for(0.1)
    log = fault_events(run)
    main, second = run.buses["main"], run.buses["second"]

    def refuses(period: float | None) -> None:
        raise ServoRejected("Bus Watchdog: servo answered access error", bus="main", servo_id=1)

    main.set_bus_watchdog = refuses  # type: ignore[method-assign]
    for bus in (main, second):
        for sid in bus.ids:
            bus.raise_error(sid, WATCHDOG_TRIPPED)
    run.run_for(1.0 / run.rig.loop.status_rate + 0.1)  # a health read of each bus
    stalls = [f for f in log if f["fault"] == "host_stall"]
    assert [f["bus"] for f in stalls] == ["second"], log
    second_joints = {run.loop.state.names[i] for i in run.loop.buses.joint_indices("second")}
    own = {f["joint"] for f in log if f["fault"] == "hardware_error"}
    assert own  # main's trips handled each on its own ...
    assert not own & second_joints  # ... and second's as its host stall


def test_a_host_stall_on_the_second_bus_alone_is_a_host_stall() -> None:
    """On a rig of two buses, every servo of the second bus tripping its Bus Watchdog while
    the first bus's servos report nothing is one ``host_stall`` fault naming the second bus,
    and none of its servos is handled as a hardware error.

    Oracle: docs/operations.md — a host stall is judged per bus ("one host_stall fault names
    the bus and its joints"), so a healthy bus looked at first changes nothing for the next.
    """
    # seed 27: loop_faults.py:237 'continue' -> 'break' (a bus not tripped ends the look)
    from motiond.daemon.rig_loader import load_rig
    from tests.daemon.test_two_buses import _two_bus_hand

    run = start(load_rig(_two_bus_hand(), "hand2.yaml"))
    run.run_for(0.1)
    assert next(iter(run.loop.buses.names)) == "main"  # the healthy bus is looked at first
    log = fault_events(run)
    second = run.buses["second"]
    for sid in second.ids:
        second.raise_error(sid, WATCHDOG_TRIPPED)
    run.run_for(1.0 / run.rig.loop.status_rate + 0.1)  # a health read of each bus
    stalls = [f for f in log if f["fault"] == "host_stall"]
    assert [f["bus"] for f in stalls] == ["second"], log
    second_joints = {run.loop.state.names[i] for i in run.loop.buses.joint_indices("second")}
    assert set(stalls[0]["joints"]) == second_joints  # type: ignore[call-overload]
    assert not [f for f in log if f["fault"] == "hardware_error"], log


INPUT_VOLTAGE = 0x01  # Hardware Error Status bit 0: input voltage (latched until a reboot)


class _AlertingBus(IdealServoBus):
    """The ideal bus with the drivers' Dynamixel 2.0 alert path — a servo's error bits come
    with every state read (the alert bit makes the drivers read Hardware Error Status at
    once), its voltage, temperature and health stamp only with a health read — and
    ``health_lost``: servos whose health replies are lost while their state replies arrive."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.health_lost: set[int] = set()

    def _read(self, out: BusState | None, health: bool | None) -> None:
        lost = [k for k, sid in enumerate(self.ids) if sid in self.health_lost]
        stamp = self._health_stamp.copy()
        before = None if out is None else (out.voltage.copy(), out.temperature.copy())
        super()._read(out, health)
        for k in lost:
            self._health_stamp[k] = stamp[k]
        if out is None or before is None:
            return
        for k in lost:
            out.voltage[k], out.temperature[k] = before[0][k], before[1][k]
            out.health_stamp[k] = stamp[k]
        for k, sid in enumerate(self.ids):
            if sid not in self.silent:
                out.hardware_error[k] = self.hardware_error.get(sid, 0)


def alerting_luxo(monkeypatch: pytest.MonkeyPatch) -> tuple[Running, _AlertingBus, int, int]:
    """luxo on ideal buses with the drivers' alert path (:class:`_AlertingBus`), run 0.3 s
    (every servo's supply read at 5 V); with the bus, its second servo's ID and that servo's
    joint index in the loop."""
    monkeypatch.setattr(rig_support, "IdealServoBus", _AlertingBus)
    run = start("luxo")
    bus = run.buses["main"]
    assert isinstance(bus, _AlertingBus)
    sid = bus.ids[1]
    i = int(run.loop.buses.joint_indices("main")[1])
    run.run_for(0.3)
    return run, bus, sid, i


def latched_on_a_health_reading(run: Running, bus: _AlertingBus, sid: int, i: int) -> None:
    """Servo ``sid`` (joint ``i``) latches its input-voltage error just before a health read:
    the loop sees it first with that health reading (stamped at its tick), and every health
    reply of the servo after it is lost (its state replies still arrive)."""
    state = run.loop.state
    health_ticks = []  # the ticks whose reading is a health reading (stamped at the tick)
    for k in range(200):
        run.step(1)
        if state.status_stamp[i] == state.time:
            health_ticks.append(k)
        if len(health_ticks) == 2:
            break
    run.step(health_ticks[1] - health_ticks[0] - 1)
    read = bus._read

    def health_lost_after_the_error(out: BusState | None, health: bool | None) -> None:
        read(out, health)
        if bus.hardware_error.get(sid):
            bus.health_lost.add(sid)  # this reading arrived; none after it does

    bus._read = health_lost_after_the_error  # type: ignore[method-assign]
    bus.raise_error(sid, INPUT_VOLTAGE)  # seen first with the next tick's health reading
    run.step(1)


def test_a_servo_waiting_for_its_supply_is_not_rebooted_on_a_reading_from_before(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # docs/operations.md: a servo whose input-voltage bit alone is latched waits, rebooting,
    # "until the servo answers with a health reading taken since".  Here its health replies
    # are lost from the moment it latches the error (its last voltage reading, 5 V, is from
    # before); the port is lost and found again meanwhile (before 6f41a23 the reopening
    # re-armed the joint, which then met the error again outside the wait): still no reading
    # since, so still no reboot.  Once a health reading arrives (5 V: inside 3.5-6.2 V) it is
    # rebooted, once.
    run, bus, sid, i = alerting_luxo(monkeypatch)
    state = run.loop.state
    bus.health_lost.add(sid)
    bus.raise_error(sid, INPUT_VOLTAGE)  # a dip shorter than a health period: 5 V read again
    run.step(2)
    assert state.status[i] == JointStatus.REBOOTING
    assert state.health[i].waiting_for_supply
    assert state.status_stamp[i] < state.health[i].supply_wait  # its reading is from before
    run.run_for(0.5)
    assert bus.reboots == []
    bus.unplugged = True
    run.run_for(0.1)
    assert state.status[i] == JointStatus.LOST
    bus.unplugged = False
    run.run_for(run.rig.watchdog.port_retry + 0.2)  # reopened, joints re-armed
    assert not bus.unplugged
    assert state.status[i] != JointStatus.LOST
    assert state.age[i] <= run.rig.safety.stale_after  # it answers its state reads
    assert bus.reboots == []  # no health reading since the error: no reboot on the old one
    assert state.health[i].waiting_for_supply
    assert state.status_stamp[i] < state.health[i].supply_wait
    bus.health_lost.clear()
    run.run_for(0.5)
    assert bus.reboots == [sid]


def test_the_health_reading_that_showed_the_input_voltage_error_is_not_one_since(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A servo whose input-voltage error arrives with a health reading, and whose later
    health replies are lost, is not rebooted on that reading: it waits for one taken since.

    Oracle: docs/operations.md — it waits "until the servo answers with a health reading
    taken since"; the reading that showed the error is not taken since.
    """
    # written for seed 27: loop_faults.py:361 '>' -> '>=' (killed once bus_io gave a reading
    # its loop time once)
    run, bus, sid, i = alerting_luxo(monkeypatch)
    state = run.loop.state
    latched_on_a_health_reading(run, bus, sid, i)
    assert state.health[i].waiting_for_supply
    assert state.status_stamp[i] == state.health[i].supply_wait  # the very reading
    run.run_for(0.5)
    assert state.age[i] <= run.rig.safety.stale_after  # its state reads answer
    assert bus.reboots == []


def test_a_servo_at_exactly_the_shutdown_temperature_is_disabled_just_below_it_is_not() -> None:
    """docs/configuration.md ``safety.temperature``: "at ``shutdown`` the joint is disabled"
    (luxo: 70 °C).  A servo reading exactly 70 °C, every other joint fine, is disabled with an
    ``overheating`` fault naming the temperature; one at 69.5 °C is derated, not disabled."""
    # seed 26 (fast-set gap): loop_faults.py:124 and :170 '>=' at the threshold itself
    for celsius, disabled in ((69.5, False), (70.0, True)):
        run = start("luxo")
        run.run_for(0.2)
        log = fault_events(run)
        s = run.loop.state
        bus = run.buses["main"]
        k = s.names.index("elbow")
        assert run.rig.safety.temperature_shutdown == 70.0
        bus.temperature[k] = celsius
        run.run_for(0.5)  # health reads
        assert s.temperature[k] == celsius
        assert bool(s.status[k] == JointStatus.DISABLED) is disabled, celsius
        if disabled:
            assert [(f["joint"], f["fault"], f["message"]) for f in log] == [
                ("elbow", "overheating", "70 °C; joint disabled (reset to re-arm)")
            ]
            assert not bus.torque_on[k]
        else:
            assert log == []
            assert bus.torque_on[k]


@pytest.mark.parametrize(("above", "estop"), [(0.0, True), (0.3, True), (-0.05, False)])
def test_a_supply_at_or_over_the_high_shutdown_estops_with_a_voltage_fault(
    above: float, estop: bool
) -> None:
    """A supply read at exactly ``shutdown_above`` or over it e-stops the rig with a
    ``voltage`` fault; just below it the rig runs on.

    Oracle: configuration.md's ``safety.voltage`` — the supply must lie strictly inside
    ``shutdown_below``..``shutdown_above`` (docs/operations.md's fault table: out of range is a
    ``voltage`` fault and an e-stop), so the boundary itself is out of range.
    """
    # seed 27: loop_faults.py:305 'supply >= safety.voltage_high_shutdown' -> 'is'
    run = start("luxo")
    run.run_for(0.1)
    log = fault_events(run)
    bus = run.buses["main"]
    bus.voltage[:] = run.rig.safety.voltage_high_shutdown + above
    run.run_for(0.5)
    voltage = [f for f in log if f["fault"] == "voltage"]
    assert (run.loop.state.phase is LoopPhase.ESTOP) is estop
    assert len(voltage) == (1 if estop else 0), voltage
    if estop:
        assert "out of range" in str(voltage[0]["message"]), voltage


def in_loop_order(run: Running) -> list[tuple[int, int, int]]:
    """luxo's ``main`` bus servos as (loop index, bus slot, servo ID), in the loop's order."""
    bus = run.buses["main"]
    idx = run.loop.buses.joint_indices("main")
    return sorted((int(i), k, bus.ids[k]) for k, i in enumerate(idx))


def until_changed(run: Running, seconds: float = 0.5) -> int:
    """Step until any joint's status changes (the health read that brings the faults); the
    number of ticks it took."""
    s = run.loop.state
    before = s.status.copy()
    for n in range(1, round(seconds * run.rig.loop.rate) + 1):
        run.step()
        if (s.status != before).any():
            return n
    raise AssertionError(f"no joint's status changed within {seconds} s")


def test_each_joint_faulted_in_one_health_read_is_handled_in_that_tick() -> None:
    """Faults seen in the same health read are each handled at that tick, whatever comes
    before them in the loop's order: the first joint overheating is disabled, the next two
    overloaded are both rebooted — not one now and the other a tick later."""
    # wave 3 read-through: loop_faults.py:169 and :172 'continue' -> 'break'
    run = start("luxo")
    run.run_for(0.3)
    s = run.loop.state
    bus = run.buses["main"]
    (i0, k0, _), (i1, _, sid1), (i2, _, sid2), (i3, _, _) = in_loop_order(run)
    bus.temperature[k0] = run.rig.safety.temperature_shutdown + 5.0
    bus.raise_error(sid1, OVERLOAD)
    bus.raise_error(sid2, OVERLOAD)
    until_changed(run)
    assert [JointStatus(int(s.status[i])) for i in (i0, i1, i2, i3)] == [
        JointStatus.DISABLED,
        JointStatus.REBOOTING,
        JointStatus.REBOOTING,
        JointStatus.OK,
    ]
    assert sorted(bus.reboots) == sorted([sid1, sid2])


def test_a_fault_behind_a_disabled_or_rebooting_joint_is_still_handled() -> None:
    """A joint disabled (overheated) and another rebooting (within its ``reboot.settle``) come
    first in the loop's order; an overload on the last servo is still rebooted at the health
    read that shows it."""
    # wave 3 read-through: loop_faults.py:160 and :166 'continue' -> 'break'
    rig = load("luxo")
    rig = dataclasses.replace(rig, safety=dataclasses.replace(rig.safety, reboot_settle=2.0))
    run = start(rig)
    run.run_for(0.3)
    s = run.loop.state
    bus = run.buses["main"]
    (i0, k0, _), (i1, _, sid1), _, (i3, _, sid3) = in_loop_order(run)
    bus.temperature[k0] = rig.safety.temperature_shutdown + 5.0
    until_changed(run)
    assert s.status[i0] == JointStatus.DISABLED
    bus.raise_error(sid1, OVERLOAD)
    until_changed(run)
    assert s.status[i1] == JointStatus.REBOOTING
    assert bus.reboots == [sid1]
    bus.raise_error(sid3, OVERLOAD)
    until_changed(run)
    assert s.status[i0] == JointStatus.DISABLED  # still: Reset re-arms it
    assert s.status[i1] == JointStatus.REBOOTING  # still settling
    assert s.status[i3] == JointStatus.REBOOTING
    assert bus.reboots == [sid1, sid3]


def test_a_waiting_servo_whose_bit_goes_rejoins_only_on_a_health_reading_since(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A servo whose input-voltage bit came with a health reading waits for its supply; the bit
    then goes (power-cycled: its state reads say 0) while its health replies are lost — the
    only health reading is the one that showed the error, not one taken since, so it waits on,
    limp; once a health reading arrives it rejoins, with no reboot."""
    # wave 3 read-through: loop_faults.py:394 's.status_stamp[i] > h.supply_wait' -> '>='
    run, bus, sid, i = alerting_luxo(monkeypatch)
    s = run.loop.state
    k = bus.ids.index(sid)
    latched_on_a_health_reading(run, bus, sid, i)
    assert s.status_stamp[i] == s.health[i].supply_wait  # the very reading, not one since
    bus.hardware_error.pop(sid)  # the bit is gone, read with every state read
    run.run_for(0.5)
    assert s.hardware_error[i] == 0
    assert s.status[i] == JointStatus.REBOOTING
    assert s.health[i].waiting_for_supply
    assert not bus.torque_on[k]
    bus.health_lost.clear()
    run.run_for(0.5)
    assert s.status[i] == JointStatus.OK
    assert bus.torque_on[k]
    assert bus.reboots == []


def test_reset_after_an_out_of_range_supply_ignores_the_reading_that_was_out_of_range(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """After a supply e-stop, ``Reset`` counts only supply readings taken since the fault: with
        every health reply lost from then on, the reading that was out of range (3 V) is not
        quoted as the supply now — the reset is refused for want of a reading since; one reading
    since, back inside the band, and it is accepted."""
    # wave 3 read-through: loop_faults.py:287 's.status_stamp > since' -> '>='
    run, bus, _, _ = alerting_luxo(monkeypatch)
    s = run.loop.state
    bus.health_period = 0.0  # a health reading with every read: one at the fault's own tick
    run.run_for(0.3)
    bus.voltage[:] = 3.0  # below luxo's 3.5 V
    for _ in range(round(0.5 * run.rig.loop.rate)):
        run.step()
        if s.phase is LoopPhase.ESTOP:
            break
    assert s.phase is LoopPhase.ESTOP
    bus.health_lost = set(bus.ids)  # no supply reading from now on
    since = s.supply_fault_at
    fresh = s.age <= run.rig.safety.stale_after
    assert fresh.all()
    assert np.all(s.status_stamp == since)  # the readings that were out of range
    refused = run.send(Reset())
    assert not refused.accepted
    assert refused.reason.startswith("no servo has reported its supply since"), refused.reason
    bus.voltage[:] = 5.0
    bus.health_lost.clear()  # read since, and back inside the band
    run.step(2)
    assert run.send(Reset()).accepted
    assert run.loop.state.phase is LoopPhase.RUNNING


@pytest.mark.parametrize(
    ("bits", "words"),
    [
        (0x01, "error bits 0x01"),
        (
            INPUT_VOLTAGE | TORQUE_LOST,
            "error bits 0x01, torque off, unasked: the servo reset (its supply dipped or its "
            "cable is loose)",
        ),
        (0x80, "error bits 0x80"),
        (0x81, "error bits 0x81"),
        (0xFF, "error bits 0xff"),
        (OVERLOAD | WATCHDOG_TRIPPED, "error bits 0x20, Bus Watchdog tripped"),
        (WATCHDOG_TRIPPED, "Bus Watchdog tripped"),
        (
            TORQUE_LOST | WATCHDOG_TRIPPED | 0x04,
            "error bits 0x04, Bus Watchdog tripped, torque off, unasked: the servo reset (its "
            "supply dipped or its cable is loose)",
        ),
        (0, "error bits 0x00"),
        # the fault stage's own finding (a rebooted servo still silent), alone and with the
        # servo's last error bits: no other finding's words (seed 29: loop_faults.py:590 '//')
        (SILENT_AFTER_REBOOT, "still silent 1 s after its reboot's settle time"),
        (
            OVERLOAD | SILENT_AFTER_REBOOT,
            "error bits 0x20, still silent 1 s after its reboot's settle time",
        ),
    ],
)
def test_a_faults_words_name_the_servos_eight_bits_in_hex_and_the_drivers_findings(
    bits: int, words: str
) -> None:
    """The fault's words: the servo's own Hardware Error Status (its low eight bits, as the
    register reads, in hex), then each of the drivers' findings above them."""
    # wave 3 read-through: loop_faults.py:570-578 (the 0xFF masks, the findings' bits)
    assert _what_failed(bits) == words


def _rebooted_for_an_overload(settle: float) -> tuple[Running, int, int]:
    """luxo on ideal buses with ``reboot.settle`` = ``settle`` [s], at 256 Hz from t = 1 s
    (every tick time exact in binary): its second servo reports an overload and is rebooted;
    at the tick of that reboot, the run with that servo's ID and its joint's loop index."""
    rig = load("luxo")
    rig = dataclasses.replace(
        rig,
        loop=dataclasses.replace(rig.loop, rate=256.0),
        safety=dataclasses.replace(rig.safety, reboot_settle=settle),
    )
    run = start(rig)
    assert run.clock.now() < 1.0
    run.scheduler = TickScheduler(rig.loop.period, run.clock.now, run.clock.advance_to, 1.0)
    run.run_for(0.3)
    s = run.loop.state
    bus = run.buses["main"]
    sid, i = bus.ids[1], int(run.loop.buses.joint_indices("main")[1])
    bus.raise_error(sid, OVERLOAD)
    for _ in range(round(0.5 * rig.loop.rate)):
        run.step()
        if bus.reboots:
            break
    assert bus.reboots == [sid]
    assert s.status[i] == JointStatus.REBOOTING
    return run, sid, i


def test_a_servo_silent_after_its_reboot_is_given_up_on_one_second_past_the_settle() -> None:
    """A rebooted servo that stays silent is waited for until 1 s (``REBOOT_TIMEOUT``) past
    ``reboot.settle`` — still ``rebooting``, no second reboot, not disabled — and acted on
    (rebooted again within the budget, or disabled) at that tick.

    Oracle: docs/operations.md's fault table — "still silent 1 s after the settle time"."""
    # wave 3 read-through: loop_faults.py:411 't < rearm_at + REBOOT_TIMEOUT' (-> '<='),
    # :55 'REBOOT_TIMEOUT = 1.0'
    settle = 0.25  # 1.25 s after the reboot is tick 320 at 256 Hz, exactly
    run, sid, i = _rebooted_for_an_overload(settle)
    s = run.loop.state
    bus = run.buses["main"]
    bus.silent.add(sid)  # from the reboot on: no reply
    for _ in range(319):
        run.step()
        assert s.status[i] == JointStatus.REBOOTING, s.time
        assert bus.reboots == [sid], s.time
    run.step()  # the very tick 1 s past the settle
    assert len(bus.reboots) == 2 or s.status[i] == JointStatus.DISABLED, (s.time, bus.reboots)


def test_a_servo_that_answered_once_after_its_reboot_then_fell_silent_is_a_failed_try() -> None:
    """A servo rebooted for an overload answers once during its settle (its error gone), then
    falls silent: 1 s past the settle that is a failed try, as for any servo still silent —
    not an input-voltage error it never reported, not a wait for its supply."""
    # wave 3 read-through: loop_faults.py:416 'max(int(s.hardware_error[i]), 1)' (-> 0, 2)
    settle = 0.5  # longer than a health period (0.2 s): a health reading comes within it
    run, sid, i = _rebooted_for_an_overload(settle)
    s = run.loop.state
    bus = run.buses["main"]
    stamp = s.status_stamp[i]
    while s.status_stamp[i] == stamp:  # the first health reading after the reboot
        run.step()
    assert s.hardware_error[i] == 0
    assert s.status[i] == JointStatus.REBOOTING  # still settling
    log = fault_events(run)
    bus.silent.add(sid)
    run.run_for(settle + 1.5)
    assert not [f for f in log if "0x01" in str(f["message"])], log
    said = [str(f["message"]) for f in log]  # the fault says what happened, in its words
    assert any("still silent 1 s after its reboot's settle time" in m for m in said), said
    assert not s.health[i].waiting_for_supply
    assert len(bus.reboots) == 2 or s.status[i] == JointStatus.DISABLED


@pytest.mark.parametrize(("after", "rebooted"), [(256, True), (255, False)])
def test_a_reboot_exactly_reboot_window_ago_is_out_of_the_budget(
    monkeypatch: pytest.MonkeyPatch, after: int, rebooted: bool
) -> None:
    """The reboot budget counts the reboots of the last ``reboot.window``: with one attempt
    in a window of 1 s, an error exactly 1 s after the first reboot is rebooted (the first is
    out of the window), one a tick (1/256 s) sooner disables the joint.

    Oracle: docs/operations.md's fault table — "More than ``reboot.attempts`` within
    ``reboot.window`` … → joint ``disabled``"; a reboot a whole window ago is not within it.
    At 256 Hz from t = 1 s every tick time is exact in binary, so the boundary is hit exactly.
    """
    # wave 3 read-through: loop_faults.py:326 't - r < safety.reboot_window' (-> '<=')
    monkeypatch.setattr(rig_support, "IdealServoBus", _AlertingBus)  # bits with every read
    rig = load("luxo")
    rig = dataclasses.replace(
        rig,
        loop=dataclasses.replace(rig.loop, rate=256.0),
        safety=dataclasses.replace(rig.safety, reboot_attempts=1, reboot_window=1.0),
    )
    run = start(rig)
    assert run.clock.now() < 1.0
    run.scheduler = TickScheduler(rig.loop.period, run.clock.now, run.clock.advance_to, 1.0)
    run.run_for(0.3)
    s = run.loop.state
    bus = run.buses["main"]
    sid, i = bus.ids[1], int(run.loop.buses.joint_indices("main")[1])
    bus.raise_error(sid, OVERLOAD)
    run.step()  # seen with this tick's state read: rebooted at this tick
    assert bus.reboots == [sid]
    run.step(after - 1)
    assert s.status[i] == JointStatus.OK  # re-armed after the settle
    bus.raise_error(sid, OVERLOAD)
    run.step()  # seen `after` ticks after the first reboot
    if rebooted:
        assert bus.reboots == [sid, sid]
        assert s.status[i] == JointStatus.REBOOTING
    else:
        assert bus.reboots == [sid]
        assert s.status[i] == JointStatus.DISABLED


def _holding_estop() -> Running:
    """luxo with ``shutdown.then: hold`` on ideal buses, run 0.2 s, then e-stopped: every
    joint held stiff at its present pose."""
    rig = load("luxo")
    run = start(dataclasses.replace(rig, shutdown=dataclasses.replace(rig.shutdown, then="hold")))
    run.run_for(0.2)
    assert run.send(EStop()).accepted
    assert run.loop.state.phase is LoopPhase.ESTOP
    assert run.buses["main"].torque_on.all()
    return run


def test_a_servo_rebooted_during_a_holding_estop_comes_back_holding() -> None:
    """With ``shutdown.then: hold`` an e-stop holds the present pose: a servo rebooted
    meanwhile (an overload) answers healthy again, its fault cleared, and is re-armed at its
    present pose — holding like the rest, not limp (that is ``then: torque_off``'s e-stop).

    Oracle: docs/operations.md — ``EStop``: "torque off, or hold with ``shutdown.then: hold``";
    a rebooted servo is "re-armed at its present pose (``fault_cleared``)"."""
    # wave 3 read-through: loop_faults.py:530 'ESTOP and then == "torque_off"' (-> 'or')
    run = _holding_estop()
    s = run.loop.state
    bus = run.buses["main"]
    sid, i = bus.ids[1], int(run.loop.buses.joint_indices("main")[1])
    log = fault_events(run)
    bus.raise_error(sid, OVERLOAD)
    run.run_for(0.8)  # seen on a health read, rebooted, the settle, a health reading after
    assert bus.reboots == [sid]
    assert [f["fault"] for f in log] == ["hardware_error"]
    assert s.status[i] == JointStatus.OK
    assert bus.torque_on.all()
    assert s.phase is LoopPhase.ESTOP


def test_a_port_reopened_during_a_holding_estop_re_arms_its_joints_holding() -> None:
    """With ``shutdown.then: hold``, a lost port found again during the e-stop is re-armed at
    the present pose: its joints hold, as they did before the port went."""
    # wave 3 read-through: loop_faults.py:559 'ESTOP and then == "torque_off"' (-> 'or')
    run = _holding_estop()
    s = run.loop.state
    bus = run.buses["main"]
    bus.unplugged = True
    run.run_for(0.1)
    assert np.all(s.status == JointStatus.LOST)
    bus.unplugged = False
    run.run_for(run.rig.watchdog.port_retry + 0.2)
    assert np.all(s.status == JointStatus.OK)
    assert bus.torque_on.all()
    assert s.phase is LoopPhase.ESTOP


@pytest.mark.parametrize("bits", [INPUT_VOLTAGE, TORQUE_LOST], ids=["input-voltage", "reset"])
def test_half_the_servos_failing_while_estopped_is_no_second_supply_estop(bits: int) -> None:
    """Half of luxo's servos latching an input-voltage error, or coming back from a reset,
    while the rig is already e-stopped: no ``voltage`` fault and no second e-stop — the rig is
    stopped already; each servo is handled as its own fault."""
    # wave 3 read-through: loop_faults.py:208 '... or s.phase is not LoopPhase.RUNNING'
    # (-> 'and'), :150 'and s.phase is LoopPhase.RUNNING'
    run = start("luxo")
    run.run_for(0.2)
    assert run.send(EStop()).accepted
    states: list[dict[str, object]] = []
    faults: list[dict[str, object]] = []

    def keep(tick: int, t: float, kind: str, data: object) -> int:
        {"state": states, "fault": faults}.get(kind, []).append(dict(data))  # type: ignore[call-overload]
        return 0

    run.loop.log_event = keep
    bus = run.buses["main"]
    for sid in bus.ids[:2]:
        bus.raise_error(sid, bits)
    run.run_for(0.5)
    assert run.loop.state.hardware_error.any() or bus.reboots  # seen
    assert not [f for f in faults if f["fault"] == "voltage"], faults
    assert states == [], states
    assert {f["joint"] for f in faults} == {
        run.loop.state.names[int(i)] for i in run.loop.buses.joint_indices("main")[:2]
    }, faults


def test_reset_reads_the_supply_of_the_servos_that_answer_not_a_silent_ones_last(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """After a low-supply e-stop three of luxo's servos read 3 V again and then fall silent;
    the fourth answers with its supply back at 5 V.  ``Reset`` judges the supply by the
    servos that answer now — the silent ones' last readings are no reading of now — so it is
    accepted (the silent joints are named, not re-armed).

    Oracle: docs/operations.md's fault table — the supply is the "median of the readings of
    the servos that answer"; a servo that stopped answering does not."""
    # seed 28: loop_faults.py:286 '(s.age <= s.rig.safety.stale_after)' -> '!='
    run, bus, _, _ = alerting_luxo(monkeypatch)
    s = run.loop.state
    bus.voltage[:] = 3.0  # below luxo's 3.5 V
    run.run_for(0.5)
    assert s.phase is LoopPhase.ESTOP
    run.run_for(0.3)  # read again since the fault: still 3 V
    silent = bus.ids[:3]
    assert np.all(s.status_stamp > s.supply_fault_at)
    bus.silent.update(silent)
    bus.voltage[3] = 5.0
    run.run_for(0.3)
    quiet = {int(run.loop.buses.joint_indices("main")[k]) for k in range(3)}
    answering = s.age <= run.rig.safety.stale_after
    assert answering.tolist() == [i not in quiet for i in range(len(s.names))]
    outcome = run.send(Reset())
    assert outcome.accepted, outcome.reason
    assert "not re-armed, no fresh data" in outcome.reason, outcome.reason


@pytest.mark.parametrize(("below", "estop"), [(0.0, True), (0.3, True), (-0.05, False)])
def test_a_supply_at_or_under_the_low_shutdown_estops_with_a_voltage_fault(
    below: float, estop: bool
) -> None:
    """A supply read at exactly ``shutdown_below`` or under it e-stops the rig with a
    ``voltage`` fault; just above it the rig runs on (derated, not stopped).

    Oracle: configuration.md's ``safety.voltage`` — the supply must lie strictly inside
    ``shutdown_below``..``shutdown_above`` (rig_config: "at or below this the rig stops")."""
    # wave 3 read-through: loop_faults.py:304 'supply <= safety.voltage_low_shutdown' (-> '<')
    run = start("luxo")
    run.run_for(0.1)
    log = fault_events(run)
    bus = run.buses["main"]
    bus.voltage[:] = run.rig.safety.voltage_low_shutdown - below
    run.run_for(0.5)
    voltage = [f for f in log if f["fault"] == "voltage"]
    assert (run.loop.state.phase is LoopPhase.ESTOP) is estop
    assert len(voltage) == (1 if estop else 0), voltage
    if estop:
        assert str(voltage[0]["message"]).startswith(
            f"supply voltage {run.rig.safety.voltage_low_shutdown - below:.2f} V out of range"
        ), voltage
