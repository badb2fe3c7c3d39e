"""Recovery behaviours no test checked (mutation run of 21 Dec 2026, drivers/bus_recovery.py;
docs/testing.md): the AX-12A's alarm is released with torque off, the not-armed error names
each read-back that failed, a servo that still reports a hardware error with torque on is not
called recovered, ``stats.recoveries`` counts recoveries, and the Bus Watchdog is armed at its
period (a survivor of the run of 21 Dec 2026, 13:28: a positive period disarmed it), and a
servo whose alarm release failed is not later taken for one that reset (bus_recovery.py:136);
and a servo whose Torque Enable reads back anything but the 1 written is not called armed
(bus_recovery.py:310, seed 24: a value above 1 passed); an AX-12A reporting only Angle Limit
Error is armed — the bit is no hardware error — unless its Alarm Shutdown takes it
(bus_recovery.py:316, seed 24: any status bit was taken for one).  Read ahead of seed 26: a
servo silent after its reboot is pinged for 2 s, rebooted again up to ``reboot_attempts``
times, then given up with a BusTimeout saying so (bus_recovery.py:230-235); an AX-12A set to
free run (Max Torque 0) is recovered only to a Torque Limit configured in its gains
(:156-167).  Seed 26: a reboot clears a servo's hardware fault only at a health reading taken
after it (bus_recovery.py:108).  Read ahead of seed 27 (lines the fast set never ran): a
rebooted servo armed before any read restored it gets its RAM gains back first (:290); one
whose Hardware Error Status still reads a bit after its reboot is not recovered, every one of
``reboot_attempts`` is tried, and the bus reports the fault with the alert (:240-247); a lost
port is reopened and configured again only once it is back (:76-82).  Wave 3 (read ahead): a
tripped Bus Watchdog is cleared with 0 before it is armed again, and takes goals again (:211).

Oracles: the simulator's control tables and the Protocol 1.0 packets on its line (e-Manual
AX-12A: WRITE = 0x03, Torque Enable 24, Torque Limit 34; "once error conditions are resolved
and Torque Limit is changed to the value other than 0, the motor can be operated again" — with
Torque Enable still 1 it drives at once, toward whatever goal it last had).
"""

from __future__ import annotations

import itertools
import math

import pytest

from motiond.drivers import BusTimeout, ConfigurationError, Fault, ServoHardwareError
from motiond.sim_backend import Fault as SimFault
from motiond.sim_backend import FaultKind

from .conftest import Rig, build_rig
from .test_ax_recovery import _loaded_ax
from .test_mutants_bus_core import instruction_ids
from .test_mutants_tick import loop_ticks

WRITE, TORQUE_ENABLE, TORQUE_LIMIT = 0x03, 24, 34
REBOOT = 0x08  # Protocol 2.0 instruction (e-Manual)
FOUR_K = 2 * math.pi / 4096  # [rad] one count of a 4096-count encoder (PROTOCOL.md §3)


def _overloaded_ax() -> Rig:
    rig = _loaded_ax()
    rig.sim.faults.add(SimFault(FaultKind.HARDWARE_ERROR, servo_id=1, bits=0x20,
                                at=rig.clock.now()))  # fmt: skip
    rig.sim.step(0.002)
    assert rig.bus.read_state().faults[0] & Fault.OVERLOAD
    return rig


def test_the_ax_alarm_is_released_with_torque_off() -> None:
    """Torque Limit is rewritten only while Torque Enable reads 0 on the servo: the release
    must not drive the joint before it is re-armed at its present position."""
    rig = _overloaded_ax()
    sim = rig.sim.servo(1)
    assert sim.table.get("Torque Enable") == 1  # the alarm leaves it as it was
    at_release: list[int] = []
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        if packet[4] == WRITE and packet[5] == TORQUE_LIMIT and packet[6] != 0:
            at_release.append(sim.table.get("Torque Enable"))
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    assert rig.bus.recover(1), rig.bus.recovery_error
    assert at_release  # Torque Limit restored (the release, then the RAM settings) ...
    assert set(at_release) == {0}  # ... each time with torque off
    assert sim.table.get("Torque Enable") == 1  # re-armed afterwards


