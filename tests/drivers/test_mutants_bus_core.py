"""A scan pings every ID a servo may have, and only those (ServoBus.scan; the mutation run of
seed 23 changed bus_core.py's own default, which ServoBus never uses: tests/bench/
mutation_run.py EQUIVALENT).  A servo that reset during a silence and is armed again no longer
reports ``TORQUE_LOST`` (bus_core.py:490, seed 24: the flag stayed, the other bits went).
During bring-up a lost reply is retried for at least ``STARTUP_PATIENCE``, not only
``STARTUP_ATTEMPTS`` times (bus_core.py:422, seed 24).  A servo's Present Current is read in
amperes at its model's unit (bus_core.py:253, seed 24: every current read 0).  Read ahead of
seed 26's survivors (lines bus_core's fast set never ran): an ID not on the bus is refused
naming those that are; a value a register cannot hold is refused before it is sent, and a
Sync Write carries each servo's value in one packet; a write the servo refuses raises naming
its answer; firmware older than required fails start-up; a port the OS refuses is PortLost;
the position stiffness at the joint (the P gain read, gear², the override, inf outside
position modes).  Seed 26: a servo gets 2 s to answer after its reboot (bus_core.py:72).
Read ahead of seed 27 (lines the fast set never ran): a ping returns the asked servo's answer
(:333); an AX-12A, without a P gain, has an unknown (inf) stiffness and nothing is read (:401).
Seed 27: a Feetech servo of the other series (its Model Number in the other byte order) is
named by its model at start-up, not as a number (:359).  Wave 3 (a mini-run of our own): once
the loop runs a lost reply is tried 3 times only, no patience (:422); the patience is bounded at
40 tries when the reply windows are short (:423); by default (``check_wire_timing`` None) a
packet sent twice is not taken for the next read's answer on a port that is no pseudo-terminal
(:188).

Oracles: the e-Manual's ID range — 0..252 are servo IDs; 253 (0xFD) is reserved (it is the
third header byte of Protocol 2.0) and 254 is the broadcast ID — counted on the simulated
line, whose parser sees each instruction packet; the stepped clock; the simulated servo's
power (a supply dip below its reset level: it boots with torque off) and its Torque Enable;
the e-Manual's register sizes, error numbers and position controller (stiffness closed form).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from motiond.drivers import (
    BusConfig,
    BusTimeout,
    CommandMode,
    ConfigurationError,
    Fault,
    JointCalibration,
    ModelMismatch,
    PortLost,
    Protocol,
    ServoBus,
    ServoConfig,
    ServoRejected,
)
from motiond.sim_backend import Fault as SimFault
from motiond.sim_backend import FaultInjector, FaultKind, ServoSpec, SimulatedBus, VirtualClock
from motiond.sim_backend.reply import Reply

from .conftest import Rig, build_rig

PING = 0x01  # Protocol 2.0 instruction


def instruction_ids(rig: Rig, instruction: int) -> list[int]:
    """A list that gets, from now on, the ID of each Protocol 2.0 instruction packet of
    ``instruction`` on ``rig``'s simulated line, in order (seen by the simulator's parser;
    shared by the tests of test_mutants_recovery)."""
    seen: list[int] = []
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        if packet[7] == instruction:  # FF FF FD 00 ID LEN_L LEN_H INST
            seen.append(packet[4])
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    return seen


def test_a_scan_pings_ids_0_to_252_once_each() -> None:
    rig = build_rig("XL330-M288", 2)
    seen = instruction_ids(rig, PING)
    found = rig.bus.scan()
    assert sorted(r.servo_id for r in found) == [1, 2]
    assert seen == list(range(253))


def test_a_servo_that_reset_and_is_armed_again_no_longer_reports_torque_lost() -> None:
    """drivers.md (silent servo): ``TORQUE_LOST`` stays set until torque is enabled again — and
    only until then: once the servo that reset holds torque again, a lost torque reported
    still would make the loop re-arm (or reboot) a servo that is fine."""
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=0.05,
                    probe_period=0.05)  # fmt: skip
    rig.bus.enable_torque()
    t = rig.clock.now()
    rig.sim.faults.add(SimFault(FaultKind.BROWNOUT, servo_id=2, at=t, until=t + 0.05,
                                voltage=1.0))  # fmt: skip
    while rig.clock.now() < t + 1.5:  # the simulated servo boots in 0.5 s
        state = rig.bus.read_state()
        rig.sim.step(0.01)
    assert state.fresh.all()
    assert state.faults[1] & Fault.TORQUE_LOST  # it came back with torque off
    assert not rig.sim.servo(2).torque_on
    for _ in range(3):  # health reads in between do not clear it
        state = rig.bus.read_state(health=True)
        rig.sim.step(0.01)
    assert state.faults[1] & Fault.TORQUE_LOST
    rig.bus.enable_torque([2])
    assert rig.sim.servo(2).torque_on
    for _ in range(3):
        state = rig.bus.read_state(health=True)
        rig.sim.step(0.01)
    assert state.fresh.all()
    assert state.faults[1] == Fault.NONE, repr(state.faults[1])
    assert state.faults[0] == Fault.NONE


STARTUP_PATIENCE = 0.25  # [s] drivers.md: bring-up retries for at least this long
STARTUP_ATTEMPTS = 3  # BringUp.STARTUP_ATTEMPTS


def _configure_with_servo_2_silent_from_packet_35(
    lost: int, **bus_kwargs: Any
) -> tuple[BusTimeout | None, list[tuple[float, bytes]]]:
    """Configure two XL330s (bus settings ``bus_kwargs``); servo 2 is silent for ``lost``
    packets from the bus's 35th (its check of the Indirect Data address, as in
    test_conformance).  Returns the error (or None) and every instruction packet (time it was
    on the line [s], bytes), then (the time it gave up, b"")."""
    rig = build_rig("XL330-M288", 2, configure=False, **bus_kwargs)
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at_packet=35, packets=lost))
    log: list[tuple[float, bytes]] = []
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        log.append((t, bytes(packet)))
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    try:
        rig.bus.configure()
    except BusTimeout as exc:
        log.append((rig.clock.now(), b""))  # when it gave up
        return exc, log
    assert rig.bus.read_register(2, "Return Delay Time") == 0  # configured
    return None, log


@pytest.mark.parametrize("lost", [STARTUP_ATTEMPTS + 1, 8, 16])
def test_a_servo_silent_for_less_than_the_startup_patience_is_configured(lost: int) -> None:
    """drivers.md: during bring-up a one-off transaction is retried for at least
    STARTUP_PATIENCE (0.25 s: a loaded host can stall a line for tens of milliseconds) —
    more tries than STARTUP_ATTEMPTS when they fit in it.  16 lost replies are ~0.16 s of
    retrying here (a reply window and the wait for its late reply each)."""
    err, log = _configure_with_servo_2_silent_from_packet_35(lost)
    assert err is None, err
    retried = [t for t, p in log if p == log[35][1]]  # the request met by the silence
    assert len(retried) == lost + 1
    assert retried[-1] - retried[0] < STARTUP_PATIENCE


def test_a_servo_silent_for_good_fails_start_up_after_the_startup_patience() -> None:
    err, log = _configure_with_servo_2_silent_from_packet_35(10_000)
    assert isinstance(err, BusTimeout)
    assert err.servo_id == 2
    gave_up = log[-1][0]
    retried = [t for t, p in log[:-1] if p == log[-2][1]]  # the request it gave up on
    assert len(retried) == err.attempts > STARTUP_ATTEMPTS
    assert gave_up - retried[0] >= STARTUP_PATIENCE - 0.001  # (its first try's own wire time)


XM430_CURRENT_UNIT = 2.69e-3  # [A] Present Current unit (e-Manual XM430-W350, PROTOCOL.md §3.5)


def test_present_current_is_read_in_amperes_at_the_models_unit() -> None:
    """Two XM430s holding against outside torques of opposite sign: each one's current is
    its Present Current register (signed, two's complement) × 2.69 mA, non-zero, and the
    two have opposite signs (the simulated motor pushes back)."""
    rig = build_rig("XM430-W350", 2, positions=[0.0, 0.0])
    rig.bus.enable_torque()
    rig.sim.servo(1).firmware.external_torque = 1.0  # [N·m]
    rig.sim.servo(2).firmware.external_torque = -0.5
    for _ in range(100):
        rig.bus.read_state()
        rig.bus.write_commands(np.zeros(2))
        rig.sim.step(0.005)
    state = rig.bus.read_state()
    raw = [rig.sim.servo(k).table.get("Present Current") for k in (1, 2)]
    assert raw[0] != 0
    assert raw[1] != 0
    assert (raw[0] > 0) != (raw[1] > 0)
    for k in (0, 1):
        assert state.current[k] == pytest.approx(raw[k] * XM430_CURRENT_UNIT, rel=1e-6), k


def test_an_id_not_on_the_bus_is_refused_naming_the_ids_that_are() -> None:
    """A register access to an ID the bus was not configured with is refused before anything
    is sent, naming the IDs it has (a typo in a tool's argument, not a silent servo)."""
    # seed 26 (read ahead): bus_core.py:269-274 (BusContext.i)
    rig = build_rig("XL330-M288", 2)
    sent = rig.sim.packets
    for access in (lambda: rig.bus.read_register(9, "Present Position"),
                   lambda: rig.bus.write_register(0, "LED", 1),
                   lambda: rig.bus.model(3), lambda: rig.bus.converter(9)):  # fmt: skip
        with pytest.raises(ConfigurationError, match=r"^bus sim: servo ID \d is not on this bus "
                                                     r"\(it has \[1, 2\]\)"):  # fmt: skip
            access()
    assert rig.sim.packets == sent


def test_a_value_a_register_cannot_hold_is_refused_before_it_is_sent() -> None:
    """Goal Position is a signed 4-byte register (e-Manual XL330, 116): 2**40 does not fit in
    it.  A single write and a Sync Write of it are refused naming the servo and the range —
    no packet on the line, every servo's goal as it was."""
    # seed 26 (read ahead): bus_core.py:500-503 (_encode), :513-518 (sync_write_register)
    rig = build_rig("XL330-M288", 2)
    goals = [rig.sim.servo(k).table.get("Goal Position") for k in (1, 2)]
    sent = rig.sim.packets
    too_big = r"Goal Position: 1099511627776 out of range \[-2147483648, 2147483647\]"
    with pytest.raises(ConfigurationError, match=rf"^bus sim, servo ID 1: {too_big}"):
        rig.bus.write_register(1, "Goal Position", 2**40)
    with pytest.raises(ConfigurationError, match=rf"^bus sim, servo ID 2: {too_big}") as err:
        rig.bus.sync_write_register("Goal Position", {1: 1000, 2: 2**40})
    assert err.value.servo_id == 2
    assert rig.sim.packets == sent
    assert [rig.sim.servo(k).table.get("Goal Position") for k in (1, 2)] == goals


SYNC_WRITE = 0x83  # Protocol 2.0 instruction


def test_a_sync_write_of_a_register_reaches_each_servo_in_one_packet() -> None:
    """sync_write_register: one Sync Write (e-Manual Protocol 2.0: instruction 0x83, ID 0xFE,
    no status packets) carries each servo's value of the register."""
    rig = build_rig("XL330-M288", 3)
    rig.bus.enable_torque()
    sent = rig.sim.packets
    rig.bus.sync_write_register("Goal Position", {1: 1000, 3: 3000, 2: 2500})
    assert rig.sim.packets == sent + 1
    (packet,) = list(rig.sim.port.written)[-1:]
    assert (packet[4], packet[7]) == (0xFE, SYNC_WRITE)
    assert [rig.sim.servo(k).table.get("Goal Position") for k in (1, 2, 3)] == [1000, 2500, 3000]


ACCESS_ERROR = 7  # Protocol 2.0 status error number (e-Manual)


def test_a_write_the_servo_refuses_raises_naming_what_it_answered() -> None:
    """e-Manual XL330: an EEPROM item (Operating Mode, 11) written with torque on is refused
    with Access Error (7) — raised as ServoRejected naming the write, the servo and its
    answer, the register left as it was."""
    # seed 26 (read ahead): bus_core.py:456-460 (check_error)
    rig = build_rig("XL330-M288", 2)
    rig.bus.enable_torque()
    with pytest.raises(ServoRejected, match=r"^bus sim, servo ID 1: write Operating Mode = 1: "
                                            r"servo answered access error") as err:  # fmt: skip
        rig.bus.write_register(1, "Operating Mode", 1)
    assert err.value.code == ACCESS_ERROR
    assert rig.sim.servo(1).table.get("Operating Mode") == 3  # position mode, as configured


def test_firmware_older_than_required_fails_start_up_naming_both_versions() -> None:
    """``min_firmware``: a servo whose firmware (Firmware Version, e-Manual XL330 6; the
    simulated servo reports 53) is older than required is refused at start-up."""
    # seed 26 (read ahead): bus_core.py:367-373 (identify)
    rig = build_rig("XL330-M288", 2, configure=False)
    rig.bus.configure()  # no requirement: taken
    assert rig.sim.servo(1).table.get("Firmware Version") == 53
    for required, refused in ((53, False), (54, True)):
        rig = build_rig("XL330-M288", 1, configure=False, servo_kwargs={"min_firmware": required})
        if not refused:
            rig.bus.configure()
            continue
        with pytest.raises(ModelMismatch, match=r"XL330-M288 firmware 53 is older than the "
                                                r"required 54"):  # fmt: skip
            rig.bus.configure()


def test_a_port_that_cannot_be_opened_is_port_lost_naming_the_cause() -> None:
    """open(): the OS refusing the device (no such file) is PortLost with its reason."""
    # seed 26 (read ahead): bus_core.py:312-315 (Registers.open)

    def missing(path: str, baud: int) -> Any:
        raise OSError(2, f"No such file or directory: {path!r}")

    cfg = BusConfig("/dev/ttyNONE", Protocol.DYNAMIXEL_2, (ServoConfig(1, "XL330-M288"),))
    bus = ServoBus(cfg, serial_factory=missing)
    with pytest.raises(PortLost, match=r"^bus /dev/ttyNONE: cannot open port: .*No such file"):
        bus.open()


XL330_STALL = 0.52  # [N·m] at 5 V (PROTOCOL.md §3.5)


@pytest.mark.parametrize(
    ("mode", "kwargs", "expected"),
    [
        (CommandMode.POSITION, {}, 1.0),
        (CommandMode.EXTENDED_POSITION, {}, 1.0),
        (CommandMode.POSITION, {"calibration": JointCalibration(gear_ratio=3.0)}, 9.0),
        (CommandMode.POSITION, {"stiffness": 2.5}, None),
        (CommandMode.POSITION, {"gains": {"Position P Gain": 0}}, math.inf),
        (CommandMode.CURRENT_BASED_POSITION, {}, math.inf),
        (CommandMode.CURRENT_BASED_POSITION, {"stiffness": 2.5}, math.inf),
        (CommandMode.CURRENT, {}, math.inf),
    ],
)
def test_the_position_stiffness_at_the_joint(
    mode: CommandMode, kwargs: dict[str, Any], expected: float | None
) -> None:
    """The position loop's stiffness at the joint (drivers.md; e-Manual position controller:
    PWM = (P/128)·e_ticks, 885 full duty): stall · (P/128)/885 · 4096/2π for the P gain read
    from the servo (the XL330's default 400), times gear² at the joint (factor ``expected``);
    the configured override as it is; inf with a P gain of 0 (no stiffness to divide by) or
    outside position and extended position modes (no static τ/K)."""
    # seed 26 (read ahead): bus_core.py:393-405 (Registers.position_stiffness)
    rig = build_rig("XL330-M288", 1, servo_kwargs={"mode": mode, **kwargs})
    p = rig.sim.servo(1).table.get("Position P Gain")
    assert p == kwargs.get("gains", {}).get("Position P Gain", 400)
    k = rig.bus.position_stiffness(1)
    if expected is None:
        assert k == kwargs["stiffness"]
    elif math.isinf(expected):
        assert k == math.inf
    else:
        shaft = XL330_STALL * (p / 128) / 885 * 4096 / (2 * math.pi)
        assert k == pytest.approx(expected * shaft, rel=1e-12)


def test_a_servo_gets_two_seconds_to_answer_after_its_reboot() -> None:
    """drivers.md (recovery): after a REBOOT a servo gets 2 s to come back (Feetech's take
    about 1.8 s) — it is pinged until then.  A servo that stays silent costs one recovery
    attempt those 2 s of the stepped clock, no less and not much more (the last ping's
    reply window), and the failure says so."""
    # seed 26: bus_core.py:72 '_REBOOT_WAIT = 2.0' -> '3.0'
    rig = build_rig("XL330-M288", 2, reboot_attempts=1)
    rig.bus.enable_torque()
    rig.bus.write_commands(rig.bus.read_state().position)  # the loop runs
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at=rig.clock.now()))
    t0 = rig.clock.now()
    assert not rig.bus.recover(2)
    assert 2.0 <= rig.clock.now() - t0 < 2.05
    assert "silent for 2 s after its reboot" in str(rig.bus.recovery_error)


