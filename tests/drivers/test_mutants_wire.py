"""Wire behaviours the mutation runs found unchecked by wire.py's fast tests (docs/testing.md):
the Feetech SDK's result codes read as what they mean, and a Protocol 1.0 model number's high
byte.

Oracles: the unmodified scservo_sdk's own result codes (COMM_RX_TIMEOUT, COMM_RX_CORRUPT), the
simulator's faults (a silent servo, a flipped checksum byte), and the e-Manual's model number
of the XL330-M288 (1200 = 0x04B0), which an X servo set to Protocol 1.0 reports at address 0.
"""

from __future__ import annotations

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
)
from motiond.drivers.ports import FeetechPort
from motiond.drivers.timing import TimeoutBudget
from motiond.drivers.wire import FeetechWire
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
