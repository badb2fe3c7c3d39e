"""Stop and hold: the reference that brings each joint to rest from its present velocity.

Each joint's velocity falls along a smoothstep, ``v(t) = v₀·(1 − 3s² + 2s³)`` with
``s = t/T_j``: acceleration is zero at both ends and peaks at ``1.5·|v₀|/T_j`` (s = ½), so
``T_j = 1.5·|v₀|/a_j`` is the shortest stop within the acceleration limit ``a_j``.  The joint
travels ``v₀·T_j/2`` while stopping and is then held.  Joints stop independently (each as
fast as its limit allows); the motion is done when the slowest is at rest.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .base import MotionError, Vector, as_vector

__all__ = ["HoldMotion"]


class HoldMotion:
    """Decelerate every joint to rest within its acceleration limit, then hold.

    Args:
        joint_names: the joints.
        q: present positions [rad].
        qd: present velocities [rad/s].
        acceleration_limit: per-joint deceleration bound [rad/s²] (> 0).
    """

    def __init__(
        self,
        joint_names: tuple[str, ...],
        q: npt.ArrayLike,
        qd: npt.ArrayLike,
        acceleration_limit: npt.ArrayLike,
    ) -> None:
        n = len(joint_names)
        self._names = tuple(joint_names)
        self._q0 = as_vector(q, n, "present positions")
        self._v0 = as_vector(qd, n, "present velocities")
        acc = as_vector(acceleration_limit, n, "acceleration limits")
        if np.any(acc <= 0.0):
            raise MotionError("acceleration limits must be > 0 rad/s²")
        stop = 1.5 * np.abs(self._v0) / acc
        # A stop shorter than a nanosecond travels < 1 nrad·(v/a): treat it as at rest.
        self.stop_times = np.where(stop < 1e-9, 0.0, stop)
        self._v0 = np.where(self.stop_times > 0.0, self._v0, 0.0)
        self.hold_position = self._q0 + 0.5 * self._v0 * self.stop_times
        # Joints at rest get 1/T = 0: s stays 0, and with v₀ = 0 they simply hold q₀.
        safe_T = np.where(self.stop_times > 0.0, self.stop_times, 1.0)
        self._inv_T = np.where(self.stop_times > 0.0, 1.0 / safe_T, 0.0)
        self._v0T = self._v0 * self.stop_times
        self._v0_6_inv_T = 6.0 * self._v0 * self._inv_T
        for arr in (self._q0, self._v0, self.stop_times, self.hold_position, self._inv_T):
            arr.flags.writeable = False

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names."""
        return self._names

    @property
    def duration(self) -> float:
        """When the slowest joint is at rest [s]."""
        return float(np.max(self.stop_times)) if self.stop_times.size else 0.0

    def done(self, t: float) -> bool:
        """True once every joint is at rest."""
        return t >= self.duration

    def sample(self, t: float) -> tuple[Vector, Vector, Vector]:
        """q [rad], q̇ [rad/s], q̈ [rad/s²] at ``t`` [s]."""
        s = np.minimum(max(t, 0.0) * self._inv_T, 1.0)
        s2 = s * s
        q = self._q0 + self._v0T * (s - s2 * s + 0.5 * s2 * s2)
        qd = self._v0 * (1.0 - s2 * (3.0 - 2.0 * s))
        qdd = self._v0_6_inv_T * (s2 - s)
        return q, qd, qdd
