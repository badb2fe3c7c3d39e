"""Point-to-point joint moves: minimum-jerk and quintic profiles under velocity/acceleration limits.

All joints of a move are synchronised: they share one duration ``T`` and arrive together.
``T`` is the requested duration, stretched (never shortened) until every joint's peak speed and
acceleration are within its limits:

* minimum jerk (rest to rest): closed form, ``v_max = 1.875·|Δ|/T`` and
  ``a_max = 5.7735·|Δ|/T²``, so ``T = max_j max(1.875·|Δ_j|/v_j, √(5.7735·|Δ_j|/a_j))``;
* quintic with boundary velocities/accelerations: the peaks are found exactly (roots of the
  derivative polynomials) and the shortest feasible ``T`` is bracketed on a geometric grid
  and refined by bisection (to 2.4e-7 of T).  Long moves are not always easier — a non-zero boundary
  acceleration makes speed grow with ``T`` — so a move with no feasible ``T`` is an error.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from .base import JointLimits, MotionError, Vector, as_vector
from .polynomial import (
    MIN_JERK_PEAK_ACCELERATION,
    MIN_JERK_PEAK_VELOCITY,
    abs_max_on_unit_interval_batch,
    evaluate_quintic,
    quintic_coefficients,
    range_on_unit_interval_batch,
    sample_quintic,
)

__all__ = ["JointGoto", "minimum_jerk_goto", "quintic_goto"]

_TOL = 1e-9  # relative slack on limit checks (floating-point round-off only)


class JointGoto:
    """A synchronised quintic move of several joints; satisfies :class:`~.base.Motion`.

    Build it with :func:`minimum_jerk_goto` or :func:`quintic_goto`.

    Attributes:
        coefficients: (6, N) quintic coefficients in ``s = t/T``.
        stretched: whether the requested duration was lengthened to respect the limits.
        requested_duration: the duration asked for [s] (0 when the limits chose it).
    """

    def __init__(
        self,
        joint_names: tuple[str, ...],
        coefficients: npt.NDArray[np.float64],
        duration: float,
        *,
        stretched: bool = False,
        requested_duration: float = 0.0,
    ) -> None:
        self._names = joint_names
        self.coefficients = coefficients
        self.coefficients.flags.writeable = False
        self._T = duration
        self.stretched = stretched
        self.requested_duration = requested_duration

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, in the order of sampled vectors."""
        return self._names

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return self._T

    def sample(self, t: float) -> tuple[Vector, Vector, Vector]:
        """q [rad], q̇ [rad/s], q̈ [rad/s²] at local time ``t`` [s] (clamped to [0, T])."""
        return sample_quintic(self.coefficients, min(max(t / self._T, 0.0), 1.0), self._T)

    def sample_grid(self, t: npt.ArrayLike) -> tuple[Vector, Vector, Vector]:
        """Vectorised :meth:`sample`: ``t`` of shape (M,) gives three (M, N) arrays."""
        s = np.clip(np.asarray(t, dtype=np.float64) / self._T, 0.0, 1.0)[:, None]
        return evaluate_quintic(self.coefficients, s, self._T)

    def done(self, t: float) -> bool:
        """True from ``t ≥ duration`` on."""
        return t >= self._T

    def peaks(self) -> tuple[Vector, Vector]:
        """Exact per-joint peak |q̇| [rad/s] and |q̈| [rad/s²] over the move."""
        return _peaks(self.coefficients, self._T)


def _peaks(c: npt.NDArray[np.float64], T: float) -> tuple[Vector, Vector]:
    k = np.arange(6, dtype=np.float64)[:, None]
    dc = (c * k)[1:]  # d/ds, ascending
    ddc = (dc * k[:-1])[1:]
    v = abs_max_on_unit_interval_batch(dc) / T
    a = abs_max_on_unit_interval_batch(ddc) / (T * T)
    return v, a


def _check_duration(duration: float | None) -> float:
    if duration is None:
        return 0.0
    if not (math.isfinite(duration) and duration >= 0.0):
        raise MotionError(f"duration must be a finite number ≥ 0 s (got {duration!r})")
    return float(duration)


def minimum_jerk_goto(
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    limits: JointLimits,
    duration: float | None = None,
) -> JointGoto:
    """A rest-to-rest minimum-jerk move from ``start`` to ``goal`` [rad].

    Args:
        start: present positions [rad], in the order of ``limits.names``.
        goal: target positions [rad].
        limits: the joints' limits (the goal must lie within the position limits).
        duration: the wished duration [s]; stretched if the limits need longer.
            None: the shortest duration the limits allow.

    Raises:
        MotionError: a goal outside the position limits (naming the joint), or bad input.
    """
    n = len(limits.names)
    q0 = as_vector(start, n, "start")
    q1 = as_vector(goal, n, "goal")
    _check_goal(q1, limits)
    wished = _check_duration(duration)
    d = np.abs(q1 - q0)
    need = np.maximum(
        MIN_JERK_PEAK_VELOCITY * d / limits.velocity,
        np.sqrt(MIN_JERK_PEAK_ACCELERATION * d / limits.acceleration),
    )
    T_limits = float(np.max(need)) if n else 0.0
    T = max(wished, T_limits)
    if T <= 0.0:  # no motion and no wish: a tiny, finite move so sampling is well defined
        T = 1e-6
    zero = np.zeros(n)
    c = quintic_coefficients(q0, zero, zero, q1, zero, zero, T)
    return JointGoto(
        limits.names, c, T, stretched=T_limits > wished > 0.0, requested_duration=wished
    )


