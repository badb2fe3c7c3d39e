"""Tick behaviours the mutation run found unchecked by bus_tick.py's fast tests (docs/testing.md):
an SCS0009's goal packed big-endian into the Sync Write, and a bus silent as a whole until each
servo is asked on its own: the retries it counts and the tick budget it keeps to; goal
currents taken from a 1-D array of one per servo, and one the register cannot hold refused
naming the servo, before anything is sent; a rebooted servo's restore done within one read
when ``restore_budget`` allows (bus_tick.py:521, :566, :193, run of seed 23).  Also: an
error number in a health reply is no hardware alert (:430); a servo that fails the check after
its probe's ping is probed again one ``probe_period`` later (:458); a servo back from a silence
without a reset is not restored (:480); state buffers for other servos are refused (:490); a
goal below the joint limit is sent as the limit (:552); a warm Sync Write keeps nothing it
allocated (:580).  Seed 24: a goal current not given is the configured current limit in the
model's unit (:609); after a group silence a servo is asked alone only while a full reply
timeout of its READ still fits in the tick budget (:285); an extended-position goal more than
16 turns out or below zero reaches its servo in all four bytes (:628); a servo that refuses the
read of its Hardware Error Status after an alert does not make the state read raise (:386); a
read whose restore of one rebooted servo used up ``restore_budget`` starts no other's (:200).
Seed 26: a restore whose write is lost, corrupt or refused leaves the read standing and starts
again from its first transaction (:201).  Goals that cannot be sent (non-finite, the wrong
shape, currents in position mode, any in velocity or PWM mode) are refused before anything is
sent; current mode sends currents whatever the positions say (:525, :538, :549).  A corrupt
answer to a lone READ after a group silence is no silence, and the servos after it are asked
(:300); a corrupt answer whose retry fails too leaves the next servo's retry standing (:319);
without a configured current limit, a goal current not given is each servo's Current Limit
register, read once (:618-626); a tripped Bus Watchdog (0xFF) is reported by the next health
read, and only for the servo that tripped (:436).  Seed 26: an STS's current takes the
direction of Present Load down to one unit (0.1 %) either way (:364).  Read ahead of seed 27
(lines the fast set never ran): a state read or goal write before start-up is refused and
sends nothing (:154, :522).  Seed 27: a servo's velocity is its Present Velocity at its
model's unit — an X servo's 0.229 rev/min, an STS's steps per second with the direction in bit
15 (:358); goal currents of the wrong shape are refused, fewer as well as more (:528).
Seed 28: an alert bit in a health reply is reported until the next health reading (:434).
Wave 3 (a mini-run of our own): each servo is asked alone at the third group-silent read (:93);
only the first silent servo leaves the group read (:257); a reading the Fast Sync Read's
fallback takes is stamped with its own request (:279); an STS's temperature rides in its state
block (:374).  Seed 28: an unanswered probe schedules the next one a probe period later (:454).

Oracles: PROTOCOL.md §4 — an SCS servo stores its 16-bit fields big-endian and counts 1024 steps
over 300° about 512 — through the simulator's own packet parser and control table (written
independently of the drivers); for the retries, the READ
instructions on the simulated line (Protocol 2.0: Sync Read 0x82, READ 0x02) and the servos that
answered them; the e-Manual's status error byte (bit 7 the alert, bits 0-6 an error number);
the stepped clock; the simulated servo's RAM and the writes it executes; Python's allocator
trace (tracemalloc).
"""

from __future__ import annotations

import gc
import itertools
import math
import re
import sys
import tracemalloc
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from motiond.drivers import BusState, CommandMode, ConfigurationError, Fault, UnsupportedOperation
from motiond.sim_backend import Fault as SimFault
from motiond.sim_backend import FaultInjector, FaultKind
from motiond.sim_backend.bus import SimulatedBus
from motiond.sim_backend.control_table import WriteRefusal
from motiond.sim_backend.dxl2_packet import status_packet, unstuff
from motiond.sim_backend.reply import Reply

from .conftest import Rig, build_rig

SCS_STEP = math.radians(300.0) / 1024  # [rad] one SCS0009 count (PROTOCOL.md §4.4)
SCS_CENTRE = 512  # [counts] the joint's zero (the pot's mid-travel)
FOUR_K = 2 * math.pi / 4096  # [rad] one count of a 4096-count encoder (PROTOCOL.md §3)


def loop_ticks(rig: Rig, ticks: int, dt: float) -> Iterator[BusState]:
    """Up to ``ticks`` ticks of a control loop holding where the servos are: read the state,
    write its positions back as goals, step the simulator ``dt`` [s]; yields each tick's
    state (shared by the tests of test_mutants_recovery)."""
    for _ in range(ticks):
        state = rig.bus.read_state()
        rig.bus.write_commands(state.position)
        rig.sim.step(dt)
        yield state


@pytest.mark.parametrize("goal", [[-0.5, 0.3], [0.0, 0.7], [0.002, -0.9]])
def test_an_scs0009_goal_reaches_its_servo_big_endian(goal: list[float]) -> None:
    # Every goal here is above 255 counts: both bytes of the register matter.
    rig = build_rig("SCS0009", 2)
    rig.bus.enable_torque()
    for _ in range(3):
        rig.bus.read_state()
        rig.bus.write_commands(np.array(goal))
        rig.sim.step(0.01)
    for i, sid in enumerate(rig.bus.ids):
        counts = SCS_CENTRE + round(goal[i] / SCS_STEP)
        assert counts > 255
        assert int(rig.sim.servo(sid).table.get("Goal_Position")) == counts, sid


def test_each_answer_after_a_group_silence_counts_as_one_retry() -> None:
    # Servo 1 is dead and its followers wait for it: for GROUP_SILENT_TICKS Sync Reads nobody
    # answers; then each servo is asked alone — servos 2 and 3 answer their own READ.
    rig = build_rig("XL330-M288", 3, fast_sync_read=False, health_period=10.0,
                    probe_period=10.0)  # fmt: skip
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=1, at=rig.clock.now()))
    assert rig.bus.stats.retries == 0
    for _ in range(rig.bus.GROUP_SILENT_TICKS - 1):
        assert not rig.bus.read_state().fresh.any()
        assert rig.bus.stats.retries == 0  # a silent group read is not retried
    state = rig.bus.read_state()
    last = list(rig.sim.port.written)[-4:]  # the Sync Read nobody answered, then the READs
    assert [(p[4], p[7]) for p in last] == [(0xFE, 0x82), (1, 0x02), (2, 0x02), (3, 0x02)]
    assert list(state.fresh) == [False, True, True]
    assert rig.bus.stats.retries == 2  # the two that answered
    rig.bus.read_state()  # servo 1 is out; 2 and 3 answer the group read again
    assert rig.bus.stats.retries == 2


@pytest.mark.parametrize(("budget", "asked"), [(1.0, [1, 2, 3, 4]), (1e-4, [1])])
def test_asking_each_servo_after_a_group_silence_keeps_to_the_tick_budget(
    budget: float, asked: list[int]
) -> None:
    # The whole bus is silent (a lost supply): at the GROUP_SILENT_TICKS-th read each servo
    # is asked alone, the first always, the next only while its READ (a full reply timeout
    # when nobody answers) still ends before t_request + tick_budget (drivers.md, "within the
    # tick budget"); those not asked wait for the next GROUP_SILENT_TICKS silent reads.
    rig = build_rig("XL330-M288", 4, fast_sync_read=False, health_period=10.0,
                    probe_period=10.0, tick_budget=budget)  # fmt: skip
    rig.sim.faults.add(SimFault(FaultKind.SILENT, at=rig.clock.now()))
    for _ in range(rig.bus.GROUP_SILENT_TICKS - 1):
        rig.bus.read_state()
    rig.bus.read_state()
    n = len(asked)
    last = list(rig.sim.port.written)[-(n + 1) :]
    assert [(p[4], p[7]) for p in last] == [(0xFE, 0x82)] + [(sid, 0x02) for sid in asked]


