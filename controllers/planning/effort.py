"""Minimum-effort joint trajectories (thesis ch. 7, "spacetime constraints"): the entry points.

:func:`plan_min_effort` finds ``q(t)`` on ``[0, T]`` minimising ``∫ τᵀ W τ dt`` with τ the
rig's inverse dynamics (gravity, springs, damping, friction, payload — whatever the model
holds), between given boundary states and through optional via points, within the joints'
position, velocity, acceleration and torque limits.  :func:`min_effort_through_keys` is the
same between a clip's ``(time, pose)`` keys.  See ``docs/planning.md`` for the method.

Pipeline: the inputs are checked (every refusal a :class:`MotionError` naming the joint and
the figures); the move is transcribed on a cubic B-spline (:mod:`.effort_problem`); the
min-jerk move with the same boundary states and via points is the start and the yardstick;
one of the methods solves it — ``"barrier"`` (§7.2.1, :mod:`.effort_barrier`),
``"gradient_projection"`` (§7.2.2 with the reduced Gauss–Newton scaling,
:mod:`.effort_projection`), ``"steepest_projection"`` (§7.2.2 as written: slow, kept for the
record) or ``"slsqp"`` (:mod:`.effort_transcription`) — and the result is checked on a dense
grid against the true limits before it is returned.  The work is bounded by
``max_iterations`` (no clock is read); a plan whose solver ran out of iterations is returned
feasible with ``converged = False``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from motiond.controllers.local.model import KinematicModel
from motiond.controllers.motion.base import JointLimits, MotionError, Vector, as_vector
from motiond.controllers.motion.goto import minimum_jerk_goto, quintic_goto

from .effort_barrier import problem_local, solve_barrier
from .effort_dynamics import planning_model, torques
from .effort_plan import EffortPlan, TorqueFigures
from .effort_problem import EffortProblem
from .effort_projection import solve_projection
from .effort_solver import Budget, SolveResult, phase_one
from .effort_spline import Matrix, UniformSpline, gauss_points
from .effort_transcription import solve_slsqp

__all__ = [
    "DEFAULT_CORRIDOR",
    "DEFAULT_METHOD",
    "METHODS",
    "EffortPlan",
    "min_effort_through_keys",
    "min_jerk_spline",
    "plan_min_effort",
]

Indices = npt.NDArray[np.intp]

METHODS = ("barrier", "gradient_projection", "steepest_projection", "slsqp")
"""The selectable solvers."""

DEFAULT_METHOD = "barrier"
"""The default: fastest and lowest-cost on the L-3 and the hand (``bench_effort.py``)."""

DEFAULT_MAX_ITERATIONS = 600
"""Iterations one request may take (phase I, every solve of a duration search included)."""

EFFORT_FLOOR = 1e-12
"""Effort per second [N²·m²] below which a move counts as effortless (1 µN·m RMS): the cost
scale never falls under it, so a move that needs no torque converges instead of chasing
rounding."""

DEFAULT_CORRIDOR = 0.3
"""How far [rad | m] a plan may stray from the min-jerk path by default.  With gravity the
unconstrained optimum may swing far (the L-3 asked to stay where it is swings 2.1 rad up,
where the arm holds for free, and back: 83 % less effort); near a desk that is a collision.
``corridor=None`` gives the unconstrained optimum."""

MIN_DURATION = 0.05
"""Shortest duration [s] the limits may choose (a move of nothing still lasts a few ticks)."""

FIGURE_POINTS, FIGURE_SUBDIVISION = 8, 8
"""The reported effort and RMS torques integrate by Gauss–Legendre with 8 points on each
eighth of a segment: the model's sharp Coulomb term, where a joint's velocity changes sign,
needs far more than a smooth τ."""

DENSE_PER_SEGMENT = 24
"""Grid points per segment on which the result's limits are checked."""

_MARGINS = (0.01, 0.05)
"""Torque reserve of the transcription; the second is tried when the dense check fails."""


