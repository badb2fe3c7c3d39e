"""Wire behaviours the mutation runs found unchecked by wire.py's fast tests (docs/testing.md):
the SDKs' result codes read as what they mean (port busy among them), a Protocol 1.0 model
number's high byte, the one-byte Length field of a Protocol 1.0 packet, and a group read's
answers on a line carrying more than was asked for (a duplicate answer, a babbling servo, a
late Fast Sync Read reply naming another servo, a frame too short for its error byte); every
family's group read called as :class:`Wire` declares it (arguments by name, the options keyword
only), and a group read result before any read; a port clock reading below zero; a READ's late
reply of another length landing in the next READ's window; a Sync Read's answers behind three
stray packets per servo asked; a timeout's message naming its reply window; a write without a
reply taken at either Status Return Level; a Feetech ping's model number; a reused result
after a read whose answers were dropped; a port that takes no bytes; a late packet from a servo
asked only in an earlier Sync Read; a Sync Read answer carrying stuffed bytes; a Protocol 1.0
group read past a silent servo; a Fast Sync Read reply that fails its CRC, and one framed for
another block length, each counted corrupt (seed 24: wire.py:762, :145, :313, :437, :636, :353,
:493, :988, :210, :371, :610, :717, :904, :806, :833); a timeout's hint naming the bus's
``timeout`` setting; a Protocol 2.0 READ above address 255 and one of more than 254 bytes, a
Sync Read whose status packets' Length passes 255; a serial error inside a group read's reply
(seed 26: wire.py:348, :750, :727, :802); then lines no fast test reached: a Feetech Sync Read
too long for the SDK, every transaction on an unplugged adapter, on one whose RX flush fails
and on one that takes no byte (PortLost each), a late answer of a later servo dropped when an
earlier servo answers after it, a read breaking inside a Fast Sync Read or a one-off reply, a
Sync Write chunk of another length, a result made for no servo; the late-reply wait after a
failure (its reply window, at least 5 ms), a group read's window (one Return Delay Time per
status packet), a reply cut off by its window, Sync Reads of one address with other lengths
and kinds, a servo of ID 0, and the moment an answer can first be taken (to half a byte, for
a READ of each family and each turn of a Sync Read); a Fast Sync Read's Length past 255 and
its reply's first moment; each family's ping (model number, firmware, raw model bytes, its
bytes on the wire); a late reply of more bytes in a READ's window; a 2.0 WRITE of more than
250 bytes; a 1.0 / Feetech READ's address and length range, a WRITE's bytes in place; a
Feetech restart the adapter takes no byte of; a Sync Read's turns (a packet named for a servo
whose turn has passed, after a relabelled or garbled one), a Sync Read ending with its last
answer, a late answer of a later servo dropped while the earlier answers stay, a packet too
early for its turn passed over (seed 26: wire.py:676, wave 3).  At the end, behaviours the
code got wrong until this file's tests found them (fixed in drivers/wire.py): a status packet
too short for its error byte, a Feetech restart on an unplugged adapter, a request too long for
the SDK's packet buffer (1.0 / Feetech: 250 B; 2.0: 1024 B, and two address bytes), a Sync
Read packet too early for any answer counted as a turn of the read, a late copy of a later
servo's answer between answers in turn kept as its answer.  Wave 3 also: a group read's
defaults as Wire declares them, its packet budget on a babbling line, two answers differing in
their last byte, a late Fast Sync Read reply of as many other servos, a group read one by one
giving each servo its block only, a later suspect transaction never shortening the wait, a
Fast Sync Read reply failing its CRC ending the read, the port busy during a group read.

Oracles: the unmodified scservo_sdk's and dynamixel_sdk's own result codes (COMM_RX_TIMEOUT,
COMM_RX_CORRUPT, COMM_TX_FAIL), the simulator's faults (a silent servo, a flipped checksum
byte), the e-Manual's model number of the XL330-M288 (1200 = 0x04B0), which an X servo set to
Protocol 1.0 reports at address 0, and the e-Manual's Protocol 1.0 instruction packet (one
Length byte = parameters + 2; a WRITE's parameters are the address and the data: n + 3 <= 255),
the unmodified SDKs' own GroupSyncRead on the same port (another user holding it busy), and
the simulator's line schedule (status packets injected at known byte-times, late replies), the
simulated servos' own control-table bytes, the reply window's closed form (wire time of request
and reply + return delays + the bus's timeout, drivers/timing.py), the e-Manual's Status Return
Level (1: only READ and PING are answered; 2: all), the unmodified scservo_sdk's own ping and
its transmit-failure code (COMM_TX_FAIL = -2; dynamixel_sdk -1001), and the e-Manual's byte
stuffing (Protocol 2.0: an FD after every FF FF FD of a packet's body, removed by the receiver);
the XM430-W350's control table (e-Manual: model number 1020, ID at 7, Indirect Addresses 29 ..
56 at 578 .., the table to 661) and Protocol 2.0's two-byte address, Data Length and Length
fields, low byte first; pyserial's ``SerialException`` (an ``OSError``) for an unplugged adapter;
the SDKs' ``TXPACKET_MAX_LEN`` (scservo_sdk and dynamixel_sdk 1.0: 250 bytes) and result codes
(COMM_TX_ERROR: -4, -2000); the e-Manual's Sync Write (one Data Length for every servo).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import os
import re
from collections.abc import Callable
from typing import Any

import dynamixel_sdk
import pytest
import scservo_sdk
import serial

from motiond.drivers import (
    BusConfig,
    BusTimeout,
    ChecksumError,
    CorruptPacket,
    ModelMismatch,
    PortLost,
    Protocol,
    ServoBus,
    ServoConfig,
    UnsupportedOperation,
)
from motiond.drivers.ports import DynamixelPort, FeetechPort
from motiond.drivers.timing import TimeoutBudget
from motiond.drivers.wire import (
    LATE_REPLY_SETTLE,
    Dxl1Wire,
    Dxl2Wire,
    FeetechWire,
    GroupReadResult,
    StatusReply,
    Wire,
)
from motiond.sim_backend import FaultInjector, ServoSpec, SimulatedBus, VirtualClock, dxl2_protocol
from motiond.sim_backend.dxl1_packet import status_packet1
from motiond.sim_backend.dxl2_packet import status_packet
from motiond.sim_backend.faults import Fault, FaultKind

PRESENT_POSITION = 56  # STS3215 memory table


def _feetech(kind: FaultKind) -> FeetechWire:
    sim = SimulatedBus([ServoSpec(1, "sts3215")], faults=FaultInjector())
    port = FeetechPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                       clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = FeetechWire(port, "sim")
    assert wire.read(1, PRESENT_POSITION, 2).data  # it answers before the fault
    sim.faults.add(Fault(kind, servo_id=1))
    return wire


def test_the_sdk_result_codes_are_the_ones_the_wire_reads() -> None:
    assert (scservo_sdk.COMM_RX_TIMEOUT, scservo_sdk.COMM_RX_CORRUPT) == (-6, -7)


def test_a_silent_feetech_servo_is_a_timeout() -> None:
    wire = _feetech(FaultKind.SILENT)
    with pytest.raises(BusTimeout, match=r"servo ID 1: no status packet for ") as err:
        wire.read(1, PRESENT_POSITION, 2)
    assert not err.value.incomplete


def test_a_feetech_reply_with_a_bad_checksum_is_a_checksum_error() -> None:
    wire = _feetech(FaultKind.CORRUPT)
    with pytest.raises(ChecksumError, match=r"servo ID 1: corrupt status packet for "):
        wire.read(1, PRESENT_POSITION, 2)


def test_an_x_servo_in_protocol_1_is_named_by_its_whole_model_number() -> None:
    """An XL330 set to Protocol 1.0 on an AX-12A bus: its model number's high byte (0x04) is
    not 0 as every catalogued 1.0 model's is — the refusal names 1200, not a wrong number."""
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(1, "xl330_m288", protocol=1)], clock=clock)
    cfg = BusConfig(port="sim", protocol=Protocol.DYNAMIXEL_1,
                    servos=(ServoConfig(1, "AX-12A", joint="j1"),))  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    with pytest.raises(ModelMismatch, match=r"servo ID 1: expected AX-12A \(model number 12\)"
                       r" for j1, found model number 1200;"):  # fmt: skip
        bus.configure()


def test_the_dynamixel_sdk_result_codes_are_the_ones_the_wire_reads() -> None:
    codes = (
        dynamixel_sdk.COMM_TX_FAIL,
        dynamixel_sdk.COMM_RX_TIMEOUT,
        dynamixel_sdk.COMM_RX_CORRUPT,
    )
    assert codes == (-1001, -3001, -3002)


def test_a_dynamixel_reply_with_a_bad_crc_is_a_checksum_error() -> None:
    sim = SimulatedBus([ServoSpec(1, "xl330_m288")], faults=FaultInjector())
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    assert wire.read(1, 132, 4).data  # Present Position (XL330 control table)
    sim.faults.add(Fault(FaultKind.CORRUPT, servo_id=1))
    with pytest.raises(ChecksumError, match=r"servo ID 1: corrupt status packet for "):
        wire.read(1, 132, 4)


def test_a_protocol_1_write_longer_than_its_length_byte_is_refused_before_sending() -> None:
    sim = SimulatedBus([ServoSpec(1, "ax12a")])
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl1Wire(port, "sim")
    assert wire.ping(1).model_number == 12
    sent = sim.packets
    # A WRITE's Length is n + 3, a status packet's n + 2: one byte each.
    for address, n in ((24, 253), (24, 1000), (256, 1)):
        with pytest.raises(UnsupportedOperation, match=rf"\(got {address}, {n} B\)"):
            wire.write(1, address, bytes(n))
    for address, n in ((24, 254), (256, 1)):
        with pytest.raises(UnsupportedOperation, match=rf"\(got {address}, {n} B\)"):
            wire.read(1, address, n)
    assert sim.packets == sent  # nothing reached the line


PRESENT_POSITION_X = 132  # XL330 control table: Present Position, 4 bytes


@pytest.mark.parametrize("lands", [39.0, 47.5])
def test_a_late_fast_sync_read_reply_complete_too_soon_is_not_the_answer(lands: float) -> None:
    """A Fast Sync Read reply delayed past its request's timeout lands in the next request's
    window — complete sooner after that request than its whole reply can cross the wire: it
    is a late answer to the earlier request and is dropped (one stray); the answer taken is
    the servos' position now, as a plain READ of each servo gives it.  ``lands``: byte-times
    after the next request when it is complete (39: mid-window; 47.5: 1.5 bytes before the
    whole request and reply, 49 byte-times, could have crossed)."""
    ids = [1, 2, 3]
    sim = SimulatedBus([ServoSpec(i, "xl330_m288", position=0.1 * i) for i in ids],
                       faults=FaultInjector())  # fmt: skip
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    first = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    assert first.missing == []
    stale = {i: first.replies[i].data for i in ids}
    sim.faults.add(Fault(FaultKind.LATE, servo_id=1, at_packet=sim.packets, packets=1,
                         delay=0.00205 + (lands - 39.0) * 10e-6))  # fmt: skip
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True).missing == ids  # timed out
    reply_bytes = 8 + len(ids) * (4 + 4)  # e-Manual: header, ID, Length, 0x55; ERR ID data CRC
    request_bytes = 14 + len(ids)
    byte_time = 10 / 1_000_000  # [s] 8N1 at 1 Mbit/s
    landed = sim.next_arrival(reply_bytes)  # the late reply's last byte reaches the host
    sent = sim.clock.now()  # the next request leaves now (nothing else runs in between)
    assert landed is not None
    # The scenario: complete after a packet of one servo's size could be, before all three.
    assert sent + (request_bytes + 8 + 8) * byte_time < landed
    assert landed < sent + (request_bytes + reply_bytes) * byte_time
    assert landed == pytest.approx(sent + lands * byte_time, abs=0.1 * byte_time)
    for i in ids:
        sim.servo(i).firmware.position += 0.5  # [rad] the servos moved since
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    assert res.missing == []
    assert res.stray == 1
    now = {i: res.replies[i].data for i in ids}
    assert all(now[i] != stale[i] for i in ids)
    assert now == {i: wire.read(i, PRESENT_POSITION_X, 4).data for i in ids}


def test_pyserial_raises_type_error_when_its_descriptor_is_closed_under_a_read() -> None:
    main, follower = os.openpty()
    try:
        ser = serial.Serial(os.ttyname(follower), timeout=0.01)
        fd, ser.fd = ser.fd, None  # what Serial.close() leaves while another thread reads
        with pytest.raises(TypeError, match=r"argument must be an int"):
            ser.read(1)
        os.close(fd)
    finally:
        os.close(main)
        os.close(follower)


class _ReadBreaksOnce:
    """The simulator's line, whose read raises as pyserial's does when the device goes away
    under it — once, when ``after`` bytes have been read since :meth:`arm`."""

    def __init__(self, line: Any) -> None:
        self._line = line
        self._left: int | None = None

    def arm(self, after: int) -> None:
        self._left = after

    def read(self, size: int = 1) -> bytes:
        if self._left is not None and self._left <= 0:
            self._left = None
            raise TypeError("argument must be an int, or have a fileno() method.")
        data: bytes = self._line.read(size)
        if self._left is not None:
            self._left -= len(data)
        return data

    def __getattr__(self, name: str) -> Any:
        return getattr(self._line, name)


def test_a_read_that_breaks_inside_a_sync_read_is_a_corrupt_reply_not_a_silence() -> None:
    """The line breaks while servo 2's status packet arrives: its answer is lost, servos 1 and
    3 are taken, and the read says it saw trouble on the line (not silent): a silent read
    would take servo 2 out of the group as a servo that does not answer."""
    ids = [1, 2, 3]
    sim = SimulatedBus([ServoSpec(i, "xl330_m288", position=0.1 * i) for i in ids])
    line = _ReadBreaksOnce(sim.port)
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=line,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids).missing == []
    status = 11 + 4  # e-Manual: a status packet is 11 bytes and its parameters
    line.arm(after=status + 3)  # inside servo 2's packet
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert res.missing == [2]
    assert sorted(res.replies) == [1, 3]
    assert res.corrupt == 1
    assert res.silent is False


def test_a_feetech_firmware_version_is_its_major_and_minor_bytes() -> None:
    """STS memory table: Firmware Major Version at 0, Minor at 1 — reported as major·100 +
    minor (3.10 → 310), whatever the two bytes are."""
    wire, sim = _feetech_wire()
    for major, minor in ((3, 10), (2, 99), (0, 7)):
        sim.servo(1).table.set("Firmware_Major_Version", major)
        sim.servo(1).table.set("Firmware_Minor_Version", minor)
        assert wire.ping(1).firmware == 100 * major + minor


def _feetech_wire() -> tuple[FeetechWire, SimulatedBus]:
    sim = SimulatedBus([ServoSpec(1, "sts3215")])
    port = FeetechPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                       clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    return FeetechWire(port, "sim"), sim


def test_a_servo_asked_in_an_earlier_fast_read_is_not_taken_when_not_asked_now() -> None:
    """After a Fast Sync Read of servos 1..3, a Sync Read of servo 1 alone: a status packet
    from servo 2 arriving before servo 1's answer (a late or unsolicited one) is not an
    answer of this read — it is stray, and servo 1's own answer is the one taken."""
    ids = [1, 2, 3]
    sim = SimulatedBus([ServoSpec(i, "xl330_m288", position=0.1 * i) for i in ids])
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True).missing == []
    # Servo 1 waits its Return Delay Time (factory 250 × 2 µs) before answering: servo 2's
    # packet is complete 60 byte-times after the request, before servo 1's (~80).
    assert sim.servo(1).return_delay == pytest.approx(500e-6)
    sim.inject(status_packet(2, 0, bytes([0x34, 0x12, 0, 0])), sim.clock.now() + 45 * 10e-6)
    res = wire.sync_read(PRESENT_POSITION_X, 4, [1])
    assert res.missing == []
    assert sorted(res.replies) == [1]
    assert res.stray == 1
    assert res.replies[1].data == wire.read(1, PRESENT_POSITION_X, 4).data