XM430_CURRENT_UNIT = 2.69e-3  # [A] Goal Current unit (PROTOCOL.md §3.5)


def test_goal_currents_are_taken_and_one_out_of_the_register_is_refused_naming_its_servo() -> None:
    rig = build_rig("XM430-W350", 2, servo_kwargs={"mode": CommandMode.CURRENT_BASED_POSITION})
    rig.bus.enable_torque()
    rig.bus.write_commands([0.0, 0.0], current=np.array([0.5, -0.25]))  # one per servo: taken
    goal = [rig.sim.servo(k).table.get("Goal Current") for k in (1, 2)]
    assert goal == [round(0.5 / XM430_CURRENT_UNIT), round(-0.25 / XM430_CURRENT_UNIT)]
    with pytest.raises(ValueError, match=r"current must have 2 entries"):
        rig.bus.write_commands([0.0, 0.0], current=[[0.5, 0.5]])
    sent = rig.sim.packets
    # 100 A is 37 175 units: Goal Current is a signed 16-bit register (-32768..32767)
    with pytest.raises(ValueError, match=r"^bus sim, servo ID 2: Goal Current: -?\d+ out of range"):
        rig.bus.write_commands([0.0, 0.0], current=[0.5, 100.0])
    assert rig.sim.packets == sent  # nothing sent
    assert [rig.sim.servo(k).table.get("Goal Current") for k in (1, 2)] == goal


@pytest.mark.parametrize("budget", [1.0, 0.0])
def test_a_rebooted_servos_restore_takes_one_read_when_its_budget_allows(budget: float) -> None:
    """``restore_budget`` is the time a state read may spend restoring a rebooted servo's RAM
    settings (at least one transaction): a second of it restores everything in the first read
    after the servo answers, and its health is read again at once; none (0) spreads the
    restore over one transaction a read, and its health waits for the last one."""
    rig = build_rig("XL330-M288", 2, health_period=0.001, restore_budget=budget)
    rig.bus.reboot(2)
    rig.sim.step(1.0)  # it boots: RAM at its defaults
    booted = rig.clock.now()
    reads = 0
    while True:
        reads += 1
        state = rig.bus.read_state()
        rig.sim.step(0.002)
        if state.health_stamp[1] > booted:  # a health reading taken since it booted
            break
        assert reads < 50
    if budget > 0.0:
        assert reads == 1
    else:
        assert reads > 3  # one transaction a read: the settings, the map, the watchdog ...
    assert state.voltage[1] == pytest.approx(float(rig.sim.servo(2).firmware.supply), abs=0.05)


def test_an_sts_reads_its_supply_in_the_state_block_at_a_tenth_of_a_volt() -> None:
    """STS memory table: Present Voltage (62) in 0.1 V — read with every state read (Feetech
    keeps health in the state block)."""
    rig = build_rig("STS3215", 2)
    for k, volts in ((1, 7.4), (2, 11.9)):
        rig.sim.servo(k).firmware.supply = volts
    rig.sim.step(0.002)
    state = rig.bus.read_state()
    assert state.voltage[0] == pytest.approx(7.4, abs=0.051)
    assert state.voltage[1] == pytest.approx(11.9, abs=0.051)


def test_an_sts_reads_its_temperature_in_the_state_block_in_degrees() -> None:
    """STS memory table: Present Temperature (63) in °C — read with every state read, as the
    supply is, and stamped as a health reading."""
    # mini-run of T3 (wave 3): bus_tick.py:374 'if temp is not None' -> 'if temp is None'
    rig = build_rig("STS3215", 2)
    for k, celsius in ((1, 41.0), (2, 56.0)):
        rig.sim.servo(k).firmware.temperature = celsius
    rig.sim.step(0.002)
    t = rig.clock.now()
    state = rig.bus.read_state(health=False)
    raw = [rig.sim.servo(k).table.get("Present_Temperature") for k in (1, 2)]
    assert raw == [41, 56]
    assert list(state.temperature) == [41.0, 56.0]
    assert (state.health_stamp >= t).all()  # stamped with this read's request


class _ErrorNumber(FaultInjector):
    """The simulator's line, where the status packets servo ``servo_id`` sends after its next
    ``skip`` carry the Protocol 2.0 error number ``number`` in their error byte (bits 0-6; the
    alert bit, 7, as the servo set it) — a status the e-Manual allows with any instruction;
    each packet is framed again by the simulator's own packet code (CRC-16 included)."""

    def __init__(self, servo_id: int, number: int, skip: int = 0) -> None:
        super().__init__()
        self.servo_id, self.number, self.skip = servo_id, number, skip

    def transform(self, bus: SimulatedBus, replies: list[Reply], t: float) -> list[Reply]:
        out: list[Reply] = []
        for r in super().transform(bus, replies, t):
            if r.servo_id == self.servo_id and r.data[:4] == b"\xff\xff\xfd\x00":
                if self.skip:
                    self.skip -= 1
                else:
                    error, params = r.data[8], unstuff(r.data[9:-2])
                    r = replace(r, data=status_packet(r.servo_id, error | self.number, params))
            out.append(r)
        return out


@pytest.mark.parametrize("number", range(1, 8))  # Result Fail … Access Error (e-Manual)
def test_an_error_number_in_a_health_reply_is_no_hardware_alert(number: int) -> None:
    # e-Manual, Status Packet: the error byte's bit 7 is the Alert (a hardware error: look at
    # Hardware Error Status); bits 0-6 are an error number about the instruction.  A health
    # reply with an error number and Hardware Error Status 0 is no hardware alert.  (A read
    # with health=True is the state Sync Read, then the health one: servo 2's first answer
    # is left as it is, its second carries the number.)
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=10.0)
    rig.bus.read_state(health=True)
    rig.sim.faults = _ErrorNumber(2, number, skip=1)
    state = rig.bus.read_state(health=True)
    assert state.fresh.all()
    assert state.error_byte[1] == number  # the health reply's, the latest
    assert state.hardware_error[1] == 0
    assert not state.faults[1] & Fault.HARDWARE_ALERT, repr(state.faults[1])
    assert state.faults[1] != Fault.NONE  # the refusal is reported, as what it is
    assert state.faults[0] == Fault.NONE


def test_a_health_reply_with_the_alert_bit_is_a_hardware_alert() -> None:
    # The contrast: an overload the simulated servo latches itself sets the alert bit of its
    # every status packet, and the health read names both the alert and the overload.
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=10.0)
    rig.sim.faults.add(SimFault(FaultKind.HARDWARE_ERROR, servo_id=2, bits=0x20,
                                at=rig.clock.now()))  # fmt: skip
    rig.sim.step(0.01)
    state = rig.bus.read_state(health=True)
    assert state.error_byte[1] & 0x80
    assert state.faults[1] & Fault.HARDWARE_ALERT
    assert state.faults[1] & Fault.OVERLOAD
    assert not state.faults[0] & Fault.HARDWARE_ALERT


