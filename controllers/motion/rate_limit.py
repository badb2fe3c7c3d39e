"""Velocity- and acceleration-bounded tracking of a reference stream (per joint, per tick).

The limiter is a second-order system ``ẍ = u`` with ``|u| ≤ a_max`` and ``|ẋ| ≤ v_max`` that
follows the reference ``r`` (and, when given, its velocity ``ṙ``).  ``u`` is Han's discrete
time-optimal control ``fhan`` (J. Han, "From PID to active disturbance rejection control",
IEEE Trans. Ind. Electron. 56(3), 2009, eq. 22): it brings the error to zero in the fewest
steps without chattering or overshooting a constant reference.  Both bounds then hold
*exactly* per step: ``|x_{k+1} − x_k| ≤ h·v_max`` and ``|ẋ_{k+1} − ẋ_k| ≤ h·a_max``.

It tracks a moving reference with no steady error as long as the reference itself moves
within the bounds; a faster reference is followed as fast as the bounds allow.  A constant
reference is reached with an overshoot below ``a_max·h²`` (a discretisation effect,
≈ 1e-5 rad at 200 Hz).

With position bounds, the limiter also never leaves ``[lower, upper]``, whatever the input
(even a reference velocity that contradicts the reference position): the velocity is kept
within the *braking envelope* ``v ≤ −a·h/2 + √((a·h/2)² + 2·a·(d − a·h²/8))`` (``d`` the
distance left), from which the discrete system stops within ``d`` at the acceleration bound,
and the envelope is enforced without ever braking harder than ``a_max``.  Starting inside
and at rest, the position bound then holds exactly.  No array is allocated per call beyond
numpy's temporaries; ``update`` writes into preallocated buffers.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .base import MotionError, Vector, as_vector

__all__ = ["ReferenceRateLimiter", "fhan"]


def fhan(x1: Vector, x2: Vector, r: Vector, h: float) -> Vector:
    """Han's time-optimal control of a discrete double integrator toward the origin.

    Args:
        x1: position error [rad] (state − reference).
        x2: velocity error [rad/s].
        r: acceleration bound [rad/s²] (> 0).
        h: step [s] (> 0).

    Returns:
        The acceleration [rad/s²], within ``[−r, r]``.
    """
    d = r * h
    d0 = h * d
    y = x1 + h * x2
    a0 = np.sqrt(d * d + 8.0 * r * np.abs(y))
    a = np.where(np.abs(y) > d0, x2 + 0.5 * (a0 - d) * np.sign(y), x2 + y / h)
    return np.where(np.abs(a) <= d, -r * a / d, -r * np.sign(a))


class ReferenceRateLimiter:
    """Shape a per-joint reference so its speed and acceleration stay within bounds.

    Args:
        velocity_limit: per-joint speed bound [rad/s] (> 0).
        acceleration_limit: per-joint acceleration bound [rad/s²] (> 0).
        position: initial output positions [rad] (the present pose: no jump).
        velocity: initial output velocities [rad/s] (default 0; clipped on the first steps
            at the acceleration bound if above the speed bound).
        lower, upper: optional position bounds [rad] the output never leaves (e.g. the soft
            limits); None: unbounded.
    """

    def __init__(
        self,
        velocity_limit: npt.ArrayLike,
        acceleration_limit: npt.ArrayLike,
        position: npt.ArrayLike,
        velocity: npt.ArrayLike = 0.0,
        *,
        lower: npt.ArrayLike | None = None,
        upper: npt.ArrayLike | None = None,
    ) -> None:
        x = np.asarray(position, dtype=np.float64)
        n = x.size
        self.velocity_limit = as_vector(velocity_limit, n, "velocity limits")
        self.acceleration_limit = as_vector(acceleration_limit, n, "acceleration limits")
        if np.any(self.velocity_limit <= 0) or np.any(self.acceleration_limit <= 0):
            raise MotionError("rate limiter bounds must be > 0")
        self.position = as_vector(x, n, "initial positions")
        self.velocity = as_vector(velocity, n, "initial velocities")
        self.acceleration = np.zeros(n)
        self.lower = None if lower is None else as_vector(lower, n, "lower bounds")
        self.upper = None if upper is None else as_vector(upper, n, "upper bounds")
        self._zero = np.zeros(n)
        self._v_prev = np.zeros(n)
        self._env = np.zeros(n)
        self._y = np.zeros(n)
        self._a = np.zeros(n)
        self._tmp = np.zeros(n)
        self._dt = -1.0  # no step size seen yet

    def reset(self, position: npt.ArrayLike, velocity: npt.ArrayLike = 0.0) -> None:
        """Restart from ``position`` [rad] / ``velocity`` [rad/s] (e.g. after a hold)."""
        n = self.position.size
        self.position[:] = as_vector(position, n, "positions")
        self.velocity[:] = as_vector(velocity, n, "velocities")
        self.acceleration[:] = 0.0

    def update(
        self,
        reference: Vector,
        dt: float,
        reference_velocity: Vector | None = None,
    ) -> tuple[Vector, Vector, Vector]:
        """Advance one tick of ``dt`` [s] toward ``reference`` [rad].

        Args:
            reference: the wanted positions [rad].
            dt: the tick [s] (> 0).
            reference_velocity: the reference's velocity [rad/s] if known (a motion's q̇);
                None: treated as a set-point (velocity 0).

        Returns:
            The shaped position [rad], velocity [rad/s], acceleration [rad/s²] at the *end*
            of the tick (a feasible reference sampled at ``t`` comes out as its value at
            ``t + dt``) — the limiter's own buffers, overwritten by the next call.
        """
        if dt != self._dt:
            self._set_step(dt)
        rv = self._zero if reference_velocity is None else reference_velocity
        amax, x, v, v0 = self.acceleration_limit, self.position, self.velocity, self._v_prev
        y, a, tmp = self._y, self._a, self._tmp
        # Han's fhan(x − r, v − ṙ, a_max, dt), in place (see fhan() for the plain form).
        np.subtract(v, rv, out=a)  # x2
        np.subtract(x, reference, out=y)
        y += dt * a  # y = x1 + h·x2
        np.abs(y, out=tmp)
        far = tmp > self._d0
        np.multiply(tmp, self._8r, out=tmp)
        tmp += self._d2
        np.sqrt(tmp, out=tmp)
        tmp -= self._d
        tmp *= 0.5
        np.copysign(tmp, y, out=tmp)  # ½(a0 − d)·sign(y)
        y *= self._inv_h
        np.copyto(y, tmp, where=far)
        a += y  # a = x2 + (far ? ½(a0 − d)·sign(y) : y/h)
        a *= self._inv_d
        np.minimum(a, 1.0, out=a)
        np.maximum(a, -1.0, out=a)
        a *= amax  # fhan = −r·sat(a/d); the sign is applied below
        np.copyto(v0, v)
        x += dt * v  # Han's discretisation: position moves with the previous velocity
        np.subtract(v, dt * a, out=v)
        np.minimum(v, self.velocity_limit, out=v)
        np.maximum(v, self._neg_vmax, out=v)
        if self.upper is not None:
            self._envelope(self.upper - x)  # the speed from which it stops in time
            np.minimum(v, np.maximum(self._env, v0 - self._dv_max), out=v)
        if self.lower is not None:
            self._envelope(x - self.lower)
            np.maximum(v, np.minimum(-self._env, v0 + self._dv_max), out=v)
        # A start above the speed bound slows down at the acceleration bound, never faster.
        acc = self.acceleration
        np.subtract(v, v0, out=acc)
        np.minimum(acc, self._dv_max, out=acc)
        np.maximum(acc, self._neg_dv_max, out=acc)
        np.add(v0, acc, out=v)
        acc *= self._inv_h
        return x, v, acc

    def _set_step(self, dt: float) -> None:
        if not dt > 0.0:
            raise MotionError(f"rate limiter step must be > 0 s (got {dt!r})")
        r = self.acceleration_limit
        self._dt = dt
        self._d = r * dt
        self._d0 = dt * self._d
        self._d2 = self._d * self._d
        self._8r = 8.0 * r
        self._inv_h = 1.0 / dt
        self._inv_d = 1.0 / self._d
        self._dv_max = self._d
        self._neg_dv_max = -self._d
        self._neg_vmax = -self.velocity_limit
        half = 0.5 * self._d
        self._env_half, self._env_half2 = half, half * half
        self._env_margin = 0.125 * self._d * dt

    def _envelope(self, distance: Vector) -> None:
        """Largest speed toward a bound ``distance`` away that can stop in time (→ _env)."""
        env = self._env
        np.subtract(distance, self._env_margin, out=env)
        np.maximum(env, 0.0, out=env)
        env *= 2.0 * self.acceleration_limit
        env += self._env_half2
        np.sqrt(env, out=env)
        env -= self._env_half
