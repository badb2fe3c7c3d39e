"""Motions built from motions: blending in from the present pose, and looping.

* :class:`BlendIn` starts any motion from where the joints *are*: the difference between the
  present state and the motion's start decays to zero along a quintic (position, velocity and
  acceleration matched at both ends), so the reference has no jump at the start.
* :class:`Looped` repeats a motion whose end joins its start (position and velocity).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from .base import JointLimits, Motion, MotionError, Vector, as_vector
from .polynomial import (
    MIN_JERK_PEAK_ACCELERATION,
    MIN_JERK_PEAK_VELOCITY,
    quintic_coefficients,
    sample_quintic,
)

__all__ = ["BlendIn", "Looped", "blend_time_for"]


_RETURN_PEAK_ACCELERATION = 3.9402339529697
"""Peak |ë|·T/|ė₀| of the quintic that starts at 0 with velocity ė₀ and returns to rest at 0
(``ë = ė₀/T·(−36s + 96s² − 60s³)``, extremum at s = (192 − √10944)/360 ≈ 0.2427)."""


def blend_time_for(
    offset: Vector, velocity_offset: Vector, limits: JointLimits, headroom: float = 0.5
) -> float:
    """A blend duration [s] that keeps the offset's own speed and acceleration in bounds.

    The offset is a linear combination of a minimum-jerk move of ``Δ = |offset|`` (peaks
    1.875·Δ/T and 5.7735·Δ/T²) and a quintic that starts at velocity ``δ = |velocity_offset|``
    and returns to rest (peaks δ and 3.9402·δ/T), so its peaks are at most the sums.  The
    result is the shortest T with ``1.875·Δ/T ≤ h·v_max`` and
    ``5.7735·Δ/T² + 3.9402·δ/T ≤ h·a_max`` per joint (``h`` = ``headroom``): the offset's
    speed stays below ``δ + h·v_max`` and its acceleration below ``h·a_max``, leaving the rest
    of each limit to the motion blended into (the safety stage still bounds the sum).
    """
    d = np.abs(offset)
    dv = np.abs(velocity_offset)
    vel = headroom * limits.velocity
    acc = headroom * limits.acceleration
    b = _RETURN_PEAK_ACCELERATION * dv
    t_acc = (b + np.sqrt(b * b + 4.0 * acc * MIN_JERK_PEAK_ACCELERATION * d)) / (2.0 * acc)
    need = np.maximum(MIN_JERK_PEAK_VELOCITY * d / vel, t_acc)
    return float(np.max(need)) if need.size else 0.0


class BlendIn:
    """``motion`` started from the present state ``(q_now, qd_now)`` without a jump.

    The reference is ``motion(t) + e(t)`` where the offset ``e`` goes from
    ``q_now − motion(0)`` (velocity ``qd_now − motion'(0)``, acceleration 0) to exactly zero
    (velocity and acceleration zero) at ``blend_time``; from then on it is ``motion`` itself.

    Args:
        motion: the motion to start.
        q_now: present positions [rad] of ``motion.joint_names``.
        qd_now: present velocities [rad/s] (default 0).
        blend_time: length of the blend [s]; None: :func:`blend_time_for` with ``limits``.
        limits: the joints' limits (needed when ``blend_time`` is None).

    Raises:
        MotionError: bad vectors, or neither ``blend_time`` nor ``limits`` given.
    """

    def __init__(
        self,
        motion: Motion,
        q_now: npt.ArrayLike,
        qd_now: npt.ArrayLike = 0.0,
        *,
        blend_time: float | None = None,
        limits: JointLimits | None = None,
    ) -> None:
        n = len(motion.joint_names)
        q = as_vector(q_now, n, "present positions")
        qd = as_vector(qd_now, n, "present velocities")
        m0, md0, _ = motion.sample(0.0)
        e0, ed0 = q - m0, qd - md0
        if blend_time is None:
            if limits is None:
                raise MotionError("BlendIn needs a blend_time or the joints' limits")
            blend_time = blend_time_for(e0, ed0, limits.subset(motion.joint_names))
        if not (math.isfinite(blend_time) and blend_time >= 0.0):
            raise MotionError(f"blend time must be ≥ 0 s (got {blend_time!r})")
        self.motion = motion
        self.blend_time = max(float(blend_time), 1e-6)
        zero = np.zeros(n)
        self._c = quintic_coefficients(e0, ed0, zero, zero, zero, zero, self.blend_time)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The blended motion's joints."""
        return self.motion.joint_names

    @property
    def duration(self) -> float:
        """The longer of the motion and the blend [s]."""
        return max(self.motion.duration, self.blend_time)

    def done(self, t: float) -> bool:
        """Finished when the motion is and the blend is over."""
        return t >= self.blend_time and self.motion.done(t)

    def sample(self, t: float) -> tuple[Vector, Vector, Vector]:
        """The motion's reference plus the decaying offset at ``t`` [s]."""
        q, qd, qdd = self.motion.sample(t)
        if t >= self.blend_time:
            return q, qd, qdd
        e, ed, edd = sample_quintic(self._c, max(t, 0.0) / self.blend_time, self.blend_time)
        return q + e, qd + ed, qdd + edd


class Looped:
    """``motion`` repeated ``repeats`` times (None: forever, ``duration = inf``).

    Raises:
        MotionError: the motion's end does not join its start (position or velocity), or
            ``repeats`` < 1.
    """

    def __init__(self, motion: Motion, repeats: int | None = None) -> None:
        D = motion.duration
        if not (math.isfinite(D) and D > 0.0):
            raise MotionError(f"only a motion of finite, positive duration loops (got {D!r})")
        if repeats is not None and repeats < 1:
            raise MotionError(f"repeats must be ≥ 1 or None for forever (got {repeats})")
        q0, qd0, _ = motion.sample(0.0)
        q1, qd1, _ = motion.sample(D)
        for what, a, b, tol in (("position", q0, q1, 1e-9), ("velocity", qd0, qd1, 1e-6)):
            gap = np.flatnonzero(np.abs(a - b) > tol)
            if gap.size:
                j = int(gap[0])
                raise MotionError(
                    f"joint {motion.joint_names[j]}: the motion's end {what} {b[j]:.6g} "
                    f"differs from its start {a[j]:.6g}, so looping it would jump; end it "
                    "where it starts",
                    joint=motion.joint_names[j],
                )
        self.motion = motion
        self.repeats = repeats
        self._period = D

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The looped motion's joints."""
        return self.motion.joint_names

    @property
    def duration(self) -> float:
        """``repeats`` × the motion's duration [s], or inf."""
        return math.inf if self.repeats is None else self.repeats * self._period

    def done(self, t: float) -> bool:
        """True after the last repeat (never for an endless loop)."""
        return t >= self.duration

    def sample(self, t: float) -> tuple[Vector, Vector, Vector]:
        """The motion at ``t`` modulo its duration (its end state after the last repeat)."""
        if t >= self.duration:
            return self.motion.sample(self._period)
        return self.motion.sample(math.fmod(t, self._period) if t > 0.0 else t)
