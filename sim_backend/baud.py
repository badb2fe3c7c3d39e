"""Baud Rate item values of each family, in [bit/s]."""

from __future__ import annotations

__all__ = ["baud_index", "baud_of"]

DXL2_BAUD = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
             6: 4_000_000, 7: 4_500_000}  # fmt: skip
# LeRobot's STS/SCS table (Feetech's own wiki gives 76800/57600/38400 for 5..7: PROTOCOL.md §4.3).
FEETECH_BAUD = {0: 1_000_000, 1: 500_000, 2: 250_000, 3: 128_000, 4: 115_200, 5: 57_600,
                6: 38_400, 7: 19_200}  # fmt: skip


def baud_of(family: str, value: int) -> float:
    """The bit rate [bit/s] that Baud Rate item ``value`` selects (Protocol 1.0: 2 M/(v+1))."""
    if family == "dxl1":
        return 2_000_000 / (value + 1)
    table = DXL2_BAUD if family == "dxl2" else FEETECH_BAUD
    return float(table.get(value, 0))


def baud_index(family: str, baudrate: float) -> int | None:
    """The Baud Rate item value closest to ``baudrate`` within 3 %, or ``None``."""
    if family == "dxl1":
        value = round(2_000_000 / baudrate) - 1
        candidates = [value] if 0 <= value <= 254 else []
    else:
        candidates = list((DXL2_BAUD if family == "dxl2" else FEETECH_BAUD).keys())
    for value in candidates:
        rate = baud_of(family, value)
        if rate and abs(rate - baudrate) <= 0.03 * baudrate:
            return value
    return None
