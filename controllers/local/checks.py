"""Checks of local control's inputs at its load- and plan-time entry points.

Entry points called once per model, plan or IK request (placements, IK tasks and starts,
rotation conversions) refuse a non-finite number or a 3×3 that is not a rotation with an
:class:`InputError` naming the argument and what is wrong.  The per-tick computations
(forward kinematics, Jacobians, RNEA, the mass matrix, forward dynamics, the integrators) do
not check: a check costs them 4–19 % (docs/local-control.md, "Hostile numbers"); they
propagate NaN/inf to their output, and the daemon's write guard
(:mod:`motiond.daemon.bus_io`) is what keeps a non-finite value from reaching a servo.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike

__all__ = [
    "ROTATION_TOLERANCE",
    "InputError",
    "NonFiniteInput",
    "NotARotation",
    "require_finite",
    "require_finite_scalar",
    "require_rotation",
]

Array = npt.NDArray[np.float64]

ROTATION_TOLERANCE = 1e-6
"""How far a rotation may be from one: every entry of ``RᵀR − I`` and ``det R − 1`` within
this (a rotation computed in float64 is within ~1e-15; a config's 6-digit one within ~1e-6)."""


class InputError(ValueError):
    """An argument of a local-control entry point is unusable.

    Attributes:
        argument: the argument's name (``target``, ``q0``, ``rotation``, …).
        problem: what is wrong with it, and what is expected.
    """

    def __init__(self, argument: str, problem: str) -> None:
        self.argument = argument
        self.problem = problem
        super().__init__(f"{argument} {problem}")


class NonFiniteInput(InputError):
    """An argument holds NaN or ±inf."""


class NotARotation(InputError):
    """A 3×3 argument is not a rotation (not orthonormal, or a reflection: det −1).

    Attributes:
        orthogonality_error: ``max |RᵀR − I|``.
        determinant: ``det R``.
    """

    def __init__(self, argument: str, orthogonality_error: float, determinant: float) -> None:
        self.orthogonality_error = orthogonality_error
        self.determinant = determinant
        what = "a reflection (det −1)" if determinant < 0.0 else "not orthonormal"
        super().__init__(
            argument,
            f"must be a rotation (orthonormal, det +1, within {ROTATION_TOLERANCE:g}); it is "
            f"{what}: max |RᵀR − I| = {orthogonality_error:.3g}, det = {determinant:.6g}",
        )


def require_finite(argument: str, value: ArrayLike) -> Array:
    """``value`` as a float64 array; :class:`NonFiniteInput` naming ``argument`` (and the
    first bad entry) when any entry is NaN or ±inf."""
    a = np.asarray(value, dtype=np.float64)
    if not np.isfinite(a).all():
        where = np.argwhere(~np.isfinite(a))[0]
        at = f"[{', '.join(str(int(k)) for k in where)}]" if a.ndim else ""
        raise NonFiniteInput(
            argument, f"must be finite; entry {argument}{at} is {float(a[tuple(where)])}"
        )
    return a


def require_rotation(argument: str, value: ArrayLike) -> Array:
    """``value`` as a finite 3×3 rotation matrix (float64).

    Raises:
        InputError: not 3×3.
        NonFiniteInput: a NaN or ±inf entry.
        NotARotation: ``RᵀR`` differs from I, or ``det R`` from +1, by more than
            :data:`ROTATION_TOLERANCE` (a scaled rotation, a shear, a reflection).
    """
    R = np.asarray(value, dtype=np.float64)
    if R.shape != (3, 3):
        raise InputError(argument, f"must be a 3×3 rotation matrix (got shape {R.shape})")
    # Plain floats, written out: for a 3×3, numpy's call overhead is the whole cost.
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    err = max(
        abs(a * a + d * d + g * g - 1.0),
        abs(b * b + e * e + h * h - 1.0),
        abs(c * c + f * f + i * i - 1.0),
        abs(a * b + d * e + g * h),
        abs(a * c + d * f + g * i),
        abs(b * c + e * f + h * i),
    )
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not (err <= ROTATION_TOLERANCE and abs(det - 1.0) <= ROTATION_TOLERANCE):
        require_finite(argument, R)  # NaN/inf fail the test above too: say which it was
        raise NotARotation(argument, err, det)
    return R


def require_finite_scalar(argument: str, value: float) -> float:
    """``value`` as a float; :class:`NonFiniteInput` when it is NaN or ±inf."""
    x = float(value)
    if not math.isfinite(x):
        raise NonFiniteInput(argument, f"must be finite (got {x})")
    return x
