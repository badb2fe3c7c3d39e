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

Within joint limits (a solution outside them is not a success) the LM step is the exact
minimiser of the damped least-squares problem within the box ``[lower − q, upper − q]`` and
the ``max_step`` trust region (:mod:`~motiond.controllers.local.ik_box`) wherever the scaled
unconstrained step would cross a limit — never a clamp that bends the step; the thesis'
method clamps q after each step, as it describes.  Both start from ``q0`` (warm start: the
previous solution) and on failure restart, alternately, from the entry of a per-model table
whose task poses are nearest the target (seeds biased toward the limits' middle) and from a
low-discrepancy sequence over the whole range (:mod:`~motiond.controllers.local.ik_seeds`),
until the budget is spent; an LM attempt that stagnates while a restart is left hands over
early.  Several tasks are solved at once (five fingertips of a hand).  Non-convergence is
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
from motiond.controllers.local.ik_box import box_damped_step_numpy
from motiond.controllers.local.ik_scalar import ScalarTasks, rotation_vector, scalar_tasks
from motiond.controllers.local.ik_seeds import (
    seed_table,
    spread_within_limits,
    uniform_within_limits,
)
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

__all__ = ["prepare_restarts", "solve_ik"]

STAGNATION_WINDOW = 4
"""Iterations over which an attempt that another start could replace must make progress."""
STAGNATION_FACTOR = 0.9
"""… by at least this factor on the weighted squared error.  Measured on 600 LM attempts on
the Panda-like arm from uniform and seed-table starts: 0.5 % of the attempts that would have
converged are given up, 45 % of all iterations saved (a window of 2: 3 %, 51 %)."""
STAGNATION_FLOOR = 1e-8
"""… unless the squared error is already below this (slow final convergence near a
singularity is still convergence)."""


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


def _within(q: Sequence[float], st: ScalarTasks, tolerance: float = 1e-9) -> bool:
    """``KinematicModel.within_limits`` on plain floats (a tenth of its cost)."""
    return all(
        lo - tolerance <= v <= hi + tolerance
        for v, lo, hi in zip(q, st.lower, st.upper, strict=True)
    )


def _done(pe: Array, oe: Array, options: IKOptions) -> bool:
    return bool(
        np.all(pe <= options.position_tolerance) and np.all(oe <= options.orientation_tolerance)
    )


def _lm_step(
    model: KinematicModel,
    J: Array,
    e: Array,
    q: Array,
    mu: float,
    options: IKOptions,
    groups: Sequence[tuple[Sequence[int], Sequence[int]]] | None = None,
) -> Array:
    """The step of :meth:`ScalarTasks.lm_step` with numpy's LU (the fallback when a Cholesky
    pivot is not positive): per group of tasks sharing no joint (``(joints, rows)``; None:
    one group of everything), the damped least-squares step scaled by one factor to
    ``max_step``, or — where that crosses a limit — the exact minimiser within
    ``[max(lower − q, −max_step), min(upper − q, max_step)]``."""
    n = model.n
    d = mu * (float(np.sum(J * J)) / n + 1e-12)
    parts = groups if groups is not None else [(range(n), range(J.shape[0]))]
    raw = []
    for joints, rows in parts:
        js, rs = np.asarray(joints, dtype=np.intp), np.asarray(rows, dtype=np.intp)
        C = J[np.ix_(rs, js)]
        A = C.T @ C
        A.flat[:: len(js) + 1] += d
        raw.append((js, C, e[rs], np.linalg.solve(A, C.T @ e[rs])))
    biggest = max((float(np.max(np.abs(x))) for *_, x in raw if x.size), default=0.0)
    scale = options.max_step / biggest if biggest > options.max_step else 1.0
    step = np.zeros(n)
    for js, C, ev, x in raw:
        x = x * scale
        lo, hi = model.lower[js] - q[js], model.upper[js] - q[js]
        if options.respect_limits and not bool(np.all((lo <= x) & (x <= hi))):
            m = options.max_step
            x = box_damped_step_numpy(C, ev, d, np.maximum(lo, -m), np.minimum(hi, m))
        step[js] = x
    return step


def _attempt_lm(
    problem: _Problem, q: Array, options: IKOptions, give_up: bool = False
) -> tuple[Array, IKStatus, int, Array, Array]:
    """One LM attempt from ``q``, in plain floats (:mod:`~motiond.controllers.local.ik_scalar`).

    μ is divided by 10 after an accepted step and multiplied by 10 after a rejected one (up to
    10 tries per iteration); the Jacobian is re-evaluated only at accepted points.  With
    ``give_up`` (another start remains to be tried) the attempt stops as STALLED once the
    squared error has fallen by less than ``STAGNATION_FACTOR`` over the last
    ``STAGNATION_WINDOW`` iterations while still above ``STAGNATION_FLOOR``: a local minimum
    of the error within the limits, which further iterations only creep towards.
    """
    st, targets = problem.scalar, problem.scalar_targets
    lower, upper = st.lower, st.upper
    clamp = options.respect_limits
    tol_p, tol_o = options.position_tolerance, options.orientation_tolerance
    max_step = options.max_step
    qv: list[float] = q.tolist()
    e, pe, oe, pose = st.evaluate(qv, targets)
    blocks: list[list[list[float]]] | None = None  # the Jacobian at qv, when first needed
    cost = sum(map(mul, e, e))
    mu = options.damping
    costs = [cost]  # after each accepted iteration, for the stagnation test
    working = st.working_set()  # the box step's active bounds, carried from step to step
    normal = st.no_normal_equations()  # the box step's CᵀC, Cᵀe at the present point

    def result(status: IKStatus, it: int) -> tuple[Array, IKStatus, int, Array, Array]:
        return np.array(qv), status, it, np.array(pe), np.array(oe)

    def done() -> bool:
        return max(pe) <= tol_p and max(oe) <= tol_o

    for it in range(1, options.max_iterations + 1):
        if done():
            return result(IKStatus.CONVERGED, it - 1)
        accepted = False
        if blocks is None:
            blocks = st.jacobian(pose)
            normal = st.no_normal_equations()
        for _ in range(10):
            step = st.lm_step(blocks, e, qv, mu, clamp, max_step, working, normal)
            if step is None:  # not numerically positive definite: numpy's LU decides
                J = st.full_jacobian(blocks)
                step = _lm_step(
                    problem.model, J, np.array(e), np.array(qv), mu, options, st.groups
                ).tolist()
            if clamp:
                q_new = [
                    min(max(a + b, lo), hi)
                    for a, b, lo, hi in zip(qv, step, lower, upper, strict=True)
                ]
            else:
                q_new = [a + b for a, b in zip(qv, step, strict=True)]
            e_new, pe_new, oe_new, pose_new = st.evaluate(q_new, targets)
            cost_new = sum(map(mul, e_new, e_new))
            if cost_new < cost:
                qv, e, pe, oe, cost, pose = q_new, e_new, pe_new, oe_new, cost_new, pose_new
                blocks = None  # re-evaluated only at accepted points, and only if needed
                mu = max(mu * 0.1, 1e-9)
                accepted = True
                break
            mu = max(mu * 10.0, 1e-6)
        if not accepted:
            return result(IKStatus.CONVERGED if done() else IKStatus.STALLED, it)
        if give_up:
            costs.append(cost)
            if (
                len(costs) > STAGNATION_WINDOW
                and cost > STAGNATION_FACTOR * costs[-1 - STAGNATION_WINDOW]
                and cost > STAGNATION_FLOOR
                and not done()
            ):
                return result(IKStatus.STALLED, it)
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


TABLE_RUN = 1
"""Restarts from the seed table between two from the full-range sequence (3 left a few
corner targets of the Panda-like arm unsolved after 25 restarts that 1 solves)."""
DIVERSE_SPREAD = 1.0
"""The spread sequence's share of each joint's range (the whole: solutions near the limits,
which the table's middle-biased seeds reach less often)."""


def _spread_draws(model: KinematicModel, seed: int) -> Array:
    """The model's 64 spread restart configurations for ``seed`` (cached in ``model.cache``)."""
    draws = model.cache.get("ik_spread_draws")
    if not isinstance(draws, dict):
        draws = {}
        model.cache["ik_spread_draws"] = draws
    q = draws.get(seed)
    if not isinstance(q, np.ndarray):
        if len(draws) >= 16:
            draws.clear()
        q = spread_within_limits(model, seed + 1, 6, DIVERSE_SPREAD)  # apart from the table's
        draws[seed] = q
    return q


def prepare_restarts(model: KinematicModel, seed: int = 0) -> None:
    """Build ``model``'s restart configurations for ``seed`` now.

    They are cached in ``model.cache``; the first solve with restarts would otherwise build
    them (a scrambled Sobol sequence: about 70 ms), so a control loop calls this when its model
    is attached, not inside a tick."""
    _spread_draws(model, seed)


class _Restarts:
    """Restart configurations: ``TABLE_RUN`` entries of the model's seed table
    (:mod:`~motiond.controllers.local.ik_seeds`: toward the limits' middle), nearest the
    targets in task space first, then one of a scrambled Sobol sequence over the whole range
    (a target's table neighbourhood can be one bad basin, and solutions near the limits are
    reached from there), and so on; both seeded.  With locked joints (held at their start
    value) the table's poses do not hold: the sequence only, the locked joints at ``start``.
    Beyond the sequence's 64 entries: uniform draws within the limits."""

    def __init__(self, problem: _Problem, start: Array, options: IKOptions) -> None:
        self.problem, self.start, self.options = problem, start, options
        self.rng: np.random.Generator | None = None
        self.order: NDArray[np.intp] | None = None
        self.table_used = 0
        self.spread_used = 0
        self.count = 0

    def _table_entry(self) -> Array | None:
        """The next table entry, nearest the targets first (None: the ranked ones are used)."""
        p = self.problem
        table = seed_table(p.model, p.frames, self.options.seed)
        if self.order is None:
            count = min(self.options.restarts + 1, len(table.q))
            self.order = table.nearest(p.targets, p.wp, p.wo, count=count)
        if self.table_used < len(self.order):
            q: Array = table.q[self.order[self.table_used]].copy()
            self.table_used += 1
            return q
        return None

    def cold_start(self) -> Array | None:
        """The start of a solve given no ``q0``: the table entry nearest the targets (None
        with locked joints: they are held where ``q0`` would put them, zeros)."""
        if not bool(np.all(self.problem.active > 0)):
            return None
        return self._table_entry()

    def next(self) -> Array:
        """The next restart's configuration."""
        p = self.problem
        self.count += 1
        if self.count % (TABLE_RUN + 1) != 0 and bool(np.all(p.active > 0)):
            entry = self._table_entry()
            if entry is not None:
                return entry
        draws = _spread_draws(p.model, self.options.seed)
        if self.spread_used < len(draws):
            draw = draws[self.spread_used]
            self.spread_used += 1
        else:
            if self.rng is None:
                self.rng = np.random.default_rng(self.options.seed)
            draw = uniform_within_limits(p.model, self.rng)
        out: Array = np.where(p.active > 0, draw, self.start)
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
        q0: the start (warm start: the previous solution); clamped into the limits first
            when they are respected.  None (no warm start): the entry of the model's seed
            table whose task poses are nearest the targets (zeros, clamped, with locked
            joints or limits not respected).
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
    restarts = _Restarts(problem, start, opts)
    if q0 is None and opts.respect_limits:
        cold = restarts.cold_start()
        if cold is not None:
            q = cold
    best: tuple[float, Array, IKStatus, float, float] | None = None
    iterations = 0
    attempts = 0
    for k in range(opts.restarts + 1):
        if k > 0 and opts.iteration_budget is not None and iterations >= opts.iteration_budget:
            break
        attempts = k + 1
        if k > 0:
            q = restarts.next()
        more = k < opts.restarts and (
            opts.iteration_budget is None or iterations < opts.iteration_budget
        )
        if opts.method == "lm":
            q_out, status, its, pe, oe = _attempt_lm(problem, q, opts, give_up=more)
        else:
            q_out, status, its, pe, oe = _attempt_newton(problem, q, opts)
        iterations += its
        pe_max, oe_max = float(max(pe.tolist())), float(max(oe.tolist()))
        ok = status is IKStatus.CONVERGED and (
            not opts.respect_limits or _within(q_out.tolist(), problem.scalar)
        )
        if ok:
            return IKResult(q_out, True, status, iterations, k + 1, pe_max, oe_max)
        score = pe_max / opts.position_tolerance + oe_max / opts.orientation_tolerance
        if best is None or score < best[0]:
            best = (score, q_out, status, pe_max, oe_max)
    assert best is not None
    _, q_best, status, pe_max, oe_max = best
    return IKResult(q_best, False, status, iterations, attempts, pe_max, oe_max)
