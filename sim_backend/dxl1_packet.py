"""Dynamixel Protocol 1.0 / Feetech SCS framing, seen from the servo.

Both use ``FF FF ID LEN INST|ERR PARAMS CHK`` with ``LEN = len(PARAMS) + 2`` and
``CHK = ~(ID + LEN + INST + ΣPARAMS) & 0xFF`` (PROTOCOL.md §2, §4.1).
"""

from __future__ import annotations

__all__ = [
    "BROADCAST_ID",
    "DxlError1",
    "FeetechStatus",
    "Instruction1",
    "checksum",
    "instruction_packet1",
    "status_packet1",
]

BROADCAST_ID = 0xFE


def checksum(body: bytes) -> int:
    """``~(ID + LEN + INST/ERR + ΣPARAMS) & 0xFF`` of ``body`` = ID..last parameter."""
    return (~sum(body)) & 0xFF


def status_packet1(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """A status packet ``FF FF ID LEN ERR PARAMS CHK``."""
    body = bytes([servo_id, len(params) + 2, error]) + params
    return b"\xff\xff" + body + bytes([checksum(body)])


def instruction_packet1(packet_id: int, instruction: int, params: bytes = b"") -> bytes:
    """An instruction packet (the host's side; used by fault injection and tests)."""
    body = bytes([packet_id, len(params) + 2, instruction]) + params
    return b"\xff\xff" + body + bytes([checksum(body)])


class Instruction1:
    """Protocol 1.0 / Feetech instruction codes."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    RESET = 0x06  # Dynamixel Factory Reset; Feetech parameter recovery (keeps the ID)
    REBOOT = 0x08  # Dynamixel Reboot; Feetech restart
    RESET_TURNS = 0x0A  # Feetech: reset the multi-turn count
    SYNC_READ = 0x82  # Feetech only (Dynamixel 1.0 has none)
    SYNC_WRITE = 0x83
    BULK_READ = 0x92  # Dynamixel MX only


class DxlError1:
    """Protocol 1.0 status ERR bits (e-Manual Protocol 1.0 §Status Packet)."""

    INPUT_VOLTAGE = 0x01
    ANGLE_LIMIT = 0x02
    OVERHEATING = 0x04
    RANGE = 0x08
    CHECKSUM = 0x10
    OVERLOAD = 0x20
    INSTRUCTION = 0x40


class FeetechStatus:
    """Feetech status ERR / Status(65) bits: the servo's condition, not the packet's."""

    VOLTAGE = 0x01
    SENSOR = 0x02
    TEMPERATURE = 0x04
    CURRENT = 0x08
    OVERLOAD = 0x20
