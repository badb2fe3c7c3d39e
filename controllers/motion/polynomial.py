"""Quintic boundary-value polynomials and exact extrema of polynomials on an interval.

Coefficients are ascending (``c[0] + c[1]·s + … + c[5]·s⁵``) in the *normalised* time
``s = t / T ∈ [0, 1]``, one column per joint, so every joint of a synchronised move shares one
evaluation.  Derivatives in physical time divide by ``T`` per order.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.polynomial import polynomial as npoly

from .base import Vector

__all__ = [
    "MIN_JERK_PEAK_ACCELERATION",
    "MIN_JERK_PEAK_VELOCITY",
    "abs_max_on_unit_interval",
    "evaluate_quintic",
    "quintic_coefficients",
    "range_on_unit_interval",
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
        for r in npoly.polyroots(dc):
            if abs(r.imag) < 1e-9 and 0.0 < r.real < 1.0:
                candidates.append(float(r.real))
    values = npoly.polyval(np.asarray(candidates), c)
    return float(np.min(values)), float(np.max(values))


def abs_max_on_unit_interval(coef: npt.ArrayLike) -> float:
    """Exact max |p(s)| over s ∈ [0, 1] for ascending coefficients ``coef``."""
    lo, hi = range_on_unit_interval(coef)
    return max(-lo, hi)
