"""Inverse kinematics: tasks on named frames, the thesis' Newton–Raphson and damped least squares.

Two methods (``IKOptions.method``):

- ``"newton"`` — the thesis' method (4.4–4.15, after Goldenberg 1985): the 6-vector residual
  (4.7) in the current tip frame (:func:`thesis_residual`), the Newton step ``r + J δ = 0``
  solved with the pseudo-inverse (4.12), and a step ``q ← q + λδ`` with λ halved until
  ``G(q) = Σ r_j²`` decreases (4.13–4.15).  ``J = ∂r/∂θ ≈ −J_tip`` (tip axes; exact at the
  solution): the exact derivative of (4.7) was tried and does worse (75 % vs 83 % success on
  the L-3), following G into (4.7)'s spurious zeros at half-turn errors — (4.7)'s orientation
  rows are ``sin(angle)·axis``, so the success test uses the true angle, never G alone.
- ``"lm"`` (default) — damped least squares (Levenberg–Marquardt) on the world-axes error
  ``[p* − p; log(R* Rᵀ)]``, robust at singularities (every chain here is singular at q = 0).

Both clamp q into the joint limits after each step (a solution outside the limits is not a
success), start from ``q0`` (warm start: the previous solution), and on failure restart from
seeded random configurations within the limits — those of a per-model table whose task poses
are nearest the target first (:mod:`~motiond.controllers.local.ik_seeds`) — until the budget
is spent.  Several tasks are solved at once (five fingertips of a hand).  Non-convergence is
a returned :class:`IKResult`, never an exception.  The LM iteration runs in plain floats
(:mod:`~motiond.controllers.local.ik_scalar`); the thesis' method in numpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property
from operator import mul

import numpy as np
from numpy.typing import ArrayLike, NDArray

from motiond.controllers.local.checks import InputError, require_finite
from motiond.controllers.local.frames import Array
from motiond.controllers.local.ik_scalar import rotation_vector, scalar_tasks
from motiond.controllers.local.ik_seeds import seed_table, uniform_within_limits
from motiond.controllers.local.ik_tasks import (
    FrameTask,
    IKOptions,
    IKResult,
    IKStatus,
    thesis_residual,
)
from motiond.controllers.local.kinematics import (
    forward_kinematics,
    frames_jacobian,
)
from motiond.controllers.local.model import KinematicModel

__all__ = ["solve_ik"]


class _Problem:
    """The stacked tasks of one solve, with their constant weights."""

    def __init__(
        self, model: KinematicModel, tasks: Sequence[FrameTask], locked: Sequence[str]
    ) -> None:
        if not tasks:
            raise ValueError("IK needs at least one task")
        self.model = model
        self.active = np.ones(model.n)
        for name in locked:
            self.active[model.dof_index(name)] = 0.0
        self.frames = [model.frame_index(t.frame) for t in tasks]
        self.targets = np.array([t.target for t in tasks])
        self.wp = [t.position_weight for t in tasks]
        self.wo = [t.orientation_weight for t in tasks]
        # the LM iteration's plain-float form (structure cached per model, targets per solve)
        self.scalar = scalar_tasks(model, self.frames, self.wp, self.wo, self.active)
        self.scalar_targets = self.scalar.targets(self.targets)

    @cached_property
    def _thesis_weights(self) -> tuple[NDArray[np.intp], Array, Array]:
        """(selected rows, their weights, the Jacobian's scale): task-major rows
        ``[position (3); orientation (3)]`` per task, weight-0 rows left out."""
        weights = np.repeat(np.column_stack([self.wp, self.wo]).reshape(-1), 3)
        rows = np.flatnonzero(weights > 0)
        w = weights[rows]
        return rows, w, w[:, None] * self.active[None, :]

    def thesis(self, q: Array) -> tuple[Array, Array, Array, Array]:
        """Residual (4.7) per task in tip axes, its Jacobian ``−J_tip``, and true errors."""
        rows, w, J_scale = self._thesis_weights
        kin = forward_kinematics(self.model, q)
        T, J = frames_jacobian(self.model, kin, self.frames)
        rs, Js = [], []
        for i in range(len(self.frames)):
            r = thesis_residual(T[i], self.targets[i])
            Rt = T[i, :3, :3].T
            Jl = np.concatenate([Rt @ J[i, :3, :], Rt @ J[i, 3:, :]])
            rs.append(r)
            Js.append(Jl)
        r_full = np.concatenate(rs)[rows]
        J_full = np.concatenate(Js)[rows]
        dp = self.targets[:, :3, 3] - T[:, :3, 3]
        dR = self.targets[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2)
        pe = np.linalg.norm(dp, axis=1) * (np.array(self.wp) > 0)
        dw = np.array([rotation_vector(D.reshape(-1).tolist()) for D in dR])
        oe = np.linalg.norm(dw, axis=1) * (np.array(self.wo) > 0)
        return r_full * w, J_full * J_scale, pe, oe


def _clamp(model: KinematicModel, q: Array, options: IKOptions) -> Array:
    if options.respect_limits:
        return np.clip(q, model.lower, model.upper)
    return q


def _done(pe: Array, oe: Array, options: IKOptions) -> bool:
    return bool(
        np.all(pe <= options.position_tolerance) and np.all(oe <= options.orientation_tolerance)
    )


def _lm_step(
    model: KinematicModel, J: Array, e: Array, q: Array, mu: float, options: IKOptions
) -> Array:
    """A damped least-squares step; joints at a limit that the step would push further out
    are frozen (their columns removed) and the step solved again — an active set."""
    JtJ = J.T @ J
    g = J.T @ e
    n = model.n
    blocked = (q <= model.lower) | (q >= model.upper) if options.respect_limits else None
    if blocked is None or not blocked.any():
        A = JtJ.copy()
        A.flat[:: n + 1] += mu * (float(np.trace(JtJ)) / n + 1e-12)
        step: Array = np.linalg.solve(A, g)
    else:
        free = np.ones(n, dtype=bool)
        for _ in range(n):
            idx = np.flatnonzero(free)
            A = JtJ[np.ix_(idx, idx)]
            A.flat[:: len(idx) + 1] += mu * (float(np.trace(A)) / len(idx) + 1e-12)
            step = np.zeros(n)
            step[idx] = np.linalg.solve(A, g[idx])
            out = ((q <= model.lower) & (step < 0.0)) | ((q >= model.upper) & (step > 0.0))
            out &= free
            if not out.any():
                break
            free &= ~out
            if not free.any():
                return np.zeros(n)
    biggest = float(np.max(np.abs(step)))
    if biggest > options.max_step:
        step *= options.max_step / biggest
    return step


def _attempt_lm(
    problem: _Problem, q: Array, options: IKOptions
) -> tuple[Array, IKStatus, int, Array, Array]:
    """One LM attempt from ``q``, in plain floats (:mod:`~motiond.controllers.local.ik_scalar`).

    μ is divided by 10 after an accepted step and multiplied by 10 after a rejected one (up to
    10 tries per iteration); the Jacobian is re-evaluated only at accepted points.
    """
    st, targets = problem.scalar, problem.scalar_targets
    lower, upper = st.lower, st.upper
    clamp = options.respect_limits
    tol_p, tol_o = options.position_tolerance, options.orientation_tolerance
    max_step = options.max_step
    qv: list[float] = q.tolist()
    e, pe, oe, pose = st.evaluate(qv, targets)
    blocks = st.jacobian(pose)
    cost = sum(map(mul, e, e))
    mu = options.damping

    def result(status: IKStatus, it: int) -> tuple[Array, IKStatus, int, Array, Array]:
        return np.array(qv), status, it, np.array(pe), np.array(oe)

    def done() -> bool:
        return max(pe) <= tol_p and max(oe) <= tol_o

    for it in range(1, options.max_iterations + 1):
        if done():
            return result(IKStatus.CONVERGED, it - 1)
        accepted = False
        for _ in range(10):
            step = st.lm_step(blocks, e, qv, mu, clamp, max_step)
            if step is None:  # not numerically positive definite: numpy's LU decides
                J = st.full_jacobian(blocks)
                step = _lm_step(problem.model, J, np.array(e), np.array(qv), mu, options).tolist()
            if clamp:
                q_new = [
                    min(max(a + b, lo), hi)
                    for a, b, lo, hi in zip(qv, step, lower, upper, strict=True)
                ]
            else:
                q_new = [a + b for a, b in zip(qv, step, strict=True)]
            e_new, pe_new, oe_new, pose = st.evaluate(q_new, targets)
            cost_new = sum(map(mul, e_new, e_new))
            if cost_new < cost:
                qv, e, pe, oe, cost = q_new, e_new, pe_new, oe_new, cost_new
                blocks = st.jacobian(pose)  # only for accepted steps
                mu = max(mu * 0.1, 1e-9)
                accepted = True
                break
            mu = max(mu * 10.0, 1e-6)
        if not accepted:
            return result(IKStatus.CONVERGED if done() else IKStatus.STALLED, it)
    status = IKStatus.CONVERGED if done() else IKStatus.MAX_ITERATIONS
    return result(status, options.max_iterations)


def _attempt_newton(
    problem: _Problem, q: Array, options: IKOptions
) -> tuple[Array, IKStatus, int, Array, Array]:
    model = problem.model
    r, J, pe, oe = problem.thesis(q)
    G = float(r @ r)
    for it in range(1, options.max_iterations + 1):
        if _done(pe, oe, options):
            return q, IKStatus.CONVERGED, it - 1, pe, oe
        # r + (∂r/∂θ) δ = 0 with ∂r/∂θ ≈ −J_tip  →  δ = J_tip⁺ r   (4.12)
        delta = np.linalg.pinv(J, rcond=1e-6) @ r
        biggest = float(np.max(np.abs(delta))) if delta.size else 0.0
        if biggest > options.max_step:
            delta *= options.max_step / biggest
        lam = 1.0
        improved = False
        while lam > 1e-4:  # (4.13–4.15): halve λ until G decreases
            q_new = _clamp(model, q + lam * delta, options)
            r_new, J_new, pe_new, oe_new = problem.thesis(q_new)
            G_new = float(r_new @ r_new)
            if G_new < G:
                q, r, J, pe, oe, G = q_new, r_new, J_new, pe_new, oe_new, G_new
                improved = True
                break
            lam *= 0.5
        if not improved:
            status = IKStatus.CONVERGED if _done(pe, oe, options) else IKStatus.STALLED
            return q, status, it, pe, oe
    status = IKStatus.CONVERGED if _done(pe, oe, options) else IKStatus.MAX_ITERATIONS
    return q, status, options.max_iterations, pe, oe


class _Restarts:
    """Restart configurations, alternately: the next entry of the model's seed table
    (:mod:`~motiond.controllers.local.ik_seeds`), nearest the targets in task space first,
    and a uniform random draw within the limits (the table's neighbourhood of a target can
    be one bad basin; uniform draws keep the restarts diverse); both seeded.  With locked
    joints (held at their start value) the table's poses do not hold: uniform draws only."""

    def __init__(self, problem: _Problem, start: Array, options: IKOptions) -> None:
        self.problem, self.start, self.options = problem, start, options
        self.rng: np.random.Generator | None = None
        self.order: NDArray[np.intp] | None = None
        self.table_used = 0
        self.count = 0

    def next(self) -> Array:
        """The next restart's configuration."""
        p = self.problem
        self.count += 1
        if self.count % 2 == 1 and bool(np.all(p.active > 0)):
            table = seed_table(p.model, p.frames, self.options.seed)
            if self.order is None:
                self.order = table.nearest(p.targets, p.wp, p.wo)
            if self.table_used < len(self.order):
                q: Array = table.q[self.order[self.table_used]].copy()
                self.table_used += 1
                return q
        self.rng = self.rng if self.rng is not None else np.random.default_rng(self.options.seed)
        out: Array = np.where(p.active > 0, uniform_within_limits(p.model, self.rng), self.start)
        return out


def solve_ik(
    model: KinematicModel,
    tasks: FrameTask | Sequence[FrameTask],
    q0: ArrayLike | None = None,
    options: IKOptions | None = None,
) -> IKResult:
    """Joint positions that bring the tasks' frames to their targets.

    Args:
        model: the tree.
        tasks: one task or several (solved together, e.g. five fingertips).
        q0: the start (warm start: the previous solution); zeros when None. Clamped into the
            limits first when they are respected.
        options: solver settings (:class:`IKOptions`).

    Raises:
        InputError: ``q0`` of the wrong length or not finite (``NonFiniteInput``); the tasks
            check their targets when built (:class:`FrameTask`).

    Returns:
        An :class:`IKResult`; ``success`` is False (with the best q found and the reason) when
        no attempt converged within the limits.
    """
    opts = options if options is not None else IKOptions()
    task_list = [tasks] if isinstance(tasks, FrameTask) else list(tasks)
    problem = _Problem(model, task_list, opts.locked)
    q = np.zeros(model.n) if q0 is None else require_finite("q0", q0).copy()
    if q.shape != (model.n,):
        raise InputError("q0", f"must have {model.n} values (got shape {q.shape})")
    q = _clamp(model, q, opts)
    start = q.copy()
    attempt = _attempt_lm if opts.method == "lm" else _attempt_newton
    restarts = _Restarts(problem, start, opts)
    best: tuple[float, Array, IKStatus, Array, Array] | None = None
    iterations = 0
    attempts = 0
    for k in range(opts.restarts + 1):
        if k > 0 and opts.iteration_budget is not None and iterations >= opts.iteration_budget:
            break
        attempts = k + 1
        if k > 0:
            q = restarts.next()
        q_out, status, its, pe, oe = attempt(problem, q, opts)
        iterations += its
        ok = status is IKStatus.CONVERGED and (
            not opts.respect_limits or model.within_limits(q_out)
        )
        score = float(
            np.max(pe) / opts.position_tolerance + np.max(oe) / opts.orientation_tolerance
        )
        if ok:
            return IKResult(
                q_out, True, status, iterations, k + 1, float(np.max(pe)), float(np.max(oe))
            )
        if best is None or score < best[0]:
            best = (score, q_out, status, pe, oe)
    assert best is not None
    _, q_best, status, pe, oe = best
    return IKResult(
        q_best, False, status, iterations, attempts, float(np.max(pe)), float(np.max(oe))
    )
