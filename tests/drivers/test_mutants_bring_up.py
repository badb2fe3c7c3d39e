"""Bring-up behaviours the mutation run found unchecked (docs/testing.md, drivers/bus_bring_up.py):
a servo that refuses an item of the health block's Indirect Address map is named with the item
it refused, as the e-Manual names it; and the Indirect Data layout check takes only the
candidate that reads back exactly the probe's bytes (bus_bring_up.py:405); the start-up report
names each servo's model number and firmware as read; a refused layout-check write and an
adapter latency timer above the bus's timeout are named with the values concerned (run of
seed 23: bus_bring_up.py:321, :393, :253); one servo failing start-up is raised as its own
error, with what it found, not as a count of one; the Bus Watchdog is armed at its period at
start-up and put back at it after a reboot; a second bring-up of servos that kept their RAM
writes no Indirect Address item that already holds its value; a servo found holding knows its
torque is on, so a reset in a silence is a lost torque; an STS3215's position limits written
at start-up survive a power cycle (seed 24: bus_bring_up.py:285, :504, :185, :164, :541, :130);
a configured profile (velocity, acceleration) is written at start-up and resent as configured
with every goal of current-based position mode; two servos carrying another tool's
calibration are refused in one message, before anything is written; a servo that does not keep
a setting is refused naming the value written and the one read; servos of one bus in two
command modes are refused; a servo left at Status Return Level 1 is set to 2, one that keeps 1
is refused; models whose state registers differ are refused on one bus (seed 26, paths the fast
set never ran: :147, :345, :136, :298, :89-98, :426); servos keeping Indirect Data at two
addresses get a warning and a health read without the map that still reads each one's supply
and temperature (:439-444); a layout candidate giving no usable answer (its READ corrupt) is
passed over for the next, and none answering is refused naming each (:397-401, :410).  Seed 26's
survivors: a ping failure names the bus and servo once (:565); a reboot's restore of RAM
settings sends one transaction per read at ``restore_budget`` 0 — a write's read-back is the
next read's (:134).  Wave 3 (read ahead): a layout candidate whose READ the servo answers with
an error number is passed over, and named with that answer when none fits (:402-404); a Bus
Watchdog a previous run left tripped is cleared with 0 before it is armed (:498); Fast Sync
Read is used only on the firmware that has it (:524).

Oracle: the simulator's firmware — the item whose write it refused (its control table's name,
"Indirect Address 1" at 168 on an XL330) and the value that was asked (the address of the
register mapped there); the model number an XM430-W350 sends in its ping reply (e-Manual: 1020)
and a servo the simulator keeps silent; the e-Manual's Bus Watchdog (X series, address 98: unit
20 ms, 1..127 arms it, 0 — its RAM default — leaves it off); the items of each host WRITE the
simulated firmware checks (its ``check_item`` sees every item written); the Feetech memory
table's Lock (55: EEPROM writes are kept over a power cycle only while it is 0), as the
simulated STS keeps its EEPROM; its own control tables
for where Indirect Data 1 is (``sim_backend/tables/dynamixel_x.json``, one layout per firmware,
from the e-Manual) and its Present Position, which an Indirect Address left pointing at it
reads through Indirect Data; the e-Manual's X-series profile units (Profile Velocity 0.229
rev/min, Profile Acceleration 214.577 rev/min²).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from motiond.drivers import (
    BusConfig,
    BusTimeout,
    CommandMode,
    ConfigurationError,
    ModelMismatch,
    Protocol,
    ServoBus,
    ServoConfig,
    ServoRejected,
)
from motiond.drivers import Fault as DriverFault
from motiond.sim_backend import FaultInjector, ServoSpec, SimulatedBus, VirtualClock
from motiond.sim_backend.control_table import ItemSpec, WriteRefusal
from motiond.sim_backend.dxl2_packet import status_packet
from motiond.sim_backend.faults import Fault, FaultKind
from motiond.sim_backend.reply import Reply

from .conftest import build_rig


def test_a_refused_health_map_write_names_the_item_the_servo_refused() -> None:
    rig = build_rig("XL330-M288", 2, configure=False)
    firmware = rig.sim.servo(2).firmware
    own_rules = firmware.check_item
    refused: list[tuple[str, int]] = []

    def refuse_health_slots(item: ItemSpec, value: int) -> WriteRefusal | None:
        # A firmware that refuses to map the health registers (all below 160 on an X servo);
        # the layout check's own mapping (Indirect Address 1, 2 = 168, 170) is taken.
        if item.name.startswith("Indirect Address") and value < 160:
            refused.append((item.name, value))
            return WriteRefusal.RANGE
        return own_rules(item, value)

    firmware.check_item = refuse_health_slots  # type: ignore[method-assign]
    with pytest.raises(ServoRejected, match=r"^bus sim, servo ID 2: ") as err:
        rig.bus.configure()
    assert len(refused) == 1  # the first refusal stops the bring-up
    name, value = refused[0]
    assert name == "Indirect Address 1"  # the e-Manual's first slot (168)
    assert f"{name} = {value}: servo answered data range error" in str(err.value)


def test_a_wrong_indirect_candidate_reading_high_bytes_is_not_taken() -> None:
    """An XL330 on firmware 53 that kept the older layout (Indirect Data 1 at 208: the sources
    disagree on which firmware has which), whose Indirect Address 17 and 18 another tool left
    pointing at Present Position.  The check reads 224 first (the documented table for 53):
    there, in this layout, are Indirect Data 17 and 18 — Present Position's low bytes, C0 08,
    which compare greater than the probe's A8 AA but are not it.  Only 208 answers with the
    probe's bytes, and the health read through it is the servo's own."""
    clock = VirtualClock()
    raw = 0x08C0  # Present Position: low byte 0xC0 > 0xA8
    q = (raw - 2048) * 2 * math.pi / 4096  # [rad] XL330: 4096 counts a turn, 2048 at 0
    sim = SimulatedBus([ServoSpec(1, "xl330_m288", position=q, firmware=53, indirect_data=208)],
                       clock=clock)  # fmt: skip
    servo = sim.servo(1)
    assert servo.info.table.items["Indirect Data 1"].address == 208
    servo.table.set("Indirect Address 17", 132)  # Present Position, bytes 0 and 1
    servo.table.set("Indirect Address 18", 133)
    assert servo.read(224, 2) == bytes([0xC0, 0x08])  # what the wrong candidate reads
    servo.firmware.supply, servo.firmware.temperature = 5.3, 44.0
    cfg = BusConfig(port="sim", protocol=Protocol.DYNAMIXEL_2,
                    servos=(ServoConfig(1, "XL330-M288", joint="j1"),),
                    health_period=0.01)  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    report = bus.configure()
    assert report.servos[0].indirect_data == 208
    assert bus.model(1).table["Indirect Data 1"].address == 208
    state = bus.read_state(health=True)
    assert state.voltage[0] == pytest.approx(5.3, abs=0.05)
    assert state.temperature[0] == pytest.approx(44.0, abs=1.0)


def test_the_start_up_report_names_each_servos_model_number_and_firmware() -> None:
    rig = build_rig(["XL330-M288", "XM430-W350"], 2, configure=False)
    report = rig.bus.configure()
    # e-Manual model numbers: XL330-M288 1200, XM430-W350 1020; firmware as the servo reads
    assert [s.model_number for s in report.servos] == [1200, 1020]
    firmware = [rig.sim.servo(k).table.get("Firmware Version") for k in (1, 2)]
    assert all(f > 0 for f in firmware)
    assert [s.firmware for s in report.servos] == firmware


def test_a_refused_layout_check_write_names_the_addresses_it_asked() -> None:
    """The layout check points Indirect Address 1 and 2 (168, 170 on an XL330) at themselves;
    a firmware that refuses that write is named with both values as sent."""
    rig = build_rig("XL330-M288", 1, configure=False, sim_firmware=53)
    firmware = rig.sim.servo(1).firmware
    own_rules = firmware.check_item

    def refuse_self_map(item: ItemSpec, value: int) -> WriteRefusal | None:
        if item.name.startswith("Indirect Address") and value >= 160:
            return WriteRefusal.RANGE
        return own_rules(item, value)

    firmware.check_item = refuse_self_map  # type: ignore[method-assign]
    with pytest.raises(ServoRejected, match=r"^bus sim, servo ID 1: Indirect Address 1, 2 = "
                       r"168, 170 \(the check of the servo's Indirect Data address\)"):  # fmt: skip
        rig.bus.configure()


def test_a_latency_timer_above_the_timeout_names_both_in_milliseconds(tmp_path: Path) -> None:
    timer = tmp_path / "bus" / "usb-serial" / "devices" / "ttyUSB0" / "latency_timer"
    timer.parent.mkdir(parents=True)
    timer.write_text("16\n")  # [ms] the FTDI default
    sim = SimulatedBus([ServoSpec(1, "xl330_m288")], clock=VirtualClock())
    cfg = BusConfig("ttyUSB0", Protocol.DYNAMIXEL_2, (ServoConfig(1, "XL330-M288"),),
                    name="main", timeout=0.012, latency=0.001, sysfs_root=str(tmp_path),
                    request_low_latency=False)  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=sim.clock.now)
    bus.open()
    with pytest.raises(ConfigurationError, match=r"latency timer is 16 ms, not less than the "
                       r"bus's `timeout` 12 ms: .* raise `timeout` above 18 ms"):  # fmt: skip
        bus.configure()


def _two_xl330s(second: str) -> tuple[SimulatedBus, ServoBus]:
    """A bus configured for two XL330-M288 (IDs 1, 2) where the simulator has an XL330 at 1
    and ``second`` at 2."""
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(1, "xl330_m288"), ServoSpec(2, second)], clock=clock,
                       faults=FaultInjector())  # fmt: skip
    cfg = BusConfig(port="sim", protocol=Protocol.DYNAMIXEL_2,
                    servos=(ServoConfig(1, "XL330-M288", joint="j1"),
                            ServoConfig(2, "XL330-M288", joint="j2")))  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    return sim, bus


def test_one_servo_of_another_model_fails_start_up_with_what_was_found() -> None:
    """The one failure is raised as it is (docs/drivers.md: the bus, the servo ID, what was
    expected and found, what to do), keeping its ``expected`` and ``found``."""
    _, bus = _two_xl330s("xm430_w350")
    with pytest.raises(ModelMismatch) as err:
        bus.configure()
    assert str(err.value) == (
        "bus sim, servo ID 2: expected XL330-M288 (model number 1200) for j2, found "
        "XM430-W350; fix the config or the servo's ID"
    )
    assert (err.value.bus, err.value.servo_id) == ("sim", 2)
    assert (err.value.expected, err.value.found) == ("XL330-M288", "XM430-W350")


def test_one_silent_servo_fails_start_up_with_its_own_message() -> None:
    sim, bus = _two_xl330s("xl330_m288")
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=2))
    with pytest.raises(BusTimeout) as err:
        bus.configure()
    # docs/drivers.md: `bus main, servo ID 1: XL330-M288 (base_yaw) did not answer ping at
    # 1000000 bit/s in 40 tries (...); check power, cable, ID and baud (`motiond scan`)`
    assert re.fullmatch(r"bus sim, servo ID 2: XL330-M288 \(j2\) did not answer ping at "
                        r"1000000 bit/s in \d+ tries \(.+\); check power, cable, ID and baud "
                        r"\(`motiond scan`\)", str(err.value), re.DOTALL)  # fmt: skip
    assert (err.value.bus, err.value.servo_id) == ("sim", 2)


def test_two_failed_servos_are_named_both_under_a_count() -> None:
    sim, bus = _two_xl330s("xm430_w350")
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1))
    with pytest.raises(BusTimeout) as err:  # the first failure's kind, the first servo's ID
        bus.configure()
    head, *lines = str(err.value).split("\n  ")
    assert head == "bus sim, servo ID 1: 2 servos failed start-up:"
    assert lines[0].startswith("bus sim, servo ID 1: XL330-M288 (j1) did not answer ping at ")
    assert lines[1].startswith("bus sim, servo ID 2: expected XL330-M288 (model number 1200)")
    assert len(lines) == 2


@pytest.mark.parametrize(("period", "raw"), [(0.1, 5), (0.02, 1), (1.0, 50), (2.54, 127),
                                             (None, 0)])  # fmt: skip
def test_start_up_arms_the_bus_watchdog_at_its_period_in_20_ms_units(
    period: float | None, raw: int
) -> None:
    rig = build_rig("XL330-M288", 2, configure=False, watchdog_period=period)
    report = rig.bus.configure()
    assert report.watchdog_armed is (period is not None)
    for sid in (1, 2):
        assert rig.sim.servo(sid).table.get("Bus Watchdog") == raw, sid


def test_start_up_clears_a_bus_watchdog_a_previous_run_left_tripped() -> None:
    """e-Manual X series, Bus Watchdog (98): once tripped it reads 0xFF and refuses goals;
    only a write of 0 clears it (a non-zero value is refused until then).  A servo whose
    watchdog a previous run left tripped (its host went silent) is cleared and armed at
    start-up — 0.1 s, 5 units of 20 ms — and takes goals again."""
    # mini-run of T3 (seed-27 wave): bus_bring_up.py:498 'BUS_WATCHDOG, 0' -> 'BUS_WATCHDOG, 1'
    rig = build_rig("XL330-M288", 2, configure=False, watchdog_period=0.1)
    rig.sim.servo(2).firmware.force_watchdog_trip()
    assert rig.sim.servo(2).table.get("Bus Watchdog") == -1  # 0xFF, as the servo reads it
    report = rig.bus.configure()
    assert report.watchdog_armed
    assert [rig.sim.servo(sid).table.get("Bus Watchdog") for sid in (1, 2)] == [5, 5]
    rig.bus.enable_torque()
    rig.bus.write_commands([0.2, -0.2])
    assert rig.sim.servo(2).table.get("Goal Position") == 2048 - round(0.2 / (2 * math.pi / 4096))


@pytest.mark.parametrize(("period", "raw"), [(0.1, 5), (1.0, 50), (2.54, 127)])
def test_a_rebooted_servo_gets_its_bus_watchdog_back_at_its_period(period: float, raw: int) -> None:
    """A reboot resets the Bus Watchdog (RAM) to 0: the servo would run unguarded until
    ``restore`` puts it back at the configured period."""
    rig = build_rig("XL330-M288", 2, watchdog_period=period)
    rig.bus.reboot(1)
    rig.sim.step(1.0)  # the simulated servo boots
    assert rig.sim.servo(1).table.get("Bus Watchdog") == 0
    rig.bus.restore(1)
    assert [rig.sim.servo(sid).table.get("Bus Watchdog") for sid in (1, 2)] == [raw, raw]


def _record_writes(sim: SimulatedBus, ids: tuple[int, ...]) -> list[tuple[int, str, int]]:
    """Each item the servos ``ids`` are asked to write from now on: (ID, item, value)."""
    written: list[tuple[int, str, int]] = []
    for sid in ids:
        firmware = sim.servo(sid).firmware
        own_rules = firmware.check_item

        def record(
            item: ItemSpec, value: int, sid: int = sid, own: Any = own_rules
        ) -> WriteRefusal | None:
            written.append((sid, item.name, value))
            refusal: WriteRefusal | None = own(item, value)
            return refusal

        firmware.check_item = record  # type: ignore[method-assign]
    return written


def test_a_second_bring_up_leaves_an_indirect_address_map_that_is_already_right() -> None:
    """motiond restarted while two XM430-W350 stayed powered: their Indirect Address items
    (RAM) still map the health block.  The new bring-up reads each and writes none of them
    (one READ each, a WRITE only for one that differs), and the health it reads through them
    is the servos' own."""
    rig = build_rig("XM430-W350", 2, health_period=0.01)
    mapped = [rig.sim.servo(sid).table.get("Indirect Address 1") for sid in (1, 2)]
    written = _record_writes(rig.sim, (1, 2))
    again = ServoBus(rig.bus.config, serial=rig.sim.port, clock=rig.clock.now)
    again.open()
    again.configure()
    assert [w for w in written if w[1].startswith("Indirect Address")] == []
    assert [rig.sim.servo(sid).table.get("Indirect Address 1") for sid in (1, 2)] == mapped
    supply = [5.3, 12.1]  # [V]
    for sid, volts in zip((1, 2), supply, strict=True):
        rig.sim.servo(sid).firmware.supply = volts
    rig.clock.advance(0.02)
    state = again.read_state(health=True)
    assert state.voltage == pytest.approx(supply, abs=0.05)


