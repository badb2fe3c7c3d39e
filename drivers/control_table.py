"""Control tables: which register lives where, how wide it is, and how its bytes encode a number.

Dynamixel tables are read from the ``.model`` files that dynamixel-sdk ships
(``dynamixel_easy_sdk/control_table/*.model``, via :mod:`importlib.resources`); they are not
retyped here.  Tables the SDK does not ship (Feetech STS/SCS, Dynamixel AX-12A) are data in
:mod:`motiond.drivers.tables`.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources

from .errors import ConfigurationError, UnknownRegister
from .names import (
    BUS_WATCHDOG,
    GOAL_CURRENT,
    GOAL_POSITION,
    GOAL_PWM,
    GOAL_VELOCITY,
    HOMING_OFFSET,
    MAX_POSITION_LIMIT,
    MIN_POSITION_LIMIT,
    POSITION_TRAJECTORY,
    PRESENT_CURRENT,
    PRESENT_LOAD,
    PRESENT_POSITION,
    PRESENT_PWM,
    PRESENT_VELOCITY,
    VELOCITY_TRAJECTORY,
)

__all__ = [
    "ByteOrder",
    "ControlTable",
    "Encoding",
    "Register",
    "dynamixel_model_files",
    "load_dynamixel_model",
]


class ByteOrder(enum.Enum):
    """Byte order of multi-byte registers: Dynamixel and Feetech STS are little-endian,
    Feetech SCS (potentiometer servos) big-endian."""

    LITTLE = "little"
    BIG = "big"


class Encoding(enum.Enum):
    """How a register's raw bits represent an integer."""

    UNSIGNED = "unsigned"
    TWOS_COMPLEMENT = "twos_complement"
    SIGN_MAGNITUDE = "sign_magnitude"


@dataclass(frozen=True)
class Register:
    """One control-table item.

    Attributes:
        name: The item's name as the vendor spells it (``"Present Position"``).
        address: First byte's address.
        size: Width [bytes]: 1, 2 or 4.
        encoding: How the raw bits map to an integer.
        sign_bit: The direction bit for sign-magnitude registers (Feetech), else 0.
    """

    name: str
    address: int
    size: int
    encoding: Encoding = Encoding.UNSIGNED
    sign_bit: int = 0

    def decode(self, data: bytes | bytearray | memoryview, order: ByteOrder) -> int:
        """Raw bytes (exactly ``size`` of them) → the register's integer value."""
        if len(data) != self.size:
            raise ValueError(f"{self.name}: expected {self.size} bytes, got {len(data)}")
        raw = int.from_bytes(data, order.value)
        return decode_raw(raw, self)

    def encode(self, value: int, order: ByteOrder) -> bytes:
        """The register's integer value → raw bytes; raises ``ValueError`` if it does not fit."""
        return encode_raw(value, self).to_bytes(self.size, order.value)


def decode_raw(raw: int, reg: Register) -> int:
    """Unsigned raw bits → signed value according to the register's encoding."""
    if reg.encoding is Encoding.TWOS_COMPLEMENT:
        bits = 8 * reg.size
        return raw - (1 << bits) if raw & (1 << (bits - 1)) else raw
    if reg.encoding is Encoding.SIGN_MAGNITUDE:
        mask = 1 << reg.sign_bit
        magnitude = raw & (mask - 1)
        return -magnitude if raw & mask else magnitude
    return raw


def encode_raw(value: int, reg: Register) -> int:
    """Signed value → unsigned raw bits; ``ValueError`` (naming the register) if out of range."""
    bits = 8 * reg.size
    if reg.encoding is Encoding.TWOS_COMPLEMENT:
        lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
        if not lo <= value <= hi:
            raise ValueError(f"{reg.name}: {value} out of range [{lo}, {hi}]")
        return value & ((1 << bits) - 1)
    if reg.encoding is Encoding.SIGN_MAGNITUDE:
        limit = (1 << reg.sign_bit) - 1
        if not -limit <= value <= limit:
            raise ValueError(f"{reg.name}: {value} out of range [{-limit}, {limit}]")
        return (-value | (1 << reg.sign_bit)) if value < 0 else value
    if not 0 <= value < (1 << bits):
        raise ValueError(f"{reg.name}: {value} out of range [0, {(1 << bits) - 1}]")
    return value


