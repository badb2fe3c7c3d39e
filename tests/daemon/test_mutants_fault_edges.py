"""The fault stage's per-joint pass and its supply readings, wave 3 of the mutation triage
(tests/bench/mutation_run.py): each joint is handled on its own in the tick its fault is seen —
a joint disabled, rebooting or just handled before it in the loop's order neither delays nor
hides another joint's fault (loop_faults.py:160, :166, :169, :172 ``continue``); a servo waiting
for its supply whose error bit goes rejoins only on a health reading taken since the wait
began, never on the reading that showed the error (:394); ``Reset`` after an out-of-range
supply does not count the reading that was out of range as one taken since (:287); the
words of a fault name the servo's own eight error bits in hex and the drivers' findings
(:570-578).

Oracles: docs/operations.md's fault table — a hardware error is rebooted "within the budget",
overheating disables the joint, and a servo whose input-voltage bit alone is latched waits
"until the servo answers with a health reading taken since", one that comes back without the
bit rejoining without a reboot; "Reset after a supply dip" is refused "until a servo has
reported its supply since".  The servos are the ideal bus (tests/daemon/ideal_bus.py; with the
drivers' alert path, :class:`tests.daemon.test_mutants_fault_stage._AlertingBus`, where error
bits come with every state read and the supply only with a health read); what reached a servo
is the bus's own record (``reboots``, ``torque_on``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from motiond.daemon.control_loop import JointStatus, LoopPhase
from motiond.daemon.loop_faults import _what_failed
from motiond.daemon.service import Reset
from tests.daemon.rig_support import Running, load, start
from tests.daemon.test_mutants_fault_stage import alerting_luxo, latched_on_a_health_reading

INPUT_VOLTAGE = 0x01  # Hardware Error Status bit 0: input voltage (latched until a reboot)
OVERLOAD = 0x20  # Hardware Error Status bit 5: overload
WATCHDOG_TRIPPED = 0x100  # the drivers' finding: the servo's Bus Watchdog expired
TORQUE_LOST = 0x200  # the drivers' finding: back from a silence with torque off, unasked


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
    ],
)
def test_a_faults_words_name_the_servos_eight_bits_in_hex_and_the_drivers_findings(
    bits: int, words: str
) -> None:
    """The fault's words: the servo's own Hardware Error Status (its low eight bits, as the
    register reads, in hex), then each of the drivers' findings above them."""
    # wave 3 read-through: loop_faults.py:570-578 (the 0xFF masks, the findings' bits)
    assert _what_failed(bits) == words
