"""What the minimum-effort solvers share: the iteration budget, the result, the barrier's
Newton iteration and the phase-I search for a strictly feasible start.

The inner iteration minimises the barrier function of thesis (7.5),
``B(y, r) = f(y) − r·Σ ln g_i(y)``, by damped Newton steps with the Gauss–Newton Hessian
``H_f + r·Gᵀ diag(1/g²) G`` (G = ∂g/∂y; the constraints' own curvature dropped), a step cut
to 99 % of the way to the nearest constraint (linear prediction, then checked), and a
backtracking search for the sufficient decrease of (7.19)'s left side,
``B(y + αp) ≤ B(y) + μ₁·α·∇Bᵀp``.  It stops when the Newton decrement ``−∇Bᵀp/2`` is below
the tolerance (B is then within about that of its minimum for this r).

Nothing here reads a clock: every iteration spends one unit of a :class:`Budget`, and a
line search at most ``LINE_SEARCH_STEPS`` evaluations, so a request is bounded in work.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from motiond.controllers.motion.base import Vector

__all__ = [
    "LINE_SEARCH_STEPS",
    "Budget",
    "Local",
    "SolveResult",
    "barrier_minimise",
    "phase_one",
    "solve_spd",
]

Matrix = npt.NDArray[np.float64]

LINE_SEARCH_STEPS = 40
"""Most trial steps in one line search (each halves α)."""

SUFFICIENT_DECREASE = 1e-4
"""μ₁ of (7.19): the fraction of the predicted decrease a step must achieve."""


@dataclass
class Budget:
    """Iterations left for one plan (shared by its phases and methods).

    Attributes:
        limit: the most iterations.
        used: spent so far.
    """

    limit: int
    used: int = 0

    def spend(self) -> bool:
        """Take one iteration; False (and nothing taken) when the budget is spent."""
        if self.used >= self.limit:
            return False
        self.used += 1
        return True


@dataclass(frozen=True)
class SolveResult:
    """A solver's outcome.

    Attributes:
        y: the final point (feasible: every g > 0, or ≥ −tolerance for the active-set and
            SLSQP methods).
        iterations: iterations this solver took.
        converged: its stopping test was met (False: the budget ran out first).
    """

    y: Vector
    iterations: int
    converged: bool


Local = Callable[[Vector, bool], tuple[float, Vector, Matrix, Vector, Matrix]]
"""``local(z, derivatives) -> (f, ∇f, H_f, g, ∂g/∂z)``; without derivatives the last three
may be empty arrays (only f and g are read)."""


def solve_spd(H: Matrix, rhs: Vector) -> Vector:
    """``H⁻¹ rhs`` for a symmetric positive semi-definite H, regularised by a relative
    10⁻¹⁰ of its diagonal (Cholesky; least squares if that still fails)."""
    d = np.diag(H)
    reg = 1e-10 * max(float(np.max(np.abs(d))) if d.size else 0.0, 1e-300)
    A = H + reg * np.eye(H.shape[0])
    try:
        L = np.linalg.cholesky(A)
        x = np.linalg.solve(L.T, np.linalg.solve(L, rhs))
    except np.linalg.LinAlgError:
        x = np.linalg.lstsq(A, rhs, rcond=None)[0]
    return np.asarray(x, dtype=np.float64)


def _barrier_value(f: float, g: Vector, r: float) -> float:
    if g.size and float(np.min(g)) <= 0.0:
        return math.inf
    return f - r * float(np.sum(np.log(g))) if g.size else f


def barrier_minimise(
    local: Local,
    z: Vector,
    r: float,
    budget: Budget,
    tolerance: float,
    stop: Callable[[Vector], bool] | None = None,
) -> tuple[Vector, bool]:
    """Minimise ``B(z, r)`` from a strictly feasible ``z``; returns ``(z, converged)``.

    ``stop(z)`` true ends the iteration early (reported as converged).
    """
    f, grad, H, g, G = local(z, True)
    B = _barrier_value(f, g, r)
    while True:
        if stop is not None and stop(z):
            return z, True
        if not budget.spend():
            return z, False
        inv = 1.0 / g
        gradB = grad - r * (G.T @ inv)
        Gs = G * inv[:, None]
        HB = H + r * (Gs.T @ Gs)
        p = -solve_spd(HB, gradB)
        decrement = -float(gradB @ p)
        if decrement <= 2.0 * tolerance:
            return z, True
        Gp = G @ p
        toward = Gp < 0.0
        alpha = 1.0
        if np.any(toward):
            alpha = min(1.0, 0.99 * float(np.min(-g[toward] / Gp[toward])))
        for _ in range(LINE_SEARCH_STEPS):
            trial = z + alpha * p
            ft, _, _, gt, _ = local(trial, False)
            Bt = _barrier_value(ft, gt, r)
            if Bt <= B - SUFFICIENT_DECREASE * alpha * decrement:
                break
            alpha *= 0.5
        else:
            return z, True  # no descent left at this precision: z is the minimiser
        z = trial
        f, grad, H, g, G = local(z, True)
        B = _barrier_value(f, g, r)


def phase_one(local: Local, z: Vector, budget: Budget) -> tuple[Vector | None, Vector, int]:
    """A strictly feasible point near ``z`` (thesis (7.12): the start must satisfy the
    constraints): minimise ``s`` subject to ``g(z) + s > 0`` and ``s > −½`` by the barrier,
    stopping as soon as ``s < 0``.

    Returns:
        ``(feasible point or None, the last point, the worst row there)``: None when the
        constraints cannot all hold (s stayed ≥ 0 down to r = 10⁻⁸) or the budget ran out.
    """
    _, _, _, g0, _ = local(z, False)
    if g0.size == 0 or float(np.min(g0)) > 0.0:
        return z, z, int(np.argmin(g0)) if g0.size else -1
    D = z.size

    def augmented(x: Vector, derivatives: bool) -> tuple[float, Vector, Matrix, Vector, Matrix]:
        zz, s = x[:D], float(x[D])
        _, _, _, g, G = local(zz, derivatives)
        ga = np.concatenate([g + s, [s + 0.5]])
        if not derivatives:
            return s, np.zeros(0), np.zeros((0, 0)), ga, np.zeros((0, 0))
        Ga = np.zeros((ga.size, D + 1))
        Ga[:-1, :D] = G
        Ga[:, D] = 1.0
        grad = np.zeros(D + 1)
        grad[D] = 1.0
        return s, grad, np.zeros((D + 1, D + 1)), ga, Ga

    x = np.concatenate([z, [max(0.0, -float(np.min(g0))) + 0.1]])
    r = 1e-2
    while r >= 1e-8:
        x, done = barrier_minimise(augmented, x, r, budget, 1e-12, stop=lambda v: v[D] < 0.0)
        if x[D] < 0.0:
            return x[:D], x[:D], -1
        if not done:
            break
        r *= 0.1
    _, _, _, g, _ = local(x[:D], False)
    return None, x[:D], int(np.argmin(g))