class ControlTable:
    """A model's registers by name, with the byte order of its family."""

    def __init__(self, model: str, registers: Iterable[Register], order: ByteOrder) -> None:
        self.model = model
        self.order = order
        self._registers: dict[str, Register] = {}
        for reg in registers:
            # The .model files list a few aliases twice (Indirect Address Write/Read); first wins.
            self._registers.setdefault(reg.name, reg)

    def __contains__(self, name: object) -> bool:
        return name in self._registers

    def __getitem__(self, name: str) -> Register:
        try:
            return self._registers[name]
        except KeyError:
            raise UnknownRegister(
                f"{self.model} has no register {name!r}; it has: {', '.join(self.names())}"
            ) from None

    def get(self, name: str) -> Register | None:
        """The register called ``name``, or ``None``."""
        return self._registers.get(name)

    def names(self) -> list[str]:
        """Register names in address order."""
        return [r.name for r in sorted(self._registers.values(), key=lambda r: r.address)]

    def registers(self) -> list[Register]:
        """All registers in address order."""
        return sorted(self._registers.values(), key=lambda r: r.address)

    def span(self, first: str, last: str) -> tuple[int, int]:
        """``(address, length)`` of the contiguous block from register ``first`` to ``last``."""
        a, b = self[first], self[last]
        return a.address, b.address + b.size - a.address


# Dynamixel items that hold signed (two's complement) values; the .model files mark only a few.
_DXL_SIGNED = {
    HOMING_OFFSET,
    GOAL_PWM,
    GOAL_CURRENT,
    GOAL_VELOCITY,
    GOAL_POSITION,
    PRESENT_PWM,
    PRESENT_CURRENT,
    PRESENT_LOAD,
    PRESENT_VELOCITY,
    PRESENT_POSITION,
    VELOCITY_TRAJECTORY,
    POSITION_TRAJECTORY,
    MIN_POSITION_LIMIT,
    MAX_POSITION_LIMIT,
}

# Spelling differences between the SDK's files, normalised so callers use one name.
_DXL_ALIASES = {"BUS Watchdog": BUS_WATCHDOG}

_MODEL_PACKAGE = "dynamixel_easy_sdk"
_MODEL_DIR = "control_table"


def dynamixel_model_files() -> Mapping[int, str]:
    """Model number → ``.model`` file name, from the SDK's ``dynamixel.model`` index."""
    text = (resources.files(_MODEL_PACKAGE) / _MODEL_DIR / "dynamixel.model").read_text("utf-8")
    index: dict[int, str] = {}
    for line in text.splitlines()[1:]:
        parts = line.strip().split("\t")
        if len(parts) >= 2 and parts[0].isdigit():
            index[int(parts[0])] = parts[1]
    return index


def load_dynamixel_model(file_name: str, model: str) -> ControlTable:
    """Parse one SDK ``.model`` file's ``[control table]`` section into a :class:`ControlTable`.

    Args:
        file_name: E.g. ``"xl330_m288.model"``.
        model: The name to give the table (used in error messages).

    Raises:
        ConfigurationError: The file is missing or malformed (the installed SDK is unusable).
    """
    path = resources.files(_MODEL_PACKAGE) / _MODEL_DIR / file_name
    try:
        text = path.read_text("utf-8")
    except OSError as exc:
        raise ConfigurationError(
            f"dynamixel-sdk control table {file_name} not found; reinstall dynamixel-sdk>=4.1"
        ) from exc
    regs: list[Register] = []
    in_table = False
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        if line.startswith("["):
            in_table = line == "[control table]"
            continue
        if not in_table or line.startswith("Address"):
            continue
        parts = line.split("\t")
        try:
            address, size, name = int(parts[0]), int(parts[1]), parts[2].strip()
        except (IndexError, ValueError):
            raise ConfigurationError(
                f"{file_name}:{lineno}: malformed control-table line"
            ) from None
        name = _DXL_ALIASES.get(name, name)
        enc = Encoding.TWOS_COMPLEMENT if name in _DXL_SIGNED else Encoding.UNSIGNED
        regs.append(Register(name, address, size, enc))
    if not regs:
        raise ConfigurationError(f"{file_name}: no [control table] section")
    return ControlTable(model, regs, ByteOrder.LITTLE)
