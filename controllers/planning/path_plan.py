"""The potential-field path planner of a rig's frame (thesis ch. 8, TRILHA on a real body).

:func:`plan_path` takes a rig model, a frame (the arm's ``tool``, Luxo's ``head``), the
present joint positions, a goal point and the obstacles, and returns a :class:`PlannedPath`:
a :class:`~motiond.controllers.motion.base.Motion` of the joints that move the frame, which
carries the frame's timed Cartesian path for display.  The steps:

1. a 3-D grid over the frame's workspace around start and goal (``margin``), within the
   chain's reach; cells closer than clearance + the frame's capsule radius (+ half a cell
   diagonal) to an obstacle, and cells out of reach, are held high; the goal low;
2. the harmonic potential (:func:`~.potential.relax_potential`) and the cheapest path under
   ``∫(αP + β) ds`` (:func:`~.graph_search.shortest_path`);
3. shortcut, corners rounded, a C² spline in arc length, every point re-checked against the
   clearances (:mod:`.path_shape`);
4. IK along the path every ``ik_step``, seeded from the previous sample: Newton steps of
   least weighted joint motion (the weights grow as a joint nears a limit) within the joint
   bounds (the soft limits, 5 mrad inside, when ``limits`` are given; bounded least squares
   by :func:`scipy.optimize.lsq_linear` when a bound is hit), the other DOFs held — a
   redundant arm's solution moves continuously along the path instead of jumping along its
   self-motion as a global solve may; a sample out of reach, or a joint moving more than
   ``max_joint_step`` per ``ik_step`` (a singularity), is refused;
5. timing: the minimum-jerk law along the arc, ``T`` stretched to the frame's speed and
   acceleration limits and every joint's (exactly, on a dense grid); the joints sampled every
   ``sample_period`` into a C² :class:`~motiond.controllers.motion.trajectory_io.
   TrajectoryClip` checked against the joints' limits;
6. the played trajectory checked: the frame within ``path_tolerance`` of the path, and every
   link's capsule (:mod:`.body`) clear of every obstacle by its clearance, at samples close
   enough that no body point moves more than ``check_step`` between two of them (the margin
   required is half of that, a Lipschitz bound).

Everything is bounded (``max_cells``, the solver's iterations, ``max_ik_samples``,
``max_ik_iterations``): a request can never hang the daemon.  Anything that cannot be
planned is a :class:`~motiond.controllers.motion.base.MotionError` saying what, where and
what to do.  Pure computation: no I/O, no clock.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.interpolate import PchipInterpolator
from scipy.optimize import lsq_linear

from motiond.controllers.local import (
    KinematicModel,
    ModelError,
    forward_kinematics,
    frame_jacobian,
    frame_pose,
    frame_poses,
)
from motiond.controllers.motion.base import JointLimits, MotionError, Vector
from motiond.controllers.motion.tracking import with_joint_bounds
from motiond.controllers.motion.trajectory_io import TrajectoryClip

from .body import Clash, body_capsules, worst_clash
from .grid import Grid
from .obstacles import Obstacle, point_margins
from .path_shape import (
    TAU,
    CartesianPath,
    TimedPath,
    fastest_timing,
    min_jerk,
    stretch_duration,
)
from .point_path import mm, search_path, xyz
from .potential import METHODS, PotentialField

__all__ = ["PathOptions", "PathReport", "PlannedPath", "plan_path"]

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PathOptions:
    """Planner settings (SI units).

    Attributes:
        resolution: grid spacing [m] (coarsened when the grid would exceed ``max_cells``).
        margin: how far the grid reaches beyond the box of start and goal [m].
        bounds: the grid's box ``(lower, upper)`` [m] instead (None: from ``margin``).
        alpha: the potential's weight α in the cost ∫(αP + β) ds.
        beta: the length's weight β.
        link_radius: every link capsule's radius [m] (the frame's own capsule included).
        link_radii: per-capsule radius [m] by capsule (``"elbow→wrist_pitch"``) or end frame.
        timing: ``"fastest"`` (default) — the fastest speed profile along the path within the
            frame's and the joints' speed and acceleration limits (two-pass integration,
            :mod:`.speed_profile`; jerk unbounded, rounded by the clip's C² spline); or
            ``"min_jerk"`` — the minimum-jerk law, one duration stretched to the tightest
            point (smooth, slower).
        max_speed: the frame's largest speed along the path [m/s].
        max_acceleration: its largest acceleration (tangential and centripetal) [m/s²].
        duration: the wished duration [s] (stretched when the limits need longer).
        blend: the largest corner cut-back when rounding corners [m].
        step: the dense path's spacing [m].
        ik_step: the path spacing of the IK samples [m].
        sample_period: the joint trajectory's sample period [s].
        path_tolerance: how far the played frame may be from the path [m].
        check_step: the most any body point may move between two collision checks [m].
        max_joint_step: the most a joint may move between two IK samples [rad | m] (more is
            a change of IK branch or a singularity: refused).
        method: the potential's solver (:data:`~.potential.METHODS`).
        max_cells: the grid's budget [cells].
        max_ik_samples: the IK's sample budget.
        max_ik_iterations: the IK's iteration budget (all samples).
        max_check_samples: the collision check's budget [configurations].
        repairs: how many times the search is repeated when the body clashes where the frame
            was clear (each time the frame's cells around the clash are barred).
    """

    resolution: float = 0.008
    margin: float = 0.08
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    alpha: float = 1.0
    beta: float = 1.0
    link_radius: float = 0.015
    link_radii: Mapping[str, float] = field(default_factory=dict)
    timing: str = "fastest"
    max_speed: float = 0.2
    max_acceleration: float = 0.5
    duration: float | None = None
    blend: float = 0.05
    step: float = 0.002
    ik_step: float = 0.005
    sample_period: float = 0.02
    path_tolerance: float = 0.001
    check_step: float = 0.002
    max_joint_step: float = 0.3
    method: str = "auto"
    max_cells: int = 262_144
    max_ik_samples: int = 2_000
    max_ik_iterations: int = 100_000
    max_check_samples: int = 50_000
    repairs: int = 4

    def __post_init__(self) -> None:
        positive = (
            "resolution", "margin", "beta", "max_speed", "max_acceleration", "blend", "step",
            "ik_step", "sample_period", "path_tolerance", "check_step", "max_joint_step",
        )  # fmt: skip
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise MotionError(f"path option {name} must be a finite number > 0 (got {value!r})")
        for name in ("alpha", "link_radius"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise MotionError(f"path option {name} must be a finite number ≥ 0 (got {value!r})")
        if self.method not in METHODS:
            raise MotionError(f"path option method must be one of {', '.join(METHODS)}")
        if self.duration is not None and not (
            math.isfinite(self.duration) and self.duration >= 0.0
        ):
            raise MotionError(f"duration must be a finite number ≥ 0 s (got {self.duration!r})")
        if self.timing not in ("fastest", "min_jerk"):
            raise MotionError(f"timing must be fastest or min_jerk (got {self.timing!r})")
        if not 0 <= self.repairs <= 20:
            raise MotionError(f"path option repairs must be 0–20 (got {self.repairs})")
        for name in ("max_cells", "max_ik_samples", "max_ik_iterations", "max_check_samples"):
            if getattr(self, name) < 27:
                raise MotionError(f"path option {name} must be ≥ 27 (got {getattr(self, name)})")


@dataclass(frozen=True, eq=False)
class PathReport:
    """What the planner did, for display and the benchmark.

    Attributes:
        grid: the workspace grid.
        free_cells: cells the frame may occupy.
        potential: the relaxed field (method, iterations, residual).
        grid_path: the search's cells' centres [m], (K, 3).
        corners: the shortcut polyline's corners [m].
        search_cost: the search's cost ∫(αP + β) ds [m].
        length: the smoothed path's length [m].
        ik_samples: IK solves along the path.
        ik_iterations: their iterations in total.
        path_error: the largest distance of the played frame from the path [m].
        body: the worst capsule/obstacle pair over the played trajectory (None without
            obstacles).
        checks: configurations the body was checked at.
        repairs: searches repeated because the body clashed where the frame was clear.
    """

    grid: Grid
    free_cells: int
    potential: PotentialField
    grid_path: Array
    corners: Array
    search_cost: float
    length: float
    ik_samples: int
    ik_iterations: int
    path_error: float
    body: Clash | None
    checks: int
    repairs: int


class PlannedPath:
    """A planned path of a frame: a :class:`~motiond.controllers.motion.base.Motion` of the
    joints that move it (a C² trajectory clip), with the Cartesian path it follows.

    Attributes:
        frame: the frame's name.
        goal: the goal point [m].
        timed: the frame's timed Cartesian path (:meth:`TimedPath.sample`, :meth:`TimedPath.
            pose`).
        clip: the joint trajectory.
        full_start: every DOF of the model at the start [rad | m] (the unplanned ones stay).
        report: what the planner did.
    """

    def __init__(
        self,
        frame: str,
        goal: Array,
        timed: TimedPath,
        clip: TrajectoryClip,
        full_start: Array,
        report: PathReport,
    ) -> None:
        self.frame = frame
        self.goal = goal
        self.timed = timed
        self.clip = clip
        self.full_start = full_start
        self.report = report

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints the plan moves, in the order of sampled vectors."""
        return self.clip.joint_names

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return self.clip.duration

    def sample(self, t: float) -> tuple[Vector, Vector, Vector]:
        """q [rad], q̇ [rad/s], q̈ [rad/s²] at ``t`` [s] (clamped to the plan)."""
        return self.clip.sample(t)

    def sample_grid(self, t: npt.ArrayLike) -> tuple[Vector, Vector, Vector]:
        """Vectorised :meth:`sample`: ``t`` of shape (M,) gives three (M, N) arrays."""
        return self.clip.sample_grid(t)

    def done(self, t: float) -> bool:
        """True from ``t ≥ duration`` on."""
        return self.clip.done(t)

    def path_points(self, spacing: float = 0.005) -> Array:
        """The frame's path for display: points every ``spacing`` [m] of arc, (N, 3) [m]."""
        L = self.timed.path.length
        return self.timed.path.position(np.linspace(0.0, L, max(2, math.ceil(L / spacing) + 1)))


_mm, _xyz = mm, xyz
_SPEED_SHARE = 0.95
_ACCELERATION_SHARE = 0.9
"""The fastest profile uses this share of each speed and acceleration limit: the C² clip
through its samples rounds its acceleration steps, a little beyond them."""
_CENTRING = 0.02
"""Per IK sample, a joint at its limit is moved this fraction of its half-range towards its
middle within the null space of the frame's position (a cubic law: little near the middle)."""


def _inside(limits: JointLimits, slack: float = 0.005) -> JointLimits:
    """``limits`` with the position range narrowed by ``slack`` [rad | m] at both ends: the IK
    keeps that far inside, so the played spline's overshoot between samples stays within."""
    lower = limits.lower + np.minimum(slack, 0.25 * (limits.upper - limits.lower))
    upper = limits.upper - np.minimum(slack, 0.25 * (limits.upper - limits.lower))
    return JointLimits.build(limits.names, lower, upper, limits.velocity, limits.acceleration)


def _reach(model: KinematicModel, q: Array, frames: Sequence[int]) -> float:
    origins = frame_poses(model, forward_kinematics(model, q))[:, :3, 3]
    pts = origins[list(frames)]
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def _chain_frames(model: KinematicModel, frame_index: int, joints: Sequence[str]) -> list[int]:
    body = int(model.frame_body[frame_index])
    ancestors = []
    while body >= 0:
        ancestors.append(body)
        body = int(model.parent[body])
    ancestors.reverse()
    planned = [b for b in ancestors if model.dof_names[b] in joints]
    chain = ancestors[ancestors.index(planned[0]) :]
    return [model.frame_index(model.dof_names[b]) for b in chain] + [frame_index]


class _NoPath(MotionError):
    """The search found no path (after a repair: none that avoids the clash either)."""


class _BodyClash(MotionError):
    """The body broke a clearance where the frame's path was clear (repaired by a new search)."""

    def __init__(self, problem: str, clash: Clash, where: Array) -> None:
        super().__init__(problem)
        self.clash = clash
        self.where = where


def _clash_text(clash: Clash) -> str:
    return (
        f"link {clash.capsule} comes {_mm(clash.distance)} from {clash.obstacle} "
        f"(its clearance is {_mm(clash.clearance)})"
    )


def plan_path(
    model: KinematicModel,
    frame: str,
    q: npt.ArrayLike,
    goal: npt.ArrayLike,
    obstacles: Sequence[Obstacle],
    *,
    limits: JointLimits | None = None,
    locked: Sequence[str] = (),
    options: PathOptions | None = None,
) -> PlannedPath:
    """Plan a collision-free path of ``frame`` to ``goal`` and its joint trajectory.

    Args:
        model: the rig's kinematics.
        frame: the frame to move (``tool``, ``head``).
        q: every DOF of ``model`` now [rad | m] (the present reference).
        goal: where the frame's origin goes, in the world frame [m].
        obstacles: the obstacles (rig config and request).
        limits: the servo joints' soft limits and rates; the plan moves only joints named
            here (None: the model's own limits; every actuated DOF may move).
        locked: DOFs that must not move (virtual ones — no servo — never move).
        options: planner settings.

    Raises:
        MotionError: what cannot be planned, where, and what to do.
    """
    planner = _Planner(model, frame, q, goal, tuple(obstacles), limits, locked, options)
    forbidden = np.zeros(planner.grid.shape, dtype=bool)
    last: _BodyClash | None = None
    for attempt in range(planner.opts.repairs + 1):
        try:
            return planner.attempt(forbidden, attempt)
        except _NoPath as exc:
            if last is None:
                raise MotionError(exc.problem) from None
            raise MotionError(
                f"{last.problem} (and no other path once the frame keeps away from there)"
            ) from None
        except _BodyClash as clash:
            last = clash
            if attempt == planner.opts.repairs:
                raise MotionError(
                    f"{clash.problem} (after {attempt} new searches around the clashes)"
                ) from None
            # lazy repair: bar the frame from where the body clashed, keep it further from
            # every obstacle by what the body lacked, and search again
            g = planner.grid
            planner.extra_radius += max(g.spacing, 0.5 * g.spacing - clash.clash.margin)
            ball = max(2.0 * g.spacing, g.spacing - clash.clash.margin)
            near = np.linalg.norm(g.centres() - clash.where, axis=-1) <= ball
            if planner.ends is not None:
                near[planner.ends[0]] = near[planner.ends[1]] = False
            forbidden |= near
    raise AssertionError("unreachable")  # pragma: no cover


class _Planner:
    """One planning request: the checked inputs and the grid, then the steps of an attempt."""

    def __init__(
        self,
        model: KinematicModel,
        frame: str,
        q: npt.ArrayLike,
        goal: npt.ArrayLike,
        obstacles: tuple[Obstacle, ...],
        limits: JointLimits | None,
        locked: Sequence[str],
        options: PathOptions | None,
    ) -> None:
        self.opts = opts = options if options is not None else PathOptions()
        self.model, self.frame, self.obstacles, self.limits = model, frame, obstacles, limits
        try:
            self.k_frame = model.frame_index(frame)
        except ModelError as exc:
            raise MotionError(str(exc)) from None
        self.q0 = q0 = np.array(q, dtype=np.float64).reshape(-1)
        if q0.shape != (model.n,) or not np.all(np.isfinite(q0)):
            raise MotionError(
                f"the start must give {model.n} finite values ({', '.join(model.dof_names)})"
            )
        self.target = target = np.array(goal, dtype=np.float64).reshape(-1)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise MotionError(f"the goal must be 3 finite numbers [m] (got {np.asarray(goal)!r})")
        for name in locked:
            if name not in model.dof_names:
                raise MotionError(
                    f"locked joint {name!r} is not a DOF ({', '.join(model.dof_names)})"
                )
        # the joints that move the frame's origin: a joint turning about an axis through it
        # (the L-3's wrist roll under the tool, Luxo's head joint at the head) stays put
        # (at the start and 0.1 rad away, lest a singular start hide a joint)
        reach_of = np.zeros(model.n)
        for qt in (q0, q0 + 0.1):
            J = frame_jacobian(model, forward_kinematics(model, qt), self.k_frame)[:3]
            reach_of = np.maximum(reach_of, np.linalg.norm(J, axis=0))
        self.joints = [
            name
            for i, name in enumerate(model.dof_names)
            if reach_of[i] > 1e-9
            and model.actuated[i]
            and name not in locked
            and (limits is None or name in limits.names)
        ]
        if not self.joints:
            raise MotionError(f"no servo joint moves frame {frame!r}: nothing to plan with")
        self.cols = np.array([model.dof_index(j) for j in self.joints], dtype=np.intp)
        self.ik_model = with_joint_bounds(model, _inside(limits)) if limits is not None else model
        self.ik_locked = tuple(n for n in model.dof_names if n not in self.joints)
        try:
            self.capsules = body_capsules(model, self.joints, opts.link_radius, opts.link_radii)
        except ValueError as exc:
            raise MotionError(str(exc)) from None
        ends = [i for i, e in enumerate(self.capsules.end) if int(e) == self.k_frame]
        self.radius = float(self.capsules.radius[ends[0]]) if ends else opts.link_radius
        origins = frame_poses(model, forward_kinematics(model, q0))[:, :3, 3]
        self.start = origins[self.k_frame]
        self._check_ends()
        chain = _chain_frames(model, self.k_frame, self.joints)
        self.root, self.reach = origins[chain[0]], _reach(model, q0, chain)
        if float(np.linalg.norm(target - self.root)) > self.reach:
            raise MotionError(
                f"the goal {_xyz(target)} is out of reach of frame {frame!r}: "
                f"{_mm(float(np.linalg.norm(target - self.root)))} from "
                f"{model.frame_names[chain[0]]}, which reaches {_mm(self.reach)} at most"
            )
        if float(np.linalg.norm(target - self.start)) < 1e-6:
            raise MotionError(f"frame {frame!r} is already at the goal {_xyz(target)}")
        self._make_grid()

    def _check_ends(self) -> None:
        """The body clear at the start, the frame clear at the goal."""
        clash = worst_clash(self.model, self.capsules, self.obstacles, self.q0[None])
        if clash is not None and clash.margin < 0.0:
            raise MotionError(
                f"at the start, {_clash_text(clash)}: move it clear first (e.g. a goto away "
                f"from {clash.obstacle}), then plan"
            )
        gm = point_margins(self.obstacles, self.target, self.radius)
        if gm.size and float(gm.min()) < 0.0:
            o = self.obstacles[int(np.argmin(gm))]
            raise MotionError(
                f"the goal {_xyz(self.target)} is within {o.name}'s clearance: frame "
                f"{self.frame!r} (radius {_mm(self.radius)}) would be "
                f"{_mm(float(gm.min()) + o.clearance)} from it, clearance {_mm(o.clearance)} — "
                f"choose a goal further from {o.name}"
            )

    def _make_grid(self) -> None:
        """Step 1: the grid, its held cells (obstacles, out of reach) and the end cells."""
        opts, start, target = self.opts, self.start, self.target
        if opts.bounds is not None:
            lo = np.array(opts.bounds[0], dtype=np.float64)
            hi = np.array(opts.bounds[1], dtype=np.float64)
            if not np.all(lo < hi):
                raise MotionError(f"bounds: lower {_xyz(lo)} must be below upper {_xyz(hi)}")
            for what, p in (("start", start), ("goal", target)):
                if np.any(p < lo) or np.any(p > hi):
                    raise MotionError(
                        f"the {what} {_xyz(p)} is outside bounds {_xyz(lo)}–{_xyz(hi)}"
                    )
        else:
            lo = np.maximum(np.minimum(start, target) - opts.margin, self.root - self.reach)
            hi = np.minimum(np.maximum(start, target) + opts.margin, self.root + self.reach)
        spacing = max(opts.resolution, float(np.prod(hi - lo) / opts.max_cells) ** (1.0 / 3.0))
        grid = Grid.covering(lo, hi, spacing)
        while grid.size > opts.max_cells:
            spacing *= 1.05 * (grid.size / opts.max_cells) ** (1.0 / 3.0)
            grid = Grid.covering(lo, hi, spacing)
        edge = 0.5 * grid.spacing * math.sqrt(3.0)
        self.grid = grid
        self.centres = grid.centres()
        self.out_of_reach = np.linalg.norm(self.centres - self.root, axis=-1) > self.reach - edge
        self.ends: tuple[tuple[int, ...], tuple[int, ...]] | None = None
        self.extra_radius = 0.0

    def attempt(self, forbidden: npt.NDArray[np.bool_], repairs: int) -> PlannedPath:
        """Steps 2–6 with the frame barred from ``forbidden`` cells too."""
        opts = self.opts
        try:
            found = search_path(
                self.grid, self.obstacles, self.start, self.target, radius=self.radius,
                alpha=opts.alpha, beta=opts.beta, method=opts.method, blend=opts.blend,
                step=opts.step, extra_held=self.out_of_reach | forbidden,
                extra_radius=self.extra_radius, what=f"frame {self.frame!r}",
            )  # fmt: skip
        except MotionError as exc:
            if exc.problem.startswith("no collision-free path"):
                raise _NoPath(exc.problem) from None
            raise
        self.ends = (found.start_cell, found.goal_cell)
        path = found.path
        s_ik, Q, iterations = self._follow(path)
        q_of_s = PchipInterpolator(s_ik, Q[:, self.cols])
        timed, clip = self._time(path, q_of_s)
        path_error, body, count = self._check(timed, clip)
        report = PathReport(
            self.grid, int(np.count_nonzero(found.free)), found.potential, found.grid_path,
            found.corners, found.cost, path.length, s_ik.size - 1, iterations, path_error, body,
            count, repairs,
        )  # fmt: skip
        return PlannedPath(self.frame, self.target, timed, clip, self.q0, report)

    def _follow(self, path: CartesianPath) -> tuple[Array, Array, int]:
        """Step 4: IK every ``ik_step`` along the path, seeded from the previous sample.

        A sample that fails, or moves a joint more than ``max_joint_step`` (per ``ik_step``),
        is approached in halves (up to 16 sub-samples, kept as knots); still failing, it is
        refused (out of reach within the limits, or a singularity).
        """
        opts, L = self.opts, path.length
        n_ik = math.ceil(L / opts.ik_step) + 1
        if n_ik > opts.max_ik_samples:
            raise MotionError(
                f"the path is {L:.3f} m long: {n_ik} IK samples at ik_step "
                f"{_mm(opts.ik_step)} exceed the budget of {opts.max_ik_samples} — raise "
                "ik_step or the budget"
            )
        grid = np.linspace(0.0, L, max(n_ik, 2))
        knots, Q = [0.0], [self.q0]
        self._iterations = 0
        for i in range(1, grid.size):
            self._toward(path, knots, Q, float(grid[i]), 0)
        return np.array(knots), np.array(Q), self._iterations

    def _solve_near(self, q_prev: Array, target: Array) -> tuple[Array, float, int]:
        """Newton steps from ``q_prev`` towards putting the frame at ``target`` [m], each the
        least *weighted* joint motion that does it (weighted least norm, after Chan & Dubey
        1995): ``δ = W⁻¹Jᵀ(J W⁻¹Jᵀ + λI)⁻¹ e`` with ``W_j = 1/(1 − u_j²)²``, ``u_j`` joint j's
        place in its range (−1 … 1) — a joint slows as it nears a limit and the others take
        over, instead of running into it and leaving them a near-singular chain.  A step that
        would cross a bound is solved again within the bounds (bounded least squares,
        :func:`scipy.optimize.lsq_linear`, in the weighted variables).  Being local, the
        solution moves continuously with the target — no jump to another point of a redundant
        arm's self-motion; the first step also drifts the joints, in the null space of the
        position, towards the middle of their ranges (:data:`_CENTRING`).

        Returns:
            ``(q, position error [m], iterations)``.
        """
        model, cols, k = self.model, self.cols, self.k_frame
        lo, hi = self.ik_model.lower[cols], self.ik_model.upper[cols]
        mid, half = 0.5 * (hi + lo), 0.5 * (hi - lo)
        q = q_prev.copy()
        damping = 1e-8  # [m²]: regularises J W⁻¹ Jᵀ at a singularity
        err = math.inf
        for it in range(1, 11):
            kin = forward_kinematics(model, q)
            e = target - frame_pose(model, kin, k)[:3, 3]
            err = float(np.linalg.norm(e))
            if err <= 1e-7:
                return q, err, it - 1
            J = frame_jacobian(model, kin, k)[:3, cols]
            x = q[cols]
            u = np.clip((x - mid) / half, -0.999, 0.999)
            winv = (1.0 - u * u) ** 2  # W⁻¹
            JW = J * winv
            M = JW @ J.T + damping * np.eye(3)
            step = JW.T @ np.linalg.solve(M, e)
            if it == 1:  # a redundant chain drifts, in its null space, away from its limits
                drift = _CENTRING * ((mid - x) / half) ** 3 * half
                step += drift - JW.T @ np.linalg.solve(M, J @ drift)
            if np.any(x + step < lo) or np.any(x + step > hi):
                root = np.sqrt(winv)  # δ = W^(-1/2) y
                A = np.vstack([J * root, math.sqrt(damping) * np.eye(cols.size)])
                b = np.concatenate([e, np.zeros(cols.size)])
                lb, ub = np.minimum(lo - x, 0.0) / root, np.maximum(hi - x, 0.0) / root
                step = root * lsq_linear(A, b, bounds=(lb, np.maximum(ub, lb + 1e-12))).x
            q[cols] = np.clip(x + step, lo, hi)
        kin = forward_kinematics(model, q)
        err = float(np.linalg.norm(target - frame_pose(model, kin, k)[:3, 3]))
        return q, err, 10

    def _toward(
        self, path: CartesianPath, knots: list[float], Q: list[Array], s: float, depth: int
    ) -> None:
        """Append the IK solution at arc ``s`` [m], halving the step when it fails or jumps."""
        opts, frame = self.opts, self.frame
        s_prev, q_prev = knots[-1], Q[-1]
        target = path.position(s)
        q, err, iterations = self._solve_near(q_prev, target)
        self._iterations += iterations
        where = f"{_xyz(target)} ({s:.3f} of {path.length:.3f} m)"
        if self._iterations > opts.max_ik_iterations:
            raise MotionError(
                f"IK along the path spent its budget ({opts.max_ik_iterations} iterations) at "
                f"{where} — raise max_ik_iterations or ik_step"
            )
        jump = np.abs(q - q_prev)
        ok = err <= 1e-5
        # halving the step halves a continuous change (near a singularity it stays large)
        if ok and float(np.max(jump)) <= opts.max_joint_step * (s - s_prev) / opts.ik_step + 1e-9:
            knots.append(s)
            Q.append(q)
            return
        if depth < 4:
            self._toward(path, knots, Q, 0.5 * (s_prev + s), depth + 1)
            self._toward(path, knots, Q, s, depth + 1)
            return
        if not ok:
            raise MotionError(
                f"frame {frame!r} cannot follow its path at {where}: the joints get "
                f"{_mm(err)} short of it within their limits — choose another goal or start"
            )
        j = self.model.dof_names[int(np.argmax(jump))]
        raise MotionError(
            f"frame {frame!r}'s path needs joint {j} to move {float(np.max(jump)):.3f} rad for "
            f"{_mm(s - s_prev)} of path at {where}: a singularity on the way — choose another "
            "goal or start",
            joint=j,
        )

    def _time(
        self, path: CartesianPath, q_of_s: PchipInterpolator
    ) -> tuple[TimedPath, TrajectoryClip]:
        """Step 5: the timing within every limit (``timing``), and the joint clip."""
        opts, L = self.opts, path.length
        if self.limits is not None:
            sub = self.limits.subset(self.joints)
            vel, acc = sub.velocity, sub.acceleration
        else:
            vel = self.model.velocity_limit[self.cols]
            acc = self.model.acceleration_limit[self.cols]
        if opts.timing == "fastest":
            grid = np.linspace(0.0, L, max(3, math.ceil(L / 0.001) + 1))
            profile = fastest_timing(
                path, _SPEED_SHARE * opts.max_speed, _ACCELERATION_SHARE * opts.max_acceleration,
                d1=q_of_s(grid, 1), d2=q_of_s(grid, 2), speed=_SPEED_SHARE * vel,
                acceleration=_ACCELERATION_SHARE * acc, grid=grid,
            )  # fmt: skip
            if opts.duration is not None and opts.duration > profile.duration:
                profile = profile.slowed(opts.duration / profile.duration)
        else:
            s_tau = L * min_jerk(TAU)[0]
            tv, ta = stretch_duration(
                path.derivative(s_tau, 1), path.derivative(s_tau, 2), opts.max_speed,
                opts.max_acceleration, L, vector=True,
            )  # fmt: skip
            jv, ja = stretch_duration(q_of_s(s_tau, 1), q_of_s(s_tau, 2), vel, acc, L)
            # 2 %: the clip's spline in time through the samples is not exactly q(s(t))
            T = 1.02 * max(tv, ta, jv, ja, opts.duration or 0.0, 0.1)
        limits = self.limits.subset(self.joints) if self.limits else None
        problem = ""
        for _ in range(8):  # the clip's spline through the samples may overshoot a limit
            timed = (
                TimedPath(path, profile.duration, profile)
                if opts.timing == "fastest"
                else (TimedPath(path, T))
            )
            times = np.linspace(
                0.0, timed.duration, max(3, math.ceil(timed.duration / opts.sample_period) + 1)
            )
            try:
                clip = TrajectoryClip(
                    self.joints, times, q_of_s(timed.arc(times)[0]), limits=limits,
                    name=f"path of {self.frame}",
                )  # fmt: skip
                return timed, clip
            except MotionError as exc:
                problem = exc.problem
                if opts.timing == "fastest":
                    profile = profile.slowed(1.1)
                else:
                    T *= 1.1
        raise MotionError(
            f"the planned path of {self.frame!r} over {timed.duration:.2f} s: {problem} — lower "
            "max_speed or max_acceleration, or give a longer duration"
        )

    def _check(self, timed: TimedPath, clip: TrajectoryClip) -> tuple[float, Clash | None, int]:
        """Step 6: the played trajectory against the path and the body against obstacles."""
        opts, model, caps, T = self.opts, self.model, self.capsules, timed.duration
        times = clip.times
        a0, b0 = caps.segments(model, self._full(clip.sample_grid(times)[0]))
        ends = np.concatenate([a0, b0], axis=1)
        travel = float(np.max(np.linalg.norm(np.diff(ends, axis=0), axis=-1)))
        count = (times.size - 1) * max(1, math.ceil(travel / opts.check_step)) + 1
        if count > opts.max_check_samples:
            raise MotionError(
                f"checking the body along the path needs {count} configurations, over the "
                f"budget of {opts.max_check_samples} — raise check_step or the budget"
            )
        t_check = np.linspace(0.0, T, count)
        Qc = self._full(clip.sample_grid(t_check)[0])
        origins = frame_poses(model, forward_kinematics(model, Qc))[:, :, :3, 3]
        played = origins[:, self.k_frame]
        off = np.linalg.norm(played - timed.path.position(timed.arc(t_check)[0]), axis=1)
        path_error = float(np.max(off))
        if path_error > opts.path_tolerance:
            raise MotionError(
                f"the joint trajectory leaves the path of {self.frame!r} by {_mm(path_error)} "
                f"at t = {t_check[int(np.argmax(off))]:.2f} s (tolerance "
                f"{_mm(opts.path_tolerance)}) — lower ik_step"
            )
        ends = np.concatenate([origins[:, caps.start], origins[:, caps.end]], axis=1)
        moved = float(np.max(np.linalg.norm(np.diff(ends, axis=0), axis=-1)))
        body = worst_clash(model, caps, self.obstacles, Qc)
        # a rigid link's points move no faster than its faster end: between two checks no
        # point of it comes closer than half the largest end travel
        if body is not None and body.margin < 0.5 * moved:
            raise _BodyClash(
                f"the path of {self.frame!r} is clear but the body is not: at t = "
                f"{t_check[body.sample]:.2f} s (the frame at {_xyz(played[body.sample])}) "
                f"{_clash_text(body)} — choose a goal with more room around it, or plan from "
                "another start",
                body,
                played[body.sample],
            )
        return path_error, body, count

    def _full(self, Q: Array) -> Array:
        out = np.repeat(self.q0[None, :], Q.shape[0], axis=0)
        out[:, self.cols] = Q
        return out