def quintic_goto(
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    limits: JointLimits,
    duration: float | None = None,
    *,
    start_velocity: npt.ArrayLike = 0.0,
    start_acceleration: npt.ArrayLike = 0.0,
    goal_velocity: npt.ArrayLike = 0.0,
    goal_acceleration: npt.ArrayLike = 0.0,
) -> JointGoto:
    """A quintic move meeting the given boundary positions, velocities and accelerations.

    Args:
        start, goal: positions [rad].
        limits: the joints' limits.
        duration: the wished duration [s], stretched if needed; None: the shortest feasible.
        start_velocity, goal_velocity: boundary velocities [rad/s].
        start_acceleration, goal_acceleration: boundary accelerations [rad/s²].

    Raises:
        MotionError: a boundary state beyond the limits, or no duration (up to 10⁴ × the
            shortest conceivable one) keeps every joint within its limits; names the joint.
    """
    n = len(limits.names)
    q0 = as_vector(start, n, "start")
    q1 = as_vector(goal, n, "goal")
    v0 = as_vector(start_velocity, n, "start velocity")
    v1 = as_vector(goal_velocity, n, "goal velocity")
    a0 = as_vector(start_acceleration, n, "start acceleration")
    a1 = as_vector(goal_acceleration, n, "goal acceleration")
    _check_goal(q1, limits)
    for name, vals, lim, unit in (
        ("start velocity", v0, limits.velocity, "rad/s"),
        ("goal velocity", v1, limits.velocity, "rad/s"),
        ("start acceleration", a0, limits.acceleration, "rad/s²"),
        ("goal acceleration", a1, limits.acceleration, "rad/s²"),
    ):
        bad = np.flatnonzero(np.abs(vals) > lim * (1 + _TOL))
        if bad.size:
            j = int(bad[0])
            raise MotionError(
                f"joint {limits.names[j]}: {name} {vals[j]:.6g} {unit} exceeds its limit "
                f"{lim[j]:.6g} {unit}",
                joint=limits.names[j],
            )
    wished = _check_duration(duration)

    def violation(T: float) -> int:
        """Index of the first joint over a limit with duration T, or -1."""
        c = quintic_coefficients(q0, v0, a0, q1, v1, a1, T)
        v, a = _peaks(c, T)
        over = np.flatnonzero(
            (v > limits.velocity * (1 + _TOL)) | (a > limits.acceleration * (1 + _TOL))
        )
        return int(over[0]) if over.size else -1

    # The mean speed over the move can never exceed the limit: a lower bound for T.
    d = np.abs(q1 - q0)
    T_low = max(float(np.max(d / limits.velocity)) if n else 0.0, 1e-3)
    T = max(wished, T_low)
    if violation(T) >= 0:
        lo, hi = T, T
        while True:
            hi *= 1.25
            if violation(hi) < 0:
                break
            lo = hi
            if hi > 1e4 * T:
                j = violation(hi)
                raise MotionError(
                    f"joint {limits.names[j]}: no duration keeps this quintic move within "
                    "its velocity and acceleration limits (the boundary velocity/acceleration "
                    "are too large for the distance); lower them or move in two steps",
                    joint=limits.names[j],
                )
        for _ in range(20):  # to 0.25·2⁻²⁰ ≈ 2.4e-7 of T
            mid = 0.5 * (lo + hi)
            if violation(mid) < 0:
                hi = mid
            else:
                lo = mid
        T = hi
    c = quintic_coefficients(q0, v0, a0, q1, v1, a1, T)
    lo_all, hi_all = range_on_unit_interval_batch(c)
    for j in range(n):
        lo_q, hi_q = float(lo_all[j]), float(hi_all[j])
        # Start may be a little outside (the present pose); the path must not go further out.
        if lo_q < min(limits.lower[j], q0[j]) - 1e-9 or hi_q > max(limits.upper[j], q0[j]) + 1e-9:
            raise MotionError(
                f"joint {limits.names[j]}: this quintic move overshoots its position limits "
                f"[{limits.lower[j]:.6g}, {limits.upper[j]:.6g}] rad (reaches "
                f"[{lo_q:.6g}, {hi_q:.6g}]); lower the boundary velocities",
                joint=limits.names[j],
            )
    return JointGoto(limits.names, c, T, stretched=T > wished > 0.0, requested_duration=wished)


def _check_goal(q1: Vector, limits: JointLimits) -> None:
    bad = np.flatnonzero((q1 < limits.lower) | (q1 > limits.upper))
    if bad.size:
        j = int(bad[0])
        raise MotionError(
            f"joint {limits.names[j]}: goal {q1[j]:.6g} rad ({math.degrees(q1[j]):.1f}°) is "
            f"outside its limits [{limits.lower[j]:.6g}, {limits.upper[j]:.6g}] rad",
            joint=limits.names[j],
        )
