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
random configurations within the limits (seeded) until the budget is spent.  Several tasks are
solved at once (five fingertips of a hand).  Non-convergence is a returned :class:`IKResult`,
never an exception.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.frames import Array
from motiond.controllers.local.ik_tasks import (
    FrameTask,
    IKOptions,
    IKResult,
    IKStatus,
    thesis_residual,
)
from motiond.controllers.local.kinematics import (
    Kinematics,
    forward_kinematics,
    frame_jacobian,
    frames_jacobian,
)
from motiond.controllers.local.model import KinematicModel

__all__ = ["solve_ik"]


def _rotation_vectors(R: Array) -> Array:
    """log of a stack of rotations ``(k, 3, 3)`` → rotation vectors ``(k, 3)`` [rad].

    Plain-float arithmetic per rotation: k is small (one per task) and this runs every
    iteration, where numpy's per-call overhead would dominate.
    """
    out = np.empty((len(R), 3))
    for i, M in enumerate(R.tolist()):
        vx = 0.5 * (M[2][1] - M[1][2])
        vy = 0.5 * (M[0][2] - M[2][0])
        vz = 0.5 * (M[1][0] - M[0][1])
        c = max(-1.0, min(1.0, 0.5 * (M[0][0] + M[1][1] + M[2][2] - 1.0)))
        theta = math.acos(c)
        if theta < 1e-6:
            out[i] = (vx, vy, vz)
        elif theta < math.pi - 1e-4:
            f = theta / math.sin(theta)
            out[i] = (vx * f, vy * f, vz * f)
        else:  # near a half turn: the axis from the symmetric part
            B = 0.5 * (np.asarray(M) + np.eye(3))
            j = int(np.argmax(np.diag(B)))
            axis = B[:, j] / math.sqrt(max(float(B[j, j]), 1e-300))
            if axis[0] * vx + axis[1] * vy + axis[2] * vz < 0.0:
                axis = -axis
            out[i] = axis * theta
    return out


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
        self.frame_array = np.array(self.frames, dtype=np.intp)
        self.single: tuple[int, Array] | None = None
        if len(self.frames) == 1:
            k = self.frames[0]
            self.single = (int(model.frame_body[k]), model.frame_offset[k])
        self.targets = np.array([t.target for t in tasks])
        self.wp = np.array([t.position_weight for t in tasks])
        self.wo = np.array([t.orientation_weight for t in tasks])
        # task-major rows: [position (3); orientation (3)] per task, as frames_jacobian's J
        self.weights = np.concatenate(
            [
                np.concatenate([np.full(3, wp), np.full(3, wo)])
                for wp, wo in zip(self.wp, self.wo, strict=True)
            ]
        )
        self.rows = np.flatnonzero(self.weights > 0)
        self.all_rows = len(self.rows) == len(self.weights)
        self.w = self.weights[self.rows]
        self.J_scale = self.w[:, None] * self.active[None, :]
        self.has_position = [bool(w > 0) for w in self.wp]
        self.has_orientation = [bool(w > 0) for w in self.wo]

    def error(self, q: Array) -> tuple[Array, Array, Array, Kinematics]:
        """(weighted error e, position errors [m], orientation errors [rad], kinematics)."""
        model = self.model
        kin = forward_kinematics(model, q)
        if self.single is not None:  # one task: basic indexing and scalar maths only
            return self._error_one(kin, *self.single)
        ks = self.frame_array
        T = kin.body[model.frame_body[ks]] @ model.frame_offset[ks]
        dp = self.targets[:, :3, 3] - T[:, :3, 3]
        dR = self.targets[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2)
        dw = _rotation_vectors(dR)
        e_full = np.concatenate((dp, dw), axis=1).reshape(-1)
        if not self.all_rows:
            e_full = e_full[self.rows]
        pe, oe = [], []
        for i, (p, w) in enumerate(zip(dp.tolist(), dw.tolist(), strict=True)):
            pe.append(math.sqrt(p[0] ** 2 + p[1] ** 2 + p[2] ** 2) if self.has_position[i] else 0.0)
            oe.append(
                math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2) if self.has_orientation[i] else 0.0
            )
        return e_full * self.w, np.array(pe), np.array(oe), kin

    def _error_one(
        self, kin: Kinematics, body: int, offset: Array
    ) -> tuple[Array, Array, Array, Kinematics]:
        T = kin.body[body] @ offset
        target = self.targets[0]
        dp = (target[:3, 3] - T[:3, 3]).tolist()
        dw = _rotation_vectors((target[:3, :3] @ T[:3, :3].T)[None])[0].tolist()
        e = np.array([*dp, *dw])
        if not self.all_rows:
            e = e[self.rows]
        pe = math.sqrt(dp[0] ** 2 + dp[1] ** 2 + dp[2] ** 2) if self.has_position[0] else 0.0
        oe = math.sqrt(dw[0] ** 2 + dw[1] ** 2 + dw[2] ** 2) if self.has_orientation[0] else 0.0
        return e * self.w, np.array([pe]), np.array([oe]), kin

    def jacobian(self, kin: Kinematics) -> Array:
        """The weighted task Jacobian (rows as :meth:`error`'s e) at ``kin``."""
        if len(self.frames) == 1:  # the common case; the one-frame form is cheaper
            J_full = frame_jacobian(self.model, kin, self.frames[0])
        else:
            J_full = frames_jacobian(self.model, kin, self.frames)[1].reshape(-1, self.model.n)
        if not self.all_rows:
            J_full = J_full[self.rows]
        out: Array = J_full * self.J_scale
        return out

    def thesis(self, q: Array) -> tuple[Array, Array, Array, Array]:
        """Residual (4.7) per task in tip axes, its Jacobian ``−J_tip``, and true errors."""
        kin = forward_kinematics(self.model, q)
        T, J = frames_jacobian(self.model, kin, self.frames)
        rs, Js = [], []
        for i in range(len(self.frames)):
            r = thesis_residual(T[i], self.targets[i])
            Rt = T[i, :3, :3].T
            Jl = np.concatenate([Rt @ J[i, :3, :], Rt @ J[i, 3:, :]])
            rs.append(r)
            Js.append(Jl)
        r_full = np.concatenate(rs)
        J_full = np.concatenate(Js)
        if not self.all_rows:
            r_full, J_full = r_full[self.rows], J_full[self.rows]
        dp = self.targets[:, :3, 3] - T[:, :3, 3]
        dR = self.targets[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2)
        pe = np.linalg.norm(dp, axis=1) * (self.wp > 0)
        oe = np.linalg.norm(_rotation_vectors(dR), axis=1) * (self.wo > 0)
        return r_full * self.w, J_full * self.J_scale, pe, oe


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
    model = problem.model
    e, pe, oe, kin = problem.error(q)
    J = problem.jacobian(kin)
    cost = float(e @ e)
    mu = options.damping
    for it in range(1, options.max_iterations + 1):
        if _done(pe, oe, options):
            return q, IKStatus.CONVERGED, it - 1, pe, oe
        accepted = False
        for _ in range(10):
            step = _lm_step(model, J, e, q, mu, options)
            q_new = _clamp(model, q + step, options)
            e_new, pe_new, oe_new, kin = problem.error(q_new)
            cost_new = float(e_new @ e_new)
            if cost_new < cost:
                q, e, pe, oe, cost = q_new, e_new, pe_new, oe_new, cost_new
                J = problem.jacobian(kin)  # only for accepted steps
                mu = max(mu * 0.1, 1e-9)
                accepted = True
                break
            mu = max(mu * 10.0, 1e-6)
        if not accepted:
            status = IKStatus.CONVERGED if _done(pe, oe, options) else IKStatus.STALLED
            return q, status, it, pe, oe
    status = IKStatus.CONVERGED if _done(pe, oe, options) else IKStatus.MAX_ITERATIONS
    return q, status, options.max_iterations, pe, oe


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