LED_X = 65  # XL330 control table: LED, 1 byte


@pytest.mark.parametrize("delay", [0.0025, 0.003, 0.004])
def test_a_write_after_a_timed_out_read_drops_the_reads_late_reply_first(delay: float) -> None:
    """A READ's reply comes after its timeout (lost to it): the next one-off transaction, a
    WRITE, first waits for that late reply and drops it, then takes its own status packet —
    the late one (4 parameter bytes) is no answer to the WRITE."""
    sim = SimulatedBus([ServoSpec(1, "xl330_m288")], faults=FaultInjector())
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    assert wire.read(1, PRESENT_POSITION_X, 4).data
    sim.faults.add(Fault(FaultKind.LATE, servo_id=1, at_packet=sim.packets, packets=1,
                         delay=delay))  # fmt: skip
    with pytest.raises(BusTimeout, match=r"servo ID 1: no status packet for "):
        wire.read(1, PRESENT_POSITION_X, 4)
    assert wire.write(1, LED_X, bytes([1])) == 0  # no error bits
    assert sim.servo(1).table.get("LED") == 1


PRESENT_INPUT_VOLTAGE_X = 144  # XL330 control table: 2 bytes


def _late_read_reply(
    address: int, length: int, delay: float
) -> tuple[Dxl2Wire, SimulatedBus, float]:
    """An XL330 whose READ of ``length`` bytes at ``address`` (the tick's, which does not drain
    first) times out, its reply ``delay`` [s] late: the wire, the simulator, and how many
    byte-times after the next request (sent now) the late reply is complete."""
    sim = SimulatedBus([ServoSpec(1, "xl330_m288", position=0.3)], faults=FaultInjector())
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    assert wire.read(1, address, length).data
    sim.faults.add(Fault(FaultKind.LATE, servo_id=1, at_packet=sim.packets, packets=1,
                         delay=delay))  # fmt: skip
    with pytest.raises(BusTimeout, match=r"servo ID 1: no status packet for "):
        wire.read(1, address, length, drain=False)
    landed = sim.next_arrival(11 + length)
    assert landed is not None
    return wire, sim, (landed - sim.clock.now()) / BYTE_TIME


def test_a_late_read_reply_complete_sooner_than_a_reply_can_be_is_refused() -> None:
    """A READ of 2 bytes times out; its reply lands in the next READ's window (the tick's,
    which does not drain first) 26 byte-times after that request — one less than the request
    (14 bytes) and a reply (11 + 2) take to cross the wire: it cannot be this request's
    answer and is refused as a late reply to an earlier one."""
    wire, _, after = _late_read_reply(PRESENT_INPUT_VOLTAGE_X, 2, 0.00179)  # [byte-times]
    assert after == pytest.approx(26, abs=0.1)
    with pytest.raises(CorruptPacket, match=r"servo ID 1: read 2 B @ 144: a status packet "
                       r"arrived before the request could be answered"):  # fmt: skip
        wire.read(1, PRESENT_INPUT_VOLTAGE_X, 2, drain=False)


def test_the_answers_after_a_silent_servo_in_a_sync_read_are_taken() -> None:
    """Servo 1 of a Sync Read of three XL330s is silent: servos 2 and 3 answer in their turn
    (each waits its Return Delay Time after the request) and are taken — later servos'
    answers are not another servo's relabelled; only servo 1 is missing, and it is silent."""
    ids = [1, 2, 3]
    sim = SimulatedBus([ServoSpec(i, "xl330_m288", position=0.1 * i) for i in ids],
                       faults=FaultInjector())  # fmt: skip
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1))
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert res.missing == [1]
    assert sorted(res.replies) == [2, 3]
    assert (res.corrupt, res.stray, res.silent) == (0, 0, True)
    assert {i: res.replies[i].data for i in (2, 3)} == {
        i: wire.read(i, PRESENT_POSITION_X, 4).data for i in (2, 3)
    }


@pytest.mark.parametrize(("address", "length"), [(PRESENT_INPUT_VOLTAGE_X, 2), (LED_X, 1),
                                                 (PRESENT_POSITION_X, 4)])  # fmt: skip
def test_a_fast_sync_read_of_any_block_length_is_taken_whole(address: int, length: int) -> None:
    """The one status packet of a Fast Sync Read: Length = 1 (instruction) + n·(ERR, ID,
    data, CRC) — its low and high bytes — split into one chunk per servo, each equal to what
    a plain READ of that servo gives."""
    ids = [1, 2, 3]
    sim = SimulatedBus([ServoSpec(i, "xl330_m288", position=0.1 * i) for i in ids])
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    res = wire.sync_read(address, length, ids, fast=True)
    assert (res.missing, res.corrupt, res.stray) == ([], 0, 0)
    assert {i: res.replies[i].data for i in ids} == {
        i: wire.read(i, address, length).data for i in ids
    }


class _AnotherUserOfThePort:
    """The simulator's line, on which — once, when the wire discards RX just before its next
    transmission (:meth:`arm`) — another user of the same port handler starts a transaction of
    its own: a script or a second thread sharing ``bus.port`` with an SDK ``GroupSyncRead``,
    whose ``txPacket`` leaves the port busy while it waits for its replies (PROTOCOL.md §7.4)."""

    def __init__(self, line: Any) -> None:
        self._line = line
        self._cut_in: Callable[[], object] | None = None

    def arm(self, cut_in: Callable[[], object]) -> None:
        self._cut_in = cut_in

    @property
    def armed(self) -> bool:
        return self._cut_in is not None

    def reset_input_buffer(self) -> None:
        cut_in, self._cut_in = self._cut_in, None
        if cut_in is not None:
            cut_in()
        self._line.reset_input_buffer()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._line, name)


@pytest.mark.parametrize("family", ["feetech", "dynamixel 2.0"])
def test_a_port_another_user_holds_busy_is_a_lost_port_not_a_corrupt_reply(family: str) -> None:
    """Another user's SDK Sync Read cuts in on the port just before the wire's READ: the SDK
    refuses to send the READ with its port-busy code (scservo_sdk COMM_PORT_BUSY = -1,
    dynamixel_sdk -1000) — the wire says the port is in use (``PortLost``: the bus cannot use
    it), not that a servo's reply was corrupt (which the bus retries: ``retry`` in bus_core), and
    the READ never reaches the line."""
    budget = TimeoutBudget(1_000_000, 0.0, 0.002)
    wire: FeetechWire | Dxl2Wire
    if family == "feetech":
        sim = SimulatedBus([ServoSpec(1, "sts3215")])
        line = _AnotherUserOfThePort(sim.port)
        ft_port = FeetechPort("sim", budget, serial=line, clock=sim.clock.now)
        assert ft_port.openPort()
        wire, address = FeetechWire(ft_port, "sim"), PRESENT_POSITION
        group: Any = scservo_sdk.GroupSyncRead(ft_port, scservo_sdk.protocol_packet_handler(),
                                               address, 2)  # fmt: skip
    else:
        sim = SimulatedBus([ServoSpec(1, "xl330_m288")])
        line = _AnotherUserOfThePort(sim.port)
        dxl_port = DynamixelPort("sim", budget, serial=line, clock=sim.clock.now)
        assert dxl_port.openPort()
        wire, address = Dxl2Wire(dxl_port, "sim"), PRESENT_POSITION_X
        group = dynamixel_sdk.GroupSyncRead(dxl_port, dynamixel_sdk.PacketHandler(2.0),
                                            address, 4)  # fmt: skip
    assert wire.read(1, address, 2).data  # the line works
    assert group.addParam(1)
    line.arm(group.txPacket)
    sent = sim.packets
    with pytest.raises(PortLost, match=rf"^bus sim: port busy during read 2 B @ {address}$"):
        wire.read(1, address, 2)
    assert not line.armed  # the other user did cut in
    assert sim.packets == sent + 1  # its Sync Read went out; the wire's READ did not


def _xl330_wire(
    ids: list[int], faults: FaultInjector | None = None
) -> tuple[Dxl2Wire, SimulatedBus]:
    sim = SimulatedBus([ServoSpec(i, "xl330_m288", position=0.1 * i) for i in ids],
                       faults=faults)  # fmt: skip
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    return Dxl2Wire(port, "sim"), sim


BYTE_TIME = 10 / 1_000_000  # [s] 8N1 at 1 Mbit/s


@pytest.mark.parametrize("strays", [3, 40])
def test_a_fast_sync_read_on_a_babbling_line_ends_within_its_reply_window(strays: int) -> None:
    """Status packets of a servo not asked (ID 7: one stuck answering, or a second master)
    arrive back to back right after a Fast Sync Read of two XL330s, ahead of the servos' reply.
    A few (3) are skipped as stray and the reply behind them is taken.  A flood (40) does not
    hold the read until its reply window closes: it gives up after a few packets, the servos
    missing, long before — the tick then asks them again with a plain Sync Read in the same
    tick, which needs that time (docs/drivers.md) — and it reports stray packets only, not a
    packet cut off by the window's close (corrupt)."""
    ids = [1, 2]
    wire, sim = _xl330_wire(ids)
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True).missing == []
    babble = status_packet(7, 0, bytes([0x21, 0x08, 0, 0]))  # 15 bytes
    request_bytes = 14 + len(ids)  # e-Manual Fast Sync Read: header .. IDs, CRC
    sent = sim.clock.now()  # the request leaves now (nothing runs in between)
    for k in range(strays):
        sim.inject(babble, sent + (request_bytes + len(babble) * k) * BYTE_TIME)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    window = wire.port.last_timeout / 1e3  # [s] the read's reply window
    if strays == 3:
        assert (res.missing, res.stray, res.corrupt) == ([], 3, 0)
        assert {i: res.replies[i].data for i in ids} == {
            i: wire.read(i, PRESENT_POSITION_X, 4).data for i in ids
        }
        return
    assert sent + window < sent + (request_bytes + strays * len(babble)) * BYTE_TIME
    assert res.missing == ids
    assert res.replies == {}
    assert (res.corrupt, 0 < res.stray < strays) == (0, True)
    # It ended before one more babbled packet would have reached the window's close.
    assert sim.clock.now() < sent + window - len(babble) * BYTE_TIME


def _inject_late_copy(
    sim: SimulatedBus, copy: bytes, ids: list[int], start: float, turns: int, before: int
) -> None:
    """Put ``copy`` (a late answer to an earlier Sync Read of ``ids``) on the line ``start``
    byte-times after the request sent now: complete after the request and ``turns`` answers
    could have crossed the wire, before servo ``before`` answers (its Return Delay Time)."""
    request_bytes = 14 + len(ids)  # e-Manual Sync Read
    sent = sim.clock.now()  # the request leaves now (nothing runs in between)
    sim.inject(copy, sent + start * BYTE_TIME)
    landed = sim.next_arrival(len(copy))
    assert landed is not None
    assert sent + (request_bytes + turns * len(copy)) * BYTE_TIME < landed
    assert landed < sent + request_bytes * BYTE_TIME + sim.servo(before).return_delay


@pytest.mark.parametrize("moved", [False, True])
def test_a_servo_that_answers_a_sync_read_twice_is_taken_only_when_both_agree(
    moved: bool,
) -> None:
    """Servo 1 of a Sync Read of three XL330s is silent.  A copy of servo 2's answer to an
    earlier Sync Read of the same block (a late reply) arrives in this read's window after the
    moment servo 2 could answer it, then servo 2 answers, then servo 3.  The same bytes twice
    (servo 2 has not moved): no doubt about the value — taken, the copy counted stray.
    Different bytes (it moved since): one of the two is not this read's answer and nothing
    says which — servo 2 is missing (corrupt) as well as servo 1; servo 3 is taken."""
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    before = wire.read(2, PRESENT_POSITION_X, 4).data
    if moved:
        sim.servo(2).firmware.position += 0.5  # [rad]
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1))
    copy = status_packet(2, 0, before)  # e-Manual status packet: 11 bytes + 4 parameters
    # Complete after the request and servo 2's turn (two answers) could have crossed the wire,
    # before servo 2's own answer (its Return Delay Time, factory 500 µs, after the request).
    _inject_late_copy(sim, copy, ids, start=40, turns=2, before=2)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    now = {i: wire.read(i, PRESENT_POSITION_X, 4).data for i in (2, 3)}
    assert (now[2] != before) is moved
    if not moved:
        assert (res.missing, res.stray, res.corrupt) == ([1], 1, 0)
        assert res.replies == {i: StatusReply(i, 0, now[i]) for i in (2, 3)}
        return
    assert (res.missing, res.stray, res.corrupt) == ([1, 2], 0, 1)
    assert res.replies == {3: StatusReply(3, 0, now[3])}


def _late_fast_reply(
    servos: list[int], asked: list[int]
) -> tuple[Dxl2Wire, SimulatedBus, float, float]:
    """XL330s ``servos``; a Fast Sync Read of ``asked`` times out, its reply 2.1 ms late (its
    first servo's): the wire, the simulator, when that reply is complete and when the next
    request leaves (now) [s]."""
    wire, sim = _xl330_wire(servos, faults=FaultInjector())
    assert wire.sync_read(PRESENT_POSITION_X, 4, asked, fast=True).missing == []
    sim.faults.add(Fault(FaultKind.LATE, servo_id=asked[0], at_packet=sim.packets, packets=1,
                         delay=0.00210))  # fmt: skip
    assert wire.sync_read(PRESENT_POSITION_X, 4, asked, fast=True).missing == asked
    late_bytes = 8 + len(asked) * (4 + 4)  # e-Manual: header, ID, Length, 0x55; ERR ID data CRC
    landed = sim.next_arrival(late_bytes)
    assert landed is not None
    return wire, sim, landed, sim.clock.now()


def _assert_after_a_whole_reply(wire: Wire, ids: list[int], sent: float, landed: float) -> None:
    """The late reply was complete after the Fast Sync Read of ``ids`` sent at ``sent`` and
    its whole reply could have crossed the wire, within that read's window."""
    window = wire.port.last_timeout / 1e3  # [s]
    reply_bytes = 8 + len(ids) * (4 + 4)
    assert sent + (14 + len(ids) + reply_bytes) * BYTE_TIME < landed < sent + window


def test_a_fast_sync_read_reply_naming_a_servo_not_asked_gives_no_servo() -> None:
    """A Fast Sync Read of servos 1, 2 and 7 times out; its reply, late, lands in the window of
    the next Fast Sync Read, of servos 1 and 2 only, after their whole reply could have
    crossed the wire.  Its chunks for 1 and 2 come first, then one for 7: not this read's
    reply (a packet of the servos asked carries nothing else), so none of it is taken — both
    servos are missing for this read, as they are absent from its replies."""
    wire, _, landed, sent = _late_fast_reply([1, 2, 7], [1, 2, 7])
    ids = [1, 2]
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    _assert_after_a_whole_reply(wire, ids, sent, landed)
    assert res.missing == ids
    assert res.replies == {}
    assert (res.stray, res.corrupt) == (1, 0)
    again = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)  # the line is clear again
    assert {i: again.replies[i].data for i in ids} == {
        i: wire.read(i, PRESENT_POSITION_X, 4).data for i in ids
    }


def test_a_packet_too_short_for_its_error_byte_is_no_answer_to_a_sync_read_of_nothing() -> None:
    """A Sync Read of no bytes (a group presence check) of STS3215 ID 200.  Before its answer,
    6 bytes that the SDK frames as a status packet of Length 1 — too short to hold an error
    byte: a status packet's Length is its parameters + 2 (error byte and checksum), so here
    the byte in the error byte's place is the checksum (0x36 = ~(200 + 1)), which the SDK
    verifies.  It is not an answer (stray); the servo's own answer is, with error byte 0 — not
    that checksum taken for an error byte (overload, overheat and angle-sensor bits)."""
    sim = SimulatedBus([ServoSpec(200, "sts3215")])
    port = FeetechPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                       clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = FeetechWire(port, "sim")
    assert wire.read(200, PRESENT_POSITION, 2).data  # it answers
    frame = bytes([0xFF, 0xFF, 200, 1, 0x36])
    assert frame[4] == (~(200 + 1)) & 0xFF
    sent = sim.clock.now()
    sim.inject(frame + b"\x00", sent + 20 * BYTE_TIME)  # after the 8-byte request
    res = wire.sync_read(PRESENT_POSITION, 0, [200])
    assert res.missing == []
    assert res.replies == {200: StatusReply(200, 0, b"")}
    assert (res.stray, res.corrupt) == (1, 0)