def test_an_alert_bit_in_a_health_reply_is_reported_until_the_next_health_reading() -> None:
    """drivers.md (faults): the Alert bit in any status packet is a hardware alert.  A health
    reply carrying it (bit 7 of its error byte) with Hardware Error Status 0 — the servo
    says it is in trouble before the register shows why — is reported as HARDWARE_ALERT by
    the state reads after it, whose own replies are clean, until the next health reading
    without the bit clears it."""
    # seed 28: bus_tick.py:434 'if hw or error & 0x80' -> 'if hw or error >> 0x80'
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=10.0)
    rig.bus.read_state(health=True)
    rig.sim.faults = _ErrorNumber(2, 0x80, skip=1)  # servo 2's health reply only (below)
    state = rig.bus.read_state(health=True)
    assert state.error_byte[1] == 0x80
    assert state.hardware_error[1] == 0
    rig.sim.faults = FaultInjector()
    for _ in range(3):
        state = rig.bus.read_state(health=False)
        assert state.error_byte[1] == 0  # its state replies are clean
        assert state.faults[1] & Fault.HARDWARE_ALERT, repr(state.faults[1])
        assert state.faults[0] == Fault.NONE
    state = rig.bus.read_state(health=True)
    assert state.faults[1] == Fault.NONE, repr(state.faults[1])


PROBE_PERIOD = 0.05  # [s]


def test_a_servo_that_fails_after_answering_its_probe_is_probed_again_one_period_later() -> None:
    """A silent servo's probe: its ping answers, then the check after the silence (its Torque
    Enable read) goes unanswered — it stays out and is pinged again ``probe_period`` after that
    failure: not before, and at the first read from then on (the stepped clock is the oracle)."""
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=10.0,
                    probe_period=PROBE_PERIOD)  # fmt: skip
    rig.bus.enable_torque()
    hold = np.zeros(2)

    def tick() -> tuple[BusState, float, float, int]:
        """One control tick: (state, read start [s], read end [s], probes sent)."""
        t0, probes = rig.clock.now(), rig.bus.stats.probes
        state = rig.bus.read_state()
        t1 = rig.clock.now()
        rig.bus.write_commands(hold)
        rig.sim.step(0.002)
        return state, t0, t1, rig.bus.stats.probes - probes

    state, *_ = tick()
    hold[:] = state.position
    t = rig.clock.now()
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at=t, until=t + 0.005))
    state, out0, out1, probed = tick()
    assert not state.fresh[1]  # taken out of the group read in this read
    assert not probed
    while rig.clock.now() < out0 + PROBE_PERIOD - 0.006:
        state, *_, probed = tick()
        assert not probed
    # the first probe is due: its ping (the next packet) answers, the three tries of the
    # Torque Enable read after it do not
    rig.sim.step(max(0.0, out1 + PROBE_PERIOD - rig.clock.now()))
    retries = rig.bus.stats.register_retries
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at_packet=rig.sim.packets + 2,
                                packets=3))  # fmt: skip
    state, fail0, fail1, probed = tick()
    assert probed == 1
    assert not state.fresh[1]
    assert rig.bus.stats.register_retries == retries + 2  # the ping answered: the read failed
    while True:
        state, t0, _, probed = tick()
        if t0 < fail0 + PROBE_PERIOD:
            assert not probed, (t0, fail0)
        elif t0 >= fail1 + PROBE_PERIOD:
            break
        if probed:
            break
        assert rig.clock.now() < fail1 + PROBE_PERIOD + 0.1
    assert probed == 1, (t0, fail1)
    state, *_ = tick()
    assert state.fresh.all()  # it answered everything this time: back in the group read


def _writes_to(rig: Rig, servo_id: int) -> list[tuple[int, bytes]]:
    """Every write the simulated servo ``servo_id`` executes from now on (address, data)."""
    servo = rig.sim.servo(servo_id)
    original = servo.write
    log: list[tuple[int, bytes]] = []

    def spy(address: int, data: bytes, t: float) -> WriteRefusal | None:
        log.append((address, bytes(data)))
        return original(address, data, t)

    servo.write = spy  # type: ignore[method-assign]
    return log


@pytest.mark.parametrize("torque_on", [False, True])
def test_a_servo_back_from_a_silence_without_a_reset_is_not_restored(torque_on: bool) -> None:
    """A servo silent for a while that did not reset (its torque as it was, its Indirect
    Address map still pointing at the health items — the simulator's RAM) is back in the
    group without a restore: nothing is written to it (a restore rewrites its RAM settings and
    Bus Watchdog, which also clears a watchdog trip), and its health is read as before."""
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=0.05,
                    probe_period=0.05)  # fmt: skip
    if torque_on:
        rig.bus.enable_torque()
    rig.bus.read_state()
    rig.sim.step(0.01)
    mapped = rig.sim.servo(2).table.get("Indirect Address 1")
    writes = _writes_to(rig, 2)
    t = rig.clock.now()
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at=t, until=t + 0.03))
    silent = False
    while rig.clock.now() < t + 0.5:
        state = rig.bus.read_state()
        silent |= not state.fresh[1]
        rig.sim.step(0.01)
    assert silent
    assert state.fresh.all()
    assert rig.bus.stats.probes >= 1
    assert rig.sim.servo(2).table.get("Indirect Address 1") == mapped  # never lost
    assert writes == []
    assert state.health_stamp[1] > t + 0.4  # its health read again
    assert state.voltage[1] == pytest.approx(float(rig.sim.servo(2).firmware.supply), abs=0.05)
    assert not state.faults[1] & Fault.TORQUE_LOST


@pytest.mark.parametrize("ids", [(1, 2), (0, 1, 2), (1, 2, 2), (1, 2, 3, 4), (1, 3, 2)])
def test_state_buffers_for_other_servos_are_refused_naming_both(ids: tuple[int, ...]) -> None:
    # Buffers made for another bus (fewer, more, other or reordered servos) would label one
    # servo's reading with another's ID: refused, nothing read into them.
    rig = build_rig("XL330-M288", 3)
    out = BusState(ids)
    with pytest.raises(ValueError, match=r"state buffers are for servos .* not \(1, 2, 3\)"):
        rig.bus.read_state(out)
    assert np.isnan(out.position).all()


def test_a_goal_below_the_joint_limit_is_sent_as_the_limit() -> None:
    # Goals are clamped to min_position..max_position [rad] (drivers.md): below the lower
    # limit means at it — also a goal more than half a turn below the zero, which as a shaft
    # angle would wrap round to the far side of the turn (and into the *upper* limit).  The
    # servo itself refuses a goal outside its Position Limits.  XL330: 4096 counts a turn
    # about 2048 (PROTOCOL.md §3).
    rig = build_rig("XL330-M288", 1, servo_kwargs={"min_position": -0.5, "max_position": 0.5})
    rig.bus.enable_torque()
    for goal, sent in ((0.2, 0.2), (-2.0, -0.5), (0.3, 0.3), (-4.0, -0.5), (0.1, 0.1),
                       (-3.5, -0.5), (-0.7, -0.5), (-0.4, -0.4), (-0.5, -0.5), (2.0, 0.5),
                       (4.0, 0.5)):  # fmt: skip
        rig.bus.write_commands([goal])
        assert rig.sim.servo(1).table.get("Goal Position") == 2048 + round(sent / FOUR_K), goal


FLOAT_BLOCK = sys.getsizeof(1.5)  # [B] a Python float object