def test_a_servo_found_holding_that_resets_in_a_silence_reports_torque_lost() -> None:
    """motiond exited holding (``close(torque_off=False)``) and starts again: start-up leaves
    the servos' torque as found — on — and knows it is on.  A supply dip then resets servo 2
    (it boots with torque off, 0.5 s): when it answers again it reports ``TORQUE_LOST`` (its
    torque came back off although it was on: the loop re-arms it), as a servo armed by this
    bus does (drivers.md, silent servo)."""
    first = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=0.05,
                      probe_period=0.05)  # fmt: skip
    first.bus.enable_torque()
    first.bus.close(torque_off=False)
    assert [first.sim.servo(sid).torque_on for sid in (1, 2)] == [True, True]
    sim, clock = first.sim, first.clock
    bus = ServoBus(first.bus.config, serial=sim.port, clock=clock.now)
    bus.open()
    bus.configure()
    assert [sim.servo(sid).torque_on for sid in (1, 2)] == [True, True]  # still holding
    t = clock.now()
    sim.faults.add(Fault(FaultKind.BROWNOUT, servo_id=2, at=t, until=t + 0.05, voltage=1.0))
    while clock.now() < t + 1.5:  # the simulated servo boots in 0.5 s
        state = bus.read_state()
        sim.step(0.01)
    assert state.fresh.all()
    assert not sim.servo(2).torque_on
    assert state.faults[1] & DriverFault.TORQUE_LOST
    assert not state.faults[0] & DriverFault.TORQUE_LOST  # servo 1 held on throughout
    assert sim.servo(1).torque_on