def test_a_ping_returns_the_servo_s_own_answer() -> None:
    """ServoBus.ping asks the one ID and returns its answer: the e-Manual's Model Number of
    the XL330-M288 (1200) and the ID that answered, one PING on the line."""
    # read ahead (bus_core.py:333, not run by the fast set)
    rig = build_rig("XL330-M288", 2)
    sent = rig.packets()
    reply = rig.bus.ping(2)
    assert reply.servo_id == 2
    assert reply.model_number == 1200
    assert reply.firmware == rig.sim.servo(2).table.get("Firmware Version")
    assert rig.packets() == sent + 1


def test_an_ax12a_has_no_p_gain_so_its_position_stiffness_is_unknown() -> None:
    """The AX-12A's position loop is set by its Compliance Margin and Slope (e-Manual
    AX-12A), not a P gain: its stiffness is unknown — inf, as documented — and nothing is
    read for it."""
    # read ahead (bus_core.py:400-401, not run by the fast set)
    rig = build_rig("AX-12A", 1)
    sent = rig.packets()
    assert rig.bus.position_stiffness(1) == math.inf
    assert rig.packets() == sent


@pytest.mark.parametrize(("configured", "number", "simulated", "found"),
                         [("STS3215", 777, "sts3215", None), ("STS3215", 777, "scs0009", "SCS0009"),
                          ("SCS0009", 1284, "sts3215", "STS3215")])  # fmt: skip
