"""Status-byte decoding (e-Manual bit tables) and the bus budget of PROTOCOL.md §6."""

from __future__ import annotations

import pytest

from motiond.drivers import Fault
from motiond.drivers.faults import (
    decode_dxl1_error,
    decode_dxl2_error,
    decode_dxl_hardware_error,
    decode_feetech_status,
)
from motiond.drivers.timing import TimeoutBudget, dxl2_tick_time, feetech_tick_time


def test_dxl2_error_byte() -> None:
    assert decode_dxl2_error(0) == Fault.NONE
    assert decode_dxl2_error(0x80) == Fault.HARDWARE_ALERT
    assert decode_dxl2_error(0x84) == Fault.HARDWARE_ALERT | Fault.RANGE
    assert decode_dxl2_error(0x07) == Fault.ACCESS
    assert decode_dxl2_error(0x03) == Fault.CHECKSUM_REJECTED


@pytest.mark.parametrize(
    ("bit", "fault"),
    [(0x01, Fault.INPUT_VOLTAGE), (0x04, Fault.OVERHEATING), (0x08, Fault.ENCODER),
     (0x10, Fault.ELECTRICAL_SHOCK), (0x20, Fault.OVERLOAD)],
)  # fmt: skip
def test_x_hardware_error_bits(bit: int, fault: Fault) -> None:
    assert decode_dxl_hardware_error(bit) == fault
    assert decode_dxl_hardware_error(0x02 | 0x40 | 0x80) == Fault.NONE  # unused bits


def test_feetech_status_bits_match_the_sdk_names() -> None:
    import importlib

    pph = importlib.import_module("scservo_sdk.protocol_packet_handler")

    assert decode_feetech_status(pph.ERRBIT_VOLTAGE) == Fault.INPUT_VOLTAGE
    assert decode_feetech_status(pph.ERRBIT_ANGLE) == Fault.ENCODER
    assert decode_feetech_status(pph.ERRBIT_OVERHEAT) == Fault.OVERHEATING
    assert decode_feetech_status(pph.ERRBIT_OVERELE) == Fault.OVERCURRENT
    assert decode_feetech_status(pph.ERRBIT_OVERLOAD) == Fault.OVERLOAD


def test_dxl1_error_bits_match_the_sdk() -> None:
    import importlib

    p1 = importlib.import_module("dynamixel_sdk.protocol1_packet_handler")

    assert decode_dxl1_error(p1.ERRBIT_VOLTAGE) == Fault.INPUT_VOLTAGE
    assert decode_dxl1_error(p1.ERRBIT_ANGLE) == Fault.ANGLE_LIMIT
    assert decode_dxl1_error(p1.ERRBIT_OVERHEAT) == Fault.OVERHEATING
    assert decode_dxl1_error(p1.ERRBIT_RANGE) == Fault.RANGE
    assert decode_dxl1_error(p1.ERRBIT_CHECKSUM) == Fault.CHECKSUM_REJECTED
    assert decode_dxl1_error(p1.ERRBIT_OVERLOAD) == Fault.OVERLOAD
    assert decode_dxl1_error(p1.ERRBIT_INSTRUCTION) == Fault.INSTRUCTION


def test_fault_names() -> None:
    assert (Fault.OVERLOAD | Fault.NO_REPLY).names() == ("overload", "no_reply")


@pytest.mark.parametrize(
    ("n", "rdt", "fast", "us"),
    [(4, 0.0, False, 1360), (4, 500e-6, False, 3360), (4, 0.0, True, 1160),
     (20, 500e-6, False, 15680), (20, 0.0, True, 4360), (6, 0.0, False, 1900)],
)  # fmt: skip
def test_tick_time_reproduces_protocol_md_table(n: int, rdt: float, fast: bool, us: int) -> None:
    assert dxl2_tick_time(n, 1_000_000, rdt, fast=fast) == pytest.approx(us * 1e-6)


def test_feetech_tick_time() -> None:
    assert feetech_tick_time(20, 1_000_000) == pytest.approx(5160e-6)
    assert feetech_tick_time(4, 1_000_000) == pytest.approx(1160e-6)


def test_timeout_budget_is_wire_plus_delay_plus_timeout() -> None:
    b = TimeoutBudget(1_000_000, return_delay=500e-6, timeout=1e-3)
    # ping: 10 B out, 14 B back, one status packet
    assert b.reply_timeout(10, 14) == pytest.approx(240e-6 + 500e-6 + 1e-3)
    assert b.reply_timeout(18, 4 * 21, replies=4) == pytest.approx(1020e-6 + 2e-3 + 1e-3)