def _sts_limits(servo: Any) -> tuple[int, int]:
    """A simulated STS's Min and Max Position Limit, as its table holds them [ticks]."""
    return servo.table.get("Min_Position_Limit"), servo.table.get("Max_Position_Limit")


def test_an_sts_position_limit_written_at_start_up_survives_a_power_cycle() -> None:
    """Configured joint limits are EEPROM items on an STS3215 (Min/Max Position Limit, 9 and
    11): start-up opens the Lock for them and closes it again, so they are kept — after the
    servos' power is cut and restored they still read as written (and the Lock as closed)."""
    rig = build_rig("STS3215", 2, configure=False,
                    servo_kwargs={"min_position": -1.0, "max_position": 1.5})  # fmt: skip
    rig.bus.configure()
    ticks = 4096 / (2 * math.pi)  # STS3215: 4096 a turn, 2048 at the centre
    limits = (2048 - round(1.0 * ticks), 2048 + round(1.5 * ticks))
    for sid in (1, 2):
        servo = rig.sim.servo(sid)
        assert _sts_limits(servo) == limits
        servo.power(False, rig.clock.now())
        servo.power(True, rig.clock.now())
    rig.clock.advance(rig.sim.servo(1).motor.boot_time + 0.1)  # [s] booted again
    for sid in (1, 2):
        servo = rig.sim.servo(sid)
        assert _sts_limits(servo) == limits
        assert servo.table.get("Lock") == 1
        assert (rig.bus.read_register(sid, "Min Position Limit"),
                rig.bus.read_register(sid, "Max Position Limit")) == limits  # fmt: skip


