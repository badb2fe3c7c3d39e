"""What to write to each servo at start-up, as data: a plan of register writes.

Planning is pure (config + model → writes) so it is tested without a bus; the bus executes the
plan, skipping registers that already hold the value (EEPROM wears, and an unchanged EEPROM
needs no torque-off), with Feetech's Lock opened around EEPROM writes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .bus import BusConfig, ServoConfig
from .errors import ConfigurationError
from .family import family_of
from .models import CommandMode, ModelSpec
from .names import (
    CURRENT_LIMIT,
    MAX_POSITION_LIMIT,
    MIN_POSITION_LIMIT,
    OPERATING_MODE,
    PROFILE_ACCELERATION,
    RETURN_DELAY_TIME,
    SHUTDOWN,
    TORQUE_ENABLE,
)
from .units import JointCalibration, UnitConverter

__all__ = ["RegisterWrite", "converter_for", "is_eeprom", "plan_configuration"]

RETURN_DELAY_UNIT = 2e-6  # [s] per raw unit (Dynamixel; Feetech uses the same)
WATCHDOG_UNIT = 0.020  # [s]


@dataclass(frozen=True)
class RegisterWrite:
    """One register to set.

    Attributes:
        name: Register name.
        value: Decoded integer value.
        why: What it is for (appears in error messages).
    """

    name: str
    value: int
    why: str


def is_eeprom(model: ModelSpec, name: str) -> bool:
    """EEPROM items sit below Torque Enable on every supported family (writes need torque off)."""
    return model.table[name].address < model.table[TORQUE_ENABLE].address


def converter_for(cfg: ServoConfig, model: ModelSpec) -> UnitConverter:
    """The unit converter of a configured servo (model defaults where the config is silent)."""
    return UnitConverter(
        ticks_per_rev=model.ticks_per_rev,
        calibration=cfg.calibration or JointCalibration(),
        velocity_unit=model.velocity_unit,
        current_unit=model.current_unit,
        load_unit=model.load_unit,
        voltage_unit=model.voltage_unit,
        torque_constant=cfg.torque_constant
        if cfg.torque_constant is not None
        else model.torque_constant,
        zero_ticks=model.zero_ticks,
        multi_turn=cfg.mode in (CommandMode.EXTENDED_POSITION, CommandMode.CURRENT_BASED_POSITION),
    )


def _limit_ticks(cfg: ServoConfig, model: ModelSpec, conv: UnitConverter) -> tuple[int, int]:
    lo = cfg.min_position if cfg.min_position is not None else -math.inf
    hi = cfg.max_position if cfg.max_position is not None else math.inf
    if lo >= hi:
        raise ConfigurationError(
            f"min_position {lo} must be below max_position {hi} [rad]", servo_id=cfg.servo_id
        )
    ends = []
    for q, default in ((lo, None), (hi, None)):
        del default
        ends.append(conv.position_ticks(q) if math.isfinite(q) else None)
    a, b = ends
    d = conv.calibration.direction
    # map joint-space ends to raw min/max (direction may swap them)
    raw_lo, raw_hi = (a, b) if d > 0 else (b, a)
    tmin = model.position_min_ticks if raw_lo is None else raw_lo
    tmax = model.position_max_ticks if raw_hi is None else raw_hi
    if not model.position_min_ticks <= tmin < tmax <= model.position_max_ticks:
        raise ConfigurationError(
            f"joint limits [{cfg.min_position}, {cfg.max_position}] rad map to raw "
            f"[{tmin}, {tmax}], outside the servo's range [{model.position_min_ticks}, "
            f"{model.position_max_ticks}] or across its 0/{model.position_max_ticks} seam; "
            "recalibrate the joint's offset or use extended-position mode",
            servo_id=cfg.servo_id,
        )
    return tmin, tmax


def plan_configuration(cfg: ServoConfig, model: ModelSpec, bus: BusConfig) -> list[RegisterWrite]:
    """The register writes that put one servo in the configured state (torque stays off).

    Raises:
        ConfigurationError: A setting the model cannot take (mode, limits, gains), naming the
            servo, the setting and the valid choices.
    """
    t = model.table
    sid = cfg.servo_id
    caps = model.capabilities
    conv = converter_for(cfg, model)
    family = family_of(model.protocol)
    plan: list[RegisterWrite] = []
    if cfg.mode not in caps.modes:
        valid = ", ".join(sorted(m.value for m in caps.modes))
        raise ConfigurationError(
            f"{model.name} has no {cfg.mode.value} mode (it has: {valid})", servo_id=sid
        )
    rdt = round(bus.return_delay / RETURN_DELAY_UNIT)
    if not 0 <= rdt <= 254:
        raise ConfigurationError(f"return_delay must be 0..508 µs (got {bus.return_delay} s)")
    if RETURN_DELAY_TIME in t:
        plan.append(RegisterWrite(RETURN_DELAY_TIME, rdt, "return delay"))
    if OPERATING_MODE in t:
        value = family.mode_values[cfg.mode]
        plan.append(RegisterWrite(OPERATING_MODE, value, f"{cfg.mode.value} mode"))
    if cfg.mode in (CommandMode.POSITION,) and MIN_POSITION_LIMIT in t:
        tmin, tmax = _limit_ticks(cfg, model, conv)
        plan.append(RegisterWrite(MIN_POSITION_LIMIT, tmin, "lower position limit"))
        plan.append(RegisterWrite(MAX_POSITION_LIMIT, tmax, "upper position limit"))
    if cfg.shutdown is not None:
        if SHUTDOWN not in t:
            raise ConfigurationError(f"{model.name} has no Shutdown register", servo_id=sid)
        plan.append(RegisterWrite(SHUTDOWN, cfg.shutdown, "shutdown mask"))
    if cfg.current_limit is not None:
        if CURRENT_LIMIT not in t or model.current_unit is None:
            raise ConfigurationError(f"{model.name} has no current limit", servo_id=sid)
        plan.append(
            RegisterWrite(
                CURRENT_LIMIT, round(cfg.current_limit / model.current_unit), "current limit"
            )
        )
    for name, value in cfg.gains.items():
        if name not in t:
            gains = [n for n in t.names() if "Gain" in n]
            raise ConfigurationError(
                f"{model.name} has no register {name!r}; its gains are: {', '.join(gains)}",
                servo_id=sid,
            )
        plan.append(RegisterWrite(name, int(value), "gain"))
    velocity_register = family.profile_velocity_register
    required = family.profile_registers_required
    if cfg.profile_velocity is not None and (required or velocity_register in t):
        raw = round(cfg.profile_velocity / model.velocity_unit)
        plan.append(RegisterWrite(velocity_register, raw, "profile velocity"))
    if cfg.profile_acceleration is not None and (required or PROFILE_ACCELERATION in t):
        raw = round(cfg.profile_acceleration / family.profile_acceleration_unit)
        if family.profile_acceleration_max is not None:
            raw = min(raw, family.profile_acceleration_max)
        plan.append(RegisterWrite(PROFILE_ACCELERATION, raw, "profile acceleration"))
    for w in plan:  # every value must fit its register before anything is sent
        try:
            t[w.name].encode(w.value, t.order)
        except ValueError as exc:
            raise ConfigurationError(f"{w.why}: {exc}", servo_id=sid) from None
    return plan
