"""Continuous Cartesian tracking of one named frame: smoothed target → warm-started IK → joints.

A :class:`CartesianTracker` follows a goal that may change at any tick (:meth:`retarget`):

1. the commanded point (and orientation, when one is asked for) moves toward the goal under
   Cartesian speed/acceleration bounds (:class:`~.target_smoothing.PointSmoother` /
   :class:`~.target_smoothing.PoseSmoother`), starting at the frame's present pose and
   velocity (``J·q̇``), so a start or a retarget never jumps;
2. IK of that point, warm-started from the previous solution with a small iteration budget
   (a point moves at most ``v_max·dt`` per tick, so one or two LM iterations suffice), with
   every joint that is not the tracker's locked (Luxo's virtual base translations);
3. a joint stage that follows the IK solution ``r`` with its velocity ``ṙ`` (feedforward) and a
   braking feedback on the remaining error, bounded per joint by the velocity and acceleration
   limits, and never leaving ``[lower, upper]``.  When no bound binds (the normal case) the
   output *is* the IK solution: the frame's FK at the output equals the smoothed point.

A goal the straight line cannot get to — the line leaves the reach from the present joint
configuration (Luxo's unreachable core inside the elbow's limit, a base yaw on its stop, the
other elbow branch) — is reached through joint space instead (a **transfer**): given a joint
solution of the goal (the loop's goal check finds one; without one the tracker searches with
restarts), the reference moves along the straight joint-space line from the present
configuration to it, timed so that the frame's speed stays within ``max_speed`` and each
joint's speed and acceleration within its limits; there the Cartesian tracking resumes.  Each
new goal is checked first (:data:`PREVIEW_STEP`: warm-started IK at points along the line); a
tick whose IK fails on the way starts a transfer from where the joints are.

Status (:class:`TrackingStatus`): ``tracking``; ``reached`` once the frame is within the
tolerances of the goal and settled (smoother and joints at rest within one tick's velocity
change); ``unreachable`` when IK fails for the commanded point and no joint solution of the
goal is known or found — the joints then brake to and hold the last good solution and the
report says why (frame, IK error in mm).  A retarget
leaves ``unreachable`` and ``reached``.

Pure computation: no clock; ``dt`` [s] is an argument of :meth:`CartesianTracker.step`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import (
    FrameTask,
    IKOptions,
    IKResult,
    KinematicModel,
    forward_kinematics,
    frame_jacobian,
    frame_pose,
    solve_ik,
)

from .base import JointLimits, MotionError, Vector, as_vector
from .quaternion import quaternion_from_matrix, quaternion_to_matrix
from .target_smoothing import PointSmoother, PoseSmoother

PATH_ORIENTATION_WEIGHT = 0.05
"""Orientation weight of the per-tick IK [m/rad]: 1 rad of orientation error costs as much as
5 cm of position, so where the commanded pose cannot be met exactly the position is kept and
the orientation gives way."""

PREVIEW_STEP = 0.02
"""Spacing [m] of the points along a new goal's straight line whose IK (warm-started from one
to the next, as the ticks do at ``v_max·dt``) decides between the line and a transfer."""

PREVIEW_POINTS = 40
"""At most this many points per check (a longer line is checked at wider spacing)."""

GOAL_RESTARTS = 8
"""Restarts of the goal's IK when the tracker must find a joint solution itself (the present
pose first; Luxo: every reachable goal from every start pose of a 2,592-pose grid with 4)."""

TRANSFER_SAMPLES = 32
"""Points of the joint-space line at which the frame's path speed ``|dp/ds|`` is measured."""

TRANSFER_MARGIN = 1.25
"""Factor on the measured ``max |dp/ds|`` (its maximum between two samples is a little more)."""

_PATH_END = np.array([1.0, 0.0, 0.0])
"""The transfer path's end ``s = 1`` as the point its smoother moves toward (read only)."""

