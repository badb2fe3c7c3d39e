"""Unit conversions between raw register values and SI, per servo: the one joint calibration.

The convention (the rig config's ``offset``/``direction``/``gear_ratio`` of a joint, and what
the calibration tools write)::

    θ = unwrap(ticks − zero_ticks) · 2π / ticks_per_rev          servo shaft angle [rad]
    q = direction · (θ − offset) / gear_ratio                    joint position [rad or m]

``offset`` is the *servo's* shaft angle at joint zero [rad], measured from the model's centre
position (``zero_ticks``, 2048 on a 4096-tick servo).  It is what a calibration reads: put the
joint at its zero, read the shaft angle — one number that does not depend on ``direction`` or
``gear_ratio``, so fixing either later does not invalidate it.  ``gear_ratio`` is servo-shaft
turns per joint turn (a 2:1 belt reduction is 2.0); ``direction`` is +1 or −1.  Velocities
scale like positions without the offset, and power is conserved through the gear:
``τ_joint = direction · τ_servo · gear_ratio``; a position-loop stiffness at the joint is the
shaft's times ``gear_ratio²``.

``unwrap`` folds a single-turn reading into (−rev/2, rev/2] around ``zero_ticks`` so a shaft
range that crosses the encoder's 0/4095 seam reads continuously; multi-turn readings
(extended or current-based position) are used as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .errors import ConfigurationError

__all__ = ["JointCalibration", "UnitConverter"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class JointCalibration:
    """How a servo's shaft maps to its joint (see the module docstring for the convention).

    Attributes:
        offset: Servo shaft angle at joint zero [rad], from the model's centre position.
        direction: +1 or −1 (joint positive = shaft positive, or reversed).
        gear_ratio: Servo-shaft revolutions per joint revolution (> 0).
    """

    offset: float = 0.0
    direction: int = 1
    gear_ratio: float = 1.0

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise ConfigurationError(f"direction must be +1 or -1 (got {self.direction})")
        if not (self.gear_ratio > 0.0 and math.isfinite(self.gear_ratio)):
            raise ConfigurationError(
                f"gear_ratio must be a positive number (got {self.gear_ratio})"
            )
        if not math.isfinite(self.offset):
            raise ConfigurationError(f"offset must be finite (got {self.offset})")

    def joint_from_servo(self, theta: float) -> float:
        """Joint position [rad or m] for a shaft angle ``theta`` [rad]."""
        return self.direction * (theta - self.offset) / self.gear_ratio

    def servo_from_joint(self, q: float) -> float:
        """Shaft angle [rad] for a joint position ``q`` [rad or m]."""
        return self.direction * q * self.gear_ratio + self.offset

    def joint_torque(self, servo_torque: float) -> float:
        """Joint effort [N·m or N] for a torque at the servo's shaft [N·m]."""
        return self.direction * servo_torque * self.gear_ratio

    def joint_stiffness(self, servo_stiffness: float) -> float:
        """Stiffness at the joint [N·m/rad] for a position-loop stiffness at the shaft."""
        return servo_stiffness * self.gear_ratio * self.gear_ratio


