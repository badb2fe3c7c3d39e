"""Wire behaviours the seed-27 mutation run (tests/bench/mutation_run.py) and a coverage read of
drivers/wire.py under the fast set found unchecked: a Protocol 1.0 / Feetech status packet too
short for its error byte answering a WRITE (the checksum byte is not an error byte); a servo
whose two answers to one Sync Read carry the same parameters but different error bytes (the
status is in doubt: neither is taken); a late Fast Sync Read reply whose first chunk names a
servo not asked (no servo is taken, and none is counted as answered); a ping after a failed
read sent at once (its 1.0 / Feetech model READ waits the line out); a group read's
instruction built by the SDK once per block and servo list; every family's read called as
:class:`Wire` declares it; a group read past a cut-off, garbled or doubled answer is not a
clean silence (seed 27: wire.py:545, :470, :944).  At the end, a
behaviour the code got wrong until this file's test (fixed in drivers/wire.py): a late Fast
Sync Read reply of fewer servos than asked was taken as this read's answer.

Oracles: the e-Manual's Protocol 1.0 status packet (``FF FF ID LEN ERR P… CHK``, Length =
parameters + 2, checksum ``~(ID + LEN + …)``) which scservo_sdk and dynamixel_sdk frame the
same way; the e-Manual's Protocol 2.0 status error byte (bit 7: Alert, a latched hardware
error) as the simulator sends it; the e-Manual's Fast Sync Read reply (one packet, one
``ERR ID DATA CRC`` part per servo in the order asked); the simulator's line schedule
(status packets injected at known byte-times, late replies).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from motiond.drivers import BusTimeout, CorruptPacket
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
from motiond.sim_backend import FaultInjector, ServoSpec, SimulatedBus
from motiond.sim_backend.dxl2_packet import status_packet
from motiond.sim_backend.faults import Fault, FaultKind

from .test_mutants_wire import _assert_after_a_whole_reply, _inject_late_copy, _late_fast_reply

BYTE_TIME = 10 / 1_000_000  # [s] 8N1 at 1 Mbit/s
PRESENT_POSITION_X = 132  # XL330 control table: Present Position, 4 bytes
TORQUE_ENABLE = {"dxl1": ("ax12a", 24), "feetech": ("sts3215", 40)}  # e-Manual / STS table


def _one_byte_wire(family: str, servo_id: int) -> tuple[Wire, SimulatedBus]:
    model, _ = TORQUE_ENABLE[family]
    sim = SimulatedBus([ServoSpec(servo_id, model)], faults=FaultInjector())
    budget = TimeoutBudget(1_000_000, 0.0, 0.002)
    if family == "feetech":
        fport = FeetechPort("sim", budget, serial=sim.port, clock=sim.clock.now)
        assert fport.openPort()
        return FeetechWire(fport, "sim"), sim
    dport = DynamixelPort("sim", budget, serial=sim.port, clock=sim.clock.now)
    assert dport.openPort()
    return Dxl1Wire(dport, "sim"), sim


def _xl330_wire(ids: list[int]) -> tuple[Dxl2Wire, SimulatedBus]:
    sim = SimulatedBus([ServoSpec(i, "xl330_m288", position=0.1 * i) for i in ids],
                       faults=FaultInjector())  # fmt: skip
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    return Dxl2Wire(port, "sim"), sim


@pytest.mark.parametrize("family", ["feetech", "dxl1"])
def test_a_one_byte_family_status_packet_without_an_error_byte_is_no_answer_to_a_write(
    family: str,
) -> None:
    """A WRITE to servo 200 (Torque Enable = 0) is answered, before the servo's own status
    packet and after a real one could have crossed the wire, by a 5-byte frame of Length 1:
    ``FF FF C8 01 36`` — a status packet's Length is its parameters + 2 (error byte and
    checksum), so this one has no error byte and 0x36 = ~(200 + 1) is its checksum, which the
    SDK verifies (a valid frame).  It is not the WRITE's answer: refused as malformed (the bus
    retries), never its checksum read as the error byte (0x36: overload, overheat, angle
    limit … bits of a servo that has none)."""
    # coverage read (wave 2): wire.py:886 'if n < 0' (Length − 2 < 0: no error byte), never
    # true under the fast set -> 'if n < -1'
    _, address = TORQUE_ENABLE[family]
    wire, sim = _one_byte_wire(family, 200)
    assert wire.write(200, address, bytes([0])) == 0  # it answers, no error
    frame = bytes([0xFF, 0xFF, 200, 1, 0x36])
    assert frame[4] == (~(200 + 1)) & 0xFF
    # The WRITE is 8 bytes and a reply 6: the frame is complete 26 byte-times after the
    # request leaves (nothing runs in between), later than request + reply, before the
    # servo's own answer (its Return Delay Time).
    sim.inject(frame + b"\x00", sim.clock.now() + 20 * BYTE_TIME)
    with pytest.raises(CorruptPacket, match=r"servo ID 200: .*malformed status packet "
                       r"\(status Length 1 < 2 has no error byte\)"):  # fmt: skip
        wire.write(200, address, bytes([0]))  # seed 29: wire.py:915, the Length it names


@pytest.mark.parametrize(("copy_error", "alert"), [(0x80, False), (0x00, True)])
def test_two_answers_of_one_servo_differing_only_in_their_error_byte_are_neither_taken(
    copy_error: int, alert: bool
) -> None:
    """Servo 1 of a Sync Read of three XL330s is silent.  A copy of servo 2's answer — the
    same Present Position bytes, another status error byte — arrives in this read's window
    after servo 2's turn could have been answered, then servo 2's own answer.  The error byte
    is part of the answer (bit 7, Alert: a latched hardware error the daemon acts on), so the
    two disagree and nothing says which is this read's: servo 2 is missing (corrupt), as when
    the positions differ; servo 3 is taken.  Both orders: an alert in the copy and not in the
    answer, and in the answer (servo 2's hardware error latched) and not in the copy."""
    # wire.py:691 'out.silent = False' (two answers of one ID) -> True;
    # coverage read (wave 2): wire.py:232 'self._error[k] != error' (GroupReadResult.same),
    # never false under the fast set -> '==' / '<' / '>' / '<=' / '>=' all survived it
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids)
    before = wire.read(2, PRESENT_POSITION_X, 4).data
    if alert:
        sim.servo(2).firmware.raise_error(0x04)  # Overheating: the Alert bit from now on
        assert wire.read(2, PRESENT_POSITION_X, 4).error & 0x80
    assert wire.read(2, PRESENT_POSITION_X, 4).data == before  # it has not moved
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1))
    copy = status_packet(2, copy_error, before)  # e-Manual status packet: 11 bytes + 4
    _inject_late_copy(sim, copy, ids, start=40, turns=2, before=2)
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert (res.missing, res.stray, res.corrupt, res.silent) == ([1, 2], 0, 1, False)
    assert res.replies == {3: StatusReply(3, 0, wire.read(3, PRESENT_POSITION_X, 4).data)}
    assert res.count == 1


