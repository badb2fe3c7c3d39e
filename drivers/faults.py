"""Per-servo faults, decoded from every status packet's error byte and from health registers.

Dynamixel 2.0 puts an *Alert* bit (0x80) in every status packet while the servo is in a
hardware-error state; the detail is in Hardware Error Status (70).  Dynamixel 1.0 and Feetech put
the fault bits in the error byte itself, so they are known within the tick that reports them.
"""

from __future__ import annotations

import enum

__all__ = [
    "Fault",
    "decode_dxl1_error",
    "decode_dxl2_error",
    "decode_dxl_hardware_error",
    "decode_feetech_status",
    "dxl2_error_number",
]


class Fault(enum.IntFlag):
    """What can be wrong with one servo (several at once)."""

    NONE = 0
    # hardware (the servo's own protection)
    INPUT_VOLTAGE = enum.auto()
    OVERHEATING = enum.auto()
    ENCODER = enum.auto()  # Dynamixel motor-encoder error, Feetech angle/sensor error
    ELECTRICAL_SHOCK = enum.auto()
    OVERLOAD = enum.auto()
    OVERCURRENT = enum.auto()
    ANGLE_LIMIT = enum.auto()
    HARDWARE_ALERT = enum.auto()  # Dynamixel 2.0 alert bit: in shutdown, detail pending
    WATCHDOG_TRIPPED = enum.auto()  # Bus Watchdog expired: goals read-only until cleared
    TORQUE_LOST = enum.auto()  # came back after silence with torque off (power loss, reboot)
    # instruction-level (the servo refused what we sent)
    INSTRUCTION = enum.auto()
    CHECKSUM_REJECTED = enum.auto()  # the servo saw a bad checksum in our packet
    RANGE = enum.auto()
    ACCESS = enum.auto()
    # communication (seen by the host)
    NO_REPLY = enum.auto()
    CORRUPT_REPLY = enum.auto()

    def names(self) -> tuple[str, ...]:
        """Names of the set flags, in declaration order."""
        return tuple(f.name.lower() for f in Fault if f and f in self and f.name)


HARDWARE = (
    Fault.INPUT_VOLTAGE
    | Fault.OVERHEATING
    | Fault.ENCODER
    | Fault.ELECTRICAL_SHOCK
    | Fault.OVERLOAD
    | Fault.OVERCURRENT
    | Fault.HARDWARE_ALERT
)
COMMUNICATION = Fault.NO_REPLY | Fault.CORRUPT_REPLY

_DXL_HW = {
    0x01: Fault.INPUT_VOLTAGE,
    0x04: Fault.OVERHEATING,
    0x08: Fault.ENCODER,
    0x10: Fault.ELECTRICAL_SHOCK,
    0x20: Fault.OVERLOAD,
}
_DXL1 = {
    0x01: Fault.INPUT_VOLTAGE,
    0x02: Fault.ANGLE_LIMIT,
    0x04: Fault.OVERHEATING,
    0x08: Fault.RANGE,
    0x10: Fault.CHECKSUM_REJECTED,
    0x20: Fault.OVERLOAD,
    0x40: Fault.INSTRUCTION,
}
_FEETECH = {
    0x01: Fault.INPUT_VOLTAGE,
    0x02: Fault.ENCODER,
    0x04: Fault.OVERHEATING,
    0x08: Fault.OVERCURRENT,
    0x20: Fault.OVERLOAD,
}
_DXL2_NUMBER = {
    0x01: Fault.INSTRUCTION,  # Result Fail
    0x02: Fault.INSTRUCTION,
    0x03: Fault.CHECKSUM_REJECTED,
    0x04: Fault.RANGE,
    0x05: Fault.RANGE,  # Data Length Error
    0x06: Fault.RANGE,  # Data Limit Error
    0x07: Fault.ACCESS,
}


def _bits(value: int, table: dict[int, Fault]) -> Fault:
    out = Fault.NONE
    for bit, fault in table.items():
        if value & bit:
            out |= fault
    return out


def dxl2_error_number(err: int) -> int:
    """Protocol 2.0 status ERR byte → its error number (bits 6–0)."""
    return err & 0x7F


def decode_dxl2_error(err: int) -> Fault:
    """Protocol 2.0 status ERR byte → faults (alert bit + error number)."""
    out = Fault.HARDWARE_ALERT if err & 0x80 else Fault.NONE
    return out | _DXL2_NUMBER.get(err & 0x7F, Fault.INSTRUCTION if err & 0x7F else Fault.NONE)


def decode_dxl_hardware_error(bits: int) -> Fault:
    """X-series Hardware Error Status (70) / Shutdown (63) bits → faults."""
    return _bits(bits, _DXL_HW)


def decode_dxl1_error(err: int) -> Fault:
    """Protocol 1.0 status error byte → faults."""
    return _bits(err, _DXL1)


def decode_feetech_status(err: int) -> Fault:
    """Feetech status error byte (also register 65 "Status") → faults."""
    return _bits(err, _FEETECH)