def plan_min_effort(
    model: KinematicModel,
    names: Sequence[str],
    q0: npt.ArrayLike,
    q1: npt.ArrayLike,
    limits: JointLimits,
    torque_limits: npt.ArrayLike | None = None,
    *,
    duration: float | None = None,
    time_weight: float | None = None,
    start_velocity: npt.ArrayLike = 0.0,
    goal_velocity: npt.ArrayLike = 0.0,
    base: npt.ArrayLike | Mapping[str, float] | None = None,
    via: Sequence[tuple[float, npt.ArrayLike]] = (),
    weights: npt.ArrayLike | None = None,
    method: str = DEFAULT_METHOD,
    segments: int | None = None,
    corridor: float | None = DEFAULT_CORRIDOR,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> EffortPlan:
    """The minimum-effort move of joints ``names`` from ``q0`` to ``q1``.

    Args:
        model: the rig's kinematic tree (its dynamics give τ).
        names: the moving joints (movable joints of ``model``).
        q0, q1: start and goal positions [rad | m], in the order of ``names``.
        limits: position, velocity and acceleration limits (``names`` or a superset).
        torque_limits: ``|τ|`` limits of the moving joints [N·m | N] (scalar or one per
            name); None: the model's effort limits.  The other actuated joints keep the
            model's (they hold while the others move).
        duration: T [s] (> 0).  None: chosen — by minimising ``effort + time_weight·T``
            when ``time_weight`` is given, else the shortest min-jerk duration the limits
            allow (what a min-jerk goto would take).
        time_weight: the price of a second in effort units [N²·m²] (> 0; only when
            ``duration`` is None).
        start_velocity, goal_velocity: boundary velocities [rad/s] (rest by default).
        base: the positions of the model's other joints [rad | m] (a full q, or a mapping by
            name; missing ones at 0).
        via: ``(t [s], q)`` points to pass through, ``0 < t < T`` (needs a duration).
        weights: ``W``, one ≥ 0 per moving joint (default 1).
        method: one of :data:`METHODS`.
        segments: spline segments (default 10, plus 4 per via point).
        corridor: keep every joint within this distance [rad | m] of the min-jerk move at
            every quadrature point and knot — in between the cubic may bulge about 1 %
            further — (:data:`DEFAULT_CORRIDOR`; None: anywhere within the limits).  With
            gravity the unconstrained optimum may swing far from the straight joint path
            (through poses that hold cheaply); the corridor keeps it near the path a goto
            would take.
        max_iterations: the work budget.

    Raises:
        MotionError: bad input (non-finite, unknown or repeated joints, a goal or via point
            outside the limits, a boundary velocity over its limit, a zero or negative
            duration), a goal the joints cannot hold within their torque limits, or no
            trajectory within every limit — naming the joint and the figures.
    """
    names = tuple(names)
    cols = _columns(model, names)
    m = len(names)
    lim = limits if limits.names == names else limits.subset(names)
    start = as_vector(q0, m, "start")
    goal = as_vector(q1, m, "goal")
    v0 = as_vector(start_velocity, m, "start velocity")
    v1 = as_vector(goal_velocity, m, "goal velocity")
    _check_within(goal, lim, "goal")
    for label, v in (("start velocity", v0), ("goal velocity", v1)):
        over = np.flatnonzero(np.abs(v) > lim.velocity * (1 + 1e-9))
        if over.size:
            j = int(over[0])
            raise MotionError(
                f"joint {names[j]}: {label} {v[j]:.6g} rad/s exceeds its limit "
                f"{lim.velocity[j]:.6g} rad/s",
                joint=names[j],
            )
    full_base = _base(model, base)
    tau_lim = _torque_limits(model, cols, names, torque_limits)
    W = np.ones(m) if weights is None else as_vector(weights, m, "weights")
    if np.any(W < 0.0) or not np.any(W > 0.0):
        raise MotionError(f"weights must be ≥ 0 and not all 0 (got {W.tolist()})")
    if method not in METHODS:
        raise MotionError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    if max_iterations < 1:
        raise MotionError(f"max_iterations must be ≥ 1 (got {max_iterations})")
    if segments is not None and segments < 2:
        raise MotionError(f"segments must be ≥ 2 (got {segments})")
    if corridor is not None and not (math.isfinite(corridor) and corridor > 0.0):
        raise MotionError(f"corridor must be a finite distance > 0 rad (got {corridor!r})")
    _check_holding(model, cols, full_base, start, v0, goal, v1, tau_lim)
    move = _Move(
        model, cols, names, full_base, (start, v0, goal, v1), lim, tau_lim, W, method, corridor
    )
    budget = Budget(max_iterations)
    if duration is not None:
        if time_weight is not None:
            raise MotionError("give either a duration or a time_weight, not both")
        T = _check_duration(duration)
        points = _via(via, T, m, lim)
        return move.plan(T, points, segments, budget)
    if via:
        raise MotionError("via points need a duration (their times are in seconds)")
    T_limits = _limit_duration(start, goal, v0, v1, lim)
    if time_weight is None:
        return move.plan(T_limits, [], segments, budget)
    if not (math.isfinite(time_weight) and time_weight > 0.0):
        raise MotionError(f"time_weight must be a finite number > 0 (got {time_weight!r})")
    return _choose_duration(move, T_limits, time_weight, segments, budget)


def min_effort_through_keys(
    model: KinematicModel,
    names: Sequence[str],
    times: npt.ArrayLike,
    poses: npt.ArrayLike,
    limits: JointLimits,
    torque_limits: npt.ArrayLike | None = None,
    *,
    start_velocity: npt.ArrayLike = 0.0,
    goal_velocity: npt.ArrayLike = 0.0,
    base: npt.ArrayLike | Mapping[str, float] | None = None,
    weights: npt.ArrayLike | None = None,
    method: str = DEFAULT_METHOD,
    segments: int | None = None,
    corridor: float | None = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> EffortPlan:
    """The minimum-effort interpolation through ``(time, pose)`` keys ("dynamically
    consistent" in-betweens of a clip or a gesture).

    Args:
        times: key times [s], strictly increasing (≥ 2); the plan's t = 0 is ``times[0]``.
        poses: ``(keys, len(names))`` positions [rad | m].
        corridor: as :func:`plan_min_effort`, but None by default: the keys already pin
            the path (a corridor there presses on many rows and costs the hand's gesture
            2.4 s of CPU instead of 0.7 s).
        the rest: as :func:`plan_min_effort`; ``segments`` defaults to 4 per key interval
            (at least 10).

    Raises:
        MotionError: as :func:`plan_min_effort`, and on fewer than 2 keys, non-increasing
            times or a shape mismatch (naming the key).
    """
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    P = np.asarray(poses, dtype=np.float64)
    m = len(tuple(names))
    if t.size < 2:
        raise MotionError(f"a minimum-effort interpolation needs ≥ 2 keys (got {t.size})")
    if P.shape != (t.size, m):
        raise MotionError(f"poses must have shape ({t.size}, {m}) (keys × joints); got {P.shape}")
    for k in range(t.size):
        if not (math.isfinite(t[k]) and np.all(np.isfinite(P[k]))):
            raise MotionError(f"key {k}: time and pose must be finite", key=k)
        if k and not t[k] > t[k - 1]:
            raise MotionError(
                f"key {k}: time {t[k]:.6g} s must be after key {k - 1}'s {t[k - 1]:.6g} s", key=k
            )
    via = [(float(t[k] - t[0]), P[k]) for k in range(1, t.size - 1)]
    return plan_min_effort(
        model,
        names,
        P[0],
        P[-1],
        limits,
        torque_limits,
        duration=float(t[-1] - t[0]),
        start_velocity=start_velocity,
        goal_velocity=goal_velocity,
        base=base,
        via=via,
        weights=weights,
        method=method,
        segments=segments if segments is not None else max(10, 4 * (t.size - 1)),
        corridor=corridor,
        max_iterations=max_iterations,
    )


def min_jerk_spline(
    duration: float,
    segments: int,
    boundary: tuple[Vector, Vector, Vector, Vector],
    via: Sequence[tuple[float, Vector]] = (),
) -> tuple[UniformSpline, Matrix]:
    """The minimum-jerk trajectory ``min ∫ q⃛² dt`` on a quintic B-spline with the given
    boundary positions and velocities, zero boundary accelerations and via points.

    Without via points this is the classic min-jerk quintic (the goto's); with them, the
    min-jerk spline through them.  Returns ``(spline, control points (K, m))``.
    """
    sp = UniformSpline(duration, segments, 5)
    q0, v0, q1, v1 = boundary
    zero = np.zeros_like(q0)
    rows = [sp.basis([0.0], d) for d in range(3)] + [sp.basis([duration], d) for d in range(3)]
    rhs = [q0, v0, zero, q1, v1, zero]
    for t, q in via:
        rows.append(sp.basis([t], 0))
        rhs.append(q)
    E, R = np.vstack(rows), np.vstack(rhs)
    _, s, Vt = np.linalg.svd(E)
    rank = int(np.sum(s > 1e-10 * s[0]))
    N = Vt[rank:].T
    cp = np.linalg.lstsq(E, R, rcond=None)[0]
    nodes, w = gauss_points(sp, 3)
    B3 = sp.basis(nodes, 3)
    Q = B3.T @ (w[:, None] * B3)
    y = np.linalg.lstsq(N.T @ Q @ N, -(N.T @ Q @ cp), rcond=None)[0]
    return sp, cp + N @ y


# ---------------------------------------------------------------------- the move


class _Move:
    """One request's checked inputs; :meth:`plan` transcribes, solves and checks for a T."""

    def __init__(
        self,
        model: KinematicModel,
        cols: Indices,
        names: tuple[str, ...],
        base: Vector,
        boundary: tuple[Vector, Vector, Vector, Vector],
        lim: JointLimits,
        tau_lim: Vector,
        weights: Vector,
        method: str,
        corridor: float | None,
    ) -> None:
        self.model, self.cols, self.names, self.base = model, cols, names, base
        self.corridor = corridor
        self.boundary, self.lim, self.tau_lim = boundary, lim, tau_lim
        self.weights, self.method = weights, method
        self.evaluations = 0

    def plan(
        self,
        T: float,
        via: Sequence[tuple[float, Vector]],
        segments: int | None,
        budget: Budget,
    ) -> EffortPlan:
        S = segments if segments is not None else 10 + 4 * len(via)
        spline = UniformSpline(T, S, 3)
        mj_spline, mj_control = min_jerk_spline(T, S, self.boundary, via)
        failure: MotionError | None = None
        for margin in _MARGINS:
            problem = self._problem(spline, via, margin, (mj_spline, mj_control))
            y0 = problem.fit(mj_spline.basis(problem.times, 0) @ mj_control)
            problem.rescale(max(problem.evaluate(y0, False).cost, EFFORT_FLOOR * T))
            try:
                result = self._solve(problem, y0, budget)
            finally:
                self.evaluations += problem.evaluations
            control = problem.control(result.y)
            failure = self._dense_check(spline, control)
            if failure is None:
                return EffortPlan(
                    self.names,
                    spline,
                    control,
                    method=self.method,
                    iterations=budget.used,
                    evaluations=self.evaluations,
                    converged=result.converged,
                    figures=self._figures(spline, control),
                    min_jerk=self._figures(mj_spline, mj_control),
                    torque_limits=self.tau_lim[self.cols],
                )
        assert failure is not None
        raise failure

    def _problem(
        self,
        spline: UniformSpline,
        via: Sequence[tuple[float, Vector]],
        margin: float,
        min_jerk: tuple[UniformSpline, Matrix],
    ) -> EffortProblem:
        lim = self.lim
        corridor = None
        if self.corridor is not None:
            corridor = (self.corridor, min_jerk[0], min_jerk[1])
        return EffortProblem(
            planning_model(self.model),
            self.cols.tolist(),
            self.base,
            spline,
            self.boundary,
            via,
            lim.lower,
            lim.upper,
            lim.velocity,
            lim.acceleration,
            self.tau_lim,
            self.weights,
            torque_margin=margin,
            corridor=corridor,
        )

    def _solve(self, problem: EffortProblem, y0: Vector, budget: Budget) -> SolveResult:
        if self.method == "slsqp":
            result = solve_slsqp(problem, y0, budget)
            ev = problem.evaluate(result.y, False)
            if float(np.min(ev.constraints)) < -1e-6:
                self._infeasible(problem, result.y, int(np.argmin(ev.constraints)))
            return result
        feasible, last, worst = phase_one(problem_local(problem), y0, budget)
        if feasible is None and budget.used >= budget.limit:
            raise MotionError(
                f"no feasible trajectory found within max_iterations = {budget.limit}; "
                "raise it or lengthen the duration"
            )
        if feasible is None:
            self._infeasible(problem, last, worst)
        assert feasible is not None
        if self.method == "barrier":
            return solve_barrier(problem, feasible, budget)
        return solve_projection(
            problem, feasible, budget, scaled=self.method == "gradient_projection"
        )

    def _infeasible(self, problem: EffortProblem, y: Vector, row: int) -> None:
        ev = problem.evaluate(y, False)
        joint, what = problem.describe_row(row, ev.tau)
        T = problem.spline.duration
        raise MotionError(
            f"joint {joint}: no trajectory over {T:.3g} s keeps within the limits — the "
            f"closest found breaks {what}; lengthen the duration, move less far, lower the "
            "payload or raise the limit",
            joint=joint,
        )

    def _states(self, spline: UniformSpline, control: Matrix, t: Vector) -> list[Matrix]:
        out = []
        for d in range(3):
            full = np.tile(self.base, (t.size, 1)) if d == 0 else np.zeros((t.size, self.model.n))
            full[:, self.cols] = spline.basis(t, d) @ control
            out.append(full)
        return out

    def _figures(self, spline: UniformSpline, control: Matrix) -> TorqueFigures:
        fine = UniformSpline(spline.duration, FIGURE_SUBDIVISION * spline.segments)
        nodes, w = gauss_points(fine, FIGURE_POINTS)
        q, qd, qdd = self._states(spline, control, nodes)
        tau = torques(self.model, q, qd, qdd)[:, self.cols]
        cost = float(np.sum(w[:, None] * self.weights[None, :] * tau**2))
        rms = np.sqrt(np.sum(w[:, None] * tau**2, axis=0) / spline.duration)
        dense = np.linspace(0.0, spline.duration, DENSE_PER_SEGMENT * spline.segments + 1)
        q, qd, qdd = self._states(spline, control, dense)
        peak = np.max(np.abs(torques(self.model, q, qd, qdd)[:, self.cols]), axis=0)
        return TorqueFigures(cost=cost, rms=rms, peak=peak)

    def _dense_check(self, spline: UniformSpline, control: Matrix) -> MotionError | None:
        """The plan against the true limits on a dense grid (None when every one holds)."""
        lim = self.lim
        t = np.linspace(0.0, spline.duration, DENSE_PER_SEGMENT * spline.segments + 1)
        q, qd, qdd = self._states(spline, control, t)
        tol = 1e-5
        for j, name in enumerate(self.names):
            c = int(self.cols[j])
            span = lim.upper[j] - lim.lower[j]
            lo = min(lim.lower[j], self.boundary[0][j])
            hi = max(lim.upper[j], self.boundary[0][j])
            for what, values, low, high, unit in (
                ("position", q[:, c], lo - tol * span, hi + tol * span, "rad"),
                (
                    "velocity",
                    qd[:, c],
                    -lim.velocity[j] * (1 + tol),
                    lim.velocity[j] * (1 + tol),
                    "rad/s",
                ),
                (
                    "acceleration",
                    qdd[:, c],
                    -lim.acceleration[j] * (1 + tol),
                    lim.acceleration[j] * (1 + tol),
                    "rad/s²",
                ),
            ):
                k = int(np.argmax(np.maximum(values - high, low - values)))
                if values[k] > high or values[k] < low:
                    return MotionError(
                        f"joint {name}: the planned move reaches {what} {values[k]:.6g} {unit} "
                        f"at t = {t[k]:.3f} s, beyond its limits; plan with more segments",
                        joint=name,
                    )
        tau = torques(self.model, q, qd, qdd)
        for held in np.flatnonzero(np.isfinite(self.tau_lim) & self.model.actuated):
            k = int(np.argmax(np.abs(tau[:, held])))
            if abs(tau[k, held]) > self.tau_lim[held] * (1 + 1e-9):
                name = self.model.dof_names[held]
                return MotionError(
                    f"joint {name}: the planned move needs {tau[k, held]:.4g} N·m at "
                    f"t = {t[k]:.3f} s, over its torque limit {self.tau_lim[held]:.4g} N·m "
                    "between the checked points; lengthen the duration",
                    joint=name,
                )
        return None


# ---------------------------------------------------------------------- checks


def _columns(model: KinematicModel, names: tuple[str, ...]) -> Indices:
    if not names:
        raise MotionError("a minimum-effort move needs at least one joint")
    if len(set(names)) != len(names):
        dup = sorted({x for x in names if names.count(x) > 1})
        raise MotionError(f"joint names must be unique; repeated: {', '.join(dup)}")
    cols = []
    for name in names:
        if name not in model.dof_names:
            raise MotionError(
                f"unknown joint {name!r}; the model's movable joints: {', '.join(model.dof_names)}",
                joint=name,
            )
        index = model.dof_index(name)
        if not model.actuated[index]:
            raise MotionError(
                f"joint {name} is virtual (no servo drives it); plan the actuated joints only",
                joint=name,
            )
        cols.append(index)
    return np.array(cols, dtype=np.intp)


def _check_within(q: Vector, lim: JointLimits, what: str) -> None:
    bad = np.flatnonzero((q < lim.lower - 1e-9) | (q > lim.upper + 1e-9))
    if bad.size:
        j = int(bad[0])
        raise MotionError(
            f"joint {lim.names[j]}: {what} {q[j]:.6g} rad ({math.degrees(q[j]):.1f}°) is "
            f"outside its limits [{lim.lower[j]:.6g}, {lim.upper[j]:.6g}] rad",
            joint=lim.names[j],
        )


def _base(model: KinematicModel, base: npt.ArrayLike | Mapping[str, float] | None) -> Vector:
    if base is None:
        return np.zeros(model.n)
    if isinstance(base, Mapping):
        for name in base:
            if name not in model.dof_names:
                raise MotionError(
                    f"base: unknown joint {name!r}; joints: {', '.join(model.dof_names)}",
                    joint=name,
                )
        return as_vector(model.q_from(base), model.n, "base positions")
    return as_vector(base, model.n, "base positions")


def _torque_limits(
    model: KinematicModel, cols: Indices, names: tuple[str, ...], given: npt.ArrayLike | None
) -> Vector:
    full = np.array(model.effort_limit, dtype=np.float64)
    if given is None:
        return full
    arr = np.array(given, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(len(names), float(arr))
    if arr.shape != (len(names),):
        raise MotionError(
            f"torque limits must have {len(names)} values (one per joint); got shape {arr.shape}"
        )
    for j, name in enumerate(names):
        if math.isnan(arr[j]) or not arr[j] > 0.0:
            raise MotionError(
                f"joint {name}: torque limit must be > 0 N·m (inf for none); got {arr[j]!r}",
                joint=name,
            )
    full[cols] = arr
    return full


def _check_duration(duration: float) -> float:
    if not (math.isfinite(duration) and duration > 0.0):
        raise MotionError(
            f"duration must be a finite number > 0 s (got {duration!r}); "
            "None lets the limits choose it"
        )
    return float(duration)


def _via(
    via: Sequence[tuple[float, npt.ArrayLike]], T: float, m: int, lim: JointLimits
) -> list[tuple[float, Vector]]:
    out: list[tuple[float, Vector]] = []
    last = 0.0
    for k, (t, q) in enumerate(via):
        tt = float(t)
        if not (math.isfinite(tt) and last < tt < T):
            raise MotionError(
                f"via point {k}: time {tt!r} s must be finite, after the previous one "
                f"({last:.6g} s) and before the end ({T:.6g} s)",
                key=k,
            )
        qv = as_vector(q, m, f"via point {k}")
        _check_within(qv, lim, f"via point {k}")
        out.append((tt, qv))
        last = tt
    return out


def _check_holding(
    model: KinematicModel,
    cols: Indices,
    base: Vector,
    q0: Vector,
    v0: Vector,
    q1: Vector,
    v1: Vector,
    tau_lim: Vector,
) -> None:
    """The torque to hold the start and the goal (at their velocities, no acceleration)
    must be within the limits: no trajectory can avoid it."""
    for what, q, v in (("the start", q0, v0), ("the goal", q1, v1)):
        qf, vf = base.copy(), np.zeros(model.n)
        qf[cols], vf[cols] = q, v
        tau = torques(model, qf[None], vf[None], np.zeros((1, model.n)))[0]
        for c in np.flatnonzero(np.isfinite(tau_lim) & model.actuated):
            if abs(tau[c]) > tau_lim[c]:
                name = model.dof_names[c]
                raise MotionError(
                    f"joint {name}: holding {what} needs {abs(tau[c]):.4g} N·m, more than "
                    f"its torque limit {tau_lim[c]:.4g} N·m; choose a pose the joint can "
                    "hold, lower the payload or raise the limit",
                    joint=name,
                )


def _limit_duration(q0: Vector, q1: Vector, v0: Vector, v1: Vector, lim: JointLimits) -> float:
    """The duration a min-jerk (or quintic, with boundary velocities) goto would take."""
    if np.any(v0) or np.any(v1):
        T = quintic_goto(q0, q1, lim, start_velocity=v0, goal_velocity=v1).duration
    else:
        T = minimum_jerk_goto(q0, q1, lim).duration
    return max(T, MIN_DURATION)


def _choose_duration(
    move: _Move, T_limits: float, time_weight: float, segments: int | None, budget: Budget
) -> EffortPlan:
    """Golden-section search of ``effort(T) + time_weight·T`` on ``[0.6, 6]·T_limits``
    (an infeasible T counts as infinitely costly)."""
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    lo, hi = 0.6 * T_limits, 6.0 * T_limits
    best: tuple[float, EffortPlan] | None = None
    seen: dict[float, float] = {}

    def value(T: float) -> float:
        nonlocal best
        if T in seen:
            return seen[T]
        try:
            plan = move.plan(T, [], segments, budget)
        except MotionError:
            seen[T] = math.inf
            return math.inf
        v = plan.figures.cost + time_weight * T
        seen[T] = v
        if best is None or v < best[0]:
            best = (v, plan)
        return v

    a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    fa, fb = value(a), value(b)
    for _ in range(12):
        if budget.used >= budget.limit:
            break
        if fa <= fb:
            hi, b, fb = b, a, fa
            a = hi - ratio * (hi - lo)
            fa = value(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + ratio * (hi - lo)
            fb = value(b)
    if best is None:
        value(T_limits)
    if best is None:
        return move.plan(T_limits, [], segments, budget)  # raises the reason
    return best[1]
