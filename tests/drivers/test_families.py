"""The protocol families (drivers/family_*.py): one per protocol, chosen once per bus.

Oracles: the vendors' documented bytes and bits — the Dynamixel e-Manual's Protocol 2.0 status
error numbers and 1.0 error bits, the Feetech restart packet (FF FF ID 02 08 ~(ID+2+8)), the
SCS's big-endian model number (SCS0009 = 1284 = 0x0504) — and the simulator answering what the
family built.
"""

from __future__ import annotations

from typing import Any

import pytest

from motiond.drivers import (
    BusConfig,
    Fault,
    Protocol,
    ServoBus,
    ServoConfig,
    UnsupportedOperation,
)
from motiond.drivers.family import family_of
from motiond.drivers.ports import DynamixelPort, FeetechPort
from motiond.drivers.scan import DEFAULT_BAUDS
from motiond.drivers.timing import TimeoutBudget
from motiond.drivers.wire import PingReply
from motiond.sim_backend import ServoSpec, SimulatedBus


@pytest.mark.parametrize("protocol", list(Protocol))
def test_every_protocol_has_one_family_that_names_it(protocol: Protocol) -> None:
    family = family_of(protocol)
    assert family.protocol is protocol
    assert family_of(protocol) is family  # one stateless instance
    assert DEFAULT_BAUDS[protocol] == family.scan_bauds
    assert 1_000_000 in family.scan_bauds


def test_a_family_refuses_the_other_vendors_port() -> None:
    budget = TimeoutBudget(1_000_000, 0.0, 0.002)
    sim = SimulatedBus([ServoSpec(1, "sts3215")])
    feetech = FeetechPort("sim", budget, serial=sim.port, clock=sim.clock.now)
    dxl = DynamixelPort("sim", budget, serial=sim.port, clock=sim.clock.now)
    with pytest.raises(UnsupportedOperation, match=r"Dynamixel 2\.0 needs a Dynamixel port"):
        family_of(Protocol.DYNAMIXEL_2).make_wire(feetech, "main")
    with pytest.raises(UnsupportedOperation, match="Feetech needs a Feetech port"):
        family_of(Protocol.FEETECH).make_wire(dxl, "main")


def test_dxl2_status_errors_are_refusals_and_the_alert_bit_is_not() -> None:
    dxl2 = family_of(Protocol.DYNAMIXEL_2)
    assert dxl2.rejection(0x80) is None  # alert only: read Hardware Error Status
    assert dxl2.rejection(0x84) == (4, "data range error")  # e-Manual: 0x04 Data Range Error
    assert dxl2.rejection(0x07) == (7, "access error (EEPROM needs torque off, or read-only)")
    assert dxl2.decode_error(0x80) == Fault.HARDWARE_ALERT


def test_dxl1_error_bits_refuse_only_instruction_checksum_and_range() -> None:
    dxl1 = family_of(Protocol.DYNAMIXEL_1)
    # e-Manual 1.0: bit 0 input voltage, 1 angle limit, 2 overheating, 3 range, 4 checksum,
    # 5 overload, 6 instruction — 2 and 5 are the servo's state, not a refusal
    assert dxl1.rejection(0x04 | 0x20) is None
    code, said = dxl1.rejection(0x08) or (0, "")
    assert code == 0x08
    assert said


def test_feetech_reads_the_scs_model_number_big_endian() -> None:
    feetech = family_of(Protocol.FEETECH)
    reply = PingReply(3, 0x0405, 0, 0, model_bytes=bytes([0x05, 0x04]))
    assert feetech.model_number(reply, "big") == 1284  # SCS0009
    assert feetech.model_number(reply, "little") == 0x0405
    assert set(feetech.other_model_numbers(bytes([0x05, 0x04]))) == {0x0405, 1284}
    assert family_of(Protocol.DYNAMIXEL_2).other_model_numbers(b"\x05\x04") == ()


class _Recording:
    """The simulator's port, keeping every request the host sent."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.sent: list[bytes] = []

    def write(self, data: Any) -> int:
        self.sent.append(bytes(data))
        return int(self.inner.write(data))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def test_feetech_reboot_is_the_documented_restart_packet_and_the_servo_restarts() -> None:
    sim = SimulatedBus([ServoSpec(7, "sts3215")])
    port = _Recording(sim.port)
    bus = ServoBus(
        BusConfig("sim", Protocol.FEETECH, (ServoConfig(7, "STS3215"),)),
        serial=port,
        clock=sim.clock.now,
    )
    bus.open()
    bus.configure()
    bus.enable_torque()
    port.sent.clear()
    bus.reboot(7)
    assert port.sent == [bytes([0xFF, 0xFF, 7, 2, 0x08, ~(7 + 2 + 0x08) & 0xFF])]
    sim.clock.advance(2.5)  # the STS boots for ≈1.8 s
    assert bus.read_register(7, "Torque Enable") == 0  # it restarted: torque came back off
    bus.close()