def test_a_configured_profile_is_written_at_start_up_and_resent_with_every_goal() -> None:
    """In current-based position mode the X series' Sync Write block runs from Goal Current
    (102) to Goal Position (116) and holds Profile Acceleration (108) and Profile Velocity
    (112): each goal write sends them too, so they must be sent as configured — a 0 there
    would switch the servo's profile off (e-Manual: Profile Velocity 0 is infinite).  The
    e-Manual's units: Profile Velocity 0.229 rev/min, so 2 rad/s is 19.10 rev/min → 83;
    Profile Acceleration 214.577 rev/min², so 10 rad/s² is 5729.6 rev/min² → 27.  The
    simulated servos' registers hold them after start-up and after goal writes."""
    # seed 26 (fast-set gap): bus_bring_up.py:147-149, the profile registers resent with goals
    rpm = 2 * math.pi / 60  # [rad/s] per rev/min
    velocity, acceleration = 2.0, 10.0  # [rad/s], [rad/s²]
    want = (round(velocity / (0.229 * rpm)), round(acceleration / (214.577 * rpm / 60)))
    assert want == (83, 27)
    rig = build_rig(
        "XM430-W350",
        2,
        servo_kwargs={
            "mode": CommandMode.CURRENT_BASED_POSITION,
            "profile_velocity": velocity,
            "profile_acceleration": acceleration,
        },
    )

    def profiles() -> list[tuple[int, int]]:
        tables = [rig.sim.servo(k).table for k in (1, 2)]
        return [(t.get("Profile Velocity"), t.get("Profile Acceleration")) for t in tables]

    assert profiles() == [want, want]
    goals = rig.sim.servo(1).table.get("Goal Position")
    for _ in range(3):
        rig.bus.write_commands(np.array([0.1, 0.2]), np.array([0.1, 0.1]))
    assert rig.sim.servo(1).table.get("Goal Position") != goals  # the goals went out
    assert profiles() == [want, want]