@dataclass(frozen=True)
class UnitConverter:
    """Raw ↔ SI for one servo (one model and one joint calibration), in joint units.

    Attributes:
        ticks_per_rev: Position resolution [ticks/rev].
        calibration: Joint calibration.
        velocity_unit: One raw velocity unit at the shaft [rad/s].
        current_unit: One raw current unit [A] (``None``: no current reading).
        load_unit: One raw load unit [fraction of maximum torque].
        voltage_unit: One raw voltage unit [V].
        torque_constant: Output torque per current at the shaft [N·m/A] (``None``: unknown).
        zero_ticks: Raw position of the model's centre (shaft angle 0).
        multi_turn: The raw reading is multi-turn (extended position): do not unwrap.
    """

    ticks_per_rev: float
    calibration: JointCalibration
    velocity_unit: float
    current_unit: float | None
    load_unit: float
    voltage_unit: float
    torque_constant: float | None
    zero_ticks: int = 2048
    multi_turn: bool = False

    @property
    def joint_per_tick(self) -> float:
        """Joint radians per raw tick, with direction."""
        c = self.calibration
        return c.direction * (2.0 * math.pi / self.ticks_per_rev) / c.gear_ratio

    @property
    def joint_at_zero_ticks(self) -> float:
        """Joint position at ``zero_ticks`` [rad]: ``−direction · offset / gear_ratio``."""
        return self.calibration.joint_from_servo(0.0)

    def unwrap(self, ticks: int) -> float:
        """Raw position minus ``zero_ticks``, folded into (−rev/2, rev/2] unless multi-turn."""
        d = float(ticks - self.zero_ticks)
        if self.multi_turn:
            return d
        rev = self.ticks_per_rev
        return d - rev * math.ceil(d / rev - 0.5)

    def shaft_angle(self, ticks: int) -> float:
        """Raw present position → shaft angle from the model's centre [rad]."""
        return self.unwrap(ticks) * 2.0 * math.pi / self.ticks_per_rev

    def position(self, ticks: int) -> float:
        """Raw present position → joint position [rad]."""
        return self.calibration.joint_from_servo(self.shaft_angle(ticks))

    def position_ticks(self, position: float) -> int:
        """Joint position [rad] → raw goal position (nearest tick), before range checks."""
        theta = self.calibration.servo_from_joint(position)
        ticks = self.zero_ticks + theta * self.ticks_per_rev / (2.0 * math.pi)
        if not self.multi_turn:
            rev = self.ticks_per_rev
            wrapped = round(ticks % rev)  # a single-turn goal lives in [0, rev) ...
            return 0 if wrapped >= rev else wrapped  # ... also after rounding (4095.6 → 0)
        return round(ticks)

    def velocity(self, raw: int) -> float:
        """Raw present velocity (already signed) → joint velocity [rad/s]."""
        c = self.calibration
        return c.direction * raw * self.velocity_unit / c.gear_ratio

    def velocity_raw(self, velocity: float) -> int:
        """Joint velocity [rad/s] → raw (signed) velocity."""
        c = self.calibration
        return round(velocity * c.gear_ratio / (c.direction * self.velocity_unit))

    def current(self, raw: int) -> float:
        """Raw present current (signed) → motor current in the joint's sign convention [A];
        NaN without a current sensor."""
        if self.current_unit is None:
            return math.nan
        return self.calibration.direction * raw * self.current_unit

    def current_raw(self, current: float) -> int:
        """Current [A] (joint sign convention) → raw goal current."""
        if self.current_unit is None:
            raise ConfigurationError("this model has no current command")
        return round(current / (self.calibration.direction * self.current_unit))

    @property
    def torque_per_raw_current(self) -> float:
        """Joint torque per raw current unit [N·m] (NaN without a sensor or torque constant)."""
        if self.torque_constant is None or self.current_unit is None:
            return math.nan
        c = self.calibration
        return c.direction * self.current_unit * self.torque_constant * c.gear_ratio

    def torque(self, raw_current: int) -> float:
        """Raw current → joint torque [N·m] via the torque constant and the gear ratio;
        NaN without a current sensor or torque constant."""
        if self.torque_constant is None:
            return math.nan
        return self.current(raw_current) * self.torque_constant * self.calibration.gear_ratio

    def current_for_torque(self, torque: float) -> float:
        """Joint torque [N·m] → motor current [A] (needs a torque constant)."""
        if self.torque_constant is None:
            raise ConfigurationError("no torque constant for this servo: configure one")
        return torque / (self.torque_constant * self.calibration.gear_ratio)

    def load(self, raw: int) -> float:
        """Raw present load (signed) → fraction of maximum torque, joint sign convention."""
        return self.calibration.direction * raw * self.load_unit

    def voltage(self, raw: int) -> float:
        """Raw input voltage → [V]."""
        return raw * self.voltage_unit

    @staticmethod
    def temperature(raw: int) -> float:
        """Raw temperature → [°C] (1 °C per unit on every supported model)."""
        return float(raw)

    def positions(self, ticks: npt.ArrayLike) -> FloatArray:
        """Vectorised :meth:`position`."""
        t = np.asarray(ticks, dtype=np.float64)
        d = t - self.zero_ticks
        if not self.multi_turn:
            rev = self.ticks_per_rev
            d = d - rev * np.ceil(d / rev - 0.5)
        return np.asarray(self.joint_at_zero_ticks + self.joint_per_tick * d, dtype=np.float64)