# A block of each family's control table (e-Manuals): Present Position.
_POSITION_BLOCK = {"dxl2": ("xl330_m288", 132, 4), "dxl1": ("ax12a", 36, 2),
                   "feetech": ("sts3215", 56, 2)}  # fmt: skip


def _family_wire(family: str, ids: list[int]) -> tuple[Wire, SimulatedBus]:
    model = _POSITION_BLOCK[family][0]
    sim = SimulatedBus([ServoSpec(i, model, position=0.1 * i) for i in ids])
    budget = TimeoutBudget(1_000_000, 0.0, 0.002)
    if family == "feetech":
        port: DynamixelPort | FeetechPort = FeetechPort("sim", budget, serial=sim.port,
                                                        clock=sim.clock.now)  # fmt: skip
    else:
        port = DynamixelPort("sim", budget, serial=sim.port, clock=sim.clock.now)
    assert port.openPort()
    if isinstance(port, FeetechPort):
        return FeetechWire(port, "sim"), sim
    return (Dxl2Wire if family == "dxl2" else Dxl1Wire)(port, "sim"), sim


@pytest.mark.parametrize("family", ["dxl2", "dxl1", "feetech"])
def test_every_familys_group_read_takes_its_arguments_as_wire_declares_them(family: str) -> None:
    """Code written against :class:`Wire` (a tool, the tick) reads a group the same way on
    every family: ``address``, ``length`` and ``ids`` by name too, ``fast`` and ``out`` by
    name only (a flag given by position is refused, not taken for the other option)."""
    _, address, length = _POSITION_BLOCK[family]
    ids = [1, 2, 3]
    wire, sim = _family_wire(family, ids)
    res = wire.sync_read(address=address, length=length, ids=ids)
    assert res.missing == []
    assert {i: res.data(i) for i in ids} == {i: sim.servo(i).read(address, length) for i in ids}
    assert len({res.data(i) for i in ids}) == 3  # three positions: each servo's own bytes
    again = wire.sync_read(address=address, length=length, ids=ids[:2], fast=False, out=res)
    assert again is res
    assert again.answered() == [1, 2]
    with pytest.raises(TypeError):
        wire.sync_read(address, length, ids, False)  # type: ignore[call-arg]


def test_every_familys_group_read_has_the_defaults_wire_declares() -> None:
    """Code written against :class:`Wire` (a tool, the tick) relies on its declared defaults:
    a group read is a plain Sync Read — the one every family has (the Fast Sync Read is
    Dynamixel 2.0's) — into a new result, unless asked otherwise; each family's ``sync_read``
    takes the same parameters, of the same kinds, with the same defaults."""
    # seed 28: wire.py:531 'fast: bool = False' -> 'True' (Wire.sync_read)
    declared = inspect.signature(Wire.sync_read).parameters
    assert (declared["fast"].default, declared["out"].default) == (False, None)
    for family in (Dxl1Wire, Dxl2Wire, FeetechWire):
        params = inspect.signature(family.sync_read).parameters
        assert [(k, v.kind, v.default) for k, v in params.items()] == [
            (k, v.kind, v.default) for k, v in declared.items()
        ], family.__name__


def test_a_group_read_result_before_any_read_holds_no_answer_and_no_rejected_packet() -> None:
    """A result made for a bus's servos (as the tick keeps one per block) says, before its
    first read, what its attributes mean for a read of nothing: no answer, none missing, no
    packet rejected as corrupt or stray, a clean silence."""
    res = GroupReadResult([1, 2, 3])
    assert (res.count, res.missing, res.corrupt, res.stray, res.silent) == (0, [], 0, 0, True)
    assert res.answered() == []
    assert res.replies == {}
    assert not any(res.has(i) for i in (1, 2, 3))


def test_a_wire_on_a_clock_reading_below_zero_waits_for_nothing_before_a_read() -> None:
    """A port's clock may read below zero (``time.monotonic``'s reference point is undefined;
    a stepped clock may start anywhere): with no failed transaction before it, a READ takes
    its wire time only (request 14 bytes, Return Delay Time, reply 15 bytes: under 1 ms); after
    a timed-out one it first waits out that failure's reply window (at least 5 ms,
    ``LATE_REPLY_SETTLE``) counted from the failure, not from the clock's zero."""
    clock = VirtualClock(-5.0)  # [s]
    sim = SimulatedBus([ServoSpec(1, "xl330_m288", position=0.3)], clock=clock,
                       faults=FaultInjector())  # fmt: skip
    sim.wire_free = clock.now()  # the simulator's line: idle since the clock's start
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    t0 = clock.now()
    assert wire.read(1, PRESENT_POSITION_X, 4).data == sim.servo(1).read(PRESENT_POSITION_X, 4)
    assert clock.now() - t0 < 1e-3
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    with pytest.raises(BusTimeout):
        wire.read(1, PRESENT_POSITION_X, 4)
    failed = clock.now()
    assert failed < -4.9
    assert wire.read(1, PRESENT_POSITION_X, 4).data == sim.servo(1).read(PRESENT_POSITION_X, 4)
    assert 5e-3 <= clock.now() - failed < 7e-3


@pytest.mark.parametrize("delay", [0.00189, 0.002])
def test_a_late_reply_of_fewer_bytes_in_a_reads_window_is_not_its_answer(delay: float) -> None:
    """A READ of Present Input Voltage (2 bytes) times out; its reply lands in the next READ's
    window — one of Present Position (4 bytes; the tick's, which does not drain first) — late
    enough that a reply could have crossed the wire, before the servo's own answer (its Return
    Delay Time, 500 µs).  It carries 2 parameter bytes, and a READ's status packet carries the
    requested Data Length (e-Manual): it is refused as the answer to another request, not taken
    as Present Position; the next READ gives the servo's own Present Position."""
    wire, sim, after = _late_read_reply(PRESENT_INPUT_VOLTAGE_X, 2, delay)  # [byte-times]
    assert 14 + 11 + 4 < after < 14 + sim.servo(1).return_delay / BYTE_TIME
    refused = r"servo ID 1: read 4 B @ 132: the status packet carries 2 parameter bytes, not 4 "
    with pytest.raises(CorruptPacket, match=refused + r"\(the answer to another request\)"):
        wire.read(1, PRESENT_POSITION_X, 4, drain=False)
    own = sim.servo(1).read(PRESENT_POSITION_X, 4)
    assert wire.read(1, PRESENT_POSITION_X, 4).data == own


def test_a_sync_read_takes_the_answers_behind_three_stray_packets_per_servo_asked() -> None:
    """Nine status packets of a servo not asked (ID 7: one stuck answering, or a second
    master) — three per servo asked — arrive back to back right after a Sync Read of three
    XL330s, ahead of their answers: all nine are skipped as stray and the three answers behind
    them taken, each what a READ of that servo gives."""
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids)
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids).missing == []
    babble = status_packet(7, 0, bytes([0x21, 0x08, 0, 0]))  # 15 bytes
    request_bytes = 14 + len(ids)  # e-Manual Sync Read: header .. IDs, CRC
    sent = sim.clock.now()  # the request leaves now (nothing runs in between)
    for k in range(3 * len(ids)):
        sim.inject(babble, sent + (request_bytes + len(babble) * k) * BYTE_TIME)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert (res.missing, res.stray, res.corrupt) == ([], 9, 0)
    assert {i: res.replies[i].data for i in ids} == {
        i: wire.read(i, PRESENT_POSITION_X, 4).data for i in ids
    }


@pytest.mark.parametrize(("fast", "strays"), [(False, 14), (False, 15), (True, 5), (True, 6)])
def test_a_group_read_on_a_babbling_line_reads_a_bounded_number_of_packets(
    fast: bool, strays: int
) -> None:
    """Status packets of a servo not asked (ID 7: one stuck answering, or a second master)
    arrive back to back right after a group read of two XL330s, ahead of their answers.  The
    read takes a bounded number of packets, so that a babbling line cannot hold the tick to
    its reply window's close (wire.py's budget): a Sync Read four per servo asked and eight
    more (16: the answers behind 14 strays are taken; behind 15, the second answer is the
    17th packet and is not read), a Fast Sync Read one per servo and four more (6: its one
    reply behind 5 strays is taken, behind 6 it is not)."""
    # wire.py:639 'tries = 4 * n + 8' (_receive) and :816 'tries = n + 4' (_fast_rx): each
    # constant and operator changed
    ids = [1, 2]
    wire, sim = _xl330_wire(ids)
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=fast).missing == []
    babble = status_packet(7, 0, bytes([0x21, 0x08, 0, 0]))  # 15 bytes
    request_bytes = 14 + len(ids)  # e-Manual (Fast) Sync Read: header .. IDs, CRC
    sent = sim.clock.now()  # the request leaves now (nothing runs in between)
    for k in range(strays):
        sim.inject(babble, sent + (request_bytes + len(babble) * k) * BYTE_TIME)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=fast)
    if fast:  # the one reply is packet strays + 1 of at most n + 4
        taken = ids if strays + 1 <= len(ids) + 4 else []
    else:  # servo k's answer is packet strays + k + 1 of at most 4·n + 8
        taken = [i for k, i in enumerate(ids) if strays + k + 1 <= 4 * len(ids) + 8]
    assert (res.answered(), res.stray, res.corrupt) == (taken, strays, 0)
    assert {i: res.data(i) for i in taken} == {
        i: sim.servo(i).read(PRESENT_POSITION_X, 4) for i in taken
    }


def test_two_answers_of_one_servo_differing_in_their_last_byte_are_neither_taken() -> None:
    """Servo 1 of a Sync Read of three XL330s is silent.  A copy of servo 2's answer — its
    Present Position bytes but the last (the high byte: 16.7 M steps off) — arrives after
    servo 2's turn could have been answered, then servo 2's own answer: they disagree, and
    nothing says which is this read's — servo 2 is missing (corrupt); servo 3 is taken."""
    # seed 28 sample (wave 3): wire.py:235 'range(self.length)' -> 'range(self.length - 1)'
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    held = _positions_held(sim, ids)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    copy = status_packet(2, 0, held[2][:3] + bytes([held[2][3] ^ 0x01]))
    _inject_late_copy(sim, copy, ids, start=40, turns=2, before=2)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert (res.missing, res.answered(), res.stray, res.corrupt) == ([1, 2], [3], 0, 1)
    assert res.data(3) == held[3]


def test_a_late_fast_reply_of_as_many_other_servos_gives_no_servo() -> None:
    """A Fast Sync Read of servos 1 and 7 times out; its reply, late, lands in the window of
    the next Fast Sync Read, of servos 1 and 2, after their whole reply could have crossed the
    wire — framed for two servos like this read's, its chunks for 1, then 7: not this read's
    reply (a packet of the servos asked carries nothing else), so none of it is taken, not
    even servo 1's first chunk — both missing, the packet stray, no valid answer counted."""
    # seed 28 sample (wave 3): wire.py:208 'k >= 0 and self._ok[k]' -> 'k > 0' (drop: the
    # first slot's answer kept), :877 'where[sid] < 0' (a chunk of a servo not asked)
    wire, _, landed, sent = _late_fast_reply([1, 2, 7], [1, 7])
    ids = [1, 2]
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    _assert_after_a_whole_reply(wire, ids, sent, landed)
    assert (res.missing, res.answered(), res.count) == (ids, [], 0)
    assert (res.stray, res.corrupt) == (1, 0)


@pytest.mark.parametrize("family", ["dxl1", "feetech"])
def test_a_group_read_of_reads_one_by_one_gives_each_servo_its_block_only(family: str) -> None:
    """A group read asked one READ at a time (Protocol 1.0; a Feetech group with one servo
    read one by one — an SCS-like servo — and one by Sync Read): each servo's answer is the
    block read, its bytes and no more, and the result says it carries that many bytes."""
    # seed 28 sample (wave 3): wire.py:202 'self.length = len(reply.data)' -> '+ 1'
    _, address, length = _POSITION_BLOCK[family]
    ids = [1, 2]
    wire, sim = _family_wire(family, ids)
    if isinstance(wire, FeetechWire):
        assert wire.plan_group_read(address, length, ids, one_by_one=[2]) == []
        assert wire.read_one_by_one == {2}
    res = wire.sync_read(address, length, ids)
    assert (res.missing, res.answered(), res.length) == ([], ids, length)
    assert {i: res.data(i) for i in ids} == {i: sim.servo(i).read(address, length) for i in ids}
    assert {i: r.data for i, r in res.replies.items()} == {i: res.data(i) for i in ids}


def test_a_timeout_names_its_reply_window_in_milliseconds() -> None:
    """A bus with a 20 ms ``timeout`` (a slow adapter): a READ of 4 bytes from a silent XL330
    waited the request (14 bytes) and the reply (11 + 4) on the wire at 1 Mbit/s, 10 µs a
    byte, plus the timeout — 20.29 ms — and says so."""
    sim = SimulatedBus([ServoSpec(1, "xl330_m288")], faults=FaultInjector())
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.020), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1))
    window = (14 + 11 + 4) * BYTE_TIME + 0.020  # [s]
    with pytest.raises(BusTimeout, match=r"^bus sim, servo ID 1: no status packet for read 4 B "
                       r"@ 132 within 20\.29 ms; ") as err:  # fmt: skip
        wire.read(1, PRESENT_POSITION_X, 4)
    assert err.value.timeout == pytest.approx(window, abs=1e-9)


def test_a_write_without_reply_is_taken_at_either_status_return_level() -> None:
    """Status Return Level (e-Manual, XL330 address 68) is written without waiting for a
    reply: at level 2 the servo does answer that write (its packet is dropped before the next
    READ, which gets its own answer); at level 1 it answers nothing.  Each write is taken."""
    sim = SimulatedBus([ServoSpec(1, "xl330_m288", position=0.3)])
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    servo = sim.servo(1)
    level = servo.info.table.items["Status Return Level"].address
    assert level == 68
    sent = sim.packets
    wire.write_no_reply(1, level, bytes([1]))
    assert servo.table.get("Status Return Level") == 1
    assert wire.read(1, PRESENT_POSITION_X, 4).data == servo.read(PRESENT_POSITION_X, 4)
    with pytest.raises(BusTimeout):  # level 1: a WRITE is not answered
        wire.write(1, LED_X, bytes([1]))
    wire.write_no_reply(1, level, bytes([2]))
    assert servo.table.get("Status Return Level") == 2
    assert wire.write(1, LED_X, bytes([1])) == 0  # level 2 again: answered, no error bits
    assert servo.table.get("LED") == 1
    assert sim.packets == sent + 5


def test_a_feetech_ping_names_the_model_number_the_sdk_reads() -> None:
    """An STS3215 (Model Number at 3, two bytes little-endian: 777, PROTOCOL.md): the wire's
    ping reply and the start-up report name what the unmodified scservo_sdk's ping reads."""
    wire, _ = _feetech_wire()
    assert scservo_sdk.SCS_GETEND() == 0  # the SDK's byte order: little-endian (STS)
    number, result, _ = scservo_sdk.protocol_packet_handler().ping(wire.port, 1)
    assert (number, result) == (777, scservo_sdk.COMM_SUCCESS)
    assert wire.ping(1).model_number == number
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(1, "sts3215")], clock=clock)
    cfg = BusConfig(port="sim", protocol=Protocol.FEETECH,
                    servos=(ServoConfig(1, "STS3215", joint="j1"),))  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    assert bus.configure().servos[0].model_number == 777