def test_a_late_fast_reply_opening_with_a_servo_not_asked_counts_no_servo_answered() -> None:
    """A Fast Sync Read of servos 7, 1 and 2 times out; its reply, late, lands in the window of
    the next Fast Sync Read, of servos 1 and 2 only, after their whole reply could have crossed
    the wire.  Its first chunk is servo 7's: not this read's reply, so nothing of it is taken —
    both servos missing, the packet stray, and the count of valid answers 0 (the tick trusts
    it: a negative count would say fewer than none answered)."""
    # coverage read (wave 2): wire.py:208 'k >= 0 and self._ok[k]' (GroupReadResult.drop) -> 'or'
    wire, _, landed, sent = _late_fast_reply([1, 2, 7], [7, 1, 2])
    ids = [1, 2]
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    _assert_after_a_whole_reply(wire, ids, sent, landed)
    assert res.missing == ids
    assert res.replies == {}
    assert (res.count, res.stray, res.corrupt) == (0, 1, 0)
    again = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True, out=res)  # the line is clear
    assert again.count == 2
    assert {i: again.replies[i].data for i in ids} == {
        i: wire.read(i, PRESENT_POSITION_X, 4).data for i in ids
    }


class _TimedLine:
    """The simulator's line, noting when each instruction packet goes out (its clock)."""

    def __init__(self, line: Any, clock: Callable[[], float]) -> None:
        self._line = line
        self._clock = clock
        self.sent: list[tuple[float, bytes]] = []

    def write(self, data: bytes) -> int | None:
        self.sent.append((self._clock(), bytes(data)))
        n: int | None = self._line.write(data)
        return n

    def __getattr__(self, name: str) -> Any:
        return getattr(self._line, name)


_MODELS = {
    "dxl2": ("xl330_m288", 132, 4, 7),
    "dxl1": ("ax12a", 36, 2, 4),
    "feetech": ("sts3215", 56, 2, 4),
}  # fmt: skip  (model, position block, INST byte)


