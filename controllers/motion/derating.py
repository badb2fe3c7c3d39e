"""Temperature and voltage derating with hysteresis, and torque limiting.

A :class:`Derating` maps a measured value per joint (temperature [°C], supply voltage [V]) to
a scale factor: 1 up to ``start``, falling linearly to 0 at ``shutdown``.  ``start <
shutdown`` derates on a *rising* value (temperature, over-voltage); ``start > shutdown`` on a
*falling* one (under-voltage).

Hysteresis is a play (backlash) operator of width ``hysteresis``: the value that drives the
scale follows a worsening measurement at once but a recovering one only after it has moved
back by ``hysteresis`` — so a sensor hovering near a threshold does not make the torque
flicker.  Reaching ``shutdown`` *trips* the joint: its scale stays 0 until :meth:`reset` is
called with the value back at ``start`` or better (a shutdown needs a decision, not a breeze).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .base import MotionError, Vector, as_vector

__all__ = ["Derating", "TorqueLimiter"]


class Derating:
    """Per-joint derating curve with hysteresis and a latched shutdown.

    Args:
        start: where derating begins (scale 1 on the good side), per joint or one value.
        shutdown: where the scale reaches 0 and the joint trips.
        hysteresis: play width (≥ 0, less than ``|shutdown − start|``), same unit.
        n: number of joints.
    """

    def __init__(
        self, start: npt.ArrayLike, shutdown: npt.ArrayLike, hysteresis: npt.ArrayLike, n: int
    ) -> None:
        s = as_vector(start, n, "derate start")
        z = as_vector(shutdown, n, "shutdown threshold")
        h = as_vector(hysteresis, n, "hysteresis")
        if np.any(s == z):
            raise MotionError("derate start and shutdown must differ")
        sign = np.where(z > s, 1.0, -1.0)
        if np.any((h < 0) | (h >= np.abs(z - s))):
            raise MotionError("hysteresis must be ≥ 0 and smaller than |shutdown − start|")
        # Work on a worsening-is-rising axis: x' = sign·x.
        self._sign = sign
        self._start = sign * s
        self._shutdown = sign * z
        self._width = self._shutdown - self._start
        self._h = h
        self._x = np.full(n, -np.inf)  # the play operator's output, on the rising axis
        self.tripped = np.zeros(n, dtype=bool)
        self.scale = np.ones(n)
        self._tmp = np.zeros(n)

    def update(self, value: Vector) -> Vector:
        """The scale factors (0…1) for the measured ``value`` (returns the internal buffer)."""
        x = self._tmp
        np.multiply(self._sign, value, out=x)
        # play operator: follow upward at once, downward only beyond the band
        np.maximum(self._x, x, out=self._x)
        np.minimum(self._x, x + self._h, out=self._x)
        self.tripped |= self._x >= self._shutdown
        np.subtract(self._shutdown, self._x, out=self.scale)
        self.scale /= self._width
        np.clip(self.scale, 0.0, 1.0, out=self.scale)
        self.scale[self.tripped] = 0.0
        return self.scale

    def reset(self) -> npt.NDArray[np.bool_]:
        """Clear the trip of every joint whose value is back at ``start`` or better.

        Returns:
            Which joints stay tripped.
        """
        self.tripped &= ~(self._x <= self._start)
        still: npt.NDArray[np.bool_] = self.tripped.copy()
        return still


class TorqueLimiter:
    """Clamp torques to ±(limit × scale); ``saturated`` tells which joints were clamped.

    Args:
        torque_limit: per-joint bound [N·m] (> 0).
    """

    def __init__(self, torque_limit: npt.ArrayLike, n: int) -> None:
        self.torque_limit = as_vector(torque_limit, n, "torque limits")
        if np.any(self.torque_limit <= 0):
            raise MotionError("torque limits must be > 0 N·m")
        self.torque = np.zeros(n)
        self.saturated = np.zeros(n, dtype=bool)
        self._bound = np.zeros(n)

    def apply(self, torque: Vector, scale: Vector | float = 1.0) -> Vector:
        """The clamped torques [N·m] (the internal buffer, overwritten next call)."""
        np.multiply(self.torque_limit, scale, out=self._bound)
        np.clip(torque, -self._bound, self._bound, out=self.torque)
        np.not_equal(self.torque, torque, out=self.saturated)
        return self.torque