def _random_q(model: KinematicModel, rng: np.random.Generator) -> Array:
    lo = np.where(np.isfinite(model.lower), model.lower, -math.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, math.pi)
    return rng.uniform(lo, hi)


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

    Returns:
        An :class:`IKResult`; ``success`` is False (with the best q found and the reason) when
        no attempt converged within the limits.
    """
    opts = options if options is not None else IKOptions()
    task_list = [tasks] if isinstance(tasks, FrameTask) else list(tasks)
    problem = _Problem(model, task_list, opts.locked)
    q = np.zeros(model.n) if q0 is None else np.asarray(q0, dtype=np.float64).copy()
    if q.shape != (model.n,):
        raise ValueError(f"q0 must have {model.n} values (got shape {q.shape})")
    q = _clamp(model, q, opts)
    start = q.copy()
    attempt = _attempt_lm if opts.method == "lm" else _attempt_newton
    rng: np.random.Generator | None = None
    best: tuple[float, Array, IKStatus, Array, Array] | None = None
    iterations = 0
    attempts = 0
    for k in range(opts.restarts + 1):
        if k > 0 and opts.iteration_budget is not None and iterations >= opts.iteration_budget:
            break
        attempts = k + 1
        if k > 0:
            rng = rng if rng is not None else np.random.default_rng(opts.seed)
            q = np.where(problem.active > 0, _random_q(model, rng), start)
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
