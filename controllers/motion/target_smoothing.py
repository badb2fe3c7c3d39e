"""Smooth a Cartesian target toward its goal under speed and acceleration bounds (IK feed).

Each tick, the error ``e = goal − p`` splits the velocity into a part along ``ê`` and a part
across it.  Along ``ê`` the acceleration is Han's discrete time-optimal control
(:func:`~.rate_limit.fhan`), which brings the distance to zero in the fewest ticks without
chattering; across it, the velocity is braked to zero with up to ``a_max/√2`` (so a target
whose goal jumped sideways cannot orbit it), the two parts sharing the bound ``a_max``.
The new velocity is then projected onto the ball ``|v| ≤ v_max``.  So, as vector norms,
``|v| ≤ v_max``, ``|Δv| ≤ a_max·dt`` and ``|Δp| ≤ v_max·dt`` hold exactly every step; a
still goal is reached along a straight line, overshooting by less than ``a_max·dt²`` (a
discretisation effect).  Orientation is handled the same way on the rotation vector of the
remaining rotation (world frame), integrated with the exponential map.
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


def _fhan(x1: float, x2: float, r: float, h: float) -> float:
    """Scalar :func:`~.rate_limit.fhan` (Han's time-optimal discrete control), for speed."""
    d = r * h
    y = x1 + h * x2
    if abs(y) > h * d:
        a = x2 + 0.5 * (math.sqrt(d * d + 8.0 * r * abs(y)) - d) * math.copysign(1.0, y)
    else:
        a = x2 + y / h
    return -r * a / d if abs(a) <= d else -r * math.copysign(1.0, a)


_SIDE_SHARE = 1.0 / math.sqrt(2.0)


def _bounded_step(e: Vector, v: Vector, vmax: float, amax: float, h: float) -> Vector:
    """The next velocity toward the error ``e`` (a vector) from velocity ``v``.

    The sideways velocity is braked with up to ``a_max/√2`` (so the target cannot orbit its
    goal); the rest of the acceleration bound, at least ``a_max/√2``, goes to Han's control
    along the error.
    """
    dist = math.sqrt(float(e @ e))
    if dist > 1e-15:
        u = e / dist
    else:
        speed = math.sqrt(float(v @ v))
        if speed == 0.0:
            return np.zeros(3)
        u, dist = v / speed, 0.0
    v_par = float(v @ u)
    v_perp = v - v_par * u
    perp = math.sqrt(float(v_perp @ v_perp))
    brake = min(perp / h, _SIDE_SHARE * amax)
    r_par = math.sqrt(amax * amax - brake * brake)
    acc = _fhan(-dist, v_par, r_par, h) * u
    if perp > 0.0:
        acc -= (brake / perp) * v_perp
    v_new = v + h * acc
    n = math.sqrt(float(v_new @ v_new))
    if n > vmax:  # projection onto the speed ball: never a larger change than h·acc
        v_new *= vmax / n
    return v_new


class PointSmoother:
    """A point [m] following its goal with bounded speed [m/s] and acceleration [m/s²].

    Args:
        position: the start point [m] (e.g. the frame's present position: no jump).
        max_speed: speed bound [m/s].
        max_acceleration: acceleration bound [m/s²].
    """

    def __init__(
        self,
        position: npt.ArrayLike,
        max_speed: float,
        max_acceleration: float,
    ) -> None:
        _check_positive(max_speed=max_speed, max_acceleration=max_acceleration)
        self.position = as_vector(position, 3, "position")
        self.velocity = np.zeros(3)
        self.max_speed, self.max_acceleration = max_speed, max_acceleration

    def step(self, goal: Vector, dt: float) -> Vector:
        """Advance ``dt`` [s] toward ``goal`` [m]; returns the new position (internal buffer)."""
        _check_positive(dt=dt)
        v_new = _bounded_step(
            goal - self.position, self.velocity, self.max_speed, self.max_acceleration, dt
        )
        self.position += dt * self.velocity  # moves with the previous velocity (Han's scheme)
        self.velocity[:] = v_new
        return self.position


class PoseSmoother:
    """A pose (point [m] + unit quaternion ``[w, x, y, z]``) following its goal.

    Args:
        position: start point [m].
        orientation: start orientation (unit quaternion).
        max_speed, max_acceleration: linear bounds [m/s], [m/s²].
        max_angular_speed, max_angular_acceleration: angular bounds [rad/s], [rad/s²].
    """

    def __init__(
        self,
        position: npt.ArrayLike,
        orientation: npt.ArrayLike,
        max_speed: float,
        max_acceleration: float,
        max_angular_speed: float,
        max_angular_acceleration: float,
    ) -> None:
        _check_positive(
            max_angular_speed=max_angular_speed, max_angular_acceleration=max_angular_acceleration
        )
        self.point = PointSmoother(position, max_speed, max_acceleration)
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
        err = quaternion_log(
            quaternion_multiply(goal_orientation, quaternion_conjugate(self.orientation))
        )
        w_new = _bounded_step(
            err, self.angular_velocity, self.max_angular_speed, self.max_angular_acceleration, dt
        )
        q = quaternion_multiply(quaternion_exp(dt * self.angular_velocity), self.orientation)
        self.orientation[:] = q / np.linalg.norm(q)
        self.angular_velocity[:] = w_new
        return self.point.position, self.orientation