def test_recoveries_are_counted() -> None:
    rig = _overloaded_ax()
    assert rig.bus.stats.recoveries == 0
    assert rig.bus.recover(1), rig.bus.recovery_error
    assert rig.bus.stats.recoveries == 1
    sim = rig.sim.servo(1)
    sim.firmware.temperature = 85.0  # a second alarm, whose cause persists: counted too
    rig.sim.step(0.002)
    rig.bus.read_state()
    assert not rig.bus.recover(1)
    assert rig.bus.stats.recoveries == 2


def test_a_recovery_that_does_not_take_names_torque_enable_read_back() -> None:
    """A hot STS3215 (no Hardware Error Status to read after its restart) latches overheating
    again and keeps torque off: the error says that Torque Enable reads 0, not only that an
    error bit is set."""
    rig = build_rig("STS3215", 2, health_period=0.05)
    rig.bus.enable_torque()
    sim = rig.sim.servo(2)
    sim.firmware.temperature = 95.0  # above its Temperature Limit (70 °C)
    rig.sim.step(0.002)
    assert rig.bus.read_state(health=True).faults[1] & Fault.OVERHEATING
    assert not rig.bus.recover(2)
    err = rig.bus.recovery_error
    assert isinstance(err, ServoHardwareError)
    assert "Torque Enable reads 0 after writing 1" in str(err)
    assert sim.table.get(sim.names.torque_enable) == 0


def test_an_ax_reporting_a_hardware_error_is_not_armed_though_it_holds_torque() -> None:
    """Alarm Shutdown 0x20 (overload only): a hot AX-12A keeps Torque Limit and reports
    overheating in every status packet.  Torque Enable and Torque Limit read back fine, so
    only the error bit tells: torque-on refused."""
    rig = build_rig("AX-12A", 1, positions=[0.0], servo_kwargs={"shutdown": 0x20})
    sim = rig.sim.servo(1)
    assert sim.table.get("Shutdown") == 0x20  # AX-12A Alarm Shutdown (18)
    sim.firmware.temperature = 85.0  # above its Temperature Limit (70 °C)
    rig.sim.step(0.002)
    with pytest.raises(ServoHardwareError, match=r"servo ID 1: .*not armed") as err:
        rig.bus.enable_torque()
    assert "the servo reports a hardware error" in str(err.value)
    assert "Torque Enable reads" not in str(err.value)
    assert "Torque Limit reads" not in str(err.value)
    assert sim.table.get("Torque Limit") != 0  # held: the error is the only sign


@pytest.mark.parametrize(("period", "raw"), [(0.1, 5), (0.02, 1), (2.54, 127), (None, 0), (0.0, 0)])
def test_the_bus_watchdog_is_armed_at_its_period_and_disarmed_by_none(
    period: float | None, raw: int
) -> None:
    """e-Manual (XL330, Bus Watchdog 98): the unit is 20 ms, 1..127 arms it, 0 disarms it."""
    rig = build_rig("XL330-M288", 2)
    rig.bus.set_bus_watchdog(period)
    for sid in (1, 2):
        sim = rig.sim.servo(sid)
        assert sim.table.get("Bus Watchdog") == raw, sid