@pytest.mark.parametrize("mode", [CommandMode.POSITION, CommandMode.CURRENT_BASED_POSITION])
def test_a_warm_sync_write_keeps_nothing_it_allocated(mode: CommandMode) -> None:
    """drivers.md / write_commands: the goals go into one kept parameter list, rewritten in
    place — nothing is allocated once warm.  Oracle: Python's allocator trace; after the warm
    writes, the traces are cleared, and what the drivers allocate during 20 more writes and
    still hold is none — the port's copy of the last packet sent apart (ports.py, known), and
    Python's float objects (a freed float's block stays with the allocator)."""
    rig = build_rig("XM430-W350", 4, servo_kwargs={"mode": mode})
    rig.bus.enable_torque()
    q = np.zeros(4)
    current = np.full(4, 0.1) if mode is CommandMode.CURRENT_BASED_POSITION else None  # [A]
    for _ in range(5):
        rig.bus.write_commands(q, current)
    gc.collect()
    tracemalloc.start(1)
    try:
        tracemalloc.clear_traces()
        for _ in range(20):
            rig.bus.write_commands(q, current)
        snapshot = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    held = [
        s
        for s in snapshot.statistics("lineno")
        if "/drivers/" in s.traceback[0].filename
        and not s.traceback[0].filename.endswith("/ports.py")
        and s.size != FLOAT_BLOCK * s.count
    ]
    assert not held, [str(s) for s in held]


@pytest.mark.parametrize(("model", "unit"), [("XL330-M288", 1.0e-3), ("XM430-W350", 2.69e-3)])
@pytest.mark.parametrize("limit", [0.3, 1.2])
def test_a_goal_current_not_given_is_the_configured_current_limit(
    model: str, unit: float, limit: float
) -> None:
    """Current-based position: a servo given no goal current (none, or NaN) is sent its
    ``current_limit`` [A] as Goal Current, in its model's unit (e-Manual: XL330 1 mA, XM430
    2.69 mA a unit; PROTOCOL.md §3.5) — the same value start-up wrote to Current Limit."""
    rig = build_rig(model, 2, servo_kwargs={"mode": CommandMode.CURRENT_BASED_POSITION,
                                            "current_limit": limit})  # fmt: skip
    rig.bus.enable_torque()
    rig.bus.read_state()
    rig.bus.write_commands(np.zeros(2))
    for k in (1, 2):
        table = rig.sim.servo(k).table
        assert table.get("Goal Current") == round(limit / unit), k
        assert table.get("Current Limit") == round(limit / unit), k
    rig.bus.write_commands(np.zeros(2), current=[math.nan, 0.1])
    assert rig.sim.servo(1).table.get("Goal Current") == round(limit / unit)
    assert rig.sim.servo(2).table.get("Goal Current") == round(0.1 / unit)


BAUD = 1_000_000  # [bit/s]
BYTE = 10 / BAUD  # [s] one byte on the wire: 8N1, 10 bit-times (PROTOCOL.md conventions)
TIMEOUT = 0.004  # [s] BusConfig.timeout: the wait beyond the wire time


def _ask_each_after_a_dead_first_servo(budget: float) -> tuple[list[tuple[int, int, float]], float]:
    """Three XL330s, the first dead: its followers wait for it, so nobody answers the Sync
    Read; at the GROUP_SILENT_TICKS-th read each is asked alone.  That read's instruction
    packets (ID, instruction, time after the read began [s] — when the packet's last byte was
    on the line) and the length of the state block they ask [bytes], from the packets."""
    rig = build_rig("XL330-M288", 3, fast_sync_read=False, health_period=10.0, probe_period=10.0,
                    tick_budget=budget, baud=BAUD, timeout=TIMEOUT,
                    return_delay=0.0)  # fmt: skip
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=1, at=rig.clock.now()))
    for _ in range(rig.bus.GROUP_SILENT_TICKS - 1):
        assert not rig.bus.read_state().fresh.any()
    seen: list[tuple[int, int, float]] = []
    lengths: set[int] = set()
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        # FF FF FD 00 ID LEN_L LEN_H INST P...: READ's and Sync Read's P are address, length
        seen.append((packet[4], packet[7], t - t0))
        lengths.add(packet[10] | packet[11] << 8)
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    t0 = rig.clock.now()
    rig.bus.read_state()
    (length,) = lengths
    return seen, length


@pytest.mark.parametrize("margin", [5e-6, -5e-6])  # [s] half a byte at 1 Mbaud
def test_a_servo_is_asked_alone_only_while_its_whole_reply_timeout_fits_in_the_tick_budget(
    margin: float,
) -> None:
    """drivers.md (silent servo): after GROUP_SILENT_TICKS silent reads each servo is asked
    alone, "within tick_budget when set" — the next READ only while it would still end, if
    nobody answered it, before the read's request time + tick_budget.  A READ nobody answers
    costs the wire time of the request and of the status it waits for plus the bus's timeout
    (e-Manual Protocol 2.0: READ is 14 bytes, its status 11 + N).  With the budget ending 5 µs
    (half a byte) after the end of servo 3's READ window (counted from when servo 2's READ
    ended) servo 3 is asked; 5 µs before it, it is not (it waits for the next
    GROUP_SILENT_TICKS reads): a window one byte short or long is told apart."""
    reference, n = _ask_each_after_a_dead_first_servo(1.0)
    assert [(sid, inst) for sid, inst, _ in reference] == [(0xFE, 0x82), (1, 0x02), (2, 0x02),
                                                           (3, 0x02)]  # fmt: skip
    asked_3 = reference[-1][2]
    read_2_ended = asked_3 - 14 * BYTE  # servo 3's READ was being sent since then
    window = (14 + 11 + n) * BYTE + TIMEOUT  # [s] servo 3's READ, were it silent
    budget = read_2_ended + window + margin
    seen, _ = _ask_each_after_a_dead_first_servo(budget)
    assert seen[:3] == reference[:3]  # the same read up to servo 3's turn
    assert ((3, 0x02) in [(sid, inst) for sid, inst, _ in seen]) is (margin > 0), (budget, seen)


@pytest.mark.parametrize("goal", [-10.0, 125.0, -125.0, 300.0, 0.5])
def test_an_extended_position_goal_reaches_its_servo_in_all_four_bytes(goal: float) -> None:
    """e-Manual XM430-W350, Operating Mode 4 (extended position): Goal Position (116, 4 bytes,
    little-endian) spans -1 048 575..1 048 575 — 256 turns each way, negative in two's
    complement.  Goals below zero and beyond 16 turns (65 536 counts) need the upper two
    bytes; the simulator's own packet parser and control table read the value back."""
    rig = build_rig("XM430-W350", 2, servo_kwargs={"mode": CommandMode.EXTENDED_POSITION})
    assert rig.sim.servo(1).table.get("Operating Mode") == 4
    rig.bus.enable_torque()
    rig.bus.write_commands(np.array([goal, -goal]))
    for sid, q in ((1, goal), (2, -goal)):
        assert rig.sim.servo(sid).table.get("Goal Position") == 2048 + round(q / FOUR_K), sid


@pytest.mark.parametrize("number", [1, 4, 7])  # Result Fail, Data Range, Access Error
def test_an_alert_whose_hardware_error_read_is_refused_leaves_the_state_read_standing(
    number: int,
) -> None:
    """The alert bit in a state reply makes the tick read Hardware Error Status at once
    (drivers.md).  A servo that answers that READ with an error number refuses it (e-Manual
    status packet: bits 0-6): the read raises nothing (read_state raises PortLost only,
    drivers.md API table) — the state is taken, the alert reported, and the servo stays in."""
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=10.0)
    rig.sim.faults.add(SimFault(FaultKind.HARDWARE_ERROR, servo_id=2, bits=0x20,
                                at=rig.clock.now()))  # fmt: skip
    rig.sim.step(0.01)
    rig.sim.faults = _ErrorNumber(2, number, skip=1)  # the state reply as sent, then refusals
    state = rig.bus.read_state(health=False)
    assert state.fresh.all()
    assert state.error_byte[1] & 0x80  # the alert, with the refusal's number
    assert state.faults[1] & Fault.HARDWARE_ALERT
    assert state.position[1] == pytest.approx(rig.truth(2), abs=2 * FOUR_K)
    state = rig.bus.read_state(health=False)  # still in the group read
    assert state.fresh.all()