def _wire_on(family: str, sim: SimulatedBus, line: Any) -> Wire:
    """The family's wire on ``line`` (the simulator's, or one seen through a wrapper)."""
    budget = TimeoutBudget(1_000_000, 0.0, 0.002)
    if family == "feetech":
        fport = FeetechPort("sim", budget, serial=line, clock=sim.clock.now)
        assert fport.openPort()
        return FeetechWire(fport, "sim")
    dport = DynamixelPort("sim", budget, serial=line, clock=sim.clock.now)
    assert dport.openPort()
    return (Dxl2Wire if family == "dxl2" else Dxl1Wire)(dport, "sim")


@pytest.mark.parametrize("family", ["dxl2", "dxl1", "feetech"])
def test_a_ping_after_a_failed_read_goes_out_at_once(family: str) -> None:
    """A READ of a silent servo times out and leaves the line suspect: the next read or write
    first waits (``settle_wait``, at least 5 ms) for its late reply.  A ping does not — a late
    reply of the servo would only prove it is there (Wire.ping): its PING goes out the moment
    it is called, and a 2.0 ping's answer (model and firmware in the status packet) ends it
    well inside the wait.  On 1.0 / Feetech a ping's model number is a READ, and that READ
    does wait the line out first."""
    # wire.py:735 / :895 ping's '_exchange(..., drain=False)' -> 'drain=True'
    model, address, length, inst_at = _MODELS[family]
    sim = SimulatedBus([ServoSpec(1, model)], faults=FaultInjector())
    line = _TimedLine(sim.port, sim.clock.now)
    wire = _wire_on(family, sim, line)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=1, at_packet=sim.packets, packets=1))
    with pytest.raises(BusTimeout, match=r"no status packet for read"):
        wire.read(1, address, length)
    wait = wire.settle_wait()
    assert wait == pytest.approx(LATE_REPLY_SETTLE, abs=1e-9)  # each window < 5 ms
    called = sim.clock.now()
    line.sent.clear()
    reply = wire.ping(1)
    assert reply.servo_id == 1
    assert reply.model_number == {"dxl2": 1200, "dxl1": 12, "feetech": 777}[family]
    (t_ping, ping), *rest = line.sent
    assert ping[inst_at] == 0x01  # PING (e-Manual / Feetech instruction table)
    assert t_ping == pytest.approx(called, abs=1e-9)
    if family == "dxl2":
        assert rest == []
        assert sim.clock.now() < called + wait / 2
        return
    ((t_read, read_tx),) = rest
    assert read_tx[inst_at] == 0x02  # READ of the model number
    assert t_read >= called + wait - 1e-9


@pytest.mark.parametrize(("family", "fast"), [("dxl2", False), ("dxl2", True), ("feetech", False)])
def test_a_group_reads_instruction_is_built_by_the_sdk_once_per_block_and_servo_list(
    family: str, fast: bool
) -> None:
    """The tick reads the same block from the same servos every cycle: the SDK builds the
    Sync Read instruction once (its ``syncReadTx``, on a stand-in port) and every read sends
    those bytes as they are — no packet built, checksummed and (2.0) stuffed per tick.  The
    same servos in another list object are the same list; another servo list is another
    instruction, built once too.  The bytes on the line are the SDK's instruction each time,
    and every servo's answer is taken."""
    # seed 27: wire.py:545 'req.ids != ids' -> 'req.ids is not ids' (the request rebuilt)
    ids = [1, 2, 3]
    model, address, length, _ = _MODELS[family]
    sim = SimulatedBus([ServoSpec(i, model, position=0.1 * i) for i in ids])
    line = _TimedLine(sim.port, sim.clock.now)
    wire = _wire_on(family, sim, line)
    built: list[list[int]] = []
    sdk_build = wire.ph.syncReadTx

    def counted(port: Any, *args: Any) -> Any:
        built.append(list(args[2]))  # the servo list it was asked to build for
        return sdk_build(port, *args)

    wire.ph.syncReadTx = counted
    out = GroupReadResult(ids)
    for _ in range(5):
        res = wire.sync_read(address, length, list(ids), fast=fast, out=out)
        assert res.missing == []
    assert built == [ids]
    assert len({tx for _, tx in line.sent}) == 1  # the same instruction five times
    for _ in range(3):
        assert wire.sync_read(address, length, [1, 2], fast=fast, out=out).missing == []
    assert built == [ids, [1, 2]]
    assert {i: out.data(i) for i in (1, 2)} == {
        i: sim.servo(i).read(address, length) for i in (1, 2)
    }