@pytest.mark.parametrize(("period", "raw"), [(0.1, 5), (None, 0)])
def test_a_tripped_bus_watchdog_is_cleared_before_it_is_armed_again(
    period: float | None, raw: int
) -> None:
    """e-Manual X series, Bus Watchdog (98): a tripped watchdog reads 0xFF and refuses goals
    and any non-zero value until 0 is written.  Re-arming a bus whose servo 2 tripped (the
    loop stalled) clears it first: it is armed again at the period (or left off), with no
    error, and takes goals again."""
    # wave 3 (read ahead): bus_recovery.py:211 'write_register(sid, BUS_WATCHDOG, 0)' -> ', 1)'
    rig = build_rig("XL330-M288", 2)
    rig.bus.enable_torque()
    rig.sim.servo(2).firmware.force_watchdog_trip()
    assert rig.sim.servo(2).table.get("Bus Watchdog") == -1  # 0xFF, as the servo reads it
    rig.bus.set_bus_watchdog(period)
    assert [rig.sim.servo(sid).table.get("Bus Watchdog") for sid in (1, 2)] == [raw, raw]
    rig.bus.write_commands([0.2, -0.2])
    assert rig.sim.servo(2).table.get("Goal Position") == 2048 - round(0.2 / FOUR_K)


def test_an_ax_whose_alarm_release_failed_is_not_taken_for_a_reset_after_a_silence() -> None:
    """A hot AX-12A: the release writes Torque Enable 0 and fails (Torque Limit stays 0 while
    the cause persists).  Its torque is off since then, as the bus knows: when it goes silent
    and answers again, Torque Enable reading 0 is no sign that it reset (TORQUE_LOST means
    torque came back off although it was on — the loop would re-arm it as a reset servo)."""
    rig = build_rig("AX-12A", 2, positions=[0.0, 0.0], health_period=0.05)
    rig.bus.enable_torque()
    sim = rig.sim.servo(1)
    sim.firmware.temperature = 85.0  # above its Temperature Limit (70 °C)
    rig.sim.step(0.002)
    assert rig.bus.read_state(health=True).faults[0] & Fault.OVERHEATING
    assert not rig.bus.recover(1)
    assert "Torque Limit reads 0" in str(rig.bus.recovery_error)
    assert sim.table.get("Torque Enable") == 0  # the release left it off
    t = rig.clock.now()
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=1, at=t, until=t + 0.05))
    for _ in range(100):
        rig.sim.step(0.005)
        state = rig.bus.read_state()
    assert rig.bus.stats.timeouts >= 1  # silent ...
    assert rig.bus.stats.probes >= 1  # ... then back
    assert state.fresh.all()
    assert not state.faults[0] & Fault.TORQUE_LOST
    assert state.faults[0] & Fault.OVERHEATING
    assert sim.table.get("Torque Enable") == 0


def _torque_enable_reads(rig: Rig, servo_id: int, value: int) -> None:
    """From now on every read of the simulated servo ``servo_id`` that covers its Torque
    Enable byte returns ``value`` there (the rest as the servo has it)."""
    servo = rig.sim.servo(servo_id)
    at = servo.info.table.item(servo.names.torque_enable).address
    original = servo.read

    def spy(address: int, length: int) -> bytes | None:
        data = original(address, length)
        if data is not None and address <= at < address + length:
            data = data[: at - address] + bytes([value]) + data[at - address + 1 :]
        return data

    servo.read = spy  # type: ignore[method-assign]


@pytest.mark.parametrize("value", [2, 0x80, 0xFF])
def test_an_ax_whose_torque_enable_reads_back_another_value_than_1_is_not_armed(
    value: int,
) -> None:
    """Torque-on is verified by reading back Torque Enable = 1 (e-Manual AX-12A: 0 off,
    1 on — the only two values): a byte that reads otherwise is a servo not working as its
    table says (another model or firmware behind the ID, a register that does not hold what
    it was written) — what the read-back is there to catch; refused, torque marked off."""
    rig = build_rig("AX-12A", 1, positions=[0.0])
    _torque_enable_reads(rig, 1, value)
    with pytest.raises(ServoHardwareError, match=rf"servo ID 1: .*not armed: Torque Enable "
                                                 rf"reads {value} after writing 1"):  # fmt: skip
        rig.bus.enable_torque()
    assert rig.sim.servo(1).table.get("Torque Enable") == 1  # the write itself went through