class _LostWriteReplies(FaultInjector):
    """Servo ``servo_id``'s status packets without parameters (its answers to writes, 11
    bytes in Protocol 2.0) are lost ``lose`` in a row, then one gets through: each write to it
    is answered at its ``lose + 1``-th try (a line that drops that servo's short packets)."""

    def __init__(self, servo_id: int, lose: int) -> None:
        super().__init__()
        self.servo_id, self.lose, self.seen = servo_id, lose, 0

    def transform(self, bus: SimulatedBus, replies: list[Reply], t: float) -> list[Reply]:
        out: list[Reply] = []
        for r in super().transform(bus, replies, t):
            if r.servo_id == self.servo_id and len(r.data) == 11:
                self.seen += 1
                if self.seen % (self.lose + 1):
                    continue
            out.append(r)
        return out


def _first_read_after_two_reboots(budget: float) -> tuple[float, list[tuple[float, int, bytes]]]:
    """Servos 2 and 3 of three XL330s rebooted and booted, before the loop's first tick (so a
    write is retried for STARTUP_PATIENCE); servo 2 answers each write at its 21st try (~0.19 s
    each).  The first state read: when it began [s] and its packets (time, ID, bytes)."""
    rig = build_rig("XL330-M288", 3, fast_sync_read=False, health_period=10.0,
                    restore_budget=budget, watchdog_period=0.1)  # fmt: skip
    rig.bus.reboot(2)
    rig.bus.reboot(3)
    rig.sim.step(1.0)  # booted: RAM at its defaults
    rig.sim.faults = _LostWriteReplies(2, lose=20)
    log: list[tuple[float, int, bytes]] = []
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        log.append((rig.clock.now(), packet[4], bytes(packet)))
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    t0 = rig.clock.now()
    rig.bus.read_state()
    return t0, log


def test_a_read_that_used_up_its_restore_budget_on_one_servo_starts_no_other() -> None:
    """``restore_budget`` is the time a state read may spend restoring rebooted servos' RAM
    settings (BusConfig; at least one transaction): a read that spent it on one servo's
    restore leaves the next rebooted servo's for the next read.  Servo 2's slow restore
    (its writes retried) takes ~1.5 s; with a budget of 5 s servo 3's restore follows in the
    same read; with a budget that runs out during servo 2's last write, it does not."""
    t0, log = _first_read_after_two_reboots(5.0)
    to_3 = [t for t, sid, _ in log if sid == 3]
    assert to_3  # the contrast: within the budget, servo 3's restore comes next
    turned_to_3 = to_3[0] - t0  # [s] spent before it, on servo 2's restore
    last_write = [p for _, sid, p in log if sid == 2][-1]
    last_write_began = next(t for t, sid, p in log if sid == 2 and p == last_write) - t0
    budget = turned_to_3 - 0.1  # inside servo 2's last write (~0.19 s of tries)
    assert last_write_began < budget
    t0, log = _first_read_after_two_reboots(budget)
    assert [p for _, sid, p in log if sid == 2][-1] == last_write  # servo 2's restore done
    assert [sid for _, sid, _ in log if sid == 3] == []  # servo 3's waits


class _SpoiledWriteReplies(FaultInjector):
    """Servo ``servo_id``'s status packets without parameters (its answers to WRITE, 11 bytes
    in Protocol 2.0): after the first ``skip``, the next ``count`` are lost, have their CRC
    broken, or carry the error number Data Range Error (e-Manual status packet: 0x04) — a
    write the servo did not confirm, or refused; the rest get through as sent."""

    def __init__(self, servo_id: int, how: str, skip: int, count: int) -> None:
        super().__init__()
        self.servo_id, self.how, self.skip, self.count = servo_id, how, skip, count

    def transform(self, bus: SimulatedBus, replies: list[Reply], t: float) -> list[Reply]:
        out: list[Reply] = []
        for r in super().transform(bus, replies, t):
            if r.servo_id == self.servo_id and len(r.data) == 11:
                if self.skip:
                    self.skip -= 1
                elif self.count:
                    self.count -= 1
                    if self.how == "lost":
                        continue
                    if self.how == "corrupt":
                        r = replace(r, data=r.data[:-1] + bytes([r.data[-1] ^ 0xFF]))
                    else:
                        r = replace(r, data=status_packet(r.servo_id, r.data[8] | 0x04, b""))
            out.append(r)
        return out


@pytest.mark.parametrize(("how", "count"), [("lost", 3), ("corrupt", 3), ("refused", 1)])
def test_a_restore_that_fails_midway_starts_again_from_the_top_and_the_read_stands(
    how: str, count: int
) -> None:
    """drivers.md / _advance_restores: a rebooted servo's RAM settings are put back over the
    loop's reads, one transaction a read here (``restore_budget`` 0).  When one of its writes
    fails — its answer lost or corrupt at each of its three tries, or refused (Data Range
    Error) — the read raises nothing (read_state raises PortLost only), and the restore
    starts again from its first transaction at the servo's next answer, then completes: the
    Indirect Address map of the health read and the Bus Watchdog (0.1 s: 5 units of 20 ms,
    e-Manual XL330) are back, and its health is read again."""
    # seed 26 (read ahead): bus_tick.py:201 each exception of the restore's except clause
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=0.001,
                    restore_budget=0.0, watchdog_period=0.1)  # fmt: skip
    rig.bus.enable_torque()
    rig.bus.write_commands(rig.bus.read_state().position)  # the loop runs: three tries a write
    rig.bus.reboot(2)
    rig.sim.step(1.0)  # it boots: RAM at its defaults
    booted = rig.clock.now()
    to_2: list[bytes] = []  # instruction packets to servo 2 alone (the state reads broadcast)
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        if packet[4] == 2:
            to_2.append(bytes(packet))
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    rig.sim.faults = _SpoiledWriteReplies(2, how, skip=1, count=count)  # its second write
    for state in loop_ticks(rig, 60, 0.002):
        if state.health_stamp[1] > booted:
            break
    assert state.health_stamp[1] > booted  # restored: its health read again
    assert rig.sim.faults.count == 0  # the failure happened
    assert to_2.count(to_2[0]) == 2  # its first transaction: at the start, and after the failure
    mine, reference = rig.sim.servo(2).table, rig.sim.servo(1).table
    for k in range(1, 8):
        name = f"Indirect Address {k}"
        assert mine.get(name) == reference.get(name), name
    assert mine.get("Bus Watchdog") == 5
    assert state.voltage[1] == pytest.approx(float(rig.sim.servo(2).firmware.supply), abs=0.05)
    assert state.fresh.all()


