"""Unit conversions between raw register values and SI, per servo.

Joint angle from raw position::

    q = offset + direction · unwrap(ticks − zero_ticks) · (2π / ticks_per_rev) / gear_ratio

``unwrap`` folds a single-turn reading into (−rev/2, rev/2] around ``zero_ticks`` so a joint
whose range crosses the encoder's 0/4095 seam reads continuously; multi-turn readings
(Dynamixel extended position) are used as they are.  ``gear_ratio`` is servo-shaft turns per
joint turn (a 2:1 belt reduction is 2.0); ``direction`` is +1 or −1.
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
    """How a servo's shaft maps to its joint.

    Attributes:
        zero_ticks: Raw position at which the joint angle equals ``offset``.
        direction: +1 or −1 (joint positive = shaft positive, or reversed).
        gear_ratio: Servo-shaft revolutions per joint revolution (> 0).
        offset: Joint angle at ``zero_ticks`` [rad].
        multi_turn: The raw reading is multi-turn (extended position): do not unwrap.
    """

    zero_ticks: int = 2048
    direction: int = 1
    gear_ratio: float = 1.0
    offset: float = 0.0
    multi_turn: bool = False

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise ConfigurationError(f"direction must be +1 or -1 (got {self.direction})")
        if not (self.gear_ratio > 0.0 and math.isfinite(self.gear_ratio)):
            raise ConfigurationError(
                f"gear_ratio must be a positive number (got {self.gear_ratio})"
            )
        if not math.isfinite(self.offset):
            raise ConfigurationError(f"offset must be finite (got {self.offset})")


@dataclass(frozen=True)
class UnitConverter:
    """Raw ↔ SI for one servo (one model and one joint calibration).

    Attributes:
        ticks_per_rev: Position resolution [ticks/rev].
        calibration: Joint calibration.
        velocity_unit: One raw velocity unit at the shaft [rad/s].
        current_unit: One raw current unit [A] (``None``: no current reading).
        load_unit: One raw load unit [fraction of maximum torque].
        voltage_unit: One raw voltage unit [V].
        torque_constant: Output torque per current at the shaft [N·m/A] (``None``: unknown).
    """

    ticks_per_rev: float
    calibration: JointCalibration
    velocity_unit: float
    current_unit: float | None
    load_unit: float
    voltage_unit: float
    torque_constant: float | None

    @property
    def _k(self) -> float:
        """Joint radians per raw tick, with direction."""
        c = self.calibration
        return c.direction * (2.0 * math.pi / self.ticks_per_rev) / c.gear_ratio

    def unwrap(self, ticks: int) -> float:
        """Raw position minus ``zero_ticks``, folded into (−rev/2, rev/2] unless multi-turn."""
        d = float(ticks - self.calibration.zero_ticks)
        if self.calibration.multi_turn:
            return d
        rev = self.ticks_per_rev
        return d - rev * math.ceil(d / rev - 0.5)

    def position(self, ticks: int) -> float:
        """Raw present position → joint angle [rad]."""
        return self.calibration.offset + self._k * self.unwrap(ticks)

    def position_ticks(self, position: float) -> int:
        """Joint angle [rad] → raw goal position (nearest tick), before range checks."""
        c = self.calibration
        d = (position - c.offset) / self._k
        ticks = c.zero_ticks + d
        if not c.multi_turn:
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
        d = t - self.calibration.zero_ticks
        if not self.calibration.multi_turn:
            rev = self.ticks_per_rev
            d = d - rev * np.ceil(d / rev - 0.5)
        return np.asarray(self.calibration.offset + self._k * d, dtype=np.float64)