def test_two_servos_carrying_another_tools_calibration_are_refused_in_one_message() -> None:
    """Start-up reads what every servo carries and decides for all of them before it writes
    anything (bus_bring_up.py: "for all of them before any is written, so a refusal leaves
    every servo as it was"): two XL330s each left with a Homing Offset by another tool are
    named in one refusal under their count — each with its register and value — and neither
    servo's settings were touched (a Return Delay Time the configuration would change, 100,
    still reads 100)."""
    # seed 26 (fast-set gap): bus_bring_up.py:345-349, several refusals in one message
    clock = VirtualClock()
    left = {1: (("homing_offset", 700),), 2: (("homing_offset", -900),)}
    rdt = ("return_delay_time", 100)
    specs = [
        ServoSpec(i, "xl330_m288", position=0.1, left_by_other_tool=(*ls, rdt))
        for i, ls in left.items()
    ]
    sim = SimulatedBus(specs, clock=clock, faults=FaultInjector())
    cfg = BusConfig(
        port="sim",
        protocol=Protocol.DYNAMIXEL_2,
        servos=tuple(ServoConfig(i, "XL330-M288", joint=f"j{i}") for i in (1, 2)),
    )
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    refusal = r"^bus sim, servo ID 1: 2 servos carry another tool's calibration:\n  "
    with pytest.raises(ConfigurationError, match=refusal) as err:
        bus.configure()
    text = str(err.value)
    lines = text.split("\n  ")
    assert len(lines) == 3, text
    for line, sid, value in ((lines[1], 1, 700), (lines[2], 2, -900)):
        assert f"servo ID {sid}" in line, line
        assert f"Homing Offset = {value} " in line, line
    for i, value in ((1, 700), (2, -900)):
        t = sim.servo(i).table
        assert (t.get("Homing Offset"), t.get("Return Delay Time")) == (value, 100)


def test_a_servo_that_does_not_keep_a_setting_is_refused_naming_what_was_written_and_read() -> None:
    """Every configuration write is read back (docs/drivers.md: start-up writes each register
    that differs, "read back"): an XL330 whose firmware answers the write of its Return
    Delay Time but keeps the factory 250 (500 µs; the configuration asks 0) is refused at
    start-up with what was written and what it reads — replies 500 µs late would overrun
    every tick's budget."""
    # seed 26 (fast-set gap): bus_bring_up.py:136-141, the read-back of each write
    rig = build_rig("XL330-M288", 2, configure=False)
    servo = rig.sim.servo(2)
    assert servo.table.get("Return Delay Time") == 250  # the e-Manual's factory value
    real_on_write = servo.firmware.on_write

    def keeps_its_delay(item: ItemSpec, old: int, new: int, t: float) -> None:
        real_on_write(item, old, new, t)
        if item.name == "Return Delay Time":
            servo.table.set("Return Delay Time", old)

    servo.firmware.on_write = keeps_its_delay  # type: ignore[method-assign]
    with pytest.raises(
        ServoRejected,
        match=r"^bus sim, servo ID 2: return delay: wrote Return Delay Time = 0 but it reads 250$",
    ):
        rig.bus.configure()


def test_servos_of_one_bus_in_different_command_modes_are_refused() -> None:
    """One Sync Write carries every servo's goal, so every servo of a bus takes the same
    command mode: a position servo and a current-based position one on one bus are refused
    at start-up, naming the modes and the fix (two buses)."""
    # seed 26 (fast-set gap): bus_bring_up.py:297-302
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(i, "xm430_w350") for i in (1, 2)], clock=clock)
    modes = (CommandMode.POSITION, CommandMode.CURRENT_BASED_POSITION)
    cfg = BusConfig(
        port="sim",
        protocol=Protocol.DYNAMIXEL_2,
        servos=tuple(ServoConfig(i + 1, "XM430-W350", mode=m) for i, m in enumerate(modes)),
    )
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    want = sorted(m.value for m in modes)
    with pytest.raises(
        ConfigurationError,
        match=re.escape(
            f"bus sim: all servos on one bus must share a command mode for one Sync Write (found "
            f"{want}); split them over two buses"
        ),
    ):
        bus.configure()
    assert [sim.servo(i).table.get("Operating Mode") for i in (1, 2)] == [3, 3]  # untouched