def test_goals_that_cannot_be_sent_are_refused_saying_why_and_nothing_is_sent() -> None:
    """write_commands (drivers.md API table): a non-finite goal position is refused naming
    the servo and its joint, goals of the wrong shape are refused, and goal currents in a
    mode that takes none (position) are refused unless all NaN ("none given") — each before
    anything is sent: no instruction packet reaches the line and every servo keeps the goal
    it had.  The next good write is taken whole."""
    # seed 26 (read ahead): bus_tick.py:525, :538, :549 (a goal refused, or a NaN sent)
    rig = build_rig("XL330-M288", 2)
    rig.bus.enable_torque()
    rig.bus.write_commands([0.1, -0.1])
    goal = [rig.sim.servo(k).table.get("Goal Position") for k in (1, 2)]
    assert goal == [2048 + round(0.1 / FOUR_K), 2048 - round(0.1 / FOUR_K)]
    sent = rig.sim.packets
    for q, why in (([0.3, math.nan], r"^bus sim, servo ID 2 \(j2\): goal position must be "
                                     r"finite \(got nan\)"),
                   ([math.inf, 0.3], r"^bus sim, servo ID 1 \(j1\): .* \(got inf\)"),
                   ([-math.inf, 0.3], r"servo ID 1 \(j1\): .* \(got -inf\)"),
                   ([0.3], r"^bus sim: position must have 2 entries \(got \(1,\)\)"),
                   ([0.3, 0.3, 0.3], r"position must have 2 entries \(got \(3,\)\)"),
                   ([[0.3, 0.3]], r"position must have 2 entries \(got \(1, 2\)\)")):  # fmt: skip
        with pytest.raises(ValueError, match=why):
            rig.bus.write_commands(q)
    with pytest.raises(UnsupportedOperation, match=r"position mode takes no goal current"):
        rig.bus.write_commands([0.3, 0.3], current=[math.nan, 0.2])
    assert rig.sim.packets == sent  # nothing sent
    assert [rig.sim.servo(k).table.get("Goal Position") for k in (1, 2)] == goal
    rig.bus.write_commands([0.3, -0.2], current=[math.nan, math.nan])  # no current given
    assert rig.sim.packets == sent + 1  # one Sync Write
    assert [rig.sim.servo(k).table.get("Goal Position") for k in (1, 2)] == [
        2048 + round(0.3 / FOUR_K),
        2048 - round(0.2 / FOUR_K),
    ]


@pytest.mark.parametrize("mode", [CommandMode.VELOCITY, CommandMode.PWM])
def test_a_mode_without_position_or_current_goals_refuses_goals(mode: CommandMode) -> None:
    """Velocity and PWM modes take neither Goal Position nor Goal Current (drivers.md modes):
    a write of goals is refused naming the mode, nothing sent."""
    rig = build_rig("XL330-M288", 2, servo_kwargs={"mode": mode})
    rig.bus.enable_torque()
    sent = rig.sim.packets
    with pytest.raises(UnsupportedOperation, match=rf"^bus sim: {mode.value} mode takes no "
                                                   r"position/current goal"):  # fmt: skip
        rig.bus.write_commands(np.zeros(2))
    assert rig.sim.packets == sent


def test_current_mode_takes_currents_whatever_the_positions_say() -> None:
    """Current mode (Operating Mode 0, e-Manual XL330) takes Goal Current only: the position
    argument is not sent, so a NaN or infinite one is no error; the currents reach the
    servos at 1 mA a unit (PROTOCOL.md §3.5) with their signs."""
    rig = build_rig("XL330-M288", 2, servo_kwargs={"mode": CommandMode.CURRENT})
    assert rig.sim.servo(1).table.get("Operating Mode") == 0
    rig.bus.enable_torque()
    rig.bus.write_commands([math.nan, math.inf], current=[0.1, -0.05])
    assert [rig.sim.servo(k).table.get("Goal Current") for k in (1, 2)] == [100, -50]


def test_a_corrupt_answer_to_a_lone_read_after_a_group_silence_is_not_silence() -> None:
    """After GROUP_SILENT_TICKS reads nobody answered (servo 1 dead, its followers waiting
    for it), each servo is asked alone: one that answers its READ with a broken CRC is there
    — it stays in the group read (a corrupt answer is not silence) — and the servos after it
    are still asked (servo 3 answers: this read's data); only the silent one is taken out.
    At the next read the Sync Read asks 2 and 3, and both answer."""
    # seed 26 (read ahead): bus_tick.py:300-301 (CorruptPacket caught; continue, not break)
    rig = build_rig("XL330-M288", 3, fast_sync_read=False, health_period=10.0,
                    probe_period=10.0)  # fmt: skip
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=1, at=rig.clock.now()))
    for _ in range(rig.bus.GROUP_SILENT_TICKS - 1):
        assert not rig.bus.read_state().fresh.any()
    n = rig.sim.packets  # next: the Sync Read (n + 1), then READ 1, READ 2 (n + 3), READ 3
    rig.sim.faults.add(SimFault(FaultKind.CORRUPT, servo_id=2, at_packet=n + 3, packets=1))
    state = rig.bus.read_state()
    last = list(rig.sim.port.written)[-4:]
    assert [(p[4], p[7]) for p in last] == [(0xFE, 0x82), (1, 0x02), (2, 0x02), (3, 0x02)]
    assert list(state.fresh) == [False, False, True]
    assert rig.bus.stats.retries == 1  # servo 3's answer
    state = rig.bus.read_state()
    (sync_read,) = list(rig.sim.port.written)[-1:]
    assert (sync_read[4], sync_read[7]) == (0xFE, 0x82)
    assert list(sync_read[12:-2]) == [2, 3]  # Sync Read parameters: address, length, IDs
    assert list(state.fresh) == [False, True, True]
    assert state.faults[0] & Fault.NO_REPLY
    assert state.faults[1] == Fault.NONE
    assert state.faults[2] == Fault.NONE


@pytest.mark.parametrize("second", [FaultKind.CORRUPT, FaultKind.SILENT])
def test_a_corrupt_answer_whose_retry_fails_too_leaves_the_next_retry_standing(
    second: FaultKind,
) -> None:
    """drivers.md (tick budget): the servos whose answer to the Sync Read was corrupt are
    asked again, one READ each, while the tick budget allows.  Servo 2's retry fails too
    (corrupt again, or unanswered): that servo is stale this tick, reported CORRUPT_REPLY and
    kept in the group; servo 3's retry is still made and its data taken.  The next read has
    both again."""
    # seed 26 (read ahead): bus_tick.py:319-320 (the retry's failure caught; continue)
    rig = build_rig("XL330-M288", 3, fast_sync_read=False, health_period=10.0,
                    probe_period=10.0, tick_budget=0.05)  # fmt: skip
    rig.bus.read_state()
    n = rig.sim.packets  # next: the Sync Read (n + 1), READ 2 (n + 2), READ 3 (n + 3)
    rig.sim.faults.add(SimFault(FaultKind.CORRUPT, servo_id=2, at_packet=n + 1, packets=1))
    rig.sim.faults.add(SimFault(second, servo_id=2, at_packet=n + 2, packets=1))
    rig.sim.faults.add(SimFault(FaultKind.CORRUPT, servo_id=3, at_packet=n + 1, packets=1))
    state = rig.bus.read_state()
    last = list(rig.sim.port.written)[-3:]
    assert [(p[4], p[7]) for p in last] == [(0xFE, 0x82), (2, 0x02), (3, 0x02)]
    assert list(state.fresh) == [True, False, True]
    assert rig.bus.stats.retries == 1
    assert state.faults[1] & Fault.CORRUPT_REPLY
    assert not state.faults[1] & Fault.NO_REPLY
    assert state.faults[2] == Fault.NONE
    assert state.position[2] == pytest.approx(rig.truth(3), abs=2 * FOUR_K)
    state = rig.bus.read_state()
    assert state.fresh.all()