def test_a_feetech_servo_of_the_other_byte_order_is_named_by_its_model(
    configured: str, number: int, simulated: str, found: str | None
) -> None:
    """Feetech's Model Number (3) is little-endian on an STS and big-endian on an SCS
    (PROTOCOL.md §4): read in the configured model's byte order, the other series' number is
    no model at all — start-up still names the servo found by its model (its number read the
    other way), not as a bare number, so the message says which config line to fix."""
    # seed 27: bus_core.py:359 'for alt in family.other_model_numbers(...)' -> 'for alt in []'
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(1, simulated)], clock=clock, faults=FaultInjector())
    cfg = BusConfig(port="sim", protocol=Protocol.FEETECH,
                    servos=(ServoConfig(1, configured, joint="j1"),))  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    if found is None:
        bus.configure()  # the configured model: taken
        return
    said = (rf"^bus sim, servo ID 1: expected {configured} \(model number {number}\) for j1, "
            rf"found {found}; fix the config or the servo's ID$")  # fmt: skip
    with pytest.raises(ModelMismatch, match=said) as err:
        bus.configure()
    assert (err.value.expected, err.value.found) == (configured, found)


def test_once_the_loop_runs_a_lost_reply_is_tried_three_times_only() -> None:
    """drivers.md: the patience of bring-up (STARTUP_PATIENCE) ends at the loop's first tick
    — a read after a Sync Write of goals; a tick cannot wait 0.25 s.  From then on a one-off
    transaction to a silent servo (a register read) gives up after its 3 tries, each a reply
    window and the wait for a late reply: well under the patience."""
    # mini-run of T3 (wave 3): bus_core.py:422 'self.ctx.starting and …' -> 'starting or …'
    rig = build_rig("XL330-M288", 2)
    rig.bus.enable_torque()
    rig.bus.write_commands(rig.bus.read_state().position)
    rig.bus.read_state()  # the loop's first tick: bring-up is over
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at=rig.clock.now()))
    t0, sent = rig.clock.now(), rig.packets()
    with pytest.raises(BusTimeout, match=r"reading Present Position") as err:
        rig.bus.read_register(2, "Present Position")
    assert err.value.attempts == 3
    assert rig.packets() - sent == 3  # three READs on the line
    assert rig.clock.now() - t0 < STARTUP_PATIENCE / 2