@pytest.mark.parametrize("value", [2, 0xFF])
def test_a_reboot_recovery_whose_torque_enable_reads_back_another_value_is_no_recovery(
    value: int,
) -> None:
    """The same read-back after an XL330's reboot (e-Manual XL330, Torque Enable 64: 0 or 1)."""
    rig = build_rig("XL330-M288", 2)
    rig.bus.enable_torque()
    rig.sim.faults.add(SimFault(FaultKind.HARDWARE_ERROR, servo_id=2, bits=0x20,
                                at=rig.clock.now()))  # fmt: skip
    rig.sim.step(0.002)
    assert rig.bus.read_state(health=True).faults[1] & Fault.OVERLOAD
    _torque_enable_reads(rig, 2, value)
    assert not rig.bus.recover(2)
    err = rig.bus.recovery_error
    assert isinstance(err, ServoHardwareError)
    assert f"Torque Enable reads {value} after writing 1" in str(err)


ANGLE_LIMIT_ERROR = 0x02  # AX-12A status error bit 1 (e-Manual)


@pytest.mark.parametrize("shutdown", [0x24, 0x24 | ANGLE_LIMIT_ERROR])
def test_an_ax_reporting_angle_limit_error_is_armed_unless_its_alarm_shutdown_takes_it(
    shutdown: int,
) -> None:
    """e-Manual AX-12A: error bit 1, Angle Limit Error, is set while Goal Position lies outside
    CW..CCW Angle Limit — here its CW limit raised to 600 after start-up (another tool) while
    the shaft rests at 512, so torque-on's goal := present is outside.  It is no hardware
    error: with the factory Alarm Shutdown (0x24: overheating, overload) the servo holds
    torque, reads back armed and is armed, the angle limit reported; with bit 1 in its Alarm
    Shutdown it shuts down (Torque Limit 0) and is not."""
    rig = build_rig("AX-12A", 1, positions=[0.0], servo_kwargs={"shutdown": shutdown})
    sim = rig.sim.servo(1)
    assert sim.table.get("Shutdown") == shutdown
    assert sim.table.get("Present Position") == 512
    sim.table.set("CW Angle Limit", 600)
    if shutdown & ANGLE_LIMIT_ERROR:
        with pytest.raises(ServoHardwareError, match=r"servo ID 1: .*not armed: Torque Limit "
                                                     r"reads 0"):  # fmt: skip
            rig.bus.enable_torque()
        return
    rig.bus.enable_torque()  # not refused
    assert sim.table.get("Torque Enable") == 1
    assert sim.table.get("Torque Limit") != 0
    state = rig.bus.read_state()
    assert state.error_byte[0] == ANGLE_LIMIT_ERROR
    assert state.faults[0] == Fault.ANGLE_LIMIT


REBOOT = 0x08  # Protocol 2.0 instruction
REBOOT_WAIT = 2.0  # [s] drivers.md: a servo gets 2 s to come back after a reboot


@pytest.mark.parametrize("attempts", [1, 2])
def test_a_servo_silent_after_its_reboot_is_rebooted_again_after_two_seconds_then_given_up(
    attempts: int,
) -> None:
    """recover(): a servo that does not answer after its REBOOT is pinged for 2 s (the time a
    servo gets to come back), then rebooted again — ``reboot_attempts`` times in all — and
    the recovery fails with a BusTimeout saying so; nothing else is sent to it (no restore,
    no torque-on).  Oracle: the instruction packets on the simulated line and the stepped
    clock."""
    # seed 26 (read ahead): bus_recovery.py:230-235 and :322-330 (_wait_alive)
    rig = build_rig("XL330-M288", 2, reboot_attempts=attempts)
    rig.bus.enable_torque()
    rig.bus.write_commands(rig.bus.read_state().position)  # the loop runs
    log: list[tuple[float, int, int]] = []  # (time [s], ID, instruction)
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        log.append((rig.clock.now(), packet[4], packet[7]))  # FF FF FD 00 ID LEN LEN INST
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at=rig.clock.now()))
    t0 = rig.clock.now()
    assert not rig.bus.recover(2)
    took = rig.clock.now() - t0
    err = rig.bus.recovery_error
    assert isinstance(err, BusTimeout)
    assert err.servo_id == 2
    assert "silent for 2 s after its reboot" in str(err)
    reboots = [t for t, sid, inst in log if inst == REBOOT]
    assert len(reboots) == attempts
    for a, b in itertools.pairwise(reboots):
        assert REBOOT_WAIT <= b - a < REBOOT_WAIT + 0.05
    assert attempts * REBOOT_WAIT <= took < attempts * (REBOOT_WAIT + 0.05)
    assert {(sid, inst) for _, sid, inst in log} == {(2, REBOOT), (2, 0x01)}  # and PINGs