def _xl330_at_status_return_level_1(keeps_it: bool) -> tuple[SimulatedBus, ServoBus]:
    """One XL330 that another tool left at Status Return Level 1 (e-Manual: a status packet
    for PING and READ only, none for WRITE); with ``keeps_it`` its firmware answers nothing
    wrong but keeps 1 whatever is written."""
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(1, "xl330_m288")], clock=clock)
    servo = sim.servo(1)
    servo.table.set("Status Return Level", 1)
    real_on_write = servo.firmware.on_write

    def keeps_level(item: ItemSpec, old: int, new: int, t: float) -> None:
        real_on_write(item, old, new, t)
        if item.name == "Status Return Level":
            servo.table.set("Status Return Level", old)

    if keeps_it:
        servo.firmware.on_write = keeps_level  # type: ignore[method-assign]
    cfg = BusConfig(port="sim", protocol=Protocol.DYNAMIXEL_2,
                    servos=(ServoConfig(1, "XL330-M288"),))  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    return sim, bus


def test_a_servo_left_at_status_return_level_1_is_set_to_answer_every_instruction() -> None:
    """Start-up's writes are checked, so every instruction must be answered: Status Return
    Level 2 (e-Manual, Dynamixel 2.0).  A servo found at 1 is set to 2 (written without
    waiting for a reply it would not send, then read back) and configured."""
    # seed 26 (fast-set gap): bus_bring_up.py:89-94, Status Return Level set to 2
    sim, bus = _xl330_at_status_return_level_1(keeps_it=False)
    bus.configure()
    assert sim.servo(1).table.get("Status Return Level") == 2
    assert sim.servo(1).table.get("Return Delay Time") == 0  # the configuration's writes went in


def test_a_servo_that_keeps_status_return_level_1_is_refused() -> None:
    """The same servo whose firmware keeps Status Return Level 1: its writes could not be
    checked, so start-up refuses it, saying so."""
    # seed 26 (fast-set gap): bus_bring_up.py:94-98
    sim, bus = _xl330_at_status_return_level_1(keeps_it=True)
    with pytest.raises(
        ServoRejected,
        match=r"^bus sim, servo ID 1: Status Return Level did not become 2; the servo's writes "
        "cannot be checked$",
    ):
        bus.configure()
    assert sim.servo(1).table.get("Return Delay Time") == 250  # nothing else was written


@pytest.mark.parametrize("models", [["STS3215", "SCS0009"], ["SCS0009", "STS3215"]])
def test_models_whose_state_registers_differ_are_refused_on_one_bus(models: list[str]) -> None:
    """One Sync Read serves every servo of a bus only if each keeps its state registers at
    the same addresses: an STS3215 (Present Current at 69, Feetech's memory table) and an
    SCS0009 (no Present Current) are refused together, either way round, naming the item."""
    # seed 26 (fast-set gap): bus_bring_up.py:424-430
    rig = build_rig(models, 2, configure=False)
    with pytest.raises(
        ConfigurationError,
        match=re.escape(
            f"bus sim: {models[1]} and {models[0]} place 'Present Current' differently; one Sync "
            "Read cannot serve both: put them on separate buses"
        ),
    ):
        rig.bus.configure()


def test_servos_keeping_indirect_data_at_two_addresses_are_read_without_the_map() -> None:
    """Two XL330s on firmware 53, one keeping the older layout (Indirect Data 1 at 208, the
    other at 224: docs/drivers.md "Indirect Data on the X330"): one health Sync Read through
    the Indirect Address map cannot serve both, so start-up warns — naming each address and
    its servos, and the fix — and the health read takes voltage and temperature from their
    own registers; each servo's supply and temperature (set in the simulated firmware) are
    read right."""
    # seed 26 (fast-set gap): bus_bring_up.py:439-444, the mixed-layout fallback
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(1, "xl330_m288", firmware=53, indirect_data=208),
                        ServoSpec(2, "xl330_m288", firmware=53)], clock=clock)  # fmt: skip
    assert [sim.servo(i).info.table.items["Indirect Data 1"].address for i in (1, 2)] == [208, 224]
    for i, (volts, celsius) in ((1, (5.1, 41.0)), (2, (4.7, 47.0))):
        sim.servo(i).firmware.supply, sim.servo(i).firmware.temperature = volts, celsius
    cfg = BusConfig(port="sim", protocol=Protocol.DYNAMIXEL_2,
                    servos=tuple(ServoConfig(i, "XL330-M288") for i in (1, 2)),
                    health_period=0.01)  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    report = bus.configure()
    [warning] = [w for w in report.warnings if "Indirect Data 1" in w]
    assert warning.startswith(
        "bus sim: the servos keep Indirect Data 1 at different addresses (at 208: servo IDs "
        "[1]; at 224: servo IDs [2]: different firmware"
    ), warning
    assert "the health read takes voltage and temperature only" in warning
    assert [s.indirect_data for s in report.servos] == [None, None]  # no map was laid out
    state = bus.read_state(health=True)
    assert state.voltage == pytest.approx([5.1, 4.7], abs=0.05)  # 0.1 V units
    assert state.temperature == pytest.approx([41.0, 47.0], abs=0.5)


