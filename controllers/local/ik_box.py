"""The box-constrained damped least-squares step of IK: the LM step that stays within the limits.

One LM step minimises ``½‖C x − e‖² + ½d‖x‖²`` over the joint change ``x``; within joint
limits it must also keep ``lo ≤ x ≤ hi`` with ``lo = lower − q``, ``hi = upper − q``.  Clamping
the unconstrained step into the box (what the solver did before) changes its direction: a
joint cut at its limit no longer gets the motion of the others that would have made up for it,
so the step can raise the error and LM rejects it (raising the damping) or stalls.  Here the
bound-constrained problem is solved exactly.  Its Hessian ``CᵀC + dI`` is positive definite,
so the problem is strictly convex, its minimiser unique, and its optimality conditions a
linear complementarity problem with a P-matrix, solved by block principal pivoting (Júdice &
Pires 1994; Kim & Park 2011 for bounds):

- the common case costs one solve: when the unconstrained minimiser lies in the box it is
  the answer (the damped solve of :mod:`~motiond.controllers.local.damped_solve`);
- otherwise a guess of the active bounds (the previous LM step's, else the bounds that
  minimiser crosses) fixes those joints at their bounds, the damped system of the free
  ones is solved with the fixed ones moved to the right-hand side, and every joint that
  breaks optimality — a free one outside the box, a fixed one whose multiplier
  ``(CᵀC + dI)x − Cᵀe`` has the wrong sign — changes sides at once; after ``_BACKUP``
  exchanges that do not shrink that set, only the last such joint changes (Murty's rule,
  which terminates for a P-matrix).  On the Panda-like arm a step that meets the limits
  takes 1 solve in half the cases, 3.1 on average.

Two forms: :func:`box_damped_step` in plain floats over columns (the iteration of
:mod:`~motiond.controllers.local.ik_scalar`) and :func:`box_damped_step_numpy` on a dense
Jacobian (the fallback when a Cholesky pivot is not positive).  The tests check both against
``scipy.optimize.lsq_linear`` (BVLS) on ``[C; √d I] x ≈ [e; 0]``; on those random problems
(up to 8 columns) BVLS takes ≈ 180 µs a call, this ≈ 110 µs (lists included), and inside the
IK iteration — warm-started, the normal equations shared by a rejected step's retries —
≈ 45–100 µs on a loaded 2-core machine; most steps need no box solve at all.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from operator import mul

import numpy as np

from motiond.controllers.local.damped_solve import damped_solver, spd_solver
from motiond.controllers.local.frames import Array

__all__ = ["box_damped_step", "box_damped_step_numpy", "normal_equations"]

_MULTIPLIER_TOLERANCE = 1e-13
"""A fixed bound is released only when its multiplier is wrong by more than this (relative to
the gradient's scale ``|Cᵀe|``): rounding must not release and re-fix a bound forever."""

SubSolve = Callable[[list[list[float]], list[float]], "list[float] | None"]
"""``solve(A, b)``: ``A⁻¹b`` for a symmetric positive-definite ``A`` (its lower triangle read)."""

_BACKUP = 1

"""Full exchanges allowed without fewer infeasible bounds before single (Murty) exchanges."""


def normal_equations(
    C: Sequence[Sequence[float]], e: Sequence[float]
) -> tuple[list[list[float]], list[float]]:
    """``CᵀC`` (k×k, both triangles) and ``Cᵀe`` of ``k`` columns ``C`` and errors ``e``."""
    k = len(C)
    H = [[0.0] * k for _ in range(k)]
    for i in range(k):
        ci, Hi = C[i], H[i]
        for j in range(i):
            H[j][i] = Hi[j] = sum(map(mul, ci, C[j]))
        Hi[i] = sum(map(mul, ci, ci))
    return H, [sum(map(mul, c, e)) for c in C]


def _box_qp(
    H: list[list[float]],
    d: float,
    g: list[float],
    first: list[float],
    lo: Sequence[float],
    hi: Sequence[float],
    solve_for: Callable[[int], SubSolve],
    side: list[int],
    guess: Sequence[float],
) -> list[float] | None:
    """``argmin ½xᵀ(H + dI)x − gᵀx`` on the box by block principal pivoting.

    ``first`` is the unconstrained minimiser; ``side`` (per joint −1: at its lower bound,
    +1: at its upper, 0: free) is the guess to start from — all free: the bounds ``guess``
    crosses — and is set in place to the answer's active bounds.  ``solve_for(size)`` gives
    an SPD solver."""
    k = len(g)
    if any(side):
        for j in range(k):
            if (side[j] > 0 and not math.isfinite(hi[j])) or (
                side[j] < 0 and not math.isfinite(lo[j])
            ):
                side[j] = 0
    else:
        for j in range(k):
            side[j] = -1 if guess[j] < lo[j] else 1 if guess[j] > hi[j] else 0
    tolerance = _MULTIPLIER_TOLERANCE * (math.sqrt(sum(map(mul, g, g))) + 1e-300)
    best, backup = k + 1, _BACKUP
    Hd = [row[:] for row in H]
    for i in range(k):
        Hd[i][i] += d
    x = [0.0] * k
    for _ in range(8 * k + 64):
        free: list[int] = []
        for j in range(k):
            if side[j] > 0:
                x[j] = hi[j]
            elif side[j] < 0:
                x[j] = lo[j]
            else:
                x[j] = 0.0
                free.append(j)
        if free:
            if len(free) == k:
                target = first
            else:
                A = [[Hd[i][j] for j in free] for i in free]
                # x is zero on the free joints here: Hd[i]·x sums over the fixed ones only
                b = [g[i] - sum(map(mul, Hd[i], x)) for i in free]
                solved = solve_for(len(free))(A, b)
                if solved is None:
                    return None
                target = solved
            for j, t in zip(free, target, strict=True):
                x[j] = t
        # infeasible: free joints outside the box, fixed ones whose multiplier
        # w = (H + dI)x − g has the wrong sign (at lower: w ≥ 0; at upper: w ≤ 0)
        bad: list[int] = []
        for j in range(k):
            s = side[j]
            if s == 0:
                if x[j] < lo[j] or x[j] > hi[j]:
                    bad.append(j)
            else:
                w = sum(map(mul, Hd[j], x)) - g[j]
                if (w < -tolerance) if s < 0 else (w > tolerance):
                    bad.append(j)
        if not bad:
            return x
        if len(bad) < best:
            best, backup = len(bad), _BACKUP
        elif backup > 0:
            backup -= 1
        else:
            bad = bad[-1:]  # Murty's single exchange: finite for a positive-definite H
        for j in bad:
            if side[j] != 0:
                side[j] = 0
            else:
                side[j] = -1 if x[j] < lo[j] else 1
    # iteration cap (degenerate rounding only): the last iterate clipped, feasible
    return [min(max(v, a), b) for v, a, b in zip(x, lo, hi, strict=True)]


def box_damped_step(
    C: Sequence[Sequence[float]],
    e: Sequence[float],
    d: float,
    lo: Sequence[float],
    hi: Sequence[float],
    unconstrained: list[float] | None = None,
    working: list[int] | None = None,
    normal: tuple[list[list[float]], list[float]] | None = None,
) -> list[float] | None:
    """``argmin ½‖C x − e‖² + ½d‖x‖²`` subject to ``lo ≤ x ≤ hi``, in plain floats.

    Args:
        C: the ``k`` columns of the (weighted) Jacobian, each ``r`` floats.
        e: the ``r`` (weighted) errors.
        d: the damping, > 0.
        lo, hi: the box per column (``lo ≤ 0 ≤ hi``: the present q is within its limits;
            ±inf where a joint has no limit) [rad or m].
        unconstrained: the minimiser without the box when the caller has it already.
        working: the bounds to start from (per column −1 lower, +1 upper, 0 free; the
            previous step's: an LM iteration's active bounds rarely change), set in place
            to the step's active bounds; None: the bounds the unconstrained minimiser crosses.
        normal: ``(CᵀC, Cᵀe)`` (:func:`normal_equations`) when the caller has them (LM
            retries a rejected step at the same point with more damping).

    Returns:
        The step (``k`` floats, within the box exactly), or None when a damped system is not
        numerically positive definite (only rounding can cause it: the caller falls back to
        :func:`box_damped_step_numpy`).
    """
    k, r = len(C), len(e)
    first = unconstrained if unconstrained is not None else damped_solver(k, r)(C, e, d)
    if first is None:
        return None
    if all(a <= v <= b for v, a, b in zip(first, lo, hi, strict=True)):
        return first
    H, g = normal if normal is not None else normal_equations(C, e)
    side = working if working is not None else [0] * k
    return _box_qp(H, d, g, first, lo, hi, spd_solver, side, first)


def box_damped_step_numpy(J: Array, e: Array, d: float, lo: Array, hi: Array) -> Array:
    """:func:`box_damped_step` on a dense ``(r, k)`` Jacobian with numpy's LU (always answers:
    ``JᵀJ + dI`` with ``d > 0`` is nonsingular)."""
    k = J.shape[1]
    H = J.T @ J
    A = H.copy()
    A.flat[:: k + 1] += d
    g = J.T @ e
    first: list[float] = np.linalg.solve(A, g).tolist()
    lo_l, hi_l = lo.tolist(), hi.tolist()
    if all(a <= v <= b for v, a, b in zip(first, lo_l, hi_l, strict=True)):
        return np.array(first)

    def lu(size: int) -> SubSolve:
        def solve(A: list[list[float]], b: list[float]) -> list[float]:
            out: list[float] = np.linalg.solve(np.array(A), np.array(b)).tolist()
            return out

        return solve

    x = _box_qp(H.tolist(), d, g.tolist(), first, lo_l, hi_l, lu, [0] * k, first)
    assert x is not None  # LU always answers
    return np.array(x)
