"""Cartesian targets: a frame sent to a position (and orientation) through IK.

A :class:`~motiond.daemon.service.Pose` without ``duration`` starts (or retargets) a
:class:`~motiond.controllers.motion.tracking.CartesianTracker` on the joints that move the
frame; with a ``duration`` it is one IK solve within the soft limits reached by a minimum-jerk
goto.  The goal's IK starts at the present pose and, if that attempt stalls (a limit in the way,
the other elbow branch), searches from :data:`GOAL_RESTARTS` more starts: a goal is refused
(and nothing changes) only when none of them reaches it — out of reach within the soft limits.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from motiond.controllers.local import FrameTask, IKOptions, IKResult, solve_ik
from motiond.controllers.local.frames import rotation_from_quaternion
from motiond.controllers.motion.base import MotionError
from motiond.controllers.motion.tracking import (
    GOAL_RESTARTS,
    CartesianTracker,
    joints_moving_frame,
)
from motiond.daemon.loop_model import RigModel
from motiond.daemon.loop_motions import MotionStage
from motiond.daemon.loop_state import LoopState
from motiond.daemon.service import CommandOutcome, PlanPath, Pose

__all__ = ["STREAM_IK_ITERATIONS", "CartesianTargets"]

STREAM_IK_ITERATIONS = 10
"""LM iterations of a streamed target's retarget (:meth:`CartesianTargets.retarget_tracker`),
warm-started at the last goal's solution.  On Luxo a sample 0.5 to 4 cm from the last goal
converges in at most 4, one 15 cm away in at most 7 (200 random steps of each size inside the
reach: none refused that the goal search with restarts reaches); 10 bounds what a sample out of
reach costs the tick, where the goal search with its 8 restarts takes 10-14 ms (more than a
200 Hz tick)."""


class CartesianTargets:
    """Cartesian targets of the loop: IK goto and tracking.

    Args:
        state: the loop's state.
        motions: the motions stage (the gotos and trackers it starts run there).

    Attributes:
        model: the rig's kinematic model (None until a behaviour with ``kinematics:`` is
            attached: every pose is refused).
    """

    reads: ClassVar[frozenset[str]] = frozenset(
        {"tick_count", "ref", "ref_v", "names", "index", "limits", "motion_limits",
         "tracking_limits"}
    )  # fmt: skip
    writes: ClassVar[frozenset[str]] = frozenset({"active"})  # retargets a running tracker

    def __init__(self, state: LoopState, motions: MotionStage) -> None:
        self.state = state
        self.motions = motions
        self.model: RigModel | None = None

    def pose(self, c: Pose, t: float, origin: str = "client") -> CommandOutcome:
        """A Cartesian target: tracked (no ``duration``), or one IK solve reached by a goto."""
        s = self.state
        k = s.tick_count
        rig = self.model
        if rig is None:
            return CommandOutcome(False, "this rig has no kinematics: section (no IK)", k)
        try:
            if c.duration is None:
                return self._track(rig, c, t, origin)
            return self._pose_goto(rig, c, t, origin)
        except (MotionError, ValueError) as exc:  # e.g. an unknown frame (ModelError)
            return CommandOutcome(False, str(exc), k)

    def plan_path(self, c: PlanPath, t: float, origin: str = "client") -> CommandOutcome:
        """A path of ``c.frame`` to ``c.position`` around the rig's obstacles, planned off the
        tick (:meth:`MotionStage.plan`) on the joints that move the frame."""
        s = self.state
        k = s.tick_count
        if self.model is None or self.motions.jobs is None:
            return CommandOutcome(False, "this rig has no kinematics: section (no paths)", k)
        try:
            names = joints_moving_frame(self.model.ik_model, c.frame, s.names)
            job = self.motions.jobs.path(c.frame, names, c.position, c.duration, c.obstacles)
        except (MotionError, ValueError) as exc:  # e.g. an unknown frame (ModelError)
            return CommandOutcome(False, str(exc), k)
        idx = np.array([s.index[n] for n in names], dtype=np.intp)
        return self.motions.plan(
            job, idx, t, f"path:{c.frame}", origin, fact=c.frame, show=not c.start
        )

    def retarget_tracker(self, frame: str, position: tuple[float, float, float]) -> CommandOutcome:
        """Retarget the tracker of ``frame`` to ``position`` [m] for a streamed target
        (:mod:`motiond.daemon.frame_stream`): IK warm-started at its last goal's solution with
        ``STREAM_IK_ITERATIONS`` iterations, never the search with restarts (too long for a
        tick); a point it cannot reach is refused and the tracker keeps its goal."""
        s = self.state
        k = s.tick_count
        rig = self.model
        active = next(
            (a for a in s.active if a.tracker is not None and a.tracker.frame == frame), None
        )
        if rig is None or active is None or active.tracker is None or active.goal_q is None:
            return CommandOutcome(False, f"no tracker of {frame} to retarget", k)
        c = Pose(frame, position)
        options = IKOptions(locked=rig.virtual, max_iterations=STREAM_IK_ITERATIONS)
        res = solve_ik(rig.ik_model, _task(c), q0=active.goal_q, options=options)
        if not res.success:
            where = ", ".join(f"{x:.4f}" for x in position)
            return CommandOutcome(
                False,
                f"no IK solution for {frame} at [{where}] m within the soft limits near its "
                f"last target (the nearest it got is {res.position_error * 1000:.1f} mm away): "
                "out of reach",
                k,
            )
        try:
            active.tracker.retarget(position, None, solution=res.q)
        except MotionError as exc:
            return CommandOutcome(False, str(exc), k)
        active.goal_q = res.q
        return CommandOutcome(True, f"tracking: {frame} retargeted (stream)", k)

    def _pose_goto(self, rig: RigModel, c: Pose, t: float, origin: str) -> CommandOutcome:
        """One IK solve within the soft limits, then a minimum-jerk goto of ``c.duration``."""
        s = self.state
        k = s.tick_count
        assert c.duration is not None
        task = _task(c)
        model = rig.ik_model  # solutions within the soft limits
        options = IKOptions(locked=rig.virtual, restarts=GOAL_RESTARTS)
        res = solve_ik(model, task, q0=rig.at(s.ref), options=options)
        if not res.success:
            return CommandOutcome(False, _out_of_reach(c, res), k)
        goal = {n: float(res.q[rig.dof[i]]) for i, n in enumerate(s.names)}
        for i, n in enumerate(s.names):
            if not s.limits.lower[i] <= goal[n] <= s.limits.upper[i]:
                return CommandOutcome(False, f"the IK solution puts {n} outside its soft limits", k)
        out = self.motions.goto(goal, c.duration, "minimum_jerk", t, f"pose:{c.frame}", origin)
        if out.accepted:
            return CommandOutcome(True, "moving", k, {**out.data, "joints": goal})
        return out

    def _track(self, rig: RigModel, c: Pose, t: float, origin: str) -> CommandOutcome:
        """Start a :class:`CartesianTracker` on the joints that move ``c.frame``, or retarget
        the one already tracking it (no restart, no jump).  The goal is checked first with a
        full IK solve (warm-started at the previous goal's solution): an unreachable goal is
        refused and changes nothing."""
        s = self.state
        k = s.tick_count
        model = rig.ik_model
        model.frame_index(c.frame)  # unknown frame: ModelError naming the frames
        active = next(
            (a for a in s.active if a.tracker is not None and a.tracker.frame == c.frame),
            None,
        )
        if active is not None:
            names = active.tracker.joint_names if active.tracker is not None else ()
        else:
            names = joints_moving_frame(model, c.frame, s.names)
        idx = np.array([s.index[n] for n in names], dtype=np.intp)
        states = self.motions.not_ok(idx)
        if states:
            return CommandOutcome(False, f"cannot track {c.frame}: {states}", k)
        present = rig.at(s.ref).copy()
        task = _task(c)
        res = None
        if active is not None and active.goal_q is not None:  # a stream: near the last goal
            res = solve_ik(model, task, q0=active.goal_q, options=IKOptions(locked=rig.virtual))
        if res is None or not res.success:  # the present pose first, then restarts
            options = IKOptions(locked=rig.virtual, restarts=GOAL_RESTARTS)
            res = solve_ik(model, task, q0=present, options=options)
        if not res.success:
            return CommandOutcome(
                False, f"{_out_of_reach(c, res)}; nothing changed", k, {"unreachable": True}
            )
        joint_goal = {n: float(res.q[model.dof_index(n)]) for n in names}
        lim = s.tracking_limits
        data: dict[str, Any] = {
            "frame": c.frame,
            "joints": joint_goal,
            "max_speed": lim.max_speed,
            "duration": None,
        }
        if active is not None and active.tracker is not None:
            active.tracker.retarget(c.position, c.orientation, solution=res.q)
            active.goal_q = res.q
            active.origin, active.fact = origin, c.frame
            way = _THROUGH_JOINTS if active.tracker.in_transfer else ""
            return CommandOutcome(
                True,
                f"tracking: {c.frame} retargeted (no restart){way}",
                k,
                {**data, "retarget": True, "motion_id": active.id, "transfer": bool(way)},
            )
        limits = s.motion_limits.subset(names)
        tracker = CartesianTracker(
            model,
            c.frame,
            limits,
            present,
            c.position,
            c.orientation,
            lim,
            velocity=s.ref_v[idx],
            solution=res.q,
        )
        motion_id = self.motions.start(tracker, idx, t, f"pose:{c.frame}", origin)
        a = s.active[-1]
        a.tracker, a.fact, a.goal_q = tracker, c.frame, res.q
        way = _THROUGH_JOINTS if tracker.in_transfer else ""
        return CommandOutcome(
            True,
            f"tracking: {c.frame} moves toward the target at up to {lim.max_speed:g} m/s{way} "
            "and holds it (new poses retarget it; motionctl hold or ik.stop ends it)",
            k,
            {**data, "retarget": False, "motion_id": motion_id, "transfer": bool(way)},
        )


_THROUGH_JOINTS = (
    ", through joint space (the straight line leaves the reach from this pose), then in a line"
)
"""What an answer adds when the tracker approaches the goal through a joint-space transfer."""


def _out_of_reach(c: Pose, res: IKResult) -> str:
    """The refusal of a goal no IK start reaches: where, how near it got, and what to do."""
    where = ", ".join(f"{x:.4f}" for x in c.position)
    return (
        f"no IK solution for {c.frame} at [{where}] m within the soft limits: out of reach "
        f"(from the present pose and {GOAL_RESTARTS} other starts the nearest the frame got is "
        f"{res.position_error * 1000:.1f} mm away{_turned(res)}); send a point nearer the rig"
    )


def _turned(res: IKResult) -> str:
    """The orientation part of a refusal (when one was asked for and missed)."""
    if res.orientation_error <= 1e-4:
        return ""
    return f", its orientation {np.degrees(res.orientation_error):.1f}° off"


def _task(c: Pose) -> FrameTask:
    """The IK task of a Pose: its frame at the point, and at the orientation if it has one."""
    if c.orientation is None:
        return FrameTask.position(c.frame, c.position)
    target = np.eye(4)
    target[:3, :3] = rotation_from_quaternion(c.orientation)
    target[:3, 3] = c.position
    return FrameTask.pose(c.frame, target)