def _corrupting_reads_at(sim: SimulatedBus, addresses: set[int], refuse: bool = False) -> list[int]:
    """Every reply to a Dynamixel 2.0 READ of one of ``addresses`` arrives with its CRC
    flipped (the simulator's ``corrupt`` fault, on those reads only) — or, with ``refuse``,
    carries the error number Data Range Error (e-Manual status packet: 0x04) with the bytes
    read; the addresses read so."""
    seen: list[int] = []
    real_dispatch = sim._dispatch
    real_transform = sim.faults.transform

    def corrupted(bus: SimulatedBus, replies: list[Reply], t: float) -> list[Reply]:
        return [
            dataclasses.replace(r, data=status_packet(r.servo_id, DATA_RANGE_ERROR, r.data[9:-2])
                                if refuse else r.data[:-1] + bytes([r.data[-1] ^ 0x5A]))
            for r in real_transform(bus, replies, t)
        ]  # fmt: skip

    def dispatch(packet: bytes, protocol: int, t: float) -> None:
        address = int.from_bytes(packet[8:10], "little") if len(packet) > 10 else -1
        if protocol == 2 and packet[7] == 0x02 and address in addresses:  # READ
            seen.append(address)
            sim.faults.transform = corrupted  # type: ignore[method-assign]
            try:
                real_dispatch(packet, protocol, t)
            finally:
                sim.faults.transform = real_transform  # type: ignore[method-assign]
        else:
            real_dispatch(packet, protocol, t)

    sim._dispatch = dispatch  # type: ignore[method-assign]
    return seen


def test_a_layout_candidate_that_gives_no_usable_answer_is_passed_over() -> None:
    """The Indirect Data layout check reads each candidate address in turn (XL330 firmware
    53: 224 first, then 208).  An XL330 keeping the older layout (208) whose replies to the
    READ at 224 are all corrupt: that candidate gave no usable answer, the next one is read,
    answers with the probe's bytes, and is taken — the health read through it is the
    servo's own."""
    # seed 26 (fast-set gap): bus_bring_up.py:397-401, a corrupt candidate is passed over
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(1, "xl330_m288", firmware=53, indirect_data=208)], clock=clock)
    sim.servo(1).firmware.supply, sim.servo(1).firmware.temperature = 5.2, 43.0
    seen = _corrupting_reads_at(sim, {224})
    cfg = BusConfig(port="sim", protocol=Protocol.DYNAMIXEL_2,
                    servos=(ServoConfig(1, "XL330-M288"),), health_period=0.01)  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    report = bus.configure()
    assert set(seen) == {224}  # read, and corrupt, at 224 only
    assert report.servos[0].indirect_data == 208
    state = bus.read_state(health=True)
    assert state.voltage[0] == pytest.approx(5.2, abs=0.05)
    assert state.temperature[0] == pytest.approx(43.0, abs=0.5)


def test_no_layout_candidate_answering_is_refused_saying_what_each_gave() -> None:
    """The same servo with every candidate's READ corrupt: its health cannot be read, so
    start-up refuses it, naming each address tried and that it gave no usable answer."""
    # seed 26 (fast-set gap): bus_bring_up.py:399-400, :410-419
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(1, "xl330_m288", firmware=53, indirect_data=208)], clock=clock)
    _corrupting_reads_at(sim, {208, 224})
    cfg = BusConfig(port="sim", protocol=Protocol.DYNAMIXEL_2,
                    servos=(ServoConfig(1, "XL330-M288"),))  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    with pytest.raises(ConfigurationError, match=r"its Indirect Data block is at none of") as err:
        bus.configure()
    text = str(err.value)
    assert re.search(r"read @224: no usable answer \(.+\); @208: no usable answer \(.+\)\.", text)


DATA_RANGE_ERROR = 0x04  # Protocol 2.0 status error number (e-Manual)


@pytest.mark.parametrize(("refused", "taken"), [({224}, 208), ({208, 224}, None)])
def test_a_layout_candidate_whose_read_is_refused_is_passed_over_and_named(
    refused: set[int], taken: int | None
) -> None:
    """The layout check's READ of a candidate answered with an error number (Data Range
    Error) is no answer with the probe's bytes, whatever bytes it carries: the next
    candidate is read and taken when it has them (the health read through it is the
    servo's own); when every candidate refuses, start-up refuses the servo, naming each
    address and what the servo answered."""
    # read ahead (bus_bring_up.py:402-404, not run by the driver tests)
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(1, "xl330_m288", firmware=53, indirect_data=208)], clock=clock)
    sim.servo(1).firmware.supply, sim.servo(1).firmware.temperature = 5.1, 42.0
    seen = _corrupting_reads_at(sim, refused, refuse=True)
    cfg = BusConfig(port="sim", protocol=Protocol.DYNAMIXEL_2,
                    servos=(ServoConfig(1, "XL330-M288"),), health_period=0.01)  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    if taken is None:
        with pytest.raises(ConfigurationError, match=r"its Indirect Data block is at none of "
                                                     r"the addresses") as err:  # fmt: skip
            bus.configure()
        assert "; read @224: refused (data range error); @208: refused (data range error)." in (
            str(err.value)
        )
        assert seen == [224, 208]  # each once: a refusal is an answer, not retried
        return
    report = bus.configure()
    assert seen == [224]
    assert report.servos[0].indirect_data == taken
    state = bus.read_state(health=True)
    assert state.voltage[0] == pytest.approx(5.1, abs=0.05)
    assert state.temperature[0] == pytest.approx(42.0, abs=0.5)