def test_a_goal_current_not_given_without_a_configured_limit_is_the_servos_current_limit() -> None:
    """Current-based position, no ``current_limit`` configured: a servo given no goal current
    is sent its own Current Limit register (e-Manual XM430, Current Limit 38, EEPROM: it
    cannot change while torque is on) — each servo's value, read from it once (one READ per
    servo at the first write; later writes are one Sync Write, one packet on the line)."""
    # seed 26 (read ahead): bus_tick.py:618-626 (the configured limit, else the register once)
    rig = build_rig("XM430-W350", 2, configure=False,
                    servo_kwargs={"mode": CommandMode.CURRENT_BASED_POSITION})  # fmt: skip
    rig.sim.servo(2).table.set("Current Limit", 700)  # another tool's limit, left as it is
    rig.bus.configure()
    limits = [rig.sim.servo(k).table.get("Current Limit") for k in (1, 2)]
    assert limits[1] == 700
    assert limits[0] != 700
    rig.bus.enable_torque()
    rig.bus.read_state()
    before = rig.sim.packets
    rig.bus.write_commands(np.zeros(2))
    assert rig.sim.packets - before == 2 + 1  # a READ of each limit, then the Sync Write
    assert [rig.sim.servo(k).table.get("Goal Current") for k in (1, 2)] == limits
    rig.bus.write_commands(np.zeros(2), current=[0.2, math.nan])
    assert rig.sim.packets - before == 3 + 1
    assert rig.sim.servo(1).table.get("Goal Current") == round(0.2 / XM430_CURRENT_UNIT)
    assert rig.sim.servo(2).table.get("Goal Current") == 700


@pytest.mark.parametrize("watchdog", [None, 0.1])
def test_a_tripped_bus_watchdog_is_reported_by_the_next_health_read(watchdog: float | None) -> None:
    """e-Manual XL330, Bus Watchdog (98): when it trips, the servo stops and the register
    reads 0xFF (-1) until it is written 0.  The health read carries it: the tripped servo
    reports WATCHDOG_TRIPPED at the next health read, the other not — whether the watchdog
    is armed (5 units of 20 ms, reading 5) or not (0) on the servo that did not trip."""
    # seed 26 (read ahead): bus_tick.py:436 (wd == 0xFF)
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=10.0,
                    watchdog_period=watchdog)  # fmt: skip
    state = rig.bus.read_state(health=True)
    assert not any(f & Fault.WATCHDOG_TRIPPED for f in state.faults)
    rig.sim.faults.add(SimFault(FaultKind.WATCHDOG_TRIP, servo_id=2, at=rig.clock.now()))
    rig.sim.step(0.002)
    assert rig.sim.servo(2).table.get("Bus Watchdog") == -1  # the byte 0xFF, read signed
    assert rig.sim.servo(1).table.get("Bus Watchdog") == (0 if watchdog is None else 5)
    state = rig.bus.read_state(health=False)
    assert not state.faults[1] & Fault.WATCHDOG_TRIPPED  # not read yet
    state = rig.bus.read_state(health=True)
    assert state.faults[1] & Fault.WATCHDOG_TRIPPED
    assert not state.faults[0] & Fault.WATCHDOG_TRIPPED


STS_CURRENT_UNIT = 6.5e-3  # [A] STS Present Current (Feetech memory table)
STS_LOAD_SIGN = 1 << 10  # Present Load: 0.1 % units, direction in bit 10 (sign-magnitude)
STS_CURRENT_SIGN = 1 << 15  # the bit Feetech's SDK decodes as Present Current's direction


def _sts_reads(rig: Rig, values: dict[str, int]) -> None:
    """From now on every read of simulated servo 1 (an STS3215) that covers one of the 2-byte
    registers in ``values`` (the simulator's names) returns that raw value there,
    little-endian (the STS byte order, PROTOCOL.md §4); the rest as the servo has it."""
    servo = rig.sim.servo(1)
    table = servo.info.table
    original = servo.read

    def spy(address: int, length: int) -> bytes | None:
        data = original(address, length)
        if data is None:
            return None
        out = bytearray(data)
        for name, raw in values.items():
            at = table.item(name).address - address
            if at >= 0 and at + 2 <= length:
                out[at : at + 2] = raw.to_bytes(2, "little")
        return bytes(out)

    servo.read = spy  # type: ignore[method-assign]


@pytest.mark.parametrize(
    ("load", "current", "sign"),
    [
        (1, 100, 1),  # the smallest load each way: its direction
        (STS_LOAD_SIGN | 1, 100, -1),
        (STS_LOAD_SIGN | 1, STS_CURRENT_SIGN | 100, -1),
        (1, STS_CURRENT_SIGN | 100, 1),  # the load's direction wins over bit 15
        (STS_LOAD_SIGN | 500, 100, -1),
        (0, 100, 1),  # no load: the current keeps its own sign, + when it gives none
        (0, STS_CURRENT_SIGN | 100, -1),
    ],
)
def test_an_sts_current_takes_the_direction_of_the_smallest_load(
    load: int, current: int, sign: int
) -> None:
    """STS: Present Current (69) is a magnitude in 6.5 mA; the direction of the drive is
    Present Load's (60, 0.1 % of full duty, direction in bit 10) — even at one unit, 0.1 %,
    either way.  At zero load the current keeps its own sign (bit 15, as Feetech's SDK
    decodes it), + when it has none.  The joint torque follows the current's sign."""
    # seed 26: bus_tick.py:364 'if load < 0' -> 'if load < -1'
    rig = build_rig("STS3215", 1, positions=[0.0])
    _sts_reads(rig, {"Present_Load": load, "Present_Current": current})
    state = rig.bus.read_state()
    assert state.current[0] == pytest.approx(sign * 100 * STS_CURRENT_UNIT, rel=1e-12)
    assert math.copysign(1.0, state.torque[0]) == sign
    magnitude = (load & (STS_LOAD_SIGN - 1)) * 1e-3
    assert state.load[0] == pytest.approx(-magnitude if load & STS_LOAD_SIGN else magnitude)


def test_a_tick_before_start_up_is_refused_and_sends_nothing() -> None:
    """Before configure() the blocks are not laid out and the servos' settings unknown: a
    state read or a goal write is refused, saying to configure first, and no packet reaches
    the line (a goal sent now would move a servo whose limits were never written)."""
    # read ahead (bus_tick.py:153-154, :521-522, not run by the fast set)
    rig = build_rig("XL330-M288", 2, configure=False)
    sent = rig.packets()
    with pytest.raises(ConfigurationError, match=r"call configure\(\) before read_state\(\)"):
        rig.bus.read_state()
    with pytest.raises(ConfigurationError, match=r"call configure\(\) before write_commands"):
        rig.bus.write_commands(np.zeros(2))
    assert rig.packets() == sent
    assert rig.bus.stats.ticks == 0
    assert rig.bus.stats.writes == 0


X_VELOCITY_UNIT = 0.0239691227  # [rad/s] a Present Velocity unit: 0.229 rev/min (PROTOCOL.md §3.5)
STS_VELOCITY_SIGN = 1 << 15  # STS Present Velocity: steps/s, direction in bit 15 (sign-magnitude)


def test_present_velocity_is_read_in_radians_per_second_at_the_models_unit() -> None:
    """Two XL330s driven towards goals on either side: each one's velocity is its Present
    Velocity register (signed, two's complement, e-Manual 128) × 0.229 rev/min; the two
    are non-zero and of opposite signs."""
    # seed 27: bus_tick.py:358 'vel * ctx.v_per_raw[i]' -> 'vel / ctx.v_per_raw[i]'
    rig = build_rig("XL330-M288", 2, positions=[0.0, 0.0])
    rig.bus.enable_torque()
    for _ in range(30):
        rig.bus.read_state()
        rig.bus.write_commands(np.array([1.0, -1.0]))
        rig.sim.step(0.005)
    state = rig.bus.read_state()
    raw = [rig.sim.servo(k).table.get("Present Velocity") for k in (1, 2)]
    assert raw[0] != 0
    assert (raw[0] > 0) != (raw[1] > 0)
    for k in (0, 1):
        assert state.velocity[k] == pytest.approx(raw[k] * X_VELOCITY_UNIT, rel=1e-9), k


@pytest.mark.parametrize(("raw", "steps"), [(300, 300), (STS_VELOCITY_SIGN | 300, -300),
                                            (1, 1), (STS_VELOCITY_SIGN | 1, -1)])  # fmt: skip