STARTUP_MAX_TRIES = 40  # drivers.md: "… did not answer ping at 1000000 bit/s in 40 tries …"


def test_bring_up_patience_is_bounded_at_40_tries_when_the_reply_windows_are_short() -> None:
    """The start-up patience is bounded in tries too (a clock that barely moves must not
    make it endless): with 0.3 ms reply windows (``timeout``, ``latency`` 0) 40 tries of the
    request a silent servo does not answer end before STARTUP_PATIENCE, and start-up fails
    there, after 40 and no more."""
    # mini-run of T3 (wave 3): bus_core.py:423 'attempt >= _STARTUP_MAX_TRIES' -> '>'
    err, log = _configure_with_servo_2_silent_from_packet_35(10_000, timeout=0.0003, latency=0.0)
    assert isinstance(err, BusTimeout)
    assert err.servo_id == 2
    gave_up = log[-1][0]
    tried = [t for t, p in log[:-1] if p == log[-2][1]]  # the request it gave up on
    assert len(tried) == err.attempts == STARTUP_MAX_TRIES
    assert gave_up - tried[0] < STARTUP_PATIENCE  # the bound, not the patience, ended it


class _FirstReplyTwice(FaultInjector):
    """The simulator's line, where the first status packet after this is sent twice, the copy
    right behind it (an adapter or servo that repeats a packet)."""

    def __init__(self) -> None:
        super().__init__()
        self.left = 1

    def transform(self, bus: SimulatedBus, replies: list[Reply], t: float) -> list[Reply]:
        out = list(super().transform(bus, replies, t))
        if self.left and out:
            self.left -= 1
            out.append(dataclasses.replace(out[-1], gap=0.0))
        return out


