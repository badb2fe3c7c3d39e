"""The e-Manual's Protocol 2.0 worked examples, byte for byte (ROBOTIS e-Manual
"DYNAMIXEL Protocol 2.0", §Instruction Details; conditions: XM430-W210, model 1030, FW 38)."""

from __future__ import annotations

import math

import pytest

from motiond.sim_backend import ServoSpec, SimulatedBus, VirtualClock
from motiond.sim_backend.dxl2_packet import crc16, instruction_packet


def _bus(n: int = 1) -> SimulatedBus:
    return SimulatedBus(
        [ServoSpec(i, "xm430_w210", firmware=38) for i in range(1, n + 1)], clock=VirtualClock()
    )


def _hex(text: str) -> bytes:
    return bytes.fromhex(text.replace("0x", "").replace(",", " "))


def _exchange(bus: SimulatedBus, packet: bytes, wait: float = 0.05) -> bytes:
    bus.port.write(packet)
    bus.clock.advance(wait)
    return bus.port.read(10_000)


def _set_position(bus: SimulatedBus, servo_id: int, ticks: int) -> None:
    fw = bus.servo(servo_id).firmware
    fw.update(bus.clock.now())
    fw.position = (ticks - 2048) * 2 * math.pi / 4096
    fw.traj_position = fw.position
    fw.update(bus.clock.now())


ACK1 = "FF FF FD 00 01 04 00 55 00 A1 0C"


def test_crc_check_value() -> None:
    assert crc16(b"123456789") == 0xFEE8


@pytest.mark.parametrize(
    ("packet", "inst", "params"),
    [
        ("FF FF FD 00 01 03 00 01 19 4E", 0x01, ""),
        ("FF FF FD 00 FE 03 00 01 31 42", 0x01, ""),
        ("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15", 0x02, "84 00 04 00"),
        ("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89", 0x03, "74 00 00 02 00 00"),
        ("FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E", 0x04, "68 00 C8 00 00 00"),
        ("FF FF FD 00 01 03 00 05 02 CE", 0x05, ""),
        ("FF FF FD 00 01 04 00 06 01 A1 E6", 0x06, "01"),
        ("FF FF FD 00 01 03 00 08 2F 4E", 0x08, ""),
        ("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC", 0x10, "01 44 58 4C 22"),
    ],
)
def test_the_packet_builder_reproduces_the_manual(packet: str, inst: int, params: str) -> None:
    raw = _hex(packet)
    assert instruction_packet(raw[4], inst, _hex(params)) == raw


def test_ping() -> None:
    bus = _bus()
    reply = _exchange(bus, _hex("FF FF FD 00 01 03 00 01 19 4E"))
    assert reply == _hex("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")


def test_broadcast_ping_answers_in_id_order() -> None:
    bus = _bus(2)
    reply = _exchange(bus, _hex("FF FF FD 00 FE 03 00 01 31 42"))
    assert reply == _hex(
        "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D"
    )


def test_read_present_position() -> None:
    bus = _bus()
    _set_position(bus, 1, 166)
    reply = _exchange(bus, _hex("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"))
    assert reply == _hex("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")


def test_write_goal_position() -> None:
    bus = _bus()
    reply = _exchange(bus, _hex("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89"))
    assert reply == _hex(ACK1)
    assert bus.servo(1).table.get("Goal Position") == 512


def test_reg_write_then_action() -> None:
    bus = _bus()
    reply = _exchange(bus, _hex("FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E"))
    assert reply == _hex(ACK1)
    servo = bus.servo(1)
    assert servo.table.get("Goal Velocity") == 0
    assert servo.table.get("Registered Instruction") == 1
    assert _exchange(bus, _hex("FF FF FD 00 01 03 00 05 02 CE")) == _hex(ACK1)
    assert servo.table.get("Goal Velocity") == 200
    assert servo.table.get("Registered Instruction") == 0


def test_factory_reset_keeps_the_id() -> None:
    bus = _bus()
    servo = bus.servo(1)
    servo.table.set("Return Delay Time", 0)
    assert _exchange(bus, _hex("FF FF FD 00 01 04 00 06 01 A1 E6")) == _hex(ACK1)
    assert servo.table.get("Return Delay Time") == 250
    assert servo.id == 1


def test_reboot_and_clear() -> None:
    bus = _bus()
    assert _exchange(bus, _hex("FF FF FD 00 01 03 00 08 2F 4E"), wait=1.0) == _hex(ACK1)
    reply = _exchange(bus, _hex("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC"))
    assert reply == _hex(ACK1)


def test_sync_read() -> None:
    bus = _bus(2)
    _set_position(bus, 1, 166)
    _set_position(bus, 2, 2079)
    reply = _exchange(bus, _hex("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA"))
    assert reply == _hex(
        "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0 FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE"
    )


def test_sync_write_sets_both_goals_and_answers_nothing() -> None:
    bus = _bus(2)
    packet = "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87"
    assert _exchange(bus, _hex(packet)) == b""
    assert bus.servo(1).table.get("Goal Position") == 150
    assert bus.servo(2).table.get("Goal Position") == 170


def test_bulk_read() -> None:
    bus = _bus(2)
    bus.servo(1).firmware.supply = 11.9
    bus.servo(2).firmware.temperature = 36.0
    reply = _exchange(bus, _hex("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05"))
    assert reply == _hex(
        "FF FF FD 00 01 06 00 55 00 77 00 C3 69 FF FF FD 00 02 05 00 55 00 24 8B A9"
    )


def test_bulk_write() -> None:
    bus = _bus(2)
    packet = "FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68"
    assert _exchange(bus, _hex(packet)) == b""
    assert bus.servo(1).table.get("Max Voltage Limit") == 160
    assert bus.servo(2).table.get("Temperature Limit") == 80
