"""The servo inspector's view of a control table (``motiond servo``): each item's name, address,
size, area (EEPROM / RAM), access, unit (SI per raw unit) and raw range, from the drivers' own
tables (:mod:`.control_table`, :mod:`.tables`) and model catalogue (:mod:`.models`) — and the
checks a write passes before it is sent: a known, writable item; a raw value in range; no
EEPROM write while torque is on (Dynamixel refuses it with an Access Error; on Feetech motiond
refuses it too, and opens Lock around the write so that it persists).

Units: positions (Present/Goal Position, the position limits) read as the shaft's angle from
the model's centre [rad]; Homing Offset as an angle [rad]; velocities [rad/s]; currents [A];
voltages [V]; temperatures [°C]; Return Delay Time [s] (2 µs units); Bus Watchdog [s] (20 ms
units); Profile Acceleration [rad/s²]. Other items are raw numbers. Ranges are the register's
encoding (width, sign) narrowed where the drivers know the model's: Goal Position and the position
limits to the single-turn range (motiond runs position mode; extended-position goals are not
offered), IDs, Torque Enable.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

from .errors import ConfigurationError, UnknownRegister
from .family import family_of
from .models import ModelSpec
from .models import Protocol as WireProtocol
from .names import (
    BUS_WATCHDOG,
    GOAL_POSITION,
    HOMING_OFFSET,
    MAX_POSITION_LIMIT,
    MIN_POSITION_LIMIT,
    PRESENT_POSITION,
    RETURN_DELAY_TIME,
    SERVO_ID,
    TORQUE_ENABLE,
)

__all__ = ["ItemInfo", "find_item", "item_info", "item_table", "raw_from_text"]

_ABSOLUTE_POSITIONS = (PRESENT_POSITION, GOAL_POSITION, MIN_POSITION_LIMIT, MAX_POSITION_LIMIT,
                       "Position Trajectory")  # fmt: skip
_VELOCITIES = ("Present Velocity", "Goal Velocity", "Profile Velocity", "Velocity Limit",
               "Velocity Trajectory", "Moving Speed", "Present Speed")  # fmt: skip
_CURRENTS = ("Present Current", "Goal Current", "Current Limit")
_VOLTAGES = ("Present Input Voltage", "Max Voltage Limit", "Min Voltage Limit",
             "Present Voltage")  # fmt: skip
_TEMPERATURES = ("Present Temperature", "Temperature Limit")
_READ_ONLY = ("Model Number", "Model Information", "Firmware Version", "Firmware Major",
              "Firmware Minor", "Moving", "Moving Status", "Realtime Tick", "Registered",
              "Hardware Error Status", "Registered Instruction", "Backup Ready",
              "Velocity Trajectory", "Position Trajectory")  # fmt: skip


@dataclass(frozen=True)
class ItemInfo:
    """One control-table item as the inspector shows it.

    Attributes:
        name: The item's name (the Dynamixel spelling on every family).
        address: First byte's address.
        size: Width [bytes].
        eeprom: In the EEPROM area (kept over power cycles; written with torque off).
        writable: The host may write it.
        unit: The SI unit of :attr:`per_raw` (``""``: a raw number).
        per_raw: SI value of one raw unit, or None (raw only).
        centre: Raw value at SI 0 for absolute positions (the model's centre), else 0.
        low: Lowest raw value it takes.
        high: Highest raw value it takes.
    """

    name: str
    address: int
    size: int
    eeprom: bool
    writable: bool
    unit: str
    per_raw: float | None
    centre: int
    low: int
    high: int

    def si(self, raw: int) -> float | None:
        """The raw value in SI (None: the item has no unit)."""
        if self.per_raw is None:
            return None
        return (raw - self.centre) * self.per_raw

    def raw(self, si: float) -> int:
        """The raw value nearest an SI value.

        Raises:
            ConfigurationError: the item has no unit.
        """
        if self.per_raw is None:
            raise ConfigurationError(f"{self.name} takes a raw number, not a value in SI")
        return round(si / self.per_raw) + self.centre


def _unit(model: ModelSpec, name: str) -> tuple[str, float | None, int]:
    rad_per_tick = 2.0 * math.pi / model.ticks_per_rev
    if name in _ABSOLUTE_POSITIONS:
        return "rad", rad_per_tick, model.zero_ticks
    if name == HOMING_OFFSET:
        return "rad", rad_per_tick, 0
    if name in _VELOCITIES:
        return "rad/s", model.velocity_unit, 0
    if name in _CURRENTS and model.current_unit is not None:
        return "A", model.current_unit, 0
    if name in _VOLTAGES:
        return "V", model.voltage_unit, 0
    if name in _TEMPERATURES:
        return "°C", 1.0, 0
    if name == RETURN_DELAY_TIME:
        return "s", 2e-6, 0
    if name == BUS_WATCHDOG:
        return "s", 0.020, 0
    if name == "Profile Acceleration":
        return "rad/s²", family_of(model.protocol).profile_acceleration_unit, 0
    return "", None, 0


def item_info(model: ModelSpec, name: str) -> ItemInfo:
    """The inspector's view of one item of ``model``.

    Raises:
        UnknownRegister: no such item (see :func:`find_item` for the nearest names).
    """
    reg = model.table[name]
    bits = 8 * reg.size
    if reg.encoding.value == "twos_complement":
        low, high = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    elif reg.encoding.value == "sign_magnitude":
        low, high = -((1 << reg.sign_bit) - 1), (1 << reg.sign_bit) - 1
    else:
        low, high = 0, (1 << bits) - 1
    if name in (GOAL_POSITION, MIN_POSITION_LIMIT, MAX_POSITION_LIMIT):
        # single-turn position mode (motiond's): extended-position goals are not offered
        low, high = model.position_min_ticks, model.position_max_ticks
    if name == SERVO_ID:
        high = 252 if model.protocol is WireProtocol.DYNAMIXEL_2 else 253
    if name == TORQUE_ENABLE:
        high = 1
    eeprom = TORQUE_ENABLE in model.table and reg.address < model.table[TORQUE_ENABLE].address
    writable = not (name.startswith("Present ") or name in _READ_ONLY)
    unit, per_raw, centre = _unit(model, name)
    return ItemInfo(name, reg.address, reg.size, eeprom, writable, unit, per_raw, centre, low,
                    high)  # fmt: skip


def item_table(model: ModelSpec) -> list[ItemInfo]:
    """Every item of ``model``'s control table, in address order."""
    return [item_info(model, r.name) for r in model.table.registers()]


def _key(text: str) -> str:
    return "".join(ch for ch in text.lower() if ch.isalnum())


def find_item(model: ModelSpec, text: str) -> ItemInfo:
    """The item ``text`` names: its exact name, or any spelling of it (``homing_offset``,
    ``Homing-Offset``, ``HOMING OFFSET``).

    Raises:
        UnknownRegister: no such item, with the nearest names.
    """
    names = model.table.names()
    by_key = {_key(n): n for n in names}
    name = text if text in model.table else by_key.get(_key(text))
    if name is None:
        near = difflib.get_close_matches(_key(text), list(by_key), n=3, cutoff=0.5)
        hint = (
            f"; did you mean {', '.join(repr(by_key[k]) for k in near)}?"
            if near
            else "; `motiond servo CONFIG table JOINT` lists them"
        )
        raise UnknownRegister(f"{model.name} has no item {text!r}{hint}")
    return item_info(model, name)


_SUFFIXES = {
    "deg": ("rad", math.pi / 180.0),
    "rad": ("rad", 1.0),
    "rpm": ("rad/s", 2.0 * math.pi / 60.0),
    "rad/s": ("rad/s", 1.0),
    "mA": ("A", 1e-3),
    "A": ("A", 1.0),
    "V": ("V", 1.0),
    "C": ("°C", 1.0),
    "us": ("s", 1e-6),
    "ms": ("s", 1e-3),
    "s": ("s", 1.0),
}


def raw_from_text(info: ItemInfo, text: str) -> int:
    """The raw value a written value means: a bare integer is raw; a number with a unit
    (``30deg``, ``0.5rad``, ``1.2A``, ``500us``, ``100ms``) is converted with the item's scale.

    Raises:
        ConfigurationError: not a number, a unit the item does not take, or out of range (the
            item's raw range and its SI equivalent).
    """
    value = text.strip()
    raw: int | None = None
    for suffix in sorted(_SUFFIXES, key=len, reverse=True):
        if value.endswith(suffix) and value[: -len(suffix)].strip():
            unit, factor = _SUFFIXES[suffix]
            if unit != info.unit:
                takes = f"values in {info.unit}" if info.unit else "a raw number"
                raise ConfigurationError(f"{info.name} takes {takes}, not {suffix} ({text!r})")
            try:
                number = float(value[: -len(suffix)])
            except ValueError:
                raise ConfigurationError(f"{info.name}: {text!r} is not a number") from None
            if not math.isfinite(number):
                raise ConfigurationError(f"{info.name}: {text!r} is not finite")
            raw = info.raw(number * factor)
            break
    if raw is None:
        try:
            raw = int(value, 0)
        except ValueError:
            raise ConfigurationError(
                f"{info.name}: {text!r} is neither a raw integer nor a value with a unit"
                + (f" (e.g. in {info.unit})" if info.unit else "")
            ) from None
    if not info.low <= raw <= info.high:
        span = f"raw {info.low}..{info.high}"
        lo, hi = info.si(info.low), info.si(info.high)
        if lo is not None and hi is not None:
            span += f" = {lo:.6g}..{hi:.6g} {info.unit}"
        raise ConfigurationError(f"{info.name}: {text} (raw {raw}) is out of range ({span})")
    return raw