def test_a_reused_result_does_not_keep_an_answer_from_the_read_before() -> None:
    """The tick refills one result read after read.  A read of three XL330s: servo 1 silent,
    servo 2's answer twice and different (a late copy of an earlier one, then its own: neither
    taken), servo 3's taken — one valid answer.  The next read into the same result, servo 3
    silent then: servo 3 is missing, not answered with the read before's bytes."""
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    before = wire.read(2, PRESENT_POSITION_X, 4).data
    sim.servo(2).firmware.position += 0.5  # [rad] it moved since
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    sim.inject(status_packet(2, 0, before), sim.clock.now() + 40 * BYTE_TIME)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert (res.missing, res.answered(), res.count) == ([1, 2], [3], 1)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=3, at_packet=sim.packets, packets=1))
    again = wire.sync_read(PRESENT_POSITION_X, 4, ids, out=res)
    assert again is res
    assert (again.missing, again.answered(), again.count) == ([3], [1, 2], 2)
    assert {i: again.data(i) for i in (1, 2)} == {
        i: sim.servo(i).read(PRESENT_POSITION_X, 4) for i in (1, 2)
    }


class _StalledLine:
    """The simulator's line, whose writes — once :attr:`stalled` — take no byte (a USB serial
    write that timed out with nothing sent: pyserial returns the count written, 0)."""

    def __init__(self, line: Any) -> None:
        self._line = line
        self.stalled = False

    def write(self, data: bytes) -> int | None:
        if self.stalled:
            return 0
        n: int | None = self._line.write(data)
        return n

    def __getattr__(self, name: str) -> Any:
        return getattr(self._line, name)


@pytest.mark.parametrize("family", ["feetech", "dynamixel 2.0"])
def test_a_port_that_takes_no_bytes_is_a_lost_port_not_a_corrupt_reply(family: str) -> None:
    """The adapter takes none of the READ's bytes: the SDK's txPacket returns its transmit
    failure (scservo_sdk COMM_TX_FAIL = -2, dynamixel_sdk -1001) — the wire says it could not
    transmit (``PortLost``: the bus cannot use the port), not that a reply was corrupt."""
    budget = TimeoutBudget(1_000_000, 0.0, 0.002)
    wire: FeetechWire | Dxl2Wire
    if family == "feetech":
        sim = SimulatedBus([ServoSpec(1, "sts3215")])
        line = _StalledLine(sim.port)
        ft_port = FeetechPort("sim", budget, serial=line, clock=sim.clock.now)
        assert ft_port.openPort()
        wire, address, length, code = FeetechWire(ft_port, "sim"), PRESENT_POSITION, 2, -2
        assert code == scservo_sdk.COMM_TX_FAIL
    else:
        sim = SimulatedBus([ServoSpec(1, "xl330_m288")])
        line = _StalledLine(sim.port)
        dxl_port = DynamixelPort("sim", budget, serial=line, clock=sim.clock.now)
        assert dxl_port.openPort()
        wire, address, length, code = Dxl2Wire(dxl_port, "sim"), PRESENT_POSITION_X, 4, -1001
        assert code == dynamixel_sdk.COMM_TX_FAIL
    assert wire.read(1, address, length).data  # it answers while the line takes bytes
    line.stalled = True
    sent = sim.packets
    with pytest.raises(PortLost, match=rf"^bus sim: could not transmit read {length} B @ "
                       rf"{address} \(result {code}\)$"):  # fmt: skip
        wire.read(1, address, length)
    assert sim.packets == sent  # nothing reached the line


def test_a_servo_asked_only_in_an_earlier_sync_read_is_not_taken_now() -> None:
    """After a Sync Read of servos 1..3, a Sync Read of servo 1 alone: a status packet from
    servo 2 arriving before servo 1's answer (a late or unsolicited one) is not an answer of
    this read — stray — and servo 1's own answer is the one taken."""
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids)
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids).missing == []
    # Servo 1 answers after its Return Delay Time (500 µs): servo 2's packet is complete
    # 65 byte-times after the request, when two answers could have crossed the wire.
    assert sim.servo(1).return_delay == pytest.approx(500e-6)
    sim.inject(status_packet(2, 0, bytes([0x34, 0x12, 0, 0])), sim.clock.now() + 50 * BYTE_TIME)
    res = wire.sync_read(PRESENT_POSITION_X, 4, [1])
    assert (res.missing, res.answered(), res.stray) == ([], [1], 1)
    assert res.data(1) == sim.servo(1).read(PRESENT_POSITION_X, 4)


GOAL_CURRENT_X = 102  # XL330 control table: Goal Current (2 bytes), then Goal Velocity (4)


def test_a_sync_read_answer_with_stuffed_bytes_is_taken_unstuffed() -> None:
    """Servo 1's Goal Current -1 (FF FF) and Goal Velocity 253 (FD 00 00 00): its answer to a
    Sync Read of the six bytes carries FF FF FD, so the servo sends an extra FD after it
    (e-Manual byte stuffing) and the status packet's Length counts it.  The answer is taken,
    as the six bytes the servo holds; servo 2's, unstuffed, too."""
    ids = [1, 2]
    wire, sim = _xl330_wire(ids)
    assert wire.write(1, GOAL_CURRENT_X, (-1).to_bytes(2, "little", signed=True)) == 0
    assert wire.write(1, GOAL_CURRENT_X + 2, (253).to_bytes(4, "little")) == 0
    held = sim.servo(1).read(GOAL_CURRENT_X, 6)
    assert held == bytes([0xFF, 0xFF, 0xFD, 0, 0, 0])
    res = wire.sync_read(GOAL_CURRENT_X, 6, ids)
    assert (res.missing, res.stray, res.corrupt) == ([], 0, 0)
    assert {i: res.data(i) for i in ids} == {1: held, 2: sim.servo(2).read(GOAL_CURRENT_X, 6)}


def test_a_protocol_1_group_read_goes_on_at_once_past_a_silent_servo() -> None:
    """Protocol 1.0 has no Sync Read: a group read of three AX-12A is one READ each.  Servo 1
    is silent: the read waits its reply window, then asks servos 2 and 3 at once — each takes
    its wire time (READ 8 bytes, reply 6 + 2) and Return Delay Time (factory 500 µs) — not
    first the late-reply wait of a one-off read after a failure (``LATE_REPLY_SETTLE``, 5 ms:
    the control tick has no time for it, ``Wire.read``'s ``drain``)."""
    ids = [1, 2, 3]
    sim = SimulatedBus([ServoSpec(i, "ax12a", position=0.1 * i) for i in ids],
                       faults=FaultInjector())  # fmt: skip
    budget = TimeoutBudget(1_000_000, 0.0, 0.002)
    port = DynamixelPort("sim", budget, serial=sim.port, clock=sim.clock.now)
    assert port.openPort()
    wire = Dxl1Wire(port, "sim")
    position = 36  # AX-12A control table: Present Position, 2 bytes
    assert wire.sync_read(position, 2, ids).missing == []
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    t0 = sim.clock.now()
    res = wire.sync_read(position, 2, ids)
    took = sim.clock.now() - t0
    assert (res.missing, res.answered(), res.silent) == ([1], [2, 3], True)
    assert {i: res.data(i) for i in (2, 3)} == {i: sim.servo(i).read(position, 2) for i in (2, 3)}
    delay = sim.servo(2).return_delay
    assert delay == pytest.approx(500e-6)
    each = (8 + 8) * BYTE_TIME + delay  # [s] one READ and its answer
    window = budget.reply_timeout(8, 8)  # [s] servo 1's
    assert took < window + 2 * each + 0.25e-3  # (the simulator's 50 µs polls)
    assert took < window + LATE_REPLY_SETTLE


@pytest.mark.parametrize("servo", [1, 3])
def test_a_fast_sync_read_reply_failing_its_crc_is_counted_corrupt(servo: int) -> None:
    """The simulator flips a byte of servo ``servo``'s part of the one Fast Sync Read status
    packet (its chunk's CRC; the last servo's is the packet's): the SDK's CRC check fails, the
    whole reply is dropped — every servo missing, one corrupt packet, no clean silence — and
    the next read is whole again."""
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True).missing == []
    sim.faults.add(Fault(FaultKind.CORRUPT, servo_id=servo, at_packet=sim.packets, packets=1))
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    assert (res.missing, res.corrupt, res.stray, res.silent) == (ids, 1, 0, False)
    again = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    assert (again.missing, again.corrupt) == ([], 0)


def test_a_fast_sync_read_reply_failing_its_crc_ends_the_read_at_once() -> None:
    """The one status packet of a Fast Sync Read of three XL330s fails its CRC (a flipped
    byte of servo 3's part): the reply of every servo asked is in and is dropped whole, so the
    read ends with it — the request (17 bytes), the servos' Return Delay Time (500 µs) and
    their reply (8 + 3·8 bytes) — not at its window's close (2 ms later)."""
    # wire.py:836 'break' -> 'continue' (_fast_rx: the read waits on to its window's close)
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True).missing == []
    sim.faults.add(Fault(FaultKind.CORRUPT, servo_id=3, at_packet=sim.packets, packets=1))
    t0 = sim.clock.now()
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    took = sim.clock.now() - t0
    assert (res.missing, res.corrupt, res.silent) == (ids, 1, False)
    whole = (17 + 8 + 3 * 8) * BYTE_TIME + 500e-6  # [s]
    assert whole - 1e-9 <= took < whole + 60e-6  # (the simulator polls every 50 µs)


class _BusyWatch:
    """The simulator's line, noting whether the port says it is in use at each read of it
    (what another user of the port handler — an SDK ``GroupSyncRead`` — would be told)."""

    def __init__(self, line: Any) -> None:
        self._line = line
        self.port: DynamixelPort | None = None
        self.busy: list[bool] = []

    def read(self, size: int = 1) -> bytes:
        data: bytes = self._line.read(size)
        if data and self.port is not None:
            self.busy.append(self.port.is_using)
        return data

    def __getattr__(self, name: str) -> Any:
        return getattr(self._line, name)


@pytest.mark.parametrize("fast", [False, True])
def test_a_group_read_holds_the_port_busy_while_its_replies_arrive(fast: bool) -> None:
    """A (Fast) Sync Read sent as the SDK's ``syncReadTx`` sends it: the port is in use from
    the request until the first status packet is in, as the SDK's own ``rxPacket`` leaves it
    (another user's SDK transaction meanwhile gets the port-busy code instead of cutting in
    on the reply, PROTOCOL.md §7.4), and free after the read."""
    # wire.py:568 'p.is_using = True' -> 'False' (_send_request)
    ids = [1, 2]
    wire, _, line = _xl330_on(ids, _BusyWatch)
    line.port = wire.port
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=fast)
    assert res.missing == []
    assert line.busy[0] is True  # the first status packet's first bytes
    assert wire.port.is_using is False


def test_a_fast_sync_read_reply_framed_for_another_block_is_counted_corrupt() -> None:
    """A Fast Sync Read of Present Input Voltage (2 bytes) times out; its reply — Length 1 +
    3·(2 + 4) = 19 — lands in the next Fast Sync Read's window, that of Present Position
    (4 bytes: chunks of 8), after a reply of that size could have crossed the wire and before
    the servos' own (their Return Delay Time, 500 µs).  Its chunks do not fit the block read:
    no servo's answer is taken from it, and it is counted as a corrupt packet."""
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    assert wire.sync_read(PRESENT_INPUT_VOLTAGE_X, 2, ids, fast=True).missing == []
    sim.faults.add(Fault(FaultKind.LATE, servo_id=1, at_packet=sim.packets, packets=1,
                         delay=0.0022))  # fmt: skip
    assert wire.sync_read(PRESENT_INPUT_VOLTAGE_X, 2, ids, fast=True).missing == ids
    late_bytes = 8 + len(ids) * (2 + 4)  # e-Manual: header, ID, Length, 0x55; ERR ID data CRC
    landed = sim.next_arrival(late_bytes)
    assert landed is not None
    after = (landed - sim.clock.now()) / BYTE_TIME  # [byte-times] from the next request
    request_bytes = 14 + len(ids)
    assert request_bytes + 8 + len(ids) * (4 + 4) < after
    assert after < request_bytes + sim.servo(1).return_delay / BYTE_TIME
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    assert (res.missing, res.answered(), res.corrupt, res.stray) == (ids, [], 1, 0)
    again = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    assert {i: again.data(i) for i in ids} == {
        i: sim.servo(i).read(PRESENT_POSITION_X, 4) for i in ids
    }


@pytest.mark.parametrize(("timeout", "shown"), [(0.002, "2"), (0.0165, "16.5")])
def test_a_timeouts_hint_names_the_buss_timeout_setting_in_milliseconds(
    timeout: float, shown: str
) -> None:
    """A READ of a silent XL330 times out: besides its reply window, the message tells the
    user which setting to raise and its value now — the bus's ``timeout`` (2 ms; 16.5 ms, an
    FTDI latency timer's 16 ms and a margin), in milliseconds as the config gives it x 1000."""
    # seed 26: wire.py:348 'timeout * 1e3' -> 'timeout * 1001.0'
    sim = SimulatedBus([ServoSpec(1, "xl330_m288")], faults=FaultInjector())
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, timeout), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1))
    hint = (r"; if it answers late \(the USB adapter's latency timer, the servo's Return Delay "
            rf"Time\), raise the bus's `timeout` \(now {shown} ms\)$")  # fmt: skip
    with pytest.raises(BusTimeout, match=r"^bus sim, servo ID 1: no status packet for read 4 B "
                       r"@ 132 within [0-9.]+ ms" + hint):  # fmt: skip
        wire.read(1, PRESENT_POSITION_X, 4)


INDIRECT_ADDRESS_29_XM = 578  # XM430 control table: Indirect Address 29 .. 56, 2 bytes each


def test_a_protocol_2_read_above_address_255_reads_the_address_asked() -> None:
    """An XM430's control table runs to 661 (e-Manual): a READ's address is two bytes, low
    then high.  Indirect Addresses 29 .. 32 (578 .. 585) are set to four values, then read
    back with one READ of their 8 bytes at 578: the values come back, each little-endian in
    its own place — the bytes at 578, not at an address two bytes off."""
    # seed 26: wire.py:750 'address & 0xFF' -> 'address % 0xFF'
    sim = SimulatedBus([ServoSpec(1, "xm430_w350")])
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    values = (100, 301, 502, 661)  # within the items' range, 64 .. 661 (e-Manual)
    for k, value in enumerate(values):
        assert wire.write(1, INDIRECT_ADDRESS_29_XM + 2 * k, value.to_bytes(2, "little")) == 0
    servo = sim.servo(1)
    assert [servo.table.get(f"Indirect Address {29 + k}") for k in range(4)] == list(values)
    data = wire.read(1, INDIRECT_ADDRESS_29_XM, 8).data
    assert data == b"".join(v.to_bytes(2, "little") for v in values)


def _xm430_wire(ids: list[int]) -> tuple[Dxl2Wire, SimulatedBus]:
    sim = SimulatedBus([ServoSpec(i, "xm430_w350", position=0.1 * i) for i in ids])
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    return Dxl2Wire(port, "sim"), sim


@pytest.mark.parametrize("length", [255, 256, 300])
def test_a_protocol_2_read_of_more_than_254_bytes_gives_them_all(length: int) -> None:
    """A READ's Data Length is two bytes, low then high (e-Manual): a READ of 255 (low byte
    0xFF), 256 (0x00 0x01) or 300 bytes from address 0 of an XM430 (its table runs to 661)
    is answered with that many bytes — its status packet's Length, Data Length + 4, needs
    its high byte too — each the byte the servo holds."""
    # seed 26: wire.py:750 'length & 0xFF' -> 'length % 0xFF'
    wire, sim = _xm430_wire([1])
    data = wire.read(1, 0, length).data
    assert len(data) == length
    assert data == sim.servo(1).read(0, length)
    assert data[:2] == (1020).to_bytes(2, "little")  # e-Manual: XM430-W350's model number


