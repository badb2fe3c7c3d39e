"""Smooth a Cartesian target toward its goal under speed and acceleration bounds (IK feed).

Each tick the smoothed target moves toward the goal with the *braking-law* velocity

    v_des = ê · min(v_max, √(2·a_max·|e|), k·|e|)

(``e`` the remaining error): the speed from which it can still stop at the goal, capped by
the speed bound and, near the goal, by a first-order approach of rate ``k`` (no chatter).
The velocity then moves toward ``v_des`` by at most ``a_max·dt``.  The new velocity is a
convex combination of the old one and ``v_des``, so ``|v| ≤ v_max`` and ``|Δv| ≤ a_max·dt``
hold exactly every step (as vector norms).  Orientation is handled the same way on the
rotation vector of the remaining rotation (world frame), integrated with the exponential map.
A step longer than ``0.5/k`` is split into sub-steps so the approach stays monotone.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from .base import MotionError, Vector, as_vector
from .quaternion import (
    quaternion_conjugate,
    quaternion_exp,
    quaternion_log,
    quaternion_multiply,
)

__all__ = ["PointSmoother", "PoseSmoother"]


def _check_positive(**values: float) -> None:
    for name, v in values.items():
        if not (math.isfinite(v) and v > 0.0):
            raise MotionError(f"{name} must be a finite number > 0 (got {v!r})")


def _braking_step(e: Vector, v: Vector, vmax: float, amax: float, k: float, dt: float) -> Vector:
    """The new velocity toward the error ``e`` (vector) from velocity ``v``."""
    dist = math.sqrt(float(e @ e))
    if dist > 0.0:
        speed = min(vmax, math.sqrt(2.0 * amax * dist), k * dist)
        v_des = e * (speed / dist)
    else:
        v_des = np.zeros_like(e)
    dv = v_des - v
    n = math.sqrt(float(dv @ dv))
    lim = amax * dt
    if n > lim:
        dv *= lim / n
    return v + dv


class PointSmoother:
    """A point [m] following its goal with bounded speed [m/s] and acceleration [m/s²].

    Args:
        position: the start point [m] (e.g. the frame's present position: no jump).
        max_speed: speed bound [m/s].
        max_acceleration: acceleration bound [m/s²].
        gain: rate [1/s] of the final first-order approach.
    """

    def __init__(
        self,
        position: npt.ArrayLike,
        max_speed: float,
        max_acceleration: float,
        gain: float = 10.0,
    ) -> None:
        _check_positive(max_speed=max_speed, max_acceleration=max_acceleration, gain=gain)
        self.position = as_vector(position, 3, "position")
        self.velocity = np.zeros(3)
        self.max_speed, self.max_acceleration, self.gain = max_speed, max_acceleration, gain

    def step(self, goal: Vector, dt: float) -> Vector:
        """Advance ``dt`` [s] toward ``goal`` [m]; returns the new position (internal buffer)."""
        n = max(1, math.ceil(dt * self.gain / 0.5))
        h = dt / n
        for _ in range(n):
            v_new = _braking_step(
                goal - self.position,
                self.velocity,
                self.max_speed,
                self.max_acceleration,
                self.gain,
                h,
            )
            self.position += 0.5 * h * (self.velocity + v_new)
            self.velocity[:] = v_new
        return self.position


class PoseSmoother:
    """A pose (point [m] + unit quaternion ``[w, x, y, z]``) following its goal.

    Args:
        position: start point [m].
        orientation: start orientation (unit quaternion).
        max_speed, max_acceleration: linear bounds [m/s], [m/s²].
        max_angular_speed, max_angular_acceleration: angular bounds [rad/s], [rad/s²].
        gain: rate [1/s] of the final first-order approach (both parts).
    """

    def __init__(
        self,
        position: npt.ArrayLike,
        orientation: npt.ArrayLike,
        max_speed: float,
        max_acceleration: float,
        max_angular_speed: float,
        max_angular_acceleration: float,
        gain: float = 10.0,
    ) -> None:
        _check_positive(
            max_angular_speed=max_angular_speed, max_angular_acceleration=max_angular_acceleration
        )
        self.point = PointSmoother(position, max_speed, max_acceleration, gain)
        q = as_vector(orientation, 4, "orientation")
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-6:
            raise MotionError(f"orientation must be a unit quaternion (norm {norm:.6g})")
        self.orientation = q / norm
        self.angular_velocity = np.zeros(3)
        self.max_angular_speed = max_angular_speed
        self.max_angular_acceleration = max_angular_acceleration

    @property
    def position(self) -> Vector:
        """The smoothed point [m]."""
        return self.point.position

    def step(
        self, goal_position: Vector, goal_orientation: Vector, dt: float
    ) -> tuple[Vector, Vector]:
        """Advance ``dt`` [s]; returns the new position [m] and orientation (internal buffers)."""
        self.point.step(goal_position, dt)
        gain = self.point.gain
        n = max(1, math.ceil(dt * gain / 0.5))
        h = dt / n
        for _ in range(n):
            err = quaternion_log(
                quaternion_multiply(goal_orientation, quaternion_conjugate(self.orientation))
            )
            w_new = _braking_step(
                err,
                self.angular_velocity,
                self.max_angular_speed,
                self.max_angular_acceleration,
                gain,
                h,
            )
            turn = quaternion_exp(0.5 * h * (self.angular_velocity + w_new))
            q = quaternion_multiply(turn, self.orientation)
            self.orientation[:] = q / np.linalg.norm(q)
            self.angular_velocity[:] = w_new
        return self.point.position, self.orientation
