"""A planned minimum-effort move: a :class:`~motiond.controllers.motion.base.Motion` with its
figures (method, iterations, effort, RMS and peak torques) and the min-jerk move's for
comparison.

The trajectory is a B-spline stored as per-segment Taylor polynomials
(:func:`.effort_spline.segment_taylor`), so a tick's :meth:`SplineTrajectory.sample` is one
segment lookup and a Horner evaluation.  Before 0 and after the duration the move gives its
boundary position and velocity with zero acceleration (the optimum's acceleration jumps at
the ends, as the closed form ``q₀ + Δ(3s² − 2s³)`` does: there is nothing to feed forward
once the move has not started or is over).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from motiond.controllers.motion.base import Vector

from .effort_spline import Matrix, UniformSpline, segment_taylor

__all__ = ["EffortPlan", "SplineTrajectory", "TorqueFigures"]


class SplineTrajectory:
    """Joint trajectories on a :class:`UniformSpline`; satisfies the Motion protocol.

    Args:
        joint_names: the joints, in the order of the sampled vectors.
        spline: the space.
        control: control points ``(K, m)`` [rad | m].
    """

    def __init__(
        self, joint_names: tuple[str, ...], spline: UniformSpline, control: Matrix
    ) -> None:
        self._names = joint_names
        self.spline = spline
        self.control = np.array(control, dtype=np.float64)
        self.control.flags.writeable = False
        self._taylor = segment_taylor(spline, self.control)
        self._taylor.flags.writeable = False
        self._h = spline.step
        ends = spline.basis([0.0, spline.duration], 0) @ self.control
        vel = spline.basis([0.0, spline.duration], 1) @ self.control
        self._start = (ends[0], vel[0])
        self._end = (ends[1], vel[1])

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, in the order of sampled vectors."""
        return self._names

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return self.spline.duration

    def done(self, t: float) -> bool:
        """True from ``t ≥ duration`` on."""
        return t >= self.spline.duration

    def sample(self, t: float) -> tuple[Vector, Vector, Vector]:
        """q [rad], q̇ [rad/s], q̈ [rad/s²] at local time ``t`` [s]."""
        if not t > 0.0 or t > self.spline.duration:
            q, v = self._start if not t > 0.0 else self._end
            return q.copy(), v.copy(), np.zeros(q.shape)
        s = min(int(t / self._h), self.spline.segments - 1)
        u = t - (s + 0.5) * self._h
        if self._taylor.shape[1] == 4:  # cubic: one (3, 4) × (4, m) product (the tick's path)
            uu = u * u
            rows = np.array(
                [[1.0, u, uu, uu * u], [0.0, 1.0, 2.0 * u, 3.0 * uu], [0.0, 0.0, 2.0, 6.0 * u]]
            )
            out = rows @ self._taylor[s]
            return out[0], out[1], out[2]
        a = self._taylor[s]
        k = a.shape[0] - 1
        q, qd, qdd = a[k].copy(), k * a[k], k * (k - 1) * a[k]
        for d in range(k - 1, -1, -1):
            q = a[d] + u * q
            if d >= 1:
                qd = d * a[d] + u * qd
            if d >= 2:
                qdd = d * (d - 1) * a[d] + u * qdd
        return q, np.asarray(qd, dtype=np.float64), np.asarray(qdd, dtype=np.float64)

    def sample_grid(self, t: npt.ArrayLike) -> tuple[Vector, Vector, Vector]:
        """Vectorised :meth:`sample`: ``t`` of shape (M,) gives three (M, m) arrays."""
        times = np.asarray(t, dtype=np.float64).reshape(-1)
        inside = (times > 0.0) & (times <= self.spline.duration)
        q = self.spline.basis(times, 0) @ self.control
        qd = self.spline.basis(times, 1) @ self.control
        qdd = self.spline.basis(times, 2) @ self.control
        qdd[~inside] = 0.0
        return q, qd, qdd


@dataclass(frozen=True)
class TorqueFigures:
    """The effort of a move, over its moving joints.

    Attributes:
        cost: ``∫τᵀWτ dt`` [N²·m²·s] (Gauss–Legendre, 8 points on each eighth of a segment).
        rms: per joint ``√(∫τ² dt / T)`` [N·m | N].
        peak: per joint ``max |τ|`` on a dense grid [N·m | N].
    """

    cost: float
    rms: Vector
    peak: Vector

    def as_dict(self, names: tuple[str, ...]) -> dict[str, Any]:
        """JSON-ready figures keyed by joint."""
        return {
            "cost": self.cost,
            "rms_torque": dict(zip(names, map(float, self.rms), strict=True)),
            "peak_torque": dict(zip(names, map(float, self.peak), strict=True)),
        }


class EffortPlan(SplineTrajectory):
    """A minimum-effort move (a Motion) and how it was found.

    Attributes:
        method: the solver ("barrier", "gradient_projection", "steepest_projection", "slsqp").
        iterations: solver iterations (phase I included).
        evaluations: inverse-dynamics passes over the trajectory (with or without derivatives).
        converged: the solver's stopping test was met within the budget (False: the plan is
            feasible but may not be the minimum).
        figures: this move's effort and torques.
        min_jerk: the min-jerk move's (same boundary states, via points and duration).
        torque_limits: the moving joints' limits [N·m | N] (inf for none).
    """

    def __init__(
        self,
        joint_names: tuple[str, ...],
        spline: UniformSpline,
        control: Matrix,
        *,
        method: str,
        iterations: int,
        evaluations: int,
        converged: bool,
        figures: TorqueFigures,
        min_jerk: TorqueFigures,
        torque_limits: Vector,
    ) -> None:
        super().__init__(joint_names, spline, control)
        self.method = method
        self.iterations = iterations
        self.evaluations = evaluations
        self.converged = converged
        self.figures = figures
        self.min_jerk = min_jerk
        self.torque_limits = torque_limits

    @property
    def saving(self) -> float:
        """``1 − cost/min-jerk cost``: the fraction of effort saved (0 when both are 0)."""
        if self.min_jerk.cost <= 0.0:
            return 0.0
        return 1.0 - self.figures.cost / self.min_jerk.cost

    def summary(self) -> dict[str, Any]:
        """JSON-ready description (for the API, motionctl and the benchmark)."""
        return {
            "method": self.method,
            "duration": self.duration,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "converged": self.converged,
            "segments": self.spline.segments,
            "min_effort": self.figures.as_dict(self.joint_names),
            "min_jerk": self.min_jerk.as_dict(self.joint_names),
            "saving": self.saving,
            "torque_limits": {
                n: (float(v) if math.isfinite(v) else None)
                for n, v in zip(self.joint_names, self.torque_limits, strict=True)
            },
        }