@pytest.mark.parametrize("fast", [False, True])
@pytest.mark.parametrize("length", [252, 256])
def test_a_sync_read_of_a_block_whose_status_length_passes_255_is_taken(
    length: int, fast: bool
) -> None:
    """A Sync Read of 252 bytes (each status packet's Length = 252 + 4 = 256 = 0x0100: the
    first block length whose Length has a high byte) or 256 from two XM430s — or a Fast Sync
    Read (its one packet's Length: 1 + 2·(length + 4), past 255 too): both answers are taken,
    each the servo's own bytes (their model number first, then their own ID at 7)."""
    # seed 26: wire.py:727 'packet[6] << 8' -> 'packet[6] >> 8'; :835 the same in _fast_chunks
    ids = [1, 2]
    wire, sim = _xm430_wire(ids)
    res = wire.sync_read(0, length, ids, fast=fast)
    assert (res.missing, res.stray, res.corrupt) == ([], 0, 0)
    assert {i: res.data(i) for i in ids} == {i: sim.servo(i).read(0, length) for i in ids}
    assert [res.data(i)[7] for i in ids] == ids  # e-Manual: ID at address 7


class _ReadFailsOnce:
    """The simulator's line, whose read raises ``serial.SerialException`` (an ``OSError``) as
    pyserial's does when the USB adapter is unplugged under it — once, when ``after`` bytes
    have been read since :meth:`arm`."""

    def __init__(self, line: Any) -> None:
        self._line = line
        self._left: int | None = None

    def arm(self, after: int) -> None:
        self._left = after

    def read(self, size: int = 1) -> bytes:
        if self._left is not None and self._left <= 0:
            self._left = None
            raise serial.SerialException(
                "device reports readiness to read but returned no data "
                "(device disconnected or multiple access on port?)"
            )
        data: bytes = self._line.read(size)
        if self._left is not None:
            self._left -= len(data)
        return data

    def __getattr__(self, name: str) -> Any:
        return getattr(self._line, name)


@pytest.mark.parametrize("fast", [True, False])
def test_a_serial_error_inside_a_group_reads_reply_is_a_lost_port(fast: bool) -> None:
    """The adapter goes away while the reply to a (Fast) Sync Read arrives: pyserial's
    ``SerialException`` (an ``OSError``) comes out as ``PortLost`` naming the read and the
    serial error — what the bus acts on (reopen the port), not an exception of pyserial's —
    the port is not left busy, and the wire is suspect (a reply may still be on its way)."""
    # seed 26: wire.py:802 'except OSError' -> 'except CosmicRayTestingException' (fast)
    ids = [1, 2, 3]
    sim = SimulatedBus([ServoSpec(i, "xl330_m288", position=0.1 * i) for i in ids])
    line = _ReadFailsOnce(sim.port)
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=line,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl2Wire(port, "sim")
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=fast).missing == []
    assert wire.settle_wait() == 0.0
    line.arm(after=10)  # inside the (first) status packet
    what = "fast sync read" if fast else "sync read"
    with pytest.raises(PortLost, match=rf"^bus sim: serial error during {what}: device "
                       r"reports readiness to read but returned no data") as err:  # fmt: skip
        wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=fast)
    assert isinstance(err.value.__cause__, serial.SerialException)
    assert port.is_using is False
    assert wire.settle_wait() >= LATE_REPLY_SETTLE - 1e-9


def test_a_feetech_sync_read_too_long_for_the_sdk_is_refused_before_sending() -> None:
    """scservo_sdk sends at most ``TXPACKET_MAX_LEN`` = 250 bytes a packet; a Sync Read
    instruction is 8 bytes and one per servo (FF FF FE LEN 0x82 ADDR DATA_LEN IDs... CHK): of
    242 servos it is sent (none answers: all missing), of 243 the SDK cannot build it — the
    wire refuses the read (``UnsupportedOperation``, with the SDK's COMM_TX_ERROR -4) and
    nothing reaches the line."""
    # _Request: 'result != SUCCESS' (the SDK's refusal)
    wire, sim = _feetech_wire()
    sdk = importlib.import_module("scservo_sdk.protocol_packet_handler")
    assert sdk.TXPACKET_MAX_LEN == 250
    sent = sim.packets
    res = wire.sync_read(PRESENT_POSITION, 2, list(range(2, 244)))  # 242 servos, none there
    assert (len(res.missing), sim.packets) == (242, sent + 1)
    with pytest.raises(UnsupportedOperation, match=r"^bus sim: sync read of 2 B from 243 servos: "
                       r"the SDK cannot build it \(result -4\)$"):  # fmt: skip
        wire.sync_read(PRESENT_POSITION, 2, list(range(2, 245)))
    assert sim.packets == sent + 1
    assert scservo_sdk.COMM_TX_ERROR == -4


UNPLUGGED = "write failed: [Errno 5] Input/output error"  # pyserial's, on a vanished device


class _UnpluggedLine:
    """The simulator's line, which — once :attr:`unplugged` — fails as pyserial's does when the
    USB adapter goes away: ``write`` raises ``SerialException`` (an ``OSError``); with
    :attr:`input_fails`, so does ``reset_input_buffer`` (termios' ``tcflush``: EIO)."""

    def __init__(self, line: Any) -> None:
        self._line = line
        self.unplugged = False
        self.input_fails = False

    def write(self, data: bytes) -> int | None:
        if self.unplugged:
            raise serial.SerialException(UNPLUGGED)
        n: int | None = self._line.write(data)
        return n

    def reset_input_buffer(self) -> None:
        if self.unplugged and self.input_fails:
            raise OSError(5, "Input/output error")
        self._line.reset_input_buffer()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._line, name)


def _xl330_on(ids: list[int], wrap: Callable[[Any], Any]) -> tuple[Dxl2Wire, SimulatedBus, Any]:
    """XL330s on the simulator's line seen through ``wrap`` (a line that fails on demand)."""
    sim = SimulatedBus([ServoSpec(i, "xl330_m288", position=0.1 * i) for i in ids])
    line = wrap(sim.port)
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=line,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    return Dxl2Wire(port, "sim"), sim, line


# Each transaction of a wire, and the name its errors give it.
_TRANSACTIONS: dict[str, tuple[str, Callable[[Wire], object]]] = {
    "read": ("read 4 B @ 132", lambda w: w.read(1, PRESENT_POSITION_X, 4)),
    "write": ("write 1 B @ 65", lambda w: w.write(1, LED_X, bytes([1]))),
    "write_no_reply": ("write", lambda w: w.write_no_reply(1, LED_X, bytes([1]))),
    "sync_write": ("sync write", lambda w: w.sync_write(LED_X, 1, {1: b"\x01", 2: b"\x00"})),
    "sync_read": ("sync read", lambda w: w.sync_read(PRESENT_POSITION_X, 4, [1, 2])),
    "fast_sync_read": ("sync read",
                       lambda w: w.sync_read(PRESENT_POSITION_X, 4, [1, 2], fast=True)),
    "ping": ("ping", lambda w: w.ping(1)),
    "reboot": ("reboot", lambda w: w.reboot(1)),
}  # fmt: skip


@pytest.mark.parametrize("op", list(_TRANSACTIONS))
def test_a_transaction_on_an_unplugged_adapter_is_a_lost_port(op: str) -> None:
    """The USB adapter is unplugged: the transaction's write raises pyserial's
    ``SerialException`` (an ``OSError``).  Every transaction of the wire says so as
    ``PortLost`` naming the transaction and the serial error (the bus reopens the port on it;
    it retries a corrupt reply instead), caused by the serial error, the port not left busy
    and the wire suspect (a reply may be on its way) — nothing reached the servos."""
    # wire.py: 'except OSError' of _exchange (425), write_no_reply (491), sync_write_param
    # (518), _sdk_reboot (579), the Sync Read's send (782)
    what, transaction = _TRANSACTIONS[op]
    wire, sim, line = _xl330_on([1, 2], _UnpluggedLine)
    assert wire.ping(1).model_number == 1200  # e-Manual: XL330-M288
    sim.step(0.01)  # any late reply settled
    assert wire.settle_wait() == 0.0
    line.unplugged = True
    sent = sim.packets
    with pytest.raises(PortLost, match=rf"^bus sim: serial error during {what}: "
                       rf"{re.escape(UNPLUGGED)}$") as err:  # fmt: skip
        transaction(wire)
    assert isinstance(err.value.__cause__, serial.SerialException)
    assert wire.port.is_using is False
    assert wire.settle_wait() >= LATE_REPLY_SETTLE - 1e-9
    assert sim.packets == sent


@pytest.mark.parametrize("op", list(_TRANSACTIONS))
def test_a_transaction_whose_rx_flush_fails_is_a_lost_port(op: str) -> None:
    """The adapter vanishes and the RX flush before the transaction (termios ``tcflush``)
    fails with EIO: every transaction says ``PortLost`` ("serial error: ...", caused by the
    ``OSError``), before sending anything."""
    # wire.py:342 'except OSError' (_begin)
    _, transaction = _TRANSACTIONS[op]
    wire, sim, line = _xl330_on([1, 2], _UnpluggedLine)
    assert wire.read(1, PRESENT_POSITION_X, 4).data
    line.unplugged = line.input_fails = True
    sent = sim.packets
    with pytest.raises(PortLost, match=r"^bus sim: serial error: \[Errno 5\] Input/output "
                       r"error$") as err:  # fmt: skip
        transaction(wire)
    assert isinstance(err.value.__cause__, OSError)
    assert sim.packets == sent


@pytest.mark.parametrize("op", list(_TRANSACTIONS))
def test_a_transaction_the_adapter_takes_no_byte_of_is_a_lost_port(op: str) -> None:
    """The adapter takes none of the transaction's bytes (a USB write timing out: pyserial
    returns 0 written): the SDK's or the wire's send reports dynamixel_sdk's COMM_TX_FAIL
    (-1001), and every transaction says it could not transmit (``PortLost``), the port not
    left busy, nothing on the line."""
    # wire.py: 'result != SUCCESS' of write_no_reply (498), sync_write_param (522),
    # _send_request (556), sync_read (785), _sdk_reboot (582)
    what, transaction = _TRANSACTIONS[op]
    if op == "write_no_reply":
        what = "write 1 B @ 65"
    wire, sim, line = _xl330_on([1, 2], _StalledLine)
    assert wire.ping(1).model_number == 1200
    line.stalled = True
    sent = sim.packets
    with pytest.raises(PortLost, match=rf"^bus sim: could not transmit {what} \(result -1001\)$"):
        transaction(wire)
    assert dynamixel_sdk.COMM_TX_FAIL == -1001
    assert wire.port.is_using is False
    assert sim.packets == sent


def test_a_late_answer_of_a_later_servo_is_dropped_when_an_earlier_one_answers_after_it() -> None:
    """Servo 1 of a Sync Read of three XL330s is silent.  A copy of servo 3's answer to an
    earlier read (a late reply) is complete after three answers could have crossed the wire,
    before servo 2 answers (its Return Delay Time, 500 µs): taken for now — then servo 2
    answers, and servos answer in the order asked, so servo 3's packet came out of turn: it
    is dropped (stray) and servo 3's own answer, behind servo 2's, is taken — its position
    now, not the copy's."""
    # wire.py:697-705 'if p < latest:' .. the drop of the later servos' answers
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    before = wire.read(3, PRESENT_POSITION_X, 4).data
    sim.servo(3).firmware.position += 0.5  # [rad] it moved since
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    copy = status_packet(3, 0, before)  # 15 bytes
    _inject_late_copy(sim, copy, ids, start=50, turns=3, before=2)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert (res.missing, res.answered(), res.stray, res.corrupt) == ([1], [2, 3], 1, 0)
    now = {i: sim.servo(i).read(PRESENT_POSITION_X, 4) for i in (2, 3)}
    assert now[3] != before
    assert {i: res.data(i) for i in (2, 3)} == now


@pytest.mark.parametrize("after", [0, 10])
def test_a_read_that_breaks_inside_a_fast_sync_read_is_counted_corrupt(after: int) -> None:
    """The line's read raises as pyserial's does when its descriptor is closed under it
    (``TypeError``), once, in a Fast Sync Read of three XL330s: before the reply's first byte
    (0) the reply is still read whole — every servo taken — and the read says it saw trouble
    (a corrupt packet, not a clean silence); 10 bytes into the reply (after its header, ID,
    Length and instruction) the reply is lost — every servo missing, corrupt.  Either way a
    read, not a ``TypeError``, and the next read is whole."""
    # wire.py:798 'except (IndexError, ValueError, TypeError)' (_fast_rx)
    ids = [1, 2, 3]
    wire, sim, line = _xl330_on(ids, _ReadBreaksOnce)
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True).missing == []
    line.arm(after=after)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    assert (res.corrupt >= 1, res.silent) == (True, False)
    if after == 0:
        assert (res.missing, res.answered(), res.corrupt) == ([], ids, 1)
        assert {i: res.data(i) for i in ids} == {
            i: sim.servo(i).read(PRESENT_POSITION_X, 4) for i in ids
        }
    else:
        assert (res.missing, res.answered()) == (ids, [])
    again = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    assert (again.missing, again.corrupt, again.silent) == ([], 0, True)


@pytest.mark.parametrize("wrong", [3, 5])
def test_a_sync_write_of_a_chunk_of_another_length_is_refused_before_sending(wrong: int) -> None:
    """A Sync Write's data block has one length for every servo (e-Manual: Data Length, then
    each ID and that many bytes): a servo's chunk of 3 or 5 bytes in a Sync Write of 4 is
    refused (``ValueError`` naming the servo and both lengths) and nothing is sent; the
    servos' Goal Position keeps its value."""
    # wire.py:505 'len(chunk) != length'
    wire, sim = _xl330_wire([1, 2])
    goal = 116  # XL330 control table: Goal Position, 4 bytes
    held = {i: sim.servo(i).read(goal, 4) for i in (1, 2)}
    sent = sim.packets
    with pytest.raises(ValueError, match=rf"^sync write: servo 2 data is {wrong} B, not 4$"):
        wire.sync_write(goal, 4, {1: bytes(4), 2: bytes(wrong)})
    assert sim.packets == sent
    assert {i: sim.servo(i).read(goal, 4) for i in (1, 2)} == held
    wire.sync_write(goal, 4, {1: (2048).to_bytes(4, "little"), 2: (1024).to_bytes(4, "little")})
    sim.step(0.001)
    assert [sim.servo(i).table.get("Goal Position") for i in (1, 2)] == [2048, 1024]


def test_a_result_made_for_no_servo_takes_the_servos_that_answer() -> None:
    """A result made for no IDs (a tool's, reused for any group): a Sync Read of three XL330s
    into it, servo 3 silent, takes servos 1 and 2 and has servo 3 missing — an ID that never
    answered has no answer, nor has an ID never asked (7); the next read, servo 2 silent,
    has servo 2 missing and not answered — its slot, made at its first answer, emptied like
    the others — and servo 3 taken."""
    # wire.py:191 'if k < 0:' (take: a slot for a new ID), :215 'k >= 0' (has: an ID without one)
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    res = GroupReadResult()
    assert not res.has(3)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=3, at_packet=sim.packets, packets=1))
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids, out=res) is res
    assert (res.missing, res.answered(), res.count) == ([3], [1, 2], 2)
    assert (res.has(3), res.has(7)) == (False, False)
    assert {i: res.data(i) for i in (1, 2)} == {
        i: sim.servo(i).read(PRESENT_POSITION_X, 4) for i in (1, 2)
    }
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=2, at_packet=sim.packets, packets=1))
    wire.sync_read(PRESENT_POSITION_X, 4, ids, out=res)
    assert (res.missing, res.answered(), res.count, res.has(2)) == ([2], [1, 3], 2, False)
    assert res.has(7) is False
    assert res.data(3) == sim.servo(3).read(PRESENT_POSITION_X, 4)


