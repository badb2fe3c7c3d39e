"""Quintic boundary-value polynomials and exact extrema of polynomials on an interval.

Coefficients are ascending (``c[0] + c[1]·s + … + c[5]·s⁵``) in the *normalised* time
``s = t / T ∈ [0, 1]``, one column per joint, so every joint of a synchronised move shares one
evaluation.  Derivatives in physical time divide by ``T`` per order.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.polynomial import polynomial as npoly
from numpy.polynomial import polyutils

from .base import Vector

__all__ = [
    "MIN_JERK_PEAK_ACCELERATION",
    "MIN_JERK_PEAK_VELOCITY",
    "abs_max_on_unit_interval",
    "abs_max_on_unit_interval_batch",
    "evaluate_quintic",
    "quintic_coefficients",
    "range_on_unit_interval",
    "range_on_unit_interval_batch",
    "sample_quintic",
]

MIN_JERK_PEAK_VELOCITY = 1.875
"""Peak speed of a rest-to-rest minimum-jerk move is ``1.875·|Δ|/T`` (at s = ½)."""

MIN_JERK_PEAK_ACCELERATION = 10.0 / np.sqrt(3.0)
"""Peak acceleration of a rest-to-rest minimum-jerk move is ``5.7735·|Δ|/T²`` (s = ½ ∓ √3/6)."""


def quintic_coefficients(
    q0: Vector, v0: Vector, a0: Vector, q1: Vector, v1: Vector, a1: Vector, T: float
) -> npt.NDArray[np.float64]:
    """Coefficients (6, N) in ``s = t/T`` meeting position, velocity and acceleration at both ends.

    Args:
        q0, q1: start and end positions [rad].
        v0, v1: start and end velocities [rad/s].
        a0, a1: start and end accelerations [rad/s²].
        T: duration [s] (> 0).
    """
    d = q1 - q0
    V0, V1 = v0 * T, v1 * T
    A0, A1 = a0 * T * T, a1 * T * T
    c = np.empty((6, q0.shape[0]))
    c[0] = q0
    c[1] = V0
    c[2] = 0.5 * A0
    c[3] = 10.0 * d - 6.0 * V0 - 4.0 * V1 - 1.5 * A0 + 0.5 * A1
    c[4] = -15.0 * d + 8.0 * V0 + 7.0 * V1 + 1.5 * A0 - A1
    c[5] = 6.0 * d - 3.0 * V0 - 3.0 * V1 - 0.5 * A0 + 0.5 * A1
    return c


def evaluate_quintic(
    c: npt.NDArray[np.float64], s: npt.NDArray[np.float64], T: float
) -> tuple[Vector, Vector, Vector]:
    """Position, velocity and acceleration of coefficients ``c`` (6, N) at normalised ``s``.

    ``s`` is a scalar array (→ vectors of N) or shape (M, 1) (→ grids of M×N); it is used as
    given (clamp it to [0, 1] first).
    """
    c0, c1, c2, c3, c4, c5 = c
    q = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
    dq = c1 + s * (2.0 * c2 + s * (3.0 * c3 + s * (4.0 * c4 + s * (5.0 * c5))))
    ddq = 2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * (20.0 * c5)))
    return q, dq / T, ddq / (T * T)


def sample_quintic(c: npt.NDArray[np.float64], s: float, T: float) -> tuple[Vector, Vector, Vector]:
    """:func:`evaluate_quintic` at one scalar ``s`` (the per-tick path).

    One (3, 6) × (6, N) product instead of fifteen array operations: about 8× faster for
    the few joints of a rig.
    """
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    iT = 1.0 / T
    iT2 = iT * iT
    basis = np.array(
        [
            1.0, s, s2, s3, s4, s4 * s,
            0.0, iT, 2.0 * s * iT, 3.0 * s2 * iT, 4.0 * s3 * iT, 5.0 * s4 * iT,
            0.0, 0.0, 2.0 * iT2, 6.0 * s * iT2, 12.0 * s2 * iT2, 20.0 * s3 * iT2,
        ]
    ).reshape(3, 6)  # fmt: skip
    out = basis @ c
    return out[0], out[1], out[2]


def range_on_unit_interval(coef: npt.ArrayLike) -> tuple[float, float]:
    """Exact (min, max) of the polynomial with ascending ``coef`` over s ∈ [0, 1].

    The extrema are at an end or at a real root of the derivative inside the interval.
    """
    c = np.asarray(coef, dtype=np.float64)
    candidates = [0.0, 1.0]
    dc = npoly.polyder(c)
    if dc.size and np.any(dc != 0.0):
        # Drop leading coefficients below 1e-6 of the largest: they would throw the companion
        # matrix out of scale (huge spurious roots, inaccurate small ones).  Only the
        # *location* of an extremum moves (by ~1e-6); its value is taken from the full
        # polynomial, so it is off by ~1e-12 (second order at a smooth extremum).
        dc = polyutils.trimcoef(dc, 1e-6 * float(np.max(np.abs(dc))))
        for r in npoly.polyroots(dc):
            if abs(r.imag) < 1e-9 and 0.0 < r.real < 1.0:
                candidates.append(float(r.real))
    values = npoly.polyval(np.asarray(candidates), c)
    return float(np.min(values)), float(np.max(values))


def _eval_columns(c: npt.NDArray[np.float64], s: npt.NDArray[np.float64]) -> Vector:
    """Evaluate column polynomials ``c`` (deg+1, N) at points ``s`` (K, N) → (K, N)."""
    out = np.zeros_like(s)
    for row in c[::-1]:
        out = out * s + row
    return out


def range_on_unit_interval_batch(coef: npt.ArrayLike) -> tuple[Vector, Vector]:
    """Exact per-column (min, max) over s ∈ [0, 1] of polynomials ``coef`` (deg+1, N).

    The derivative's roots come from the eigenvalues of a batch of companion matrices (one
    LAPACK call for every column); a column whose derivative's leading coefficient is below
    1e-6 of its largest falls back to :func:`range_on_unit_interval`, which trims it.
    """
    c = np.asarray(coef, dtype=np.float64)
    col_scale = np.max(np.abs(c), axis=0) if c.size else np.zeros(0)
    while c.shape[0] > 1 and np.all(np.abs(c[-1]) <= 1e-6 * col_scale):
        c = c[:-1]  # a degree no column uses (a cubic stored as a quintic)
    deg, n = c.shape[0] - 1, c.shape[1]
    ends = np.stack([c[0], c.sum(axis=0)])  # p(0), p(1)
    lo, hi = ends.min(axis=0), ends.max(axis=0)
    if deg < 2 or n == 0:
        return lo, hi
    dc = c[1:] * np.arange(1, deg + 1, dtype=np.float64)[:, None]  # derivative, ascending
    m = deg - 1  # derivative degree
    lead = dc[m]
    scale = np.max(np.abs(dc), axis=0)
    ok = np.abs(lead) > 1e-6 * np.where(scale > 0, scale, 1.0)
    if np.any(ok):
        b = dc[:m, ok] / lead[ok]  # monic: s^m + b[m-1] s^(m-1) + … + b[0]
        comp = np.zeros((int(ok.sum()), m, m))
        if m > 1:
            comp[:, np.arange(1, m), np.arange(m - 1)] = 1.0
        comp[:, :, m - 1] = -b.T
        roots = np.linalg.eigvals(comp)  # (k, m)
        real = np.abs(roots.imag) < 1e-9
        r = roots.real
        inside = real & (r > 0.0) & (r < 1.0)
        pts = np.where(inside, r, 0.0).T  # (m, k); outside → s = 0, already an end
        vals = _eval_columns(c[:, ok], pts)
        lo[ok] = np.minimum(lo[ok], vals.min(axis=0))
        hi[ok] = np.maximum(hi[ok], vals.max(axis=0))
    for j in np.flatnonzero(~ok):
        lo[j], hi[j] = range_on_unit_interval(c[:, j])
    return lo, hi


def abs_max_on_unit_interval_batch(coef: npt.ArrayLike) -> Vector:
    """Exact per-column max |p(s)| over s ∈ [0, 1] (see :func:`range_on_unit_interval_batch`)."""
    lo, hi = range_on_unit_interval_batch(coef)
    return np.maximum(-lo, hi)


def abs_max_on_unit_interval(coef: npt.ArrayLike) -> float:
    """Exact max |p(s)| over s ∈ [0, 1] for ascending coefficients ``coef``."""
    lo, hi = range_on_unit_interval(coef)
    return max(-lo, hi)