@pytest.mark.parametrize("configured", [None, 600])
def test_an_ax_set_to_free_run_is_recovered_only_to_a_configured_torque_limit(
    configured: int | None,
) -> None:
    """e-Manual AX-12A: Torque Limit (34, RAM) takes Max Torque (14, EEPROM) at power-on; the
    alarm release writes it back.  Max Torque 0 (the servo set to free run) leaves nothing to
    restore it to: the recovery fails with a ConfigurationError saying what to set, torque
    left off — unless a Torque Limit is configured in the servo's gains, which is written
    and the servo armed."""
    # seed 26 (read ahead): bus_recovery.py:156-167 (_torque_limit)
    gains = {} if configured is None else {"gains": {"Torque Limit": configured}}
    rig = build_rig("AX-12A", 2, positions=[0.0, 0.0], servo_kwargs=gains)
    sim = rig.sim.servo(1)
    sim.table.set("Max Torque", 0)
    recovered = rig.bus.recover(1)
    if configured is None:
        assert not recovered
        err = rig.bus.recovery_error
        assert isinstance(err, ConfigurationError)
        assert err.servo_id == 1
        assert "Max Torque (EEPROM) reads 0" in str(err)
        assert sim.table.get("Torque Enable") == 0
        return
    assert recovered, rig.bus.recovery_error
    assert sim.table.get("Torque Limit") == configured
    assert sim.table.get("Torque Enable") == 1


def test_a_reboot_clears_a_hardware_fault_only_at_a_health_reading_taken_after_it() -> None:
    """An overloaded XL330 (Hardware Error Status 0x20, the alert bit in its status) rebooted
    by the loop: the reboot is a request, not evidence — while the servo boots (silent) its
    faults still report the overload it had, and they clear at the first health reading
    taken after its reboot (its register reads 0 then, e-Manual: a reboot clears Hardware
    Error Status), as the daemon re-arms a rebooted servo only on such a reading."""
    # seed 26: bus_recovery.py:108 '&= ~Fault.TORQUE_LOST' -> '&= not Fault.TORQUE_LOST'
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=0.001,
                    restore_budget=1.0)  # fmt: skip
    rig.bus.enable_torque()
    rig.bus.write_commands(rig.bus.read_state().position)
    rig.sim.faults.add(SimFault(FaultKind.HARDWARE_ERROR, servo_id=2, bits=0x20,
                                at=rig.clock.now()))  # fmt: skip
    rig.sim.step(0.002)
    overload = Fault.OVERLOAD | Fault.HARDWARE_ALERT
    assert rig.bus.read_state(health=True).faults[1] & overload == overload
    rig.bus.reboot(2)
    rebooted = rig.clock.now()
    booting = 0
    for state in loop_ticks(rig, 200, 0.01):
        if state.health_stamp[1] > rebooted:
            break
        booting += 1
        assert state.faults[1] & overload == overload, repr(state.faults[1])
        assert state.faults[0] == Fault.NONE
    assert booting > 10  # ~0.5 s of boot (the simulated servo's) at 10 ms a tick
    assert state.health_stamp[1] > rebooted
    assert state.hardware_error[1] == 0
    assert state.faults[1] == Fault.NONE, repr(state.faults[1])


