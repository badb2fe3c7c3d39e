"""Dynamixel Protocol 1.0 (AX-12A, and an X servo switched to 1.0) through dynamixel_sdk."""

from __future__ import annotations

import math

import dynamixel_sdk as dxl

from motiond.sim_backend import ServoSpec, SimulatedBus, VirtualClock
from motiond.sim_backend.dxl1_packet import instruction_packet1

from .conftest import PortFactory


def _ax(n: int = 2) -> SimulatedBus:
    return SimulatedBus(
        [ServoSpec(i, "ax12a", return_delay_us=0) for i in range(1, n + 1)], clock=VirtualClock()
    )


def test_ping_read_write(dxl_port: PortFactory) -> None:
    bus = _ax()
    port = dxl_port(bus)
    ph = dxl.PacketHandler(1.0)
    assert ph.ping(port, 2) == (12, dxl.COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 1, 36) == (512, 0, 0)  # Present Position
    assert ph.write2ByteTxRx(port, 1, 30, 700) == (0, 0)
    assert bus.servo(1).table.get("Goal Position") == 700
    assert ph.write1ByteTxRx(port, 1, 25, 2) == (0, 0x08)  # LED = 2: Range Error bit
    assert ph.write2ByteTxRx(port, 1, 36, 1) == (0, 0x08)  # read-only item


def test_the_servo_moves_to_its_goal(dxl_port: PortFactory) -> None:
    bus = _ax(1)
    port = dxl_port(bus)
    ph = dxl.PacketHandler(1.0)
    assert ph.write1ByteTxRx(port, 1, 24, 1) == (0, 0)
    assert ph.write2ByteTxRx(port, 1, 30, 700) == (0, 0)
    bus.step(1.5)
    position = ph.read2ByteTxRx(port, 1, 36)[0]
    assert abs(position - 700) <= 4  # within the compliance margin + slope


def test_a_bad_checksum_gets_the_checksum_error_bit() -> None:
    bus = _ax(1)
    packet = bytearray(instruction_packet1(1, 0x02, bytes([36, 2])))
    packet[-1] ^= 0x01
    bus.port.write(bytes(packet))
    bus.clock.advance(0.01)
    assert bus.port.read(100) == bytes.fromhex("FF FF 01 02 10") + bytes([~(1 + 2 + 0x10) & 0xFF])


def test_sync_write_and_no_sync_read(dxl_port: PortFactory) -> None:
    bus = _ax(2)
    port = dxl_port(bus)
    ph = dxl.PacketHandler(1.0)
    group = dxl.GroupSyncWrite(port, ph, 30, 2)
    assert group.addParam(1, [0x00, 0x01])
    assert group.addParam(2, [0x10, 0x01])
    assert group.txPacket() == 0
    assert [s.table.get("Goal Position") for s in bus.servos] == [0x100, 0x110]
    assert dxl.GroupSyncRead(port, ph, 36, 2).txRxPacket() == dxl.COMM_NOT_AVAILABLE


def test_lock_keeps_only_the_ram_control_items_writable(dxl_port: PortFactory) -> None:
    bus = _ax(1)
    port = dxl_port(bus)
    ph = dxl.PacketHandler(1.0)
    assert ph.write1ByteTxRx(port, 1, 47, 1) == (0, 0)
    assert ph.write2ByteTxRx(port, 1, 30, 600) == (0, 0)
    assert ph.write1ByteTxRx(port, 1, 5, 10) == (0, 0x08)
    assert ph.write1ByteTxRx(port, 1, 47, 0) == (0, 0x08)  # only a power cycle unlocks


def test_an_x_servo_in_protocol_1(dxl_port: PortFactory) -> None:
    bus = SimulatedBus([ServoSpec(1, "xl330_m288", protocol=1)], clock=VirtualClock())
    port = dxl_port(bus)
    assert dxl.PacketHandler(1.0).ping(port, 1) == (1200, 0, 0)
    assert dxl.PacketHandler(2.0).ping(port, 1)[1] == dxl.COMM_RX_TIMEOUT
    assert dxl.PacketHandler(1.0).read4ByteTxRx(port, 1, 132) == (2048, 0, 0)


def test_ax12a_position_unit_is_the_e_manuals_0_29_degrees(dxl_port: PortFactory) -> None:
    """e-Manual AX-12A: Goal/Present Position 0..1023 over 300°, 0.29°/unit, centre 512.

    A goal 300 units above the centre turns the shaft 300 × 0.29° = 87°, within the rounding of
    the manual's two-digit unit (0.293° exactly: 1 %) and the compliance margin (±4 units)."""
    unit = math.radians(0.29)
    bus = _ax(1)
    port = dxl_port(bus)
    ph = dxl.PacketHandler(1.0)
    assert ph.write1ByteTxRx(port, 1, 24, 1) == (0, 0)
    assert ph.write2ByteTxRx(port, 1, 30, 812) == (0, 0)
    bus.step(2.0)
    shaft = bus.servo(1).firmware.position
    assert abs(shaft - 300 * unit) <= 0.012 * 300 * unit + 4 * unit
    # And the other way: a shaft at -90° reads 512 - 90/0.29 ≈ 202.
    low = SimulatedBus([ServoSpec(1, "ax12a", position=-math.pi / 2)], clock=VirtualClock())
    raw = ph.read2ByteTxRx(dxl_port(low), 1, 36)[0]
    assert abs((512 - raw) - 90.0 / 0.29) <= 0.012 * 90.0 / 0.29