@pytest.mark.parametrize("failure", ["unplugged", "no byte taken"])
def test_a_feetech_sync_read_that_cannot_be_sent_is_a_lost_port(failure: str) -> None:
    """A Feetech Sync Read (instruction 0x82) of two STS3215 whose request cannot go out —
    the adapter unplugged (pyserial's ``SerialException``) or taking no byte (0 written) —
    says ``PortLost``, the port not left busy, nothing on the line."""
    # wire.py:1071 'except OSError' and :1074 'result != SUCCESS' (FeetechWire._sync_read)
    sim = SimulatedBus([ServoSpec(i, "sts3215") for i in (1, 2)])
    line: _UnpluggedLine | _StalledLine
    line = _UnpluggedLine(sim.port) if failure == "unplugged" else _StalledLine(sim.port)
    port = FeetechPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=line,
                       clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = FeetechWire(port, "sim")
    assert wire.sync_read(PRESENT_POSITION, 2, [1, 2]).missing == []
    if isinstance(line, _UnpluggedLine):
        line.unplugged = True
        error = rf"serial error during sync read: {re.escape(UNPLUGGED)}"
    else:
        line.stalled = True
        error = r"could not transmit sync read \(result -1001\)"
    sent = sim.packets
    with pytest.raises(PortLost, match=rf"^bus sim: {error}$"):
        wire.sync_read(PRESENT_POSITION, 2, [1, 2])
    assert port.is_using is False
    assert sim.packets == sent


def test_a_read_that_breaks_inside_a_one_off_reply_is_a_malformed_reply() -> None:
    """The line's read raises as pyserial's does when its descriptor is closed under it
    (``TypeError``) while a READ's status packet arrives: the READ fails as a malformed
    status packet (``CorruptPacket`` naming the READ and the error: the bus retries it), not
    with a ``TypeError``; the port is not left busy and the wire is suspect (the rest of the
    reply is on its way), so the next READ first lets it pass and takes its own answer."""
    # wire.py:425 'except (IndexError, ValueError, TypeError, OSError)' (_exchange)
    wire, sim, line = _xl330_on([1], _ReadBreaksOnce)
    assert wire.read(1, PRESENT_POSITION_X, 4).data
    line.arm(after=5)
    malformed = r"^bus sim, servo ID 1: malformed status packet during read 4 B @ 132 "
    with pytest.raises(CorruptPacket, match=malformed + r"\(TypeError: argument must be an int"
                       ) as err:  # fmt: skip
        wire.read(1, PRESENT_POSITION_X, 4)
    assert isinstance(err.value.__cause__, TypeError)
    assert wire.port.is_using is False
    assert wire.settle_wait() >= LATE_REPLY_SETTLE - 1e-9
    assert wire.read(1, PRESENT_POSITION_X, 4).data == sim.servo(1).read(PRESENT_POSITION_X, 4)


RETURN_DELAY = 500e-6  # [s] e-Manual: Dynamixel X factory Return Delay Time, 250 × 2 µs


def _xl330_budgeted(ids: list[int], timeout: float) -> tuple[Dxl2Wire, SimulatedBus]:
    """XL330s on a bus whose budget counts their Return Delay Time (as configured)."""
    sim = SimulatedBus([ServoSpec(i, "xl330_m288", position=0.1 * i) for i in ids],
                       faults=FaultInjector())  # fmt: skip
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, RETURN_DELAY, timeout),
                         serial=sim.port, clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    return Dxl2Wire(port, "sim"), sim


@pytest.mark.parametrize("timeout", [0.002, 0.020])
def test_a_failed_reads_late_reply_is_awaited_for_its_reply_window_at_least_5_ms(
    timeout: float,
) -> None:
    """A READ of 4 bytes from a silent XL330 times out after its reply window — request (14
    bytes) and reply (11 + 4) on the wire at 10 µs a byte, one Return Delay Time (500 µs), the
    bus's ``timeout`` — and the next read or write first waits that long again for its late
    reply (``settle_wait``), at least ``LATE_REPLY_SETTLE`` (5 ms): 5 ms after a 2.79 ms
    window, 20.79 ms after a 20.79 ms one; counted down as time passes; 0 once over."""
    # wire.py:324 'max(p.last_timeout / 1000.0, LATE_REPLY_SETTLE)', :325 'p.now() + window'
    wire, sim = _xl330_budgeted([1], timeout)
    assert wire.settle_wait() == 0.0
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    with pytest.raises(BusTimeout) as err:
        wire.read(1, PRESENT_POSITION_X, 4)
    window = (14 + 11 + 4) * BYTE_TIME + RETURN_DELAY + timeout  # [s]
    assert err.value.timeout == pytest.approx(window, abs=1e-9)
    wait = max(window, LATE_REPLY_SETTLE)
    assert wire.settle_wait() == pytest.approx(wait, abs=1e-9)
    sim.step(0.001)
    assert wire.settle_wait() == pytest.approx(wait - 0.001, abs=1e-9)
    sim.step(wait)
    assert wire.settle_wait() == 0.0


def test_a_later_suspect_transaction_never_shortens_the_wait_for_an_earlier_reply() -> None:
    """A READ of 100 bytes from a silent XL330 times out: the next read or write first waits
    its reply window (request 14 and reply 111 bytes, one Return Delay Time, the 20 ms
    ``timeout``: 21.75 ms) for its late reply.  A ping goes out at once (it does not wait)
    and is answered; then a write without reply, which leaves the line suspect for the ping's
    shorter window (about 20.7 ms) from now — the READ's late reply may still come after
    that: the wait stays the READ's, counted from its failure."""
    # wire.py:339 'max(self._suspect_until, p.now() + window)' -> 'p.now() + window'
    wire, sim = _xl330_budgeted([1], 0.020)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    with pytest.raises(BusTimeout):
        wire.read(1, 0, 100)
    failed = sim.clock.now()
    window = (14 + 111) * BYTE_TIME + RETURN_DELAY + 0.020  # [s]
    assert wire.settle_wait() == pytest.approx(window, abs=1e-9)
    assert wire.ping(1).model_number == 1200  # e-Manual: XL330-M288
    assert wire.port.last_timeout / 1e3 < window  # the ping's: a shorter request and reply
    wire.write_no_reply(1, LED_X, bytes([1]))
    assert sim.clock.now() + wire.port.last_timeout / 1e3 < failed + window
    assert wire.settle_wait() == pytest.approx(failed + window - sim.clock.now(), abs=1e-9)


@pytest.mark.parametrize("fast", [False, True])
def test_a_group_read_of_silent_servos_waits_one_return_delay_per_status_packet(
    fast: bool,
) -> None:
    """A Sync Read of three silent XL330s waits its reply window: the request (14 + 3 bytes)
    and three status packets' bytes (11 + 4 each: what dynamixel_sdk's ``syncReadTx`` sets for
    either kind, a little more than a Fast Sync Read's one packet, 8 + 3·(4 + 4)) on the wire,
    one Return Delay Time (500 µs) per status packet — three for a Sync Read, one for a Fast
    Sync Read (one packet, e-Manual) — and the bus's ``timeout`` (2 ms), then reports all three
    missing."""
    # wire.py:552 'replies=1 if req.fast else len(ids)'
    ids = [1, 2, 3]
    wire, sim = _xl330_budgeted(ids, 0.002)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=None, at_packet=sim.packets, packets=1))
    t0 = sim.clock.now()
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=fast)
    took = sim.clock.now() - t0
    assert (res.missing, res.silent) == (ids, True)
    packets = 1 if fast else len(ids)
    window = (14 + 3 + 3 * (11 + 4)) * BYTE_TIME + packets * RETURN_DELAY + 0.002
    assert wire.port.last_timeout / 1e3 == pytest.approx(window, abs=1e-9)
    assert window <= took < window + 60e-6  # (the simulator polls every 50 µs)


def test_a_reply_cut_off_by_its_window_is_an_incomplete_timeout_naming_the_window() -> None:
    """An XL330's answer to a READ of 4 bytes loses its last 3 bytes on the line: when its
    reply window closes (request 14 and reply 15 bytes at 10 µs, one Return Delay Time, the
    20 ms ``timeout`` of a slow adapter: 20.79 ms) part of a packet has arrived — a
    ``BusTimeout`` marked incomplete (a late or cut-off reply, not a silent servo) that names
    the window in ms."""
    # wire.py:362 'p.packet_timeout == 0', :365 'timeout_s * 1e3'
    wire, sim = _xl330_budgeted([1], 0.020)
    sim.faults.add(Fault(FaultKind.TRUNCATE, servo_id=1, at_packet=sim.packets, packets=1,
                         count=3))  # fmt: skip
    with pytest.raises(BusTimeout, match=r"^bus sim, servo ID 1: the status packet for read 4 B "
                       r"@ 132 was incomplete when its 20\.79 ms window closed \(a late or cut-off "
                       r"reply\); if it answers late ") as err:  # fmt: skip
        wire.read(1, PRESENT_POSITION_X, 4)
    assert err.value.incomplete is True
    assert err.value.timeout == pytest.approx((14 + 15) * BYTE_TIME + RETURN_DELAY + 0.020)
    assert wire.read(1, PRESENT_POSITION_X, 4).data == sim.servo(1).read(PRESENT_POSITION_X, 4)


def test_a_sync_read_of_a_block_after_another_at_its_address_sends_its_own_request() -> None:
    """Sync Reads kept by block address: one of Present Position (4 bytes at 132), then one of
    its first 2 bytes, then Fast Sync Reads of each, then a plain one again — each read is
    answered with its own block (the servos' bytes of that length), never with the kept
    request of another length or of the other kind."""
    # wire.py:543 'self._fast_requests if fast else self._requests', :545 the kept request's test
    ids = [1, 2]
    wire, sim = _xl330_wire(ids)
    for length, fast in ((4, False), (2, False), (2, True), (4, True), (4, False), (2, True)):
        res = wire.sync_read(PRESENT_POSITION_X, length, ids, fast=fast)
        assert (res.missing, res.stray, res.corrupt) == ([], 0, 0), (length, fast)
        assert {i: res.data(i) for i in ids} == {
            i: sim.servo(i).read(PRESENT_POSITION_X, length) for i in ids
        }


@pytest.mark.parametrize("fast", [False, True])
def test_a_servo_with_id_0_answers_a_group_read(fast: bool) -> None:
    """ID 0 is a servo's ID like any other (e-Manual: 0 .. 252): in a (Fast) Sync Read of
    XL330s 0 and 1 both answers are taken."""
    # wire.py:665 '0 <= sid < 256'
    wire, sim = _xl330_wire([0, 1])
    res = wire.sync_read(PRESENT_POSITION_X, 4, [0, 1], fast=fast)
    assert (res.missing, res.answered()) == ([], [0, 1])
    assert {i: res.data(i) for i in (0, 1)} == {
        i: sim.servo(i).read(PRESENT_POSITION_X, 4) for i in (0, 1)
    }


# A READ of Present Position per family: (model, address, length, request bytes, reply bytes).
_ONE_OFF = {"dxl2": ("xl330_m288", 132, 4, 14, 11 + 4), "dxl1": ("ax12a", 36, 2, 8, 6 + 2),
            "feetech": ("sts3215", 56, 2, 8, 6 + 2)}  # fmt: skip


def _status(family: str, servo_id: int, data: bytes) -> bytes:
    """A status packet as the family frames it (e-Manual / Feetech: the same 1.0 framing)."""
    if family == "dxl2":
        return status_packet(servo_id, 0, data)
    return status_packet1(servo_id, 0, data)


@pytest.mark.parametrize("family", ["dxl2", "dxl1", "feetech"])
@pytest.mark.parametrize("early", [0.0, 0.5])
def test_a_reads_answer_is_taken_from_the_moment_the_wire_could_carry_it(
    family: str, early: float
) -> None:
    """The servo is silent; a status packet of its ID and the READ's length is complete
    exactly when the request and a reply could have crossed the wire (request + reply bytes
    at 10 µs: 29 byte-times for a 2.0 READ of 4 bytes, 16 for a 1.0 / Feetech READ of 2) —
    taken as the answer; half a byte earlier it was on its way before the request: a late
    reply, refused."""
    # wire.py:449 'n_params + self._overhead', :307 '_overhead = 6', :715 '_overhead = 11'
    _, address, length, request, reply = _ONE_OFF[family]
    wire, sim = _family_wire(family, [1])
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    data = bytes([0x21, 0x03, 0, 0][:length])
    packet = _status(family, 1, data)
    assert len(packet) == reply
    sent = sim.clock.now()  # the request leaves now (nothing runs in between)
    sim.inject(packet, sent + (request + reply - early - len(packet)) * BYTE_TIME)
    landed = sim.next_arrival(len(packet))
    assert landed == pytest.approx(sent + (request + reply - early) * BYTE_TIME, abs=1e-9)
    if early:
        with pytest.raises(CorruptPacket, match=r"a status packet arrived before the request "
                           r"could be answered"):  # fmt: skip
            wire.read(1, address, length, drain=False)
        return
    assert wire.read(1, address, length, drain=False).data == data


@pytest.mark.parametrize("family", ["dxl2", "feetech"])
@pytest.mark.parametrize("turn", [0, 1])
@pytest.mark.parametrize("early", [0.0, 0.5])
def test_a_sync_read_answer_is_taken_from_the_moment_the_wire_could_carry_it(
    family: str, turn: int, early: float
) -> None:
    """A Sync Read of Present Position from two silent servos; a status packet of the servo
    in ``turn`` (0: the first asked, 1: the second) is complete exactly when the request and
    ``turn + 1`` answers could have crossed the wire (the servos answer one after another,
    e-Manual) — taken as its answer; half a byte earlier it was on its way before: stray."""
    # wire.py:637 'per_packet = length + self._overhead', :693-694 the earliest moment of turn p
    _, address, length, _, reply = _ONE_OFF[family]
    ids = [1, 2]
    request = (14 if family == "dxl2" else 8) + len(ids)  # e-Manual / Feetech Sync Read
    wire, sim = _family_wire(family, ids)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=None, at_packet=sim.packets, packets=1))
    data = bytes([0x21, 0x03, 0, 0][:length])
    packet = _status(family, ids[turn], data)
    sent = sim.clock.now()
    complete = request + (turn + 1) * reply - early  # [byte-times]
    sim.inject(packet, sent + (complete - len(packet)) * BYTE_TIME)
    res = wire.sync_read(address, length, ids)
    if early:
        assert (res.missing, res.answered(), res.stray) == (ids, [], 1)
        return
    assert (res.answered(), res.stray) == ([ids[turn]], 0)
    assert res.data(ids[turn]) == data


@pytest.mark.parametrize("early", [0.0, 0.5])
def test_a_fast_sync_read_reply_is_taken_from_the_moment_the_wire_could_carry_it(
    early: float,
) -> None:
    """A Fast Sync Read of two silent XL330s; the one status packet the two would send
    (e-Manual: header, ID 0xFE, Length, 0x55, then ERR ID data CRC per servo: 8 + 2·(4 + 4)
    bytes, as the simulator's servos build it) is complete exactly when the request (14 + 2
    bytes) and it could have crossed the wire — taken, each servo's bytes; half a byte
    earlier it was on its way before the request: stray, both servos missing."""
    # wire.py:817 'whole = 8 + n * (length + 4)', :818 the earliest moment of the reply
    ids = [1, 2]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    servos = {i: sim.servo(i) for i in ids}
    parts = dxl2_protocol._fast_read([(i, PRESENT_POSITION_X, 4) for i in ids], servos)
    packet = b"".join(part.data for part in parts)
    assert len(packet) == 8 + len(ids) * (4 + 4)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=None, at_packet=sim.packets, packets=1))
    sent = sim.clock.now()
    request = 14 + len(ids)
    sim.inject(packet, sent + (request - early) * BYTE_TIME)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    if early:
        assert (res.missing, res.answered(), res.stray) == (ids, [], 1)
        return
    assert (res.missing, res.stray) == ([], 0)
    assert {i: res.data(i) for i in ids} == {i: servos[i].read(PRESENT_POSITION_X, 4) for i in ids}


# Each family's ping: (simulated model, Model Number's address, firmware item, model number).
# And the bytes it puts on the line and gets back (e-Manual packets: a 2.0 PING of 10 bytes
# answered with 14 — model number and firmware; a 1.0 / Feetech PING of 6 answered with 6, then
# a READ of 8 answered with 6 + 3 bytes (AX: Model Number, Firmware Version) or 6 + 5 (FW
# major, minor, one byte, Model Number)).
_PINGED = {"dxl2": ("xl330_m288", 0, "Firmware Version", 1200, (10, 14)),
           "dxl1": ("ax12a", 0, "Firmware Version", 12, (6 + 8, 6 + 9)),
           "sts": ("sts3215", 3, "Firmware_Major_Version", 777, (6 + 8, 6 + 11)),
           "scs": ("scs0009", 3, "Firmware_Major_Version", None, (6 + 8, 6 + 11))}  # fmt: skip


