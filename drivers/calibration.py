"""What calibrating a joint does to its servo, through the drivers (no packet code of its own).

* :func:`shaft_angle` — the shaft's angle from the model's centre [rad] for a Present Position,
  in the factory frame (calibration first puts the servo's frame there: :func:`frame_resets`).
* :func:`frame_resets` — the factory values of the frame registers another tool (or an older
  calibration) may have left: Homing Offset 0, Drive Mode's reverse bit clear, Feetech Phase's
  direction bits clear.
* :func:`homing_offset_for` — the Homing Offset (Feetech: Ofs) that makes the servo read its
  centre at a joint's zero, where the model has one and can take it.
* :func:`write_eeprom` — EEPROM writes with torque off (Dynamixel refuses them with torque on)
  and Feetech's Lock opened around them, each read back.

The joint calibration stays the drivers' one convention (:mod:`.units`): the offset is the
*shaft's* angle at joint zero, whatever Homing Offset the servo counts in afterwards.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .errors import ConfigurationError
from .found_state import (
    DRIVE_MODE,
    DRIVE_MODE_REVERSE,
    HOMING_OFFSET_POSITION_MODE_MAX,
    PHASE,
    PHASE_REVERSE,
    FoundState,
)
from .models import ModelSpec
from .models import Protocol as WireProtocol
from .names import HOMING_OFFSET, LOCK, TORQUE_ENABLE
from .servo_bus import ServoBus
from .startup import RegisterWrite

__all__ = ["frame_resets", "homing_offset_for", "shaft_angle", "write_eeprom"]


def shaft_angle(model: ModelSpec, ticks: int) -> float:
    """Present Position ``ticks`` (factory frame, single turn) → shaft angle [rad] from the
    model's centre, not folded (0..4095 → −π..π on a 4096-tick servo)."""
    return (ticks - model.zero_ticks) * 2.0 * math.pi / model.ticks_per_rev


def frame_resets(found: FoundState, model: ModelSpec) -> list[RegisterWrite]:
    """The writes that put a servo's frame back to the factory's (empty: it is there)."""
    out: list[RegisterWrite] = []
    if found.homing_offset:
        out.append(RegisterWrite(HOMING_OFFSET, 0, f"Homing Offset {found.homing_offset} → 0"))
    if found.drive_mode is not None and found.drive_mode & DRIVE_MODE_REVERSE:
        value = found.drive_mode & ~DRIVE_MODE_REVERSE
        out.append(RegisterWrite(DRIVE_MODE, value, f"Drive Mode {found.drive_mode} → {value}"))
    if found.phase is not None and found.phase & PHASE_REVERSE:
        value = found.phase & ~PHASE_REVERSE
        out.append(RegisterWrite(PHASE, value, f"Phase {found.phase} → {value}"))
    return out


def homing_offset_for(model: ModelSpec, offset: float) -> int:
    """The raw Homing Offset that makes the servo read its centre when its shaft is at
    ``offset`` [rad] (the joint's zero): Dynamixel ``Present = actual + H`` → ``H = −offset``,
    Feetech ``Present = actual − Ofs`` → ``Ofs = +offset``, in ticks.

    Raises:
        ConfigurationError: the model has no Homing Offset, or it cannot take this one
            (Dynamixel X ignores more than ±1024 ticks in position mode; Feetech's is 11 bits).
    """
    if HOMING_OFFSET not in model.table:
        raise ConfigurationError(f"{model.name} has no Homing Offset register")
    ticks = round(offset * model.ticks_per_rev / (2.0 * math.pi))
    if model.protocol is WireProtocol.FEETECH:
        reg = model.table[HOMING_OFFSET]
        limit = (1 << reg.sign_bit) - 1 if reg.sign_bit else 2047
        if abs(ticks) > limit:
            raise ConfigurationError(
                f"{model.name}: a Homing Offset (Ofs) of {ticks} ticks is beyond its ±{limit}"
            )
        return ticks
    if abs(ticks) > HOMING_OFFSET_POSITION_MODE_MAX:
        degrees = HOMING_OFFSET_POSITION_MODE_MAX * 360.0 / model.ticks_per_rev
        raise ConfigurationError(
            f"{model.name}: the joint's zero is {abs(ticks)} ticks from the centre; a Homing "
            f"Offset beyond ±{HOMING_OFFSET_POSITION_MODE_MAX} (±{degrees:.0f}°) is ignored in "
            "position mode (e-Manual)"
        )
    return -ticks


def write_eeprom(bus: ServoBus, servo_id: int, writes: Sequence[RegisterWrite]) -> None:
    """Write EEPROM items of one servo: torque off first (read back), Feetech's Lock opened
    around the writes and closed after, each value read back.

    Raises:
        DriverError: a write refused or lost, or a value that does not read back.
    """
    if not writes:
        return
    model = bus.model(servo_id)
    if bus.read_register(servo_id, TORQUE_ENABLE):
        bus.write_register(servo_id, TORQUE_ENABLE, 0)
    unlock = model.protocol is WireProtocol.FEETECH and LOCK in model.table
    if unlock:
        bus.write_register(servo_id, LOCK, 0)
    try:
        for w in writes:
            bus.write_register(servo_id, w.name, w.value)
    finally:
        if unlock:
            bus.write_register(servo_id, LOCK, 1)
    for w in writes:
        got = bus.read_register(servo_id, w.name)
        if got != w.value:
            raise ConfigurationError(
                f"{w.name} reads {got} after writing {w.value} ({w.why})", servo_id=servo_id
            )