def test_a_rebooted_servo_gets_its_gains_back_before_its_torque_is_turned_on() -> None:
    """A reboot resets RAM to its defaults (e-Manual X series: Position P Gain, RAM, 400 at
    power-on); arming the servo before any state read restored it must first put the
    configured gain back — else it would hold its joint at the factory stiffness."""
    # read ahead (bus_recovery.py:290, not run by the fast set): the restore in enable_torque
    rig = build_rig("XL330-M288", 2, servo_kwargs={"gains": {"Position P Gain": 500}})
    sim = rig.sim.servo(1)
    assert sim.table.get("Position P Gain") == 500
    rig.bus.reboot(1)
    for _ in range(100):  # 1 s: the simulated servo has booted
        rig.sim.step(0.01)
    assert sim.table.get("Position P Gain") == 400  # RAM at its defaults
    assert sim.table.get("Torque Enable") == 0
    rig.bus.enable_torque([1])
    assert sim.table.get("Torque Enable") == 1
    assert sim.table.get("Position P Gain") == 500


def test_a_servo_whose_hardware_error_persists_after_its_reboot_is_not_recovered() -> None:
    """An XL330 still too hot after its reboot: its Hardware Error Status reads bit 2
    (e-Manual: 0x04, Overheating Error) again, so it is not armed — recovery fails naming the
    register's value, its torque stays off, and the bus reports the overheating with the
    alert (the loop must not take it for a recovered servo)."""
    # read ahead (bus_recovery.py:240-247, not run by the fast set): hw after the reboot
    rig = build_rig("XL330-M288", 2, reboot_attempts=3)
    rig.bus.enable_torque()
    sim = rig.sim.servo(1)
    sim.firmware.temperature = 95.0  # above its Temperature Limit (EEPROM)
    rig.sim.step(0.05)  # the servo shuts down
    assert int(sim.table.get("Hardware Error Status")) == 0x04
    reboots = instruction_ids(rig, REBOOT)
    assert rig.bus.recover(1) is False
    assert reboots == [1, 1, 1]  # every one of reboot_attempts tried: the cause may clear
    err = rig.bus.recovery_error
    assert isinstance(err, ServoHardwareError)
    assert "not armed: Hardware Error Status reads 0x04 after its reboot" in str(err)
    assert err.servo_id == 1
    assert sim.table.get("Torque Enable") == 0
    state = rig.bus.read_state(health=False)
    assert state.hardware_error[0] == 0x04
    hot = Fault.OVERHEATING | Fault.HARDWARE_ALERT
    assert state.faults[0] & hot == hot, repr(state.faults[0])
    assert state.faults[1] & hot == Fault.NONE


def test_a_lost_port_is_reopened_and_configured_again_only_once_it_is_back() -> None:
    """An unplugged adapter (pyserial raises on every call): reopen() says False while it is
    gone; once it is back it reopens the port and configures again — the servo that lost its
    RAM gain meanwhile (a power cycle of its own) has it written back — and the state reads."""
    # read ahead (bus_recovery.py:76-82, not run by the fast set): Recovery.reopen
    rig = build_rig("XL330-M288", 2, servo_kwargs={"gains": {"Position P Gain": 500}})
    t = rig.clock.now()
    rig.sim.faults.add(SimFault(FaultKind.UNPLUG, at=t, until=t + 0.5))
    rig.sim.step(0.01)
    assert rig.bus.reopen() is False
    rig.sim.servo(1).table.set("Position P Gain", 400)  # its power-on value (e-Manual)
    rig.sim.step(1.0)
    assert rig.bus.reopen() is True
    assert rig.sim.servo(1).table.get("Position P Gain") == 500
    assert rig.bus.read_state().fresh.all()