def test_an_sts_velocity_is_its_steps_per_second_with_the_direction_of_bit_15(
    raw: int, steps: int
) -> None:
    """STS Present Velocity (58): steps per second — 4096 steps a turn — with the direction
    in bit 15 (Feetech memory table; sign-magnitude, as Feetech's SDK decodes it)."""
    # seed 27: bus_tick.py:358 (the velocity's unit), bus_core.py:121-124 (sign-magnitude)
    rig = build_rig("STS3215", 1, positions=[0.0])
    _sts_reads(rig, {"Present_Velocity": raw})
    state = rig.bus.read_state()
    assert state.velocity[0] == pytest.approx(steps * FOUR_K, rel=1e-12)


@pytest.mark.parametrize("mode", [CommandMode.POSITION, CommandMode.CURRENT_BASED_POSITION])
@pytest.mark.parametrize("current", [[math.nan], [0.1], [], [0.1, 0.1, 0.1], [[0.1, 0.1]]])
def test_goal_currents_of_the_wrong_shape_are_refused_and_nothing_is_sent(
    mode: CommandMode, current: list[float] | list[list[float]]
) -> None:
    """write_commands takes one goal current per servo (a 1-D array of the bus's length):
    fewer, more or a 2-D array is refused naming the length wanted and the shape given —
    even all NaN ("none given") in position mode — before anything is sent."""
    # seed 27: bus_tick.py:528 'cur.shape[0] != n' -> 'cur.shape[0] > n'
    rig = build_rig("XL330-M288", 2, servo_kwargs={"mode": mode})
    rig.bus.enable_torque()
    goals = [rig.sim.servo(k).table.get("Goal Position") for k in (1, 2)]
    sent = rig.packets()
    shape = np.asarray(current, dtype=np.float64).shape
    with pytest.raises(ValueError, match=rf"^bus sim: current must have 2 entries "
                                         rf"\(got {re.escape(str(shape))}\)$"):  # fmt: skip
        rig.bus.write_commands([0.1, 0.2], current=current)
    assert rig.packets() == sent
    assert [rig.sim.servo(k).table.get("Goal Position") for k in (1, 2)] == goals
    rig.bus.write_commands([0.1, 0.2], current=[math.nan, math.nan])  # the right shape: taken
    assert [rig.sim.servo(k).table.get("Goal Position") for k in (1, 2)] == [
        2048 + round(0.1 / FOUR_K),
        2048 + round(0.2 / FOUR_K),
    ]


SYNC_READ, FAST_SYNC_READ, READ = 0x82, 0x8A, 0x02  # Protocol 2.0 instructions (e-Manual)


def test_each_servo_is_asked_alone_at_the_third_group_silent_read() -> None:
    """drivers.md (silent servo): only after ``Tick.GROUP_SILENT_TICKS`` (3) reads in a row
    that no servo of the group answered is each servo asked on its own.  A dead servo 1 whose
    followers wait for it: the first two reads are one Sync Read each, nothing else; the
    third is followed by one READ to each servo."""
    # mini-run of T3 (wave 3): bus_tick.py:93 'GROUP_SILENT_TICKS = 3' -> '= 4'
    rig = build_rig("XL330-M288", 3, fast_sync_read=False, health_period=10.0,
                    probe_period=10.0)  # fmt: skip
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=1, at=rig.clock.now()))
    for _ in range(2):
        before = rig.packets()
        assert not rig.bus.read_state().fresh.any()
        assert rig.packets() == before + 1
        assert [(p[4], p[7]) for p in list(rig.sim.port.written)[-1:]] == [(0xFE, SYNC_READ)]
    before = rig.packets()
    assert list(rig.bus.read_state().fresh) == [False, True, True]
    assert rig.packets() == before + 4
    sent = list(rig.sim.port.written)[-4:]
    assert [(p[4], p[7]) for p in sent] == [(0xFE, SYNC_READ), (1, READ), (2, READ), (3, READ)]


def test_only_the_first_silent_servo_leaves_the_group_read() -> None:
    """drivers.md (silent servo): a servo silent on its own leaves the group read after that
    one tick — the first silent one in list order: the servos behind it may only have been
    waiting for it.  Servo 2 of 4 is dead and 3 and 4 wait for it: after the tick that met
    the silence only servo 2 is out, and 3 and 4 answer the next read."""
    # mini-run of T3 (wave 3): bus_tick.py:257 'silent_alone = res.missing[:1]' -> '[:2]'
    rig = build_rig("XL330-M288", 4, fast_sync_read=False, health_period=10.0,
                    probe_period=10.0)  # fmt: skip
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at=rig.clock.now()))
    assert list(rig.bus.read_state().fresh) == [True, False, False, False]
    for _ in range(2):
        assert list(rig.bus.read_state().fresh) == [True, False, True, True]


def test_a_reading_taken_by_the_fast_sync_read_fallback_is_stamped_with_its_own_request() -> None:
    """drivers.md: a reading is stamped with the time of its request.  A Fast Sync Read that
    a silent servo spoils is followed by a plain Sync Read of the servos it lost: the reading
    servo 1 gives there is stamped with that second request — after the first went out, not
    before it."""
    # mini-run of T3 (wave 3): bus_tick.py:279 'self._late[i] = True' -> '= False'
    rig = build_rig("XL330-M288", 3, health_period=10.0, probe_period=10.0)
    assert rig.bus.fast_sync_read
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at=rig.clock.now()))
    sent: list[tuple[float, int]] = []
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        sent.append((t, packet[7]))
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    state = rig.bus.read_state()
    assert [inst for _, inst in sent] == [FAST_SYNC_READ, SYNC_READ]
    assert state.fresh[0]
    assert sent[0][0] < state.stamp[0] <= sent[1][0]


def test_a_servo_whose_probe_goes_unanswered_is_pinged_once_a_probe_period() -> None:
    """drivers.md (silent servo): a servo out of the group read is pinged every
    ``probe_period`` until it answers — a ping that goes unanswered schedules the next one a
    period later, not at the next read.  Servo 2 silent for 0.3 s, read every 10 ms with a
    probe period of 50 ms: about 6 pings (one per period), each at least a period after
    the one before, not one per read; the data of servo 1 stays fresh throughout."""
    # seed 28: bus_tick.py:454 '_next_probe[i] = self.ctx.clock() + …' -> '- …'
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=10.0,
                    probe_period=PROBE_PERIOD)  # fmt: skip
    t0 = rig.clock.now()
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at=t0, until=t0 + 0.3))
    pings: list[float] = []
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        if packet[4] == 2 and packet[7] == 0x01:  # PING of servo 2
            pings.append(t)
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    while rig.clock.now() < t0 + 0.29:
        assert rig.bus.read_state().fresh[0]
        rig.sim.step(0.01)
    assert 4 <= len(pings) <= 6, pings
    assert all(b - a >= PROBE_PERIOD for a, b in itertools.pairwise(pings)), pings


def test_the_bus_counts_each_health_read_it_makes_and_only_those() -> None:
    """``Bus.stats`` (docs/drivers.md: counters since open): a read with ``health=True`` is a
    state read and a health read; one with ``health=False`` a state read only.  The daemon's
    allocation benchmark and the hardware suite read these counters to see the health
    schedule."""
    # seed 29: bus_tick.py:408 'health_reads += 1' -> '+= 0'
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=10.0)
    stats = rig.bus.stats
    health0, state0 = stats.health_reads, stats.state_reads
    for health in (True, False, True, False, True):
        assert rig.bus.read_state(health=health).fresh.all()
    assert stats.health_reads - health0 == 3
    assert stats.state_reads - state0 == 5