@pytest.mark.parametrize("family", list(_PINGED))
def test_a_ping_names_the_model_number_the_firmware_and_the_raw_model_bytes(family: str) -> None:
    """A ping's reply names the servo's model number (little-endian, as the protocol reads
    it: e-Manual XL330-M288 1200, AX-12A 12; STS3215 777), its firmware version (Dynamixel:
    the Firmware Version byte, set here to 41; Feetech: major·100 + minor, 4.02 → 402) and —
    on the 1.0 framing — the Model Number's two bytes as they came (an SCS stores it
    big-endian: the bus decodes them in the configured model's byte order); on the wire it
    costs the PING and, on the 1.0 framing, one READ of the identification bytes."""
    # wire.py:933 Dxl1Wire._identify, :993 FeetechWire._identify, :736 Dxl2Wire.ping
    model, at, firmware_item, number, (tx_bytes, rx_bytes) = _PINGED[family]
    sim = SimulatedBus([ServoSpec(1, model)])
    budget = TimeoutBudget(1_000_000, 0.0, 0.002)
    wire: Wire
    if family in ("sts", "scs"):
        ft_port = FeetechPort("sim", budget, serial=sim.port, clock=sim.clock.now)
        assert ft_port.openPort()
        wire = FeetechWire(ft_port, "sim")
    else:
        dxl_port = DynamixelPort("sim", budget, serial=sim.port, clock=sim.clock.now)
        assert dxl_port.openPort()
        wire = (Dxl2Wire if family == "dxl2" else Dxl1Wire)(dxl_port, "sim")
    servo = sim.servo(1)
    servo.table.set(firmware_item, 41 if family.startswith("dxl") else 4)
    if not family.startswith("dxl"):
        servo.table.set("Firmware_Minor_Version", 2)
    raw = servo.read(at, 2)
    assert raw is not None
    stats = dataclasses.replace(wire.port.stats)
    reply = wire.ping(1)
    assert (wire.port.stats.tx_bytes - stats.tx_bytes, wire.port.stats.rx_bytes - stats.rx_bytes) \
        == (tx_bytes, rx_bytes)  # fmt: skip
    assert (reply.servo_id, reply.error) == (1, 0)
    assert reply.model_number == int.from_bytes(raw, "little")
    if number is not None:
        assert reply.model_number == number
    assert reply.firmware == (41 if family.startswith("dxl") else 402)
    assert reply.model_bytes == (b"" if family == "dxl2" else raw)


@pytest.mark.parametrize("delay", [0.0019, 0.002])
def test_a_late_reply_of_more_bytes_in_a_reads_window_is_not_its_answer(delay: float) -> None:
    """A READ of Present Position (4 bytes) times out; its reply lands in the next READ's
    window — one of Present Input Voltage (2 bytes; the tick's, which does not drain first) —
    late enough that a reply could have crossed the wire, before the servo's own answer (its
    Return Delay Time, 500 µs).  It carries 4 parameter bytes, and a READ's status packet
    carries the requested Data Length (e-Manual): refused as the answer to another request —
    not cut to its first 2 bytes, which would be Present Position's low half; the next READ
    gives the servo's own Present Input Voltage."""
    # seed 26: wire.py:442 'len(params) != n_params' -> 'len(params) < n_params'
    wire, sim, after = _late_read_reply(PRESENT_POSITION_X, 4, delay)  # [byte-times]
    assert 14 + 11 + 2 < after < 14 + sim.servo(1).return_delay / BYTE_TIME
    refused = r"servo ID 1: read 2 B @ 144: the status packet carries 4 parameter bytes, not 2 "
    with pytest.raises(CorruptPacket, match=refused + r"\(the answer to another request\)"):
        wire.read(1, PRESENT_INPUT_VOLTAGE_X, 2, drain=False)
    own = sim.servo(1).read(PRESENT_INPUT_VOLTAGE_X, 2)
    assert wire.read(1, PRESENT_INPUT_VOLTAGE_X, 2).data == own


def test_a_protocol_2_write_of_more_than_250_bytes_reaches_the_servo_whole() -> None:
    """A WRITE's Length is two bytes (e-Manual: data + 5): a WRITE of 251 bytes at 64 of an
    XM430 — Length 256, low byte 0x00 — reaches the servo as one well-formed packet, which it
    answers: with Access Error (7: the block holds read-only items, Present Position among
    them), nothing of it taken (Torque Enable stays 0) — not a packet it cannot parse (no
    answer: a timeout)."""
    # wire.py:756 '(n + 5) & 0xFF, (n + 5) >> 8' (Dxl2Wire._write_packet)
    wire, sim = _xm430_wire([1])
    held = sim.servo(1).read(64, 251)
    assert held is not None
    assert sim.servo(1).table.get("Torque Enable") == 0
    data = bytes([1]) + held[1:]  # Torque Enable 1, the rest as it is
    assert wire.write(1, 64, data) == 7
    assert sim.servo(1).table.get("Torque Enable") == 0


@pytest.mark.parametrize("family", ["dxl1", "feetech"])
def test_a_one_byte_address_read_is_sent_for_addresses_0_to_255_and_lengths_from_0(
    family: str,
) -> None:
    """A 1.0 / Feetech READ carries a one-byte address and length (e-Manual): a negative
    address or length is refused before sending (``UnsupportedOperation`` naming both); a
    READ of 0 bytes (a presence check) is sent and answered with no data, one at address 255
    is sent (the servo's table ends before it: it answers with an error and no data, which
    is no READ's answer — refused as such, not as out of range)."""
    # wire.py:879 '0 <= address <= 0xFF and 0 <= n <= 0xFF - 3'
    wire, sim = _family_wire(family, [1])
    name = "dynamixel1" if family == "dxl1" else "feetech"
    sent = sim.packets
    for address, n in ((-1, 2), (0, -1)):
        with pytest.raises(UnsupportedOperation, match=rf"^bus sim, servo ID 1: {name} addresses "
                           rf"0\.\.255 and carries at most 244 B in one packet \(got {address}, "
                           rf"{n} B\)$"):  # fmt: skip
            wire.read(1, address, n)
    assert sim.packets == sent
    assert wire.read(1, 0, 0) == StatusReply(1, 0, b"")
    assert sim.packets == sent + 1
    with pytest.raises(CorruptPacket, match=r"read 1 B @ 255: the status packet carries 0 "):
        wire.read(1, 255, 1)
    assert sim.packets == sent + 2


# Goal Position and the speed after it (AX-12A: Moving Speed; STS3215: Goal_Time), 2 bytes each.
_GOAL = {"dxl1": (30, "Goal Position", "Moving Speed"),
         "feetech": (42, "Goal_Position", "Goal_Time")}  # fmt: skip


@pytest.mark.parametrize("n", [2, 4])
@pytest.mark.parametrize("family", ["dxl1", "feetech"])
def test_a_one_byte_family_write_puts_its_bytes_in_place(family: str, n: int) -> None:
    """A 1.0 / Feetech WRITE of ``n`` bytes at Goal Position (2: it alone; 4: it and the
    speed item after it) is one packet of n + 7 bytes (e-Manual: FF FF ID LEN=n+3 0x03 ADDR
    data CHK), answered with no error: the servo holds the bytes written, little-endian, from
    the address on."""
    # wire.py:895 'n + 3', :896 'tx[6 : 6 + n] = data' (_OneByteFamilyWire._write_packet)
    address, goal, after = _GOAL[family]
    wire, sim = _family_wire(family, [1])
    servo = sim.servo(1)
    before = servo.read(address, 4)
    assert before is not None
    data = bytes([0x34, 0x02, 0x10, 0x01][:n])
    tx = wire.port.stats.tx_bytes
    assert wire.write(1, address, data) == 0
    assert wire.port.stats.tx_bytes - tx == n + 7
    assert servo.read(address, 4) == data + before[n:]
    assert servo.table.get(goal) == int.from_bytes((data + before[n:])[:2], "little")
    if n == 4:
        assert servo.table.get(after) == 0x0110


def test_a_feetech_restart_the_adapter_takes_no_byte_of_is_a_lost_port() -> None:
    """A Feetech restart (instruction 0x08, not answered) whose bytes the adapter does not
    take (0 written): ``PortLost`` saying the restart could not be sent, the port not left
    busy, nothing on the line."""
    # wire.py:985 'self.port.writePort(tx) != len(tx)' (FeetechWire.reboot)
    sim = SimulatedBus([ServoSpec(1, "sts3215")])
    line = _StalledLine(sim.port)
    port = FeetechPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=line,
                       clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = FeetechWire(port, "sim")
    assert wire.ping(1).model_number == 777
    line.stalled = True
    sent = sim.packets
    with pytest.raises(PortLost, match=r"^bus sim: could not send restart$"):
        wire.reboot(1)
    assert port.is_using is False
    assert sim.packets == sent


@pytest.mark.parametrize("family", ["dxl2", "feetech"])
@pytest.mark.parametrize("second", ["relabelled", "garbled"])
@pytest.mark.parametrize("third", [2, 3])
def test_a_sync_read_answer_named_for_a_servo_whose_turn_has_passed_is_corrupt(
    family: str, second: str, third: int
) -> None:
    """A Sync Read of three servos, silent to it; the line carries three status packets, one
    a turn, each complete just after the request and that many answers could have crossed the
    wire.  The first is servo 1's: taken.  The second, in servo 2's turn, is named for servo 1
    again with other bytes (a corrupt ID byte that the checksum passed: Feetech's is 8 bits)
    or fails its checksum — corrupt either way.  The third packet of a read is the third
    servo's answer or a later one (servos answer in turn, once each, e-Manual): named for
    servo 3 it is taken; named for servo 2 it is servo 3's answer under a corrupt ID byte —
    corrupt too, servo 2 not taken from it.  Servo 1's bytes as it sent them."""
    # seed 26: wire.py:676 'received += 1' -> 'received += 0' (a relabelled answer not counted
    # as a turn), and '+= 2'; :659, the same for a packet the SDK rejects; :663 and :677
    # 'continue' -> 'break'; :635 'received = 0' -> '-1'; :678 'received += 1' -> '+= 0'
    _, address, length, _, reply = _ONE_OFF[family]
    ids = [1, 2, 3]
    wire, sim = _family_wire(family, ids)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=None, at_packet=sim.packets, packets=1))
    first = bytes([0x21, 0x03, 0, 0][:length])
    packets = [_status(family, 1, first)]
    if second == "relabelled":
        packets.append(_status(family, 1, bytes([0x22, 0x03, 0, 0][:length])))
    else:
        garbled = bytearray(_status(family, 2, first))
        garbled[-1] ^= 0xFF  # its CRC / checksum byte
        packets.append(bytes(garbled))
    last = bytes([0x23, 0x03, 0, 0][:length])
    packets.append(_status(family, third, last))
    request = (14 if family == "dxl2" else 8) + len(ids)  # e-Manual / Feetech Sync Read
    sent = sim.clock.now()  # the request leaves now (nothing runs in between)
    for turn, packet in enumerate(packets):  # complete 1 byte-time after turn + 1 answers
        sim.inject(packet, sent + (request + turn * reply + 1) * BYTE_TIME)
    res = wire.sync_read(address, length, ids)
    if third == 2:
        assert (res.missing, res.answered(), res.corrupt, res.stray) == ([2, 3], [1], 2, 0)
    else:
        assert (res.missing, res.answered(), res.corrupt, res.stray) == ([2], [1, 3], 1, 0)
        assert res.data(3) == last
    assert (res.data(1), res.silent) == (first, False)


def _sync_read_timed(
    wire: Wire, sim: SimulatedBus, ids: list[int]
) -> tuple[GroupReadResult, float]:
    """A Sync Read of Present Position (XL330) and how long it took [s] on the stepped clock."""
    t0 = sim.clock.now()
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    return res, sim.clock.now() - t0


def test_a_sync_read_every_servo_answers_ends_with_the_last_answer() -> None:
    """A Sync Read of three XL330s that all answer ends when the third answer is in — each
    servo waits its Return Delay Time (500 µs) after the packet before it, so the request (14
    + 3 bytes) and three answers (15 bytes each) take 17 + 3·(50 + 15) byte-times — not when
    its reply window (the request, three answers and the 2 ms ``timeout``) closes."""
    # wire.py:632 'n = len(ids)' -> 'len(ids) + 1', :633 'wanted = n' -> 'n + 1' (the read
    # waits for one more answer than it asked for, to the window's close)
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids)
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids).missing == []
    res, took = _sync_read_timed(wire, sim, ids)
    assert (res.missing, res.stray, res.corrupt) == ([], 0, 0)
    last = (17 + 3 * (50 + 15)) * BYTE_TIME  # [s]
    assert last - 1e-9 <= took < last + 60e-6  # (the simulator polls every 50 µs)
    assert took < wire.port.last_timeout / 1e3  # (2.62 ms)


def _positions_held(sim: SimulatedBus, ids: list[int]) -> dict[int, bytes]:
    """Each simulated XL330's Present Position bytes, as its answer would carry them."""
    held = {i: sim.servo(i).read(PRESENT_POSITION_X, 4) for i in ids}
    return {i: data for i, data in held.items() if data is not None}


def test_a_late_answer_of_a_later_servo_dropped_keeps_the_earlier_answers() -> None:
    """A Sync Read of four XL330s, servo 2 silent; on the line, in time order: servo 1's
    answer, a copy of servo 4's answer to an earlier read (a late reply, complete after four
    answers could have crossed the wire: taken for now), servo 3's answer, servo 4's own.
    Servos answer in the order asked, so servo 4's first packet came out of turn: dropped
    (stray) when servo 3's comes — servo 1's, which came in turn, kept — and servo 4's own
    answer taken.  Servo 2 never answers: the read waits for it to its window's close."""
    # wire.py:702 'where[other] > p and out.has(other)' -> 'or' (servo 1's answer dropped),
    # :704 'wanted += 1' -> '+= 0' (the read ends before servo 2's window closes)
    ids = [1, 2, 3, 4]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    held = _positions_held(sim, ids)
    stale = bytes([0x34, 0x12, 0, 0])
    assert stale != held[4]
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=None, at_packet=sim.packets, packets=1))
    sent = sim.clock.now()  # the request (14 + 4 bytes, e-Manual Sync Read) leaves now
    # (ID, bytes, start [byte-times]): turn p's answer can be complete from 18 + (p+1)·15.
    line = [(1, held[1], 19), (4, stale, 64), (3, held[3], 80), (4, held[4], 96)]
    for sid, data, start in line:
        sim.inject(status_packet(sid, 0, data), sent + start * BYTE_TIME)
    res, took = _sync_read_timed(wire, sim, ids)
    assert (res.missing, res.answered(), res.stray, res.corrupt) == ([2], [1, 3, 4], 1, 0)
    assert {i: res.data(i) for i in (1, 3, 4)} == {i: held[i] for i in (1, 3, 4)}
    assert took >= wire.port.last_timeout / 1e3 - 1e-9


def test_a_sync_read_packet_too_early_for_its_turn_is_passed_over_for_the_answers() -> None:
    """A Sync Read of three XL330s, servo 1 silent; ahead of the answers, a copy of servo 3's
    answer complete 40 byte-times after the request — before the request (17 bytes) and three
    answers (15 each) could have crossed the wire, so it was on its way before (a late
    reply): passed over (stray), and servos 2 and 3's own answers behind it are taken."""
    # wire.py:696 'continue' -> 'break' (the read ends at the early packet)
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    copy = status_packet(3, 0, bytes([0x34, 0x12, 0, 0]))
    sim.inject(copy, sim.clock.now() + 25 * BYTE_TIME)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert (res.missing, res.answered(), res.stray, res.corrupt) == ([1], [2, 3], 1, 0)
    assert {i: res.data(i) for i in (2, 3)} == {
        i: sim.servo(i).read(PRESENT_POSITION_X, 4) for i in (2, 3)
    }


