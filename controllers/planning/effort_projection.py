"""The thesis' second algorithm (§7.2.2): gradient projection onto the constraints' null space.

The thesis' variables are the trajectory *and* the torques, ``X = (τ, y)``, kept on the
dynamics ``C(X) = τ − ID(q(y), q̇(y), q̈(y)) = 0`` (7.9.a) while the cost ``f = Σ w τᵀWτ``
falls (7.9.b).  Each iteration:

1. ``A = [V U]`` (7.13), the constraints' Jacobian split into t dependent columns V and the
   rest: here the dependent variables are every τ (``∂C/∂τ = I``) plus, for each limit
   that is active (an inequality held at its bound, added to C: Rosen's active set), one
   trajectory variable picked by QR with column pivoting so that V is well conditioned;
2. ``Z = [−V⁻¹U; I]`` (7.14): its columns span the directions that keep ``C`` (linearised)
   at 0 — with ``V = I`` for τ its τ block is ``J = ∂τ/∂y``, i.e. the torques follow the
   trajectory;
3. ``p_z = −Zᵀg`` (7.15) — the projected gradient — scaled by the reduced Gauss–Newton
   Hessian, ``p_z = −(ZᵀGZ)⁻¹Zᵀg`` (G = ∇²f = 2wW on the τ block, the projected Newton
   direction of Gill, Murray & Wright 1981 §5.1, the thesis' reference; ``scaled=False`` keeps
   the thesis' plain steepest descent, which needs far more iterations);
4. ``p = Z p_z`` (7.16), ``s = αp`` (7.17) with α bounded by the first inactive limit it
   would cross (that limit then joins the active set) and chosen for (7.19):
   ``μ₁·α·(−gᵀp) ≤ f(X^k) − f(X^{k+1}) ≤ μ₂·α·(−gᵀp)`` (the right side only widens a
   steepest step: a scaled step of 1 is the minimiser of the local model);
5. back onto ``C = 0`` (7.18.b): τ is recomputed from the dynamics (exact, V = I) and the
   active torque limits, which bend, are met again by minimum-norm corrections in y.

At a point where the projected step vanishes, the active limits' Lagrange multipliers are
read from ``∇f = Aᵀλ``; one with the wrong sign (the limit is holding the cost up) leaves the
active set; when none does the point satisfies the KKT conditions and the method stops.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.linalg

from motiond.controllers.motion.base import Vector

from .effort_problem import EffortProblem
from .effort_solver import (
    LINE_SEARCH_STEPS,
    SUFFICIENT_DECREASE,
    Budget,
    Matrix,
    SolveResult,
    solve_spd,
)

__all__ = ["null_space_basis", "solve_projection"]

UPPER_DECREASE = 0.9
"""μ₂ of (7.19)–(7.20): with μ₁ = 10⁻⁴, 0 < μ₁ ≤ μ₂ ≤ 1."""

FEASIBILITY_TOLERANCE = 1e-9
"""A scaled limit row may read down to −this after a restoration (round-off)."""

RESTORATION_STEPS = 3
"""Most minimum-norm corrections putting the active torque limits back at their bounds."""


Indices = npt.NDArray[np.intp]


def null_space_basis(A: Matrix) -> tuple[Matrix, Indices, Indices]:
    """The thesis' ``Z = [−V⁻¹U; I]`` (7.14) for ``A`` (t × D, full row rank), un-permuted.

    Returns:
        ``(Z (D, D − t), dependent column indices (V's), independent ones (U's))``;
        ``A @ Z = 0`` and ``Z[independent] = I``.
    """
    t, D = A.shape
    if t == 0:
        return np.eye(D), np.zeros(0, dtype=np.intp), np.arange(D, dtype=np.intp)
    _, _, piv = scipy.linalg.qr(A, mode="economic", pivoting=True)
    dep = np.asarray(piv[:t], dtype=np.intp)
    ind = np.asarray(piv[t:], dtype=np.intp)
    V, U = A[:, dep], A[:, ind]
    Z = np.zeros((D, D - t))
    Z[dep] = -np.linalg.solve(V, U)
    Z[ind] = np.eye(D - t)
    return Z, dep, ind


def _rank(A: Matrix) -> int:
    if A.shape[0] == 0:
        return 0
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > 1e-9 * max(1.0, float(s[0]))))


def solve_projection(
    problem: EffortProblem,
    y0: Vector,
    budget: Budget,
    tolerance: float = 1e-5,
    scaled: bool = True,
) -> SolveResult:
    """Minimise the effort from a feasible ``y0`` by gradient projection with an active set.

    Args:
        problem: the transcribed move.
        y0: a start meeting every limit (thesis (7.12)).
        budget: iterations left.
        tolerance: stop when the predicted decrease is below this fraction of the cost.
        scaled: use the reduced Gauss–Newton Hessian (False: the thesis' steepest descent).
    """
    start = budget.used
    y = y0
    ev = problem.evaluate(y)
    active: list[int] = []
    alpha_prev = 1.0
    while True:
        if not budget.spend():
            return SolveResult(y, budget.used - start, False)
        assert ev.grad is not None
        assert ev.hess is not None
        assert ev.jac is not None
        grad, G = ev.grad, ev.jac
        A = G[active] if active else np.zeros((0, y.size))
        Z, _, _ = null_space_basis(A)
        gz = Z.T @ grad  # Zᵀg: the thesis' τ block contributes Jᵀ∂f/∂τ = ∇_y f
        if scaled:
            pz = -solve_spd(Z.T @ ev.hess @ Z, gz)
        else:
            pz = -gz
        p = Z @ pz
        predicted = -float(grad @ p)
        if predicted <= tolerance * max(ev.cost, 1e-12):
            if not active:
                return SolveResult(y, budget.used - start, True)
            lam = np.linalg.lstsq(A.T, grad, rcond=None)[0]
            worst = int(np.argmin(lam))
            if lam[worst] >= -1e-9 * max(1.0, float(np.max(np.abs(lam)))):
                return SolveResult(y, budget.used - start, True)
            active.pop(worst)
            continue
        g = ev.constraints
        Gp = G @ p
        inactive = np.ones(g.size, dtype=bool)
        inactive[active] = False
        toward = inactive & (Gp < 0.0)
        alpha_max, blocking = np.inf, -1
        if np.any(toward):
            ratios = np.full(g.size, np.inf)
            ratios[toward] = np.maximum(g[toward], 0.0) / -Gp[toward]
            blocking = int(np.argmin(ratios))
            alpha_max = float(ratios[blocking])
        alpha = min(1.0 if scaled else 2.0 * alpha_prev, alpha_max)
        accepted = None
        for _ in range(LINE_SEARCH_STEPS):
            trial = _restore(problem, y + alpha * p, A, active)
            if trial is not None:
                et = problem.evaluate(trial, False)
                decrease = ev.cost - et.cost
                feasible = float(np.min(et.constraints)) >= -FEASIBILITY_TOLERANCE
                if feasible and decrease >= SUFFICIENT_DECREASE * alpha * predicted:
                    accepted = trial
                    if (
                        not scaled
                        and decrease > UPPER_DECREASE * alpha * predicted
                        and 2.0 * alpha <= alpha_max
                    ):
                        wider = _restore(problem, y + 2.0 * alpha * p, A, active)
                        if wider is not None:
                            ew = problem.evaluate(wider, False)
                            if (
                                float(np.min(ew.constraints)) >= -FEASIBILITY_TOLERANCE
                                and ew.cost < et.cost
                            ):
                                accepted, alpha = wider, 2.0 * alpha
                    break
            alpha *= 0.5
        if accepted is None:
            # a limit that blocks at once is held, and the step projected again
            if (
                blocking >= 0
                and alpha_max < 1e-12
                and blocking not in active
                and _rank(G[[*active, blocking]]) > len(active)
            ):
                active.append(blocking)
                continue
            return SolveResult(y, budget.used - start, True)
        alpha_prev = alpha
        y = accepted
        ev = problem.evaluate(y)
        assert ev.jac is not None
        if (
            blocking >= 0
            and alpha >= alpha_max * (1.0 - 1e-9)
            and blocking not in active
            and _rank(ev.jac[[*active, blocking]]) > len(active)
        ):
            active.append(blocking)


def _restore(problem: EffortProblem, y: Vector, A: Matrix, active: list[int]) -> Vector | None:
    """Put the active limits back at their bounds (7.18.b): ``y ← y − A⁺ g_active(y)``."""
    if not active:
        return y
    pinv = np.linalg.pinv(A)
    for _ in range(RESTORATION_STEPS):
        g = problem.evaluate(y, False).constraints[active]
        if float(np.max(np.abs(g))) <= FEASIBILITY_TOLERANCE:
            return y
        y = y - pinv @ g
    g = problem.evaluate(y, False).constraints[active]
    return y if float(np.max(np.abs(g))) <= 1e3 * FEASIBILITY_TOLERANCE else None
