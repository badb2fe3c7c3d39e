"""Clamped uniform B-splines as linear maps: the trajectory space of the minimum-effort planner.

A joint trajectory is ``q(t) = Σ_k c_k B_k(t)`` on ``[0, T]`` with ``S`` equal segments and a
clamped knot vector of degree ``k`` (``K = S + k`` control points).  Position, velocity and
acceleration at any times are *linear* in the control points, so the planner precomputes
the basis matrices once and the optimiser only ever multiplies by them.  The derivative of
a degree-``k`` spline is the degree-``k − 1`` spline on the inner knots with control points
``k·(c_{i+1} − c_i)/(t_{i+k+1} − t_{i+1})`` (de Boor), the matrix
:meth:`UniformSpline.derivative_map`; by the convex-hull property a bound on those control
points bounds the derivative everywhere.

Units: times [s]; the control points carry the joint's unit ([rad] or [m]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.interpolate import BSpline

from motiond.controllers.motion.base import Vector

__all__ = ["UniformSpline", "gauss_points", "segment_taylor"]

Matrix = npt.NDArray[np.float64]


@dataclass(frozen=True)
class UniformSpline:
    """A clamped B-spline space: ``segments`` equal segments over ``[0, duration]``.

    Attributes:
        duration: T [s] (> 0).
        segments: S (≥ 1).
        degree: k (≥ 1); 3 gives a C² trajectory (piecewise-linear acceleration).
    """

    duration: float
    segments: int
    degree: int = 3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(f"spline duration must be a finite number > 0 s (got {self.duration})")
        if self.segments < 1 or self.degree < 1:
            raise ValueError(f"spline needs ≥ 1 segment and degree ≥ 1 (got {self})")

    @property
    def size(self) -> int:
        """Number of control points K = S + k."""
        return self.segments + self.degree

    @property
    def step(self) -> float:
        """Segment length h = T/S [s]."""
        return self.duration / self.segments

    def knots(self) -> Vector:
        """The clamped knot vector (k + 1 repeated end knots), length K + k + 1 [s]."""
        inner = np.linspace(0.0, self.duration, self.segments + 1)
        k = self.degree
        return np.concatenate([np.zeros(k), inner, np.full(k, self.duration)])

    def derivative_map(self, order: int) -> Matrix:
        """The matrix taking control points to those of the ``order``-th derivative spline.

        Shape ``(K − order, K)``; the derivative's knots are ``knots()[order:-order]``.
        """
        t = self.knots()
        k = self.degree
        D = np.eye(self.size)
        for r in range(order):
            kk = k - r
            tt = t[r : len(t) - r] if r else t
            m = D.shape[0]
            step = np.zeros((m - 1, m))
            for i in range(m - 1):
                span = tt[i + kk + 1] - tt[i + 1]
                step[i, i] = -kk / span
                step[i, i + 1] = kk / span
            D = step @ D
        return D

    def basis(self, times: npt.ArrayLike, order: int = 0) -> Matrix:
        """``B`` of shape ``(len(times), K)``: the ``order``-th derivative at ``times`` is
        ``B @ c`` (times are clipped into ``[0, T]``)."""
        x = np.clip(np.asarray(times, dtype=np.float64), 0.0, self.duration)
        k = self.degree - order
        if k < 0:
            return np.zeros((x.size, self.size))
        t = self.knots()
        tt = t[order : len(t) - order] if order else t
        design = BSpline.design_matrix(x, tt, k).toarray()
        return np.asarray(design @ self.derivative_map(order), dtype=np.float64)


def gauss_points(spline: UniformSpline, per_segment: int) -> tuple[Vector, Vector]:
    """Gauss–Legendre nodes [s] and weights [s] with ``per_segment`` points in each segment
    (exact for polynomials of degree ``2·per_segment − 1`` on each segment)."""
    x, w = np.polynomial.legendre.leggauss(per_segment)
    h = spline.step
    starts = np.arange(spline.segments) * h
    nodes = (starts[:, None] + 0.5 * h * (x[None, :] + 1.0)).ravel()
    weights = np.tile(0.5 * h * w, spline.segments)
    return nodes, weights


def segment_taylor(spline: UniformSpline, control: Matrix) -> Matrix:
    """Per-segment Taylor coefficients about each segment's midpoint, for fast sampling.

    Args:
        spline: the space.
        control: control points ``(K, n)``.

    Returns:
        ``(S, k + 1, n)``: on segment ``s``, ``q(t) = Σ_d a[s, d]·(t − m_s)^d`` with
        ``m_s = (s + ½)·h``; exact, since q is one polynomial of degree k there.
    """
    mids = (np.arange(spline.segments) + 0.5) * spline.step
    k = spline.degree
    out = np.empty((spline.segments, k + 1, control.shape[1]))
    for d in range(k + 1):
        out[:, d, :] = (spline.basis(mids, d) @ control) / math.factorial(d)
    return out
