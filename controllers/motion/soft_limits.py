"""Soft joint limits: keep a reference inside the limits with a margin, and arriving slowly.

The reference position is clamped to ``[lower + margin, upper − margin]`` and its velocity
toward a bound to ``√(2·a·d)`` (``d`` the distance left to that bound, ``a`` the joint's
acceleration limit) — the speed from which the joint can still stop at the bound — and to
the speed limit.  So a reference that runs into a limit decelerates into it instead of
hitting it.  Stateless and per tick: feed its output to
:class:`~.rate_limit.ReferenceRateLimiter`, which turns the clamped reference into a
trajectory that respects the acceleration bound (its time-optimal braking never overshoots a
constant target, so the output stays within the soft range and the margin is spare).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .base import JointLimits, MotionError, Vector, as_vector

__all__ = ["SoftJointLimits"]


class SoftJointLimits:
    """Clamp references near the joint limits.

    Args:
        limits: the joints' hard limits (position, speed, acceleration).
        margin: per-joint distance [rad] kept from each hard limit (≥ 0, less than half
            the range).
    """

    def __init__(self, limits: JointLimits, margin: npt.ArrayLike) -> None:
        n = len(limits.names)
        m = as_vector(margin, n, "soft-limit margins")
        bad = np.flatnonzero((m < 0) | (2 * m >= limits.upper - limits.lower))
        if bad.size:
            j = int(bad[0])
            raise MotionError(
                f"joint {limits.names[j]}: soft-limit margin {m[j]:.6g} rad must be ≥ 0 and "
                "less than half the joint's range",
                joint=limits.names[j],
            )
        self.limits = limits
        self.lower = limits.lower + m
        self.upper = limits.upper - m
        self._two_a = 2.0 * limits.acceleration
        self.position = np.zeros(n)
        self.velocity = np.zeros(n)
        self.clamped = np.zeros(n, dtype=bool)
        self._tmp = np.zeros(n)
        self._tmp2 = np.zeros(n)

    def apply(self, q_ref: Vector, qd_ref: Vector) -> tuple[Vector, Vector]:
        """The shaped reference position [rad] and velocity [rad/s].

        Returns the object's buffers (overwritten by the next call); ``clamped`` tells which
        joints were changed.
        """
        q, qd = self.position, self.velocity
        np.minimum(q_ref, self.upper, out=q)
        np.maximum(q, self.lower, out=q)
        up, down = self._tmp, self._tmp2
        np.subtract(self.upper, q, out=up)
        np.sqrt(self._two_a * up, out=up)
        np.minimum(up, self.limits.velocity, out=up)
        np.subtract(q, self.lower, out=down)
        np.sqrt(self._two_a * down, out=down)
        np.minimum(down, self.limits.velocity, out=down)
        np.negative(down, out=down)
        np.minimum(qd_ref, up, out=qd)
        np.maximum(qd, down, out=qd)
        self.clamped[:] = (q != q_ref) | (qd != qd_ref)
        return q, qd
