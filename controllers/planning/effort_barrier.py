"""The thesis' first algorithm (§7.2.1): the logarithmic barrier method.

``B(y, r) = f(y) − r·Σ ln g_i(y)`` (7.5); for each r the minimiser ``y*(r)`` solves
``∂B/∂y = 0`` (7.6), found by Newton's method (:func:`.effort_solver.barrier_minimise`); then
r shrinks and ``y* = lim_{r→0} y*(r)`` (7.7).  The dynamics are substituted (τ is an explicit
function of the trajectory, so the equality constraints of the thesis' formulation vanish
into y), and every limit is an inequality ``g ≥ 0`` under the barrier.  For a convex problem
the cost at ``y*(r)`` is within ``r·(number of rows)`` of the optimum (the duality gap), so
the outer loop stops when that bound is below ``tolerance`` of the cost.
"""

from __future__ import annotations

import numpy as np

from motiond.controllers.motion.base import Vector

from .effort_problem import EffortProblem
from .effort_solver import Budget, Local, Matrix, SolveResult, barrier_minimise

__all__ = ["problem_local", "solve_barrier"]

SHRINK = 0.1
"""r is divided by 10 after each inner minimisation."""


def problem_local(problem: EffortProblem) -> Local:
    """The problem as the solvers' ``local(y, derivatives)`` callable."""

    def local(y: Vector, derivatives: bool) -> tuple[float, Vector, Matrix, Vector, Matrix]:
        ev = problem.evaluate(y, derivatives)
        if not derivatives:
            return ev.cost, np.zeros(0), np.zeros((0, 0)), ev.constraints, np.zeros((0, 0))
        assert ev.grad is not None
        assert ev.hess is not None
        assert ev.jac is not None
        return ev.cost, ev.grad, ev.hess, ev.constraints, ev.jac

    return local


def solve_barrier(
    problem: EffortProblem, y0: Vector, budget: Budget, tolerance: float = 1e-5
) -> SolveResult:
    """Minimise the effort from a strictly feasible ``y0`` by the barrier method.

    Args:
        problem: the transcribed move.
        y0: start with every ``g > 0``.
        budget: iterations left.
        tolerance: relative accuracy of the cost (gap bound and Newton decrement).
    """
    start = budget.used
    local = problem_local(problem)
    rows = max(1, problem.constraint_count)
    f0 = problem.evaluate(y0, False).cost
    r = 0.1 * max(f0, 1e-12) / rows
    y = y0
    while True:
        f = problem.evaluate(y, False).cost
        y, ok = barrier_minimise(local, y, r, budget, tolerance * max(f, 1e-12))
        if not ok:
            return SolveResult(y, budget.used - start, False)
        f = problem.evaluate(y, False).cost
        if rows * r <= tolerance * max(f, 1e-12):
            return SolveResult(y, budget.used - start, True)
        r *= SHRINK