def test_a_ping_failure_names_the_bus_and_servo_once() -> None:
    """docs/drivers.md's start-up failure: "bus main, servo ID 1: XL330-M288 (base_yaw) did
    not answer ping at 1000000 bit/s in 40 tries (...)" — the bus and servo named once, at
    the front; the reason in brackets is the last try's, without them again."""
    # seed 26: bus_bring_up.py:565 'if where and text.startswith' -> 'if not where and …'
    sim, bus = _two_xl330s("xl330_m288")
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=2))
    with pytest.raises(BusTimeout, match=r"^bus sim, servo ID 2: XL330-M288 \(j2\) did not") as err:
        bus.configure()
    text = str(err.value)
    assert text.count("servo ID 2") == 1, text
    assert " tries (no status packet for ping within " in text, text


def test_a_reboot_restore_of_ram_settings_takes_one_transaction_per_read() -> None:
    """After a reboot the servo's RAM settings (here a configured profile and a gain) are put
    back spread over the reads: with ``restore_budget`` 0 each read carries at most one
    restore transaction (a READ, or a WRITE: its read-back is the next one), so a read costs
    at most one transaction more than a healthy one (docs/drivers.md: "spread over the
    reads, ``config.restore_budget`` of each (at least one transaction)") — one instruction
    packet more than a healthy read; the settings are back at the end, on the simulated
    servo."""
    # seed 26: bus_bring_up.py:134 'if not unlock: yield' -> 'if not not unlock: yield'
    rig = build_rig(
        "XL330-M288",
        2,
        servo_kwargs={
            "profile_velocity": 2.0,
            "profile_acceleration": 10.0,
            "gains": {"Position P Gain": 600},
        },
        health_period=0.005,
        restore_budget=0.0,
    )
    servo = rig.sim.servo(2)

    def settings() -> tuple[int, int, int]:
        t = servo.table
        return t.get("Profile Velocity"), t.get("Profile Acceleration"), t.get("Position P Gain")

    configured = settings()
    assert configured == (83, 27, 600)
    rig.bus.enable_torque()

    def read() -> tuple[int, bool]:
        """One loop read and write: the instruction packets it sent, and whether servo 2
        answered."""
        before = rig.sim.packets
        state = rig.bus.read_state()
        rig.bus.write_commands(np.where(np.isfinite(state.position), state.position, 0.0))
        return rig.sim.packets - before, bool(state.fresh[1])

    healthy = max(read()[0] for _ in range(20))
    rig.bus.reboot(2)
    assert settings() != configured  # the reboot reset them to the RAM defaults
    packets, answered, done = [], None, None
    for k in range(400):
        rig.sim.step(0.005)
        n, fresh = read()
        packets.append(n)
        if answered is None and fresh:
            answered = k
        if done is None and settings() == configured:
            done = k
    assert answered is not None
    assert done is not None
    assert done > answered + 3  # spread over several reads
    # the read it answers in also carries the probe that found it; from then on, one more
    assert max(packets[answered + 1 : done + 1]) <= healthy + 1, (
        healthy,
        packets[answered : done + 1],
    )


@pytest.mark.parametrize(("firmware", "wanted", "fast"),
                         [(45, True, False), (46, True, True), (46, False, False)])  # fmt: skip
def test_fast_sync_read_is_used_only_on_the_firmware_that_has_it(
    firmware: int, wanted: bool, fast: bool
) -> None:
    """PROTOCOL.md §2 (e-Manual): Fast Sync Read needs X330 firmware 46 or later.  XL330s on
    firmware 45 are read with a plain Sync Read (0x82) — the report says so — and on 46 with
    Fast Sync Read (0x8A), unless the bus's ``fast_sync_read`` is off."""
    # mini-run of T3 (wave 3): bus_bring_up.py:524 'r is not None and …' -> 'r is not None or …',
    # :521 'not …config.fast_sync_read or not …' -> '… and …'
    rig = build_rig("XL330-M288", 2, configure=False, sim_firmware=firmware,
                    fast_sync_read=wanted)  # fmt: skip
    report = rig.bus.configure()
    assert [s.firmware for s in report.servos] == [firmware, firmware]
    assert report.fast_sync_read is fast
    state = rig.bus.read_state(health=False)
    assert state.fresh.all()
    (packet,) = list(rig.sim.port.written)[-1:]
    assert (packet[4], packet[7]) == (0xFE, 0x8A if fast else 0x82)
