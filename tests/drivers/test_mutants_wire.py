"""Wire behaviours the mutation runs found unchecked by wire.py's fast tests (docs/testing.md):
the SDKs' result codes read as what they mean, a Protocol 1.0 model number's high byte, and
the one-byte Length field of a Protocol 1.0 packet.

Oracles: the unmodified scservo_sdk's and dynamixel_sdk's own result codes (COMM_RX_TIMEOUT,
COMM_RX_CORRUPT, COMM_TX_FAIL), the simulator's faults (a silent servo, a flipped checksum
byte), the e-Manual's model number of the XL330-M288 (1200 = 0x04B0), which an X servo set to
Protocol 1.0 reports at address 0, and the e-Manual's Protocol 1.0 instruction packet (one
Length byte = parameters + 2; a WRITE's parameters are the address and the data: n + 3 <= 255).
"""

from __future__ import annotations

import dynamixel_sdk
import pytest
import scservo_sdk

from motiond.drivers import (
    BusConfig,
    BusTimeout,
    ChecksumError,
    ModelMismatch,
    Protocol,
    ServoBus,
    ServoConfig,
    UnsupportedOperation,
)
from motiond.drivers.ports import DynamixelPort, FeetechPort
from motiond.drivers.timing import TimeoutBudget
from motiond.drivers.wire import Dxl1Wire, Dxl2Wire, FeetechWire
from motiond.sim_backend import FaultInjector, ServoSpec, SimulatedBus, VirtualClock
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