# -- behaviours the code got wrong until these tests (fixed in drivers/wire.py) ---------------


def test_a_status_packet_too_short_for_its_error_byte_is_no_answer_to_a_write() -> None:
    """A Protocol 2.0 status packet is at least 11 bytes: header, ID, Length, 0x55, the error
    byte, CRC (e-Manual; Length = parameters + 4).  One of Length 3 — instruction and CRC, no
    error byte, a valid CRC — complete after a WRITE and its answer could have crossed the
    wire, before the servo's own answer: it is not the WRITE's answer — refused (or skipped
    for the servo's own, no error bits) — never its CRC byte (here 0xE2) read as the error byte
    (0x80: the hardware alert bit)."""
    wire, sim = _xl330_wire([1])
    assert wire.write(1, LED_X, bytes([1])) == 0
    short = bytes([0xFF, 0xFF, 0xFD, 0x00, 1, 3, 0, 0x55, 0xE2, 0xCF])  # CRC-16 of the 8 before
    sim.inject(short, sim.clock.now() + 30 * BYTE_TIME)  # the WRITE is 13 bytes
    try:
        error = wire.write(1, LED_X, bytes([0]))
    except CorruptPacket as exc:
        said = str(exc)
    else:
        assert error == 0
        return
    # refused, naming the Length it read (seed 29: wire.py:779)
    assert "(status Length 3 < 4 has no error byte)" in said, said


def test_a_feetech_restart_on_an_unplugged_adapter_is_a_lost_port() -> None:
    """The USB adapter is unplugged: a Feetech restart (instruction 0x08, not answered) says
    ``PortLost`` like every other transaction (errors.py: serial exceptions are translated at
    the bus boundary; nothing above the drivers sees pyserial's)."""
    sim = SimulatedBus([ServoSpec(1, "sts3215")])
    line = _UnpluggedLine(sim.port)
    port = FeetechPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=line,
                       clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = FeetechWire(port, "sim")
    assert wire.ping(1).model_number == 777
    line.unplugged = True
    with pytest.raises(PortLost, match=r"^bus sim: .*Input/output error"):
        wire.reboot(1)


@pytest.mark.parametrize("family", ["feetech", "dxl1"])
def test_a_write_too_long_for_the_sdks_packet_is_refused_as_unsupported(family: str) -> None:
    """A WRITE of 244 bytes is a 251-byte packet (7 + n), over scservo_sdk's and dynamixel_sdk
    Protocol 1.0's ``TXPACKET_MAX_LEN`` (250): like a WRITE past the Length byte, it is refused
    as ``UnsupportedOperation`` before sending — not a lost port (the bus would reopen it) nor
    a corrupt reply (the bus would retry it)."""
    wire, sim = _family_wire(family, [1])
    sent = sim.packets
    with pytest.raises(UnsupportedOperation, match=r"\(got 0, 244 B\)"):
        wire.write(1, 0, bytes(244))
    assert sim.packets == sent


@pytest.mark.parametrize("family", ["feetech", "dxl1"])
def test_the_longest_read_and_write_the_sdks_packet_holds_are_taken(family: str) -> None:
    """The bound is the SDK's 250-byte buffer, not less: a WRITE of 243 bytes (a 250-byte
    packet) goes on the wire; a READ of 245 bytes (a 251-byte reply, 6 + n) is refused before
    sending, as ``UnsupportedOperation`` naming the most one packet carries (244)."""
    wire, sim = _family_wire(family, [1])
    sent = sim.packets
    with pytest.raises(UnsupportedOperation, match=r"at most 244 B in one packet \(got 0, 245 B\)"):
        wire.read(1, 0, 245)
    assert sim.packets == sent
    wire.write(1, 0, bytes(243))
    assert sim.packets > sent


@pytest.mark.parametrize(
    ("address", "n", "most"),
    [(0x10000, 4, 1013), (-1, 4, 1013), (0, 1014, 1013)],
)
def test_a_protocol_2_read_it_cannot_address_or_frame_is_refused_before_sending(
    address: int, n: int, most: int
) -> None:
    """Protocol 2.0 has two address bytes (0..65535), and dynamixel_sdk's packet buffer holds
    1024 bytes: a READ's reply is 11 + n, so at most 1013 bytes.  A READ past either is
    ``UnsupportedOperation`` before anything is sent — not a "malformed status packet" (the
    bus would retry it as a corrupt reply)."""
    wire, sim = _xl330_wire([1])
    sent = sim.packets
    with pytest.raises(
        UnsupportedOperation, match=rf"at most {most} B in one packet \(got {address}, {n} B\)"
    ):
        wire.read(1, address, n)
    assert sim.packets == sent


def test_a_protocol_2_write_too_long_for_the_sdks_packet_is_refused_before_sending() -> None:
    """A Protocol 2.0 WRITE is 12 + n bytes before stuffing: 1013 data bytes pass
    dynamixel_sdk's 1024-byte buffer, so they are refused (at most 1012) before sending."""
    wire, sim = _xl330_wire([1])
    sent = sim.packets
    with pytest.raises(
        UnsupportedOperation, match=r"at most 1012 B in one packet \(got 0, 1013 B\)"
    ):
        wire.write(1, 0, bytes(1013))
    assert sim.packets == sent


def test_a_packet_before_any_answer_could_cross_the_wire_costs_no_servo_its_answer() -> None:
    """A Sync Read of three XL330s that all answer; ahead of their answers, a copy of servo 3's
    answer complete 25 byte-times after the request — before even one answer could have
    crossed the wire (17 + 15 byte-times), so it is none of this read's answers (a late
    reply): passed over (stray).  It is not a turn of this read: every servo's own answer
    behind it is taken, not refused as another servo's relabelled."""
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids)
    sim.inject(status_packet(3, 0, bytes([0x34, 0x12, 0, 0])), sim.clock.now() + 10 * BYTE_TIME)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert (res.missing, res.answered(), res.stray, res.corrupt) == ([], ids, 1, 0)


def test_a_late_copy_of_a_later_servos_answer_between_answers_is_never_its_answer() -> None:
    """A Sync Read of three XL330s that all answer; on the line, in time order: servo 1's
    answer, a copy of servo 3's answer to an earlier read (a late reply, complete after three
    answers could have crossed the wire), servo 2's answer, servo 3's own.  Whichever way the
    packets are read — the copy out of turn, or servo 2's answer relabelled as 3 — the copy's
    bytes are not servo 3's position now: servo 3 is taken with its own bytes or missing."""
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    held = _positions_held(sim, ids)
    stale = bytes([0x34, 0x12, 0, 0])
    assert stale != held[3]
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=None, at_packet=sim.packets, packets=1))
    sent = sim.clock.now()  # the request (17 bytes) leaves now
    line = [(1, held[1], 18), (3, stale, 50), (2, held[2], 66), (3, held[3], 82)]
    for sid, data, start in line:
        sim.inject(status_packet(sid, 0, data), sent + start * BYTE_TIME)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert res.has(1)
    assert res.data(1) == held[1]
    assert not res.has(3) or res.data(3) == held[3]


def test_a_servo_in_doubt_after_a_late_copy_gets_no_answer_from_a_later_packet() -> None:
    """As above: servo 1's answer, a late copy of servo 3's, servo 2's answer, servo 3's own
    — the copy and servo 3's own answer disagree, so servo 3's answer is in doubt for the
    rest of the read: a further packet of its ID (its answer once more) is passed over as
    stray, not taken nor counted as another corrupt answer; servo 1's answer is kept."""
    # wire.py:706 'conflicted.add(sid)' (an answer taken ahead of its place, then another)
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids, faults=FaultInjector())
    held = _positions_held(sim, ids)
    stale = bytes([0x34, 0x12, 0, 0])
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=None, at_packet=sim.packets, packets=1))
    sent = sim.clock.now()  # the request (17 bytes) leaves now
    line = [(1, held[1], 18), (3, stale, 50), (2, held[2], 66), (3, held[3], 82),
            (3, held[3], 98)]  # fmt: skip
    for sid, data, start in line:
        sim.inject(status_packet(sid, 0, data), sent + start * BYTE_TIME)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    # Servo 2's and servo 3's own answers came after a turn each: corrupt (two); the last
    # packet is stray.
    assert (res.missing, res.answered(), res.stray, res.corrupt) == ([2, 3], [1], 1, 2)
    assert res.data(1) == held[1]


def test_a_refused_reply_leaves_the_line_suspect_from_the_refusal() -> None:
    """A READ's reply is refused (complete sooner than a reply to it could be: a late one to
    the READ before it, which timed out): the real answer may still be on its way, so the
    next read or write first waits a reply window — at least ``LATE_REPLY_SETTLE`` (5 ms) —
    counted from the refusal, not from the timeout before it."""
    # wire.py:420 '_reject: self.suspect()' -> dropped
    wire, sim, _ = _late_read_reply(PRESENT_INPUT_VOLTAGE_X, 2, 0.00179)
    timed_out = sim.clock.now()
    with pytest.raises(CorruptPacket, match=r"arrived before the request could be answered"):
        wire.read(1, PRESENT_INPUT_VOLTAGE_X, 2, drain=False)
    assert sim.clock.now() > timed_out
    wait = max(wire.port.last_timeout / 1e3, LATE_REPLY_SETTLE)
    assert wire.settle_wait() == pytest.approx(wait, abs=1e-9)


def _feetech_pair(models: tuple[str, str]) -> tuple[FeetechWire, SimulatedBus]:
    sim = SimulatedBus([ServoSpec(i, m) for i, m in enumerate(models, 1)], faults=FaultInjector())
    port = FeetechPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                       clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    return FeetechWire(port, "sim"), sim


def test_a_servo_silent_to_a_read_too_does_not_end_the_group_read_plan() -> None:
    """At start-up, a Feetech group of an STS3215 (ID 1) gone silent altogether and an SCS0009
    (ID 2: the SCS series has no Sync Read, Feetech): both missing from the group's Sync
    Read.  Servo 1 answers neither a Sync Read alone nor a READ — not a Sync Read matter, the
    tick will say it is silent — and the plan goes on to servo 2, which answers a READ only:
    read one by one from now on."""
    # wire.py:1069 'continue' -> 'break' (FeetechWire.plan_group_read)
    wire, sim = _feetech_pair(("sts3215", "scs0009"))
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1))
    assert wire.plan_group_read(PRESENT_POSITION, 2, [1, 2], ()) == [2]
    assert wire.read_one_by_one == frozenset({2})


def test_a_mixed_group_read_names_its_missing_servos_in_the_order_asked() -> None:
    """A Feetech group read of an SCS0009 (ID 1, read one by one: no Sync Read) and an STS3215
    (ID 2, by Sync Read), both silent: ``missing`` lists them in the order asked, [1, 2] (the
    tick walks it in the group's order), not in the order the two reads found them."""
    # wire.py:1103 'out.missing[:] = [i for i in ids if not out.has(i)]' (_mixed_read)
    wire, sim = _feetech_pair(("scs0009", "sts3215"))
    assert wire.plan_group_read(PRESENT_POSITION, 2, [1, 2], one_by_one=[1]) == []
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=None, at_packet=sim.packets, packets=2))
    res = wire.sync_read(PRESENT_POSITION, 2, [1, 2])
    assert (res.missing, res.answered(), res.silent) == ([1, 2], [], True)


def test_a_group_read_whose_echo_differs_leaves_the_line_suspect() -> None:
    """On an adapter that echoes its TX, a Feetech Sync Read's echo differs from the request
    (a byte flipped on the line: the address): the servos heard something else — both missing,
    one corrupt packet — and they may answer what they heard, so the next read or write first
    waits a reply window (at least ``LATE_REPLY_SETTLE``, 5 ms) for that and drops it."""
    # wire.py:602 '_echo_failed: self.suspect()' -> dropped
    sim = SimulatedBus([ServoSpec(1, "sts3215"), ServoSpec(2, "sts3215")])
    sim.port.echo = True
    port = FeetechPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                       clock=sim.clock.now)  # fmt: skip
    port.echo = True
    assert port.openPort()
    wire = FeetechWire(port, "sim")
    assert wire.sync_read(PRESENT_POSITION, 2, [1, 2]).missing == []
    assert wire.settle_wait() == 0.0
    sim.port.corrupt_next_tx(5, 0x10)  # FF FF FE LEN 0x82 ADDR …: the address byte
    res = wire.sync_read(PRESENT_POSITION, 2, [1, 2])
    assert (res.missing, res.answered(), res.corrupt, res.silent) == ([1, 2], [], 1, False)
    assert wire.settle_wait() >= LATE_REPLY_SETTLE - 1e-9


_NO_REPLY = {
    "write_no_reply": lambda w: w.write_no_reply(1, LED_X, bytes([1])),
    "sync_write": lambda w: w.sync_write(LED_X, 1, {1: b"\x01"}),
}  # fmt: skip


@pytest.mark.parametrize("op", [*_NO_REPLY, "feetech restart"])
def test_a_transaction_without_reply_leaves_the_port_free_for_another_user(op: str) -> None:
    """A transaction nothing answers (a write without reply, a Sync Write, a Feetech restart)
    does not leave the port "busy" once it is sent: another user of the port — the unmodified
    SDK's own ping on it (a tool sharing ``bus.port``) — gets the servo's answer, not the SDK's
    port-busy code (PROTOCOL.md §7.4)."""
    # wire.py:508, :535, :1040 'self.port.is_using = False' -> 'True'
    if op == "feetech restart":
        wire, sim = _feetech_pair(("sts3215", "sts3215"))
        wire.reboot(1)
        sim.step(2.0)  # it restarts
        number, result, _ = scservo_sdk.protocol_packet_handler().ping(wire.port, 1)
        assert (wire.port.is_using, result, number) == (False, scservo_sdk.COMM_SUCCESS, 777)
        return
    dxl, sim = _xl330_wire([1])
    _NO_REPLY[op](dxl)
    sim.step(0.01)  # an answer to the write (Status Return Level 2) is in: the SDK drops it
    number, result, _ = dynamixel_sdk.PacketHandler(2.0).ping(dxl.port, 1)
    assert (dxl.port.is_using, result, number) == (False, dynamixel_sdk.COMM_SUCCESS, 1200)


def test_a_read_whose_echo_differs_leaves_the_line_suspect() -> None:
    """On an adapter that echoes its TX, a Feetech READ's echo differs from the request (its
    address byte flipped on the line): the READ fails (``EchoMismatch``, a corrupt packet the
    bus retries), and since the servo may answer what it heard, the next read or write first
    waits a reply window (at least ``LATE_REPLY_SETTLE``, 5 ms) for that answer and drops it."""
    # wire.py:436 'except EchoMismatch: self.suspect()' (_exchange)
    sim = SimulatedBus([ServoSpec(1, "sts3215")])
    sim.port.echo = True
    port = FeetechPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                       clock=sim.clock.now)  # fmt: skip
    port.echo = True
    assert port.openPort()
    wire = FeetechWire(port, "sim")
    assert wire.read(1, PRESENT_POSITION, 2).data
    assert wire.settle_wait() == 0.0
    sim.port.corrupt_next_tx(5, 0x10)  # FF FF ID 04 02 ADDR …: the address byte
    with pytest.raises(CorruptPacket, match=r"the echo of a transmission differs"):
        wire.read(1, PRESENT_POSITION, 2)
    assert wire.settle_wait() >= LATE_REPLY_SETTLE - 1e-9


def test_the_late_reply_wait_after_a_short_window_is_5_ms() -> None:
    """docs/drivers.md: after a failed one-off transaction the next read or write waits one
    reply window, at least 5 ms.  A READ of a silent XL330 on a 2 ms bus (its window: 2.29 ms)
    leaves a wait of 5 ms — the floor as documented, not the window."""
    # wire.py:60 'LATE_REPLY_SETTLE = 0.005' (tests elsewhere compare with the constant)
    wire, sim = _xl330_wire([1], faults=FaultInjector())
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    with pytest.raises(BusTimeout, match=r"within 2\.29 ms"):
        wire.read(1, PRESENT_POSITION_X, 4)
    assert wire.settle_wait() == pytest.approx(0.005, abs=1e-9)