@pytest.mark.parametrize("family", ["dxl2", "dxl1", "feetech"])
def test_every_familys_read_takes_its_arguments_as_wire_declares_them(family: str) -> None:
    """Code written against :class:`Wire` (a tool, the bus) reads one register the same way
    on every family: ``servo_id``, ``address`` and ``length`` by name too, and ``drain`` by
    name only — a flag given by position is refused, not taken for the drain option."""
    # seed 27: wire.py:470 'def read(self, servo_id, address, length, *, drain=True)' -> '/'
    model, address, length, _ = _MODELS[family]
    sim = SimulatedBus([ServoSpec(1, model, position=0.3)])
    wire = _wire_on(family, sim, sim.port)
    reply = wire.read(servo_id=1, address=address, length=length, drain=False)
    assert (reply.servo_id, reply.error, reply.data) == (1, 0, sim.servo(1).read(address, length))
    with pytest.raises(TypeError, match=r"positional argument"):
        wire.read(1, address, length, False)  # type: ignore[call-arg]


@pytest.mark.parametrize("kind", [FaultKind.TRUNCATE, FaultKind.CORRUPT])
@pytest.mark.parametrize("cut", [1, 2])
def test_a_protocol_1_group_read_past_a_cut_off_reply_is_not_a_clean_silence(
    cut: int, kind: FaultKind
) -> None:
    """Protocol 1.0 has no Sync Read: a group read of three AX-12A is one READ each.  Servo
    ``cut``'s answer loses its last 3 bytes on the line (TRUNCATE: when its window closes
    part of a packet has arrived) or fails its checksum (CORRUPT) — that servo is missing and
    the read counts one corrupt reply, and it did not end in a clean silence (``silent``
    False: something answered, too late, cut off or garbled, unlike a silent servo); the
    others are taken."""
    # seed 27: wire.py:944 'out.silent = False' (_read_each, an incomplete timeout) -> True;
    # and :948, its twin for a corrupt reply
    ids = [1, 2, 3]
    sim = SimulatedBus([ServoSpec(i, "ax12a", position=0.1 * i) for i in ids],
                       faults=FaultInjector())  # fmt: skip
    port = DynamixelPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                         clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = Dxl1Wire(port, "sim")
    position = 36  # AX-12A control table: Present Position, 2 bytes
    assert wire.sync_read(position, 2, ids).silent
    sim.faults.add(Fault(kind, servo_id=cut, at_packet=sim.packets, packets=3, count=3))
    res = wire.sync_read(position, 2, ids)
    others = [i for i in ids if i != cut]
    assert (res.missing, res.answered(), res.corrupt, res.silent) == ([cut], others, 1, False)
    assert {i: res.data(i) for i in others} == {i: sim.servo(i).read(position, 2) for i in others}


def test_a_sync_read_past_a_reply_failing_its_crc_is_not_a_clean_silence() -> None:
    """A Sync Read of three XL330s; servo 2's status packet fails its CRC on the line: servo
    2 is missing, one corrupt packet counted, and the read did not end in a clean silence
    (something answered, garbled) — servos 1 and 3 are taken."""
    # wire.py:660 'out.silent = False' (_receive, a packet the SDK rejects) -> True
    ids = [1, 2, 3]
    wire, sim = _xl330_wire(ids)
    assert wire.sync_read(PRESENT_POSITION_X, 4, ids).silent
    sim.faults.add(Fault(FaultKind.CORRUPT, servo_id=2, at_packet=sim.packets, packets=1))
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids)
    assert (res.missing, res.answered(), res.corrupt, res.silent) == ([2], [1, 3], 1, False)
    assert {i: res.data(i) for i in (1, 3)} == {
        i: sim.servo(i).read(PRESENT_POSITION_X, 4) for i in (1, 3)
    }


# -- a behaviour the code got wrong until this test (fixed in drivers/wire.py) ----------------


def test_a_late_fast_reply_for_fewer_servos_than_asked_is_not_this_reads_answer() -> None:
    """A Fast Sync Read of servo 1 alone times out; its reply, late, lands in the window of the
    next Fast Sync Read, of servos 1 and 2, after their whole reply could have crossed the wire
    (61 byte-times after the request; request and reply take 16 + 24).  The e-Manual's Fast
    Sync Read reply is one packet whose Length the first servo sets for every servo asked
    (1 + n·(4 + data)), as the simulator sends it: a packet for one servo is not the answer to
    a request for two.  Servo 1 has moved since: its position must not be read from the
    earlier request's reply."""
    wire, sim, landed, sent = _late_fast_reply([1, 2], [1])  # the late reply for one servo
    sim.servo(1).firmware.position += 0.5  # [rad]
    ids = [1, 2]
    res = wire.sync_read(PRESENT_POSITION_X, 4, ids, fast=True)
    _assert_after_a_whole_reply(wire, ids, sent, landed)
    now = {i: wire.read(i, PRESENT_POSITION_X, 4).data for i in ids}
    assert {i: r.data for i, r in res.replies.items()} == {i: now[i] for i in res.replies}