__all__ = [
    "GOAL_RESTARTS",
    "CartesianTracker",
    "TrackingLimits",
    "TrackingReport",
    "TrackingStatus",
    "joints_moving_frame",
    "with_joint_bounds",
]


@dataclass(frozen=True)
class TrackingLimits:
    """Bounds and tolerances of Cartesian tracking.

    Attributes:
        max_speed: speed bound of the commanded point [m/s].
        max_acceleration: its acceleration bound [m/s²].
        max_angular_speed: angular speed bound of the commanded orientation [rad/s].
        max_angular_acceleration: its angular acceleration bound [rad/s²].
        position_tolerance: ``reached`` when the frame is this close to the goal [m].
        orientation_tolerance: … and its orientation this close [rad] (when one is asked).
        iterations: IK iterations per tick (warm start); a failing tick retries once with
            ``retry_iterations`` before the point counts as unreachable.
        retry_iterations: the retry's iteration budget.
    """

    max_speed: float = 0.2
    max_acceleration: float = 1.0
    max_angular_speed: float = 2.0
    max_angular_acceleration: float = 10.0
    position_tolerance: float = 1e-3
    orientation_tolerance: float = math.radians(1.0)
    iterations: int = 8
    retry_iterations: int = 20

    def __post_init__(self) -> None:
        for name in (
            "max_speed",
            "max_acceleration",
            "max_angular_speed",
            "max_angular_acceleration",
            "position_tolerance",
            "orientation_tolerance",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise MotionError(f"tracking {name} must be a finite number > 0 (got {v!r})")
        if not 1 <= self.iterations <= self.retry_iterations:
            raise MotionError(
                f"tracking iterations must be ≥ 1 and ≤ retry_iterations "
                f"(got {self.iterations}, {self.retry_iterations})"
            )


class TrackingStatus(str, enum.Enum):
    """Where a tracker stands."""

    TRACKING = "tracking"
    REACHED = "reached"
    UNREACHABLE = "unreachable"


@dataclass(frozen=True)
class TrackingReport:
    """A tracker's status after its last step.

    Attributes:
        frame: the tracked frame.
        status: tracking, reached or unreachable.
        position_error: distance from the frame (FK at the output q) to the goal [m].
        orientation_error: angle from the frame's orientation to the goal's [rad] (0 when no
            orientation is asked for).
        reason: why it is unreachable (empty otherwise).
    """

    frame: str
    status: TrackingStatus
    position_error: float
    orientation_error: float
    reason: str = ""


@dataclass
class _Transfer:
    """A move through joint space to a joint solution of the goal.

    Attributes:
        start: the tracked joints' configuration where it began [rad or m].
        delta: ``solution - start`` of the tracked joints [rad or m].
        solution: the goal's full model configuration.
        path: the path parameter ``s`` ∈ [0, 1] as the first coordinate of a bounded point.
    """

    start: Vector
    delta: Vector
    solution: Vector
    path: PointSmoother


def joints_moving_frame(
    model: KinematicModel, frame: str, candidates: Sequence[str]
) -> tuple[str, ...]:
    """The joints among ``candidates`` that move ``frame`` (its ancestors), in that order.

    Raises:
        MotionError: on an unknown frame or joint, or when none of them moves the frame.
    """
    try:
        k = model.frame_index(frame)
        idx = [model.dof_index(n) for n in candidates]
    except ValueError as exc:
        raise MotionError(str(exc)) from None
    support = model.frame_support[k]
    out = tuple(n for n, i in zip(candidates, idx, strict=True) if support[i] > 0.0)
    if not out:
        raise MotionError(f"no joint among {', '.join(candidates)} moves frame {frame!r}")
    return out


def with_joint_bounds(model: KinematicModel, limits: JointLimits) -> KinematicModel:
    """``model`` with its position limits narrowed to ``limits`` (e.g. the rig's soft limits),
    so IK solutions respect them.  Build it once (IK caches per-model structure)."""
    joints = []
    for j in model.joints:
        if j.name in limits.names:
            i = limits.index(j.name)
            lo = max(j.limits.lower, float(limits.lower[i]))
            hi = min(j.limits.upper, float(limits.upper[i]))
            j = replace(j, limits=replace(j.limits, lower=lo, upper=hi))
        joints.append(j)
    return KinematicModel(joints, model.extra_frames, gravity=model.gravity, name=model.name)


class CartesianTracker:
    """Track a (possibly moving) Cartesian goal of one frame with a set of joints.

    Args:
        model: the kinematic model; IK respects its position limits (narrow them to the soft
            limits with :func:`with_joint_bounds`).
        frame: the tracked frame's name.
        joints: the joints the tracker drives, with their limits (position bounds the output
            never leaves [rad or m], velocity [rad/s], acceleration [rad/s²]); every other
            degree of freedom is locked at its value in ``q``.
        q: the full model configuration now (the present reference) [rad or m].
        position: the goal point in the world frame [m].
        orientation: the goal orientation, a unit quaternion ``(w, x, y, z)``; None: any.
        limits: Cartesian bounds and tolerances.
        velocity: the tracked joints' present velocities [rad/s] (default at rest).
        solution: a full model configuration that puts the frame at the goal (the loop's
            goal check); None: searched for when the straight line cannot get there.

    Raises:
        MotionError: on an unknown frame/joint, a non-finite goal, a non-unit quaternion, or
            a present pose outside the joints' bounds that no joint solution of the goal
            brings inside (a present pose outside them starts with a transfer).
    """

    def __init__(
        self,
        model: KinematicModel,
        frame: str,
        joints: JointLimits,
        q: npt.ArrayLike,
        position: npt.ArrayLike,
        orientation: npt.ArrayLike | None = None,
        limits: TrackingLimits | None = None,
        velocity: npt.ArrayLike = 0.0,
        solution: npt.ArrayLike | None = None,
    ) -> None:
        self.model = model
        self.frame = frame
        self.limits = limits if limits is not None else TrackingLimits()
        self.joint_limits = joints
        try:
            self._frame = model.frame_index(frame)
            self._dof = np.array([model.dof_index(n) for n in joints.names], dtype=np.intp)
        except ValueError as exc:
            raise MotionError(str(exc)) from None
        n = len(joints.names)
        self._q_model = as_vector(q, model.n, "model configuration").copy()
        self.q = self._q_model[self._dof].copy()
        # a joint outside its bounds (a lamp fallen onto its hard stop, past the soft limit) is
        # brought inside by a transfer; only a goal with no joint solution refuses it
        outside = [
            name
            for i, name in enumerate(joints.names)
            if not joints.lower[i] - 1e-9 <= self.q[i] <= joints.upper[i] + 1e-9
        ]
        self.qd = as_vector(velocity, n, "joint velocities").copy()
        self.qdd = np.zeros(n)
        self._locked = tuple(name for name in model.dof_names if name not in joints.names)
        for name in self._locked:  # IK would clamp them, and solve for another pose
            i = model.dof_index(name)
            if not model.lower[i] <= self._q_model[i] <= model.upper[i]:
                raise MotionError(
                    f"tracking {frame}: the locked joint {name} is at {self._q_model[i]:.6g}, "
                    f"outside the model's limits [{model.lower[i]:.6g}, {model.upper[i]:.6g}]"
                )
        self._options = IKOptions(locked=self._locked, max_iterations=self.limits.iterations)
        self._retry = replace(self._options, max_iterations=self.limits.retry_iterations)
        T, twist = self._present_frame()  # the frame's present pose and velocity: no jump
        lim = self.limits
        self._point = PointSmoother(T[:3, 3], lim.max_speed, lim.max_acceleration)
        self._point.velocity[:] = twist[:3]
        self._pose: PoseSmoother | None = None
        self._ref = self.q.copy()  # the IK solution being followed
        self._ref_prev = self.q.copy()
        self._ik_q = self._q_model.copy()  # warm start: the previous IK solution (full)
        self._last_good = self._ik_q.copy()
        self._goal_p = np.zeros(3)
        self._goal_R: Vector | None = None
        self._target = np.eye(4)
        self._status = TrackingStatus.TRACKING
        self._reason = ""
        self._p_err = 0.0
        self._o_err = 0.0
        self._transfer: _Transfer | None = None
        self._solution: Vector | None = None  # a joint solution of the goal, when known
        self._transferred = False  # a transfer to this goal ended (no second one)
        self._commanded = np.zeros(3)  # the frame at the transfer's reference
        self._q_ref = np.zeros(model.n)  # the full configuration at the reference (a buffer)
        self.retarget(position, orientation, solution)
        if outside and self._transfer is None:
            i = joints.index(outside[0])
            raise MotionError(
                f"tracking {frame}: joint {outside[0]} is at {self.q[i]:.6g}, outside its "
                f"bounds [{joints.lower[i]:.6g}, {joints.upper[i]:.6g}], and no joint solution "
                "of the goal brings it inside; move it inside first (a goto)",
                joint=outside[0],
            )
        self._p_err, self._o_err = self._errors(T)

    # --- the Motion-like surface the loop reads -------------------------------------------------

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints this tracker drives, in the order of its vectors."""
        return self.joint_limits.names

    @property
    def duration(self) -> float:
        """A tracker has no end of its own (``inf``); it is stopped from outside."""
        return math.inf

    def sample(self, t: float) -> tuple[Vector, Vector, Vector]:
        """The output of the last :meth:`step` (``t`` is ignored: a tracker is stepped)."""
        return self.q, self.qd, self.qdd

    def done(self, t: float) -> bool:
        """Never: a tracker holds its goal until it is stopped from outside."""
        return False

    @property
    def goal(self) -> Vector:
        """The goal point [m] (world frame)."""
        return self._goal_p

    @property
    def commanded_position(self) -> Vector:
        """The smoothed point the IK solves for this tick [m] (in a transfer: the frame at
        the reference)."""
        return self._commanded if self._transfer is not None else self._point.position

    @property
    def in_transfer(self) -> bool:
        """True while the goal is approached through joint space (the straight line cannot
        get there from here)."""
        return self._transfer is not None

    @property
    def commanded_orientation(self) -> Vector | None:
        """The smoothed orientation (unit quaternion ``[w, x, y, z]``), None if not tracked."""
        return None if self._pose is None else self._pose.orientation

    @property
    def cartesian_velocity(self) -> Vector:
        """The smoothed point's velocity [m/s]."""
        return self._point.velocity

    @property
    def status(self) -> TrackingStatus:
        """The status after the last step (what :meth:`report` says, without building it)."""
        return self._status

    def report(self) -> TrackingReport:
        """The status after the last step (or at construction)."""
        return TrackingReport(self.frame, self._status, self._p_err, self._o_err, self._reason)

    # --- goal ------------------------------------------------------------------------------------

    def retarget(
        self,
        position: npt.ArrayLike,
        orientation: npt.ArrayLike | None = None,
        solution: npt.ArrayLike | None = None,
    ) -> None:
        """Change the goal [m] (and orientation, a unit quaternion ``(w, x, y, z)``; None: any).

        The commanded point keeps its position and velocity (no restart, no jump); after
        ``unreachable`` a different goal restarts it at the last good pose, at rest (the same
        goal again changes nothing).  If the straight line from the commanded point cannot get
        to the goal, the goal is approached through joint space (a transfer) to ``solution``
        (a full model configuration at the goal; None: searched for).

        Raises:
            MotionError: on a non-finite point or a non-unit quaternion (nothing changes).
        """
        p = as_vector(position, 3, f"tracking {self.frame}: target position")
        R: Vector | None = None
        if orientation is not None:
            quat = as_vector(orientation, 4, f"tracking {self.frame}: target orientation")
            norm = float(np.linalg.norm(quat))
            if abs(norm - 1.0) > 1e-6:
                raise MotionError(
                    f"tracking {self.frame}: orientation must be a unit quaternion "
                    f"(w, x, y, z); its norm is {norm:.6g}"
                )
            R = quat / norm
        sol: Vector | None = None
        if solution is not None:
            sol = as_vector(solution, self.model.n, f"tracking {self.frame}: goal solution").copy()
        if self._status is TrackingStatus.UNREACHABLE:
            same_rotation = (R is None and self._goal_R is None) or (
                R is not None and self._goal_R is not None and np.array_equal(R, self._goal_R)
            )
            if same_rotation and np.array_equal(p, self._goal_p):
                return  # the same goal again (a stream that stands still): still unreachable
            self._restart_at_last_good()
        if self._transfer is not None:  # resume from the reference, as it moves
            tr = self._transfer
            self._transfer = None
            self._restart_at_reference(tr.delta * float(tr.path.velocity[0]))
        self._goal_p[:] = p
        self._goal_R = R
        self._solution = sol
        self._transferred = False
        if R is not None and self._pose is None:
            lim = self.limits
            T, twist = self._present_frame()
            pose = PoseSmoother(
                self._point.position,
                quaternion_from_matrix(T[:3, :3]),
                lim.max_speed,
                lim.max_acceleration,
                lim.max_angular_speed,
                lim.max_angular_acceleration,
            )
            pose.point = self._point  # same point state: the position part continues
            pose.angular_velocity[:] = twist[3:]
            self._pose = pose
        elif R is None:
            self._pose = None
        self._status = TrackingStatus.TRACKING
        self._reason = ""
        if self._ref_outside() or not self._line_reaches_goal():
            self._start_transfer()

    def _present_frame(self) -> tuple[Vector, Vector]:
        """The frame's pose (4×4) at the output q and its twist ``J·q̇`` [m/s; rad/s]."""
        kin = forward_kinematics(self.model, self._q_model)
        T = frame_pose(self.model, kin, self._frame)
        twist: Vector = frame_jacobian(self.model, kin, self._frame)[:, self._dof] @ self.qd
        return T, twist

    def _restart_at_last_good(self) -> None:
        """After ``unreachable``: the commanded pose restarts at the last good one, at rest."""
        T = frame_pose(self.model, forward_kinematics(self.model, self._last_good), self._frame)
        lim = self.limits
        self._point = PointSmoother(T[:3, 3], lim.max_speed, lim.max_acceleration)
        self._pose = None
        self._ik_q[:] = self._last_good

    def _restart_at_reference(self, velocity: Vector) -> None:
        """The commanded pose restarts at the frame's pose at the reference (the configuration
        the joints follow) moving with ``J·velocity`` (``velocity``: the reference's [rad/s]),
        the IK warm start there — after a transfer, or a retarget during one: no jump."""
        q = self._q_model.copy()
        q[self._dof] = self._ref
        kin = forward_kinematics(self.model, q)
        T = frame_pose(self.model, kin, self._frame)
        twist: Vector = frame_jacobian(self.model, kin, self._frame)[:, self._dof] @ velocity
        lim = self.limits
        self._point = PointSmoother(T[:3, 3], lim.max_speed, lim.max_acceleration)
        self._point.velocity[:] = twist[:3]
        self._pose = None
        if self._goal_R is not None:
            pose = PoseSmoother(
                T[:3, 3],
                quaternion_from_matrix(T[:3, :3]),
                lim.max_speed,
                lim.max_acceleration,
                lim.max_angular_speed,
                lim.max_angular_acceleration,
            )
            pose.point = self._point
            pose.angular_velocity[:] = twist[3:]
            self._pose = pose
        self._ik_q[:] = q
        self._last_good[:] = q

    # --- the way to a goal: the straight line, or joint space ----------------------------------

    def _ref_outside(self) -> bool:
        """Whether a joint of the reference is outside its bounds (the start of a lamp that
        fell past its soft limit: IK would clamp it, so only a transfer brings it in)."""
        lim = self.joint_limits
        return bool(np.any((self._ref < lim.lower - 1e-9) | (self._ref > lim.upper + 1e-9)))

    def _line_reaches_goal(self) -> bool:
        """Whether warm-started IK follows the straight line from the commanded point to the
        goal (points :data:`PREVIEW_STEP` apart, each from the last one's solution); a goal
        within :data:`PREVIEW_STEP` is left to the ticks."""
        start = self._point.position
        span = self._goal_p - start
        length = float(np.linalg.norm(span))
        if length <= PREVIEW_STEP:  # a stream's next goal: the ticks' own IK checks it (a
            return True  # failing tick starts a transfer), no solve here on every retarget
        start = start.copy()
        n = min(PREVIEW_POINTS, math.ceil(length / PREVIEW_STEP))
        q = self._ik_q
        for k in range(1, n + 1):
            task = FrameTask.position(self.frame, start + span * (k / n))
            res = solve_ik(self.model, task, q0=q, options=self._retry)
            if not self._good(res):
                return False
            q = res.q
        return True

    def _goal_solution(self) -> Vector | None:
        """A joint solution of the goal: the one given, else IK from the output q with
        :data:`GOAL_RESTARTS` restarts (None when there is none within the bounds)."""
        if self._solution is None:
            if self._goal_R is not None:
                target = np.eye(4)
                target[:3, :3] = quaternion_to_matrix(self._goal_R)
                target[:3, 3] = self._goal_p
                task = FrameTask.pose(self.frame, target)
            else:
                task = FrameTask.position(self.frame, self._goal_p)
            options = replace(self._options, max_iterations=60, restarts=GOAL_RESTARTS)
            res = solve_ik(self.model, task, q0=self._q_model, options=options)
            if not res.success:
                return None
            self._solution = res.q.copy()
        return self._solution

    def _start_transfer(self) -> bool:
        """Begin the move through joint space from the reference (the last good solution the
        joints follow) to the goal's solution; False (nothing changes) when there is none."""
        solution = None if self._transferred else self._goal_solution()
        if solution is None:
            return False
        target = np.clip(solution[self._dof], self.joint_limits.lower, self.joint_limits.upper)
        start = self._ref.copy()
        delta = target - start
        lim = self.joint_limits
        moving = np.abs(delta) > 1e-12
        if not bool(np.any(moving)):
            speed, accel = 1.0, 1.0  # already there: the path ends at once
        else:
            path = self._path_speed(start, target)  # max |dp/ds| [m]
            speed = float(np.min(lim.velocity[moving] / np.abs(delta[moving])))
            accel = float(np.min(lim.acceleration[moving] / np.abs(delta[moving])))
            if path > 0.0:
                speed = min(speed, self.limits.max_speed / path)
                accel = min(accel, self.limits.max_acceleration / path)
        smoother = PointSmoother(np.zeros(3), speed, accel)
        if bool(np.any(moving)):  # the joints' present velocity along the path: no jolt
            ds = float(self.qd @ delta) / float(delta @ delta)
            smoother.velocity[0] = min(max(ds, 0.0), speed)
        full = self._q_model.copy()
        full[self._dof] = target
        self._transfer = _Transfer(start, delta, full, smoother)
        here = self._q_model.copy()
        here[self._dof] = start
        self._commanded[:] = frame_pose(
            self.model, forward_kinematics(self.model, here), self._frame
        )[:3, 3]
        return True

    def _path_speed(self, start: Vector, target: Vector) -> float:
        """``max |dp/ds|`` [m] of the frame along the joint line from ``start`` to ``target``
        (sampled at :data:`TRANSFER_SAMPLES` points, times :data:`TRANSFER_MARGIN`)."""
        q = self._q_model.copy()
        prev: Vector | None = None
        most = 0.0
        for k in range(TRANSFER_SAMPLES + 1):
            q[self._dof] = start + (target - start) * (k / TRANSFER_SAMPLES)
            p = frame_pose(self.model, forward_kinematics(self.model, q), self._frame)[:3, 3]
            if prev is not None:
                most = max(most, float(np.linalg.norm(p - prev)) * TRANSFER_SAMPLES)
            prev = p
        return most * TRANSFER_MARGIN

    def _step_transfer(self, dt: float) -> None:
        """Advance the transfer's path one tick (→ ``_ref``); at its end the Cartesian tracking
        resumes at the goal's solution."""
        tr = self._transfer
        assert tr is not None
        s = min(max(float(tr.path.step(_PATH_END, dt)[0]), 0.0), 1.0)
        np.copyto(self._ref, tr.start + tr.delta * s)
        step = float(np.max(np.abs(tr.delta)))
        at_rest = (
            abs(float(tr.path.velocity[0])) * step
            <= 1e-9 + float(np.min(self.joint_limits.acceleration)) * dt
        )
        if (1.0 - s) * step <= 1e-9 and at_rest:
            np.copyto(self._ref, tr.solution[self._dof])
            self._transfer = None
            self._transferred = True

    # --- one tick --------------------------------------------------------------------------------

    def step(self, dt: float) -> tuple[Vector, Vector, Vector]:
        """Advance one tick of ``dt`` [s].

        Returns:
            Joint positions [rad or m], velocities [rad/s] and accelerations [rad/s²] of
            :attr:`joint_names` (the tracker's buffers, overwritten by the next step).
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise MotionError(f"tracking step must be > 0 s (got {dt!r})")
        np.copyto(self._ref_prev, self._ref)
        transfer = self._transfer is not None
        if transfer:
            self._step_transfer(dt)
        elif self._status is not TrackingStatus.UNREACHABLE:
            self._solve(dt)
        self._follow(dt)
        self._q_model[self._dof] = self.q
        T = frame_pose(self.model, forward_kinematics(self.model, self._q_model), self._frame)
        self._p_err, self._o_err = self._errors(T)
        if transfer:
            qr = self._q_ref
            np.copyto(qr, self._q_model)
            qr[self._dof] = self._ref
            self._commanded[:] = frame_pose(
                self.model, forward_kinematics(self.model, qr), self._frame
            )[:3, 3]
            if self._transfer is None:  # it ended: the Cartesian tracking resumes here
                self._restart_at_reference(np.zeros(len(self._dof)))
            self._status = TrackingStatus.TRACKING
        elif self._status is not TrackingStatus.UNREACHABLE:
            self._status = TrackingStatus.REACHED if self._settled(dt) else TrackingStatus.TRACKING
        return self.q, self.qd, self.qdd

    def _solve(self, dt: float) -> None:
        """Move the commanded pose one tick and solve its IK (→ ``_ref``)."""
        target = self._target
        if self._pose is not None and self._goal_R is not None:
            p, quat = self._pose.step(self._goal_p, self._goal_R, dt)
            target[:3, :3] = quaternion_to_matrix(quat)
            target[:3, 3] = p
            task = FrameTask.pose(self.frame, target, PATH_ORIENTATION_WEIGHT)
        else:
            p = self._point.step(self._goal_p, dt)
            task = FrameTask.position(self.frame, p)
        res = solve_ik(self.model, task, q0=self._ik_q, options=self._options)
        if not self._good(res):
            res = solve_ik(self.model, task, q0=self._ik_q, options=self._retry)
        if not self._good(res) and task.orientation_weight > 0.0:
            # the orientation cannot be met here without losing the point: it gives way
            point_only = FrameTask.position(self.frame, p)
            res = solve_ik(self.model, point_only, q0=self._ik_q, options=self._retry)
        if not self._good(res) and self._start_transfer():
            self._step_transfer(dt)  # the line cannot go on from here: through joint space
            return
        if not self._good(res):
            self._status = TrackingStatus.UNREACHABLE
            where = ", ".join(f"{x:.4f}" for x in p)
            goal = ", ".join(f"{x:.4f}" for x in self._goal_p)
            rot = (
                f", orientation error {math.degrees(res.orientation_error):.2f}°"
                if self._goal_R is not None
                else ""
            )
            self._reason = (
                f"frame {self.frame}: no IK solution on the way to [{goal}] m: the point "
                f"[{where}] m is out of reach (IK {res.status.value}, error "
                f"{res.position_error * 1000:.1f} mm{rot}); holding the last reachable pose"
            )
            np.copyto(self._ref, self._last_good[self._dof])
            return
        self._ik_q[:] = res.q
        self._last_good[:] = res.q
        np.copyto(self._ref, res.q[self._dof])

    def _good(self, res: IKResult) -> bool:
        """Converged, or the position within the tracking tolerance: the orientation along the
        path is best effort (a 5-DOF arm cannot follow a straight pose path: its intermediate
        poses leave its 5-D workspace); the goal's own orientation is checked for ``reached``.
        The IK keeps q within the model's limits either way."""
        return res.success or res.position_error <= self.limits.position_tolerance

    def _follow(self, dt: float) -> None:
        """The joint stage: follow ``_ref`` within the joints' bounds."""
        lim = self.joint_limits
        a = lim.acceleration
        w = (self._ref - self._ref_prev) / dt  # the reference's velocity (feedforward)
        e = self._ref_prev - self.q  # the error left from the previous tick
        fb = np.sign(e) * np.minimum(np.abs(e) / dt, np.sqrt(2.0 * a * np.abs(e)))
        v = np.clip(w + fb, -lim.velocity, lim.velocity)
        v_prev = self.qd
        np.clip(v, v_prev - a * dt, v_prev + a * dt, out=v)
        # the braking envelope toward each bound: a speed from which the joint stops in time
        up = np.sqrt(2.0 * a * np.maximum(lim.upper - self.q, 0.0))
        down = np.sqrt(2.0 * a * np.maximum(self.q - lim.lower, 0.0))
        np.minimum(v, np.maximum(up, v_prev - a * dt), out=v)
        np.maximum(v, np.minimum(-down, v_prev + a * dt), out=v)
        # never outside the bounds (a joint that starts outside them only moves inward)
        q_new = np.clip(
            self.q + v * dt, np.minimum(lim.lower, self.q), np.maximum(lim.upper, self.q)
        )
        v = (q_new - self.q) / dt
        self.qdd[:] = (v - v_prev) / dt
        self.qd[:] = v
        self.q[:] = q_new

    def _errors(self, T: Vector) -> tuple[float, float]:
        p_err = float(np.linalg.norm(self._goal_p - T[:3, 3]))
        if self._goal_R is None:
            return p_err, 0.0
        R = quaternion_to_matrix(self._goal_R) @ T[:3, :3].T
        c = max(-1.0, min(1.0, 0.5 * (float(np.trace(R)) - 1.0)))
        return p_err, math.acos(c)

    def _settled(self, dt: float) -> bool:
        lim = self.limits
        if self._p_err > lim.position_tolerance or self._o_err > lim.orientation_tolerance:
            return False
        if float(np.linalg.norm(self._point.velocity)) > lim.max_acceleration * dt:
            return False
        if self._pose is not None and (
            float(np.linalg.norm(self._pose.angular_velocity)) > lim.max_angular_acceleration * dt
        ):
            return False
        return bool(np.all(np.abs(self.qd) <= self.joint_limits.acceleration * dt))