@pytest.mark.parametrize("check_wire_timing", [None, True])
def test_a_packet_sent_twice_is_not_taken_for_the_next_reads_answer(
    check_wire_timing: bool | None,
) -> None:
    """BusConfig.check_wire_timing: a status packet that completes sooner than the wire could
    carry it after the request is an earlier request's — rejected; ``None`` (the default) is
    on except for pseudo-terminals.  On this port (not /dev/pts/*) a servo's answer sent twice
    leaves its copy in RX: the next reads still get their own answers (Status Return Level
    2, Operating Mode 3, e-Manual XL330 as configured), not the copy's value, one register
    late."""
    # wave 3 (read ahead): bus_core.py:188 'if config.check_wire_timing is not None' -> 'is None'
    rig = build_rig("XL330-M288", 1, check_wire_timing=check_wire_timing)
    rig.sim.faults = _FirstReplyTwice()
    assert rig.bus.read_register(1, "Return Delay Time") == 0
    assert rig.sim.faults.left == 0  # its answer was sent twice
    assert rig.bus.read_register(1, "Status Return Level") == 2
    assert rig.bus.read_register(1, "Operating Mode") == 3


def test_a_torque_off_one_servo_does_not_answer_turns_the_others_off_then_raises() -> None:
    """drivers.md / ``Bus.disable_torque``: Torque Enable = 0 for each servo that answers, the
    first failure raised after trying them all — a silent servo neither keeps the others
    driven nor passes for one that is off."""
    # seed 29: bus_core.py:530 'first = first or exc' -> 'first and exc' (no failure raised)
    rig = build_rig("XL330-M288", 3)
    rig.bus.enable_torque()
    assert all(rig.sim.servos[k].torque_on for k in range(3))
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at=rig.clock.now()))
    with pytest.raises(BusTimeout, match=r"servo ID 2") as err:
        rig.bus.disable_torque()
    assert err.value.servo_id == 2
    assert [rig.sim.servos[k].torque_on for k in range(3)] == [False, True, False]
