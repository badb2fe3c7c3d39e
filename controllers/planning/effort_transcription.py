"""The direct transcription solved by a general NLP solver: scipy's SLSQP.

The same finite problem as the thesis' methods (:mod:`.effort_problem`: the spline's free
control points, the quadrature cost, the scaled limit rows), handed to
:func:`scipy.optimize.minimize` with ``method="SLSQP"`` (Kraft's sequential least-squares
QP: a quasi-Newton BFGS model of the Lagrangian, every limit row an inequality with its
analytic Jacobian).  SLSQP does not need a feasible start and gives the comparison the
issue asks for; its ``maxiter`` takes the iterations left in the budget.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import minimize

from motiond.controllers.motion.base import Vector

from .effort_problem import EffortProblem
from .effort_solver import Budget, Matrix, SolveResult

__all__ = ["solve_slsqp"]

Point = np.ndarray[tuple[int], np.dtype[np.float64]]
"""A 1-D float vector, as scipy's stubs type SLSQP's iterate."""


def solve_slsqp(
    problem: EffortProblem, y0: Vector, budget: Budget, tolerance: float = 1e-10
) -> SolveResult:
    """Minimise the effort by SLSQP from ``y0`` (feasible or not).

    Args:
        problem: the transcribed move.
        y0: start.
        budget: iterations left (SLSQP's ``maxiter``).
        tolerance: SLSQP's ``ftol`` on the scaled cost.
    """
    left = budget.limit - budget.used
    if left <= 0:
        return SolveResult(y0, 0, False)

    def cost(y: Point) -> float:
        return problem.evaluate(y).cost

    def grad(y: Point) -> Point:
        g = problem.evaluate(y).grad
        assert g is not None
        return np.asarray(g, dtype=np.float64).reshape(-1)

    def rows(y: Point) -> Point:
        return np.asarray(problem.evaluate(y, False).constraints, dtype=np.float64).reshape(-1)

    def rows_jac(y: Point) -> Matrix:
        j = problem.evaluate(y).jac
        assert j is not None
        return j

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # SLSQP's trial points may overflow
        # scipy-stubs' overloads do not cover a constraint dict carrying its own "jac"
        res = minimize(  # type: ignore[call-overload]
            cost,
            y0,
            jac=grad,
            method="SLSQP",
            constraints=[{"type": "ineq", "fun": rows, "jac": rows_jac}],
            options={"maxiter": left, "ftol": tolerance},
        )
    its = int(res.nit)
    budget.used += min(its, left)
    y = np.asarray(res.x, dtype=np.float64)
    return SolveResult(y, its, bool(res.success))
