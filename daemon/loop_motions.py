"""Motions: starting, sampling, finishing and cancelling what moves the joints.

The active motions (:class:`~motiond.daemon.loop_state.ActiveMotion`: trajectories, clips,
Cartesian trackers) each drive a set of joints; a new one on a joint replaces (cancels) the one
there.  Every tick :meth:`MotionStage.step` samples them into the reference (position,
velocity, acceleration), steps the trackers, and raises ``finished``/``failed``/``cancelled``
events — into the behaviour network too for the motions it (or ``ik.track``) started.
Joint gotos (:meth:`MotionStage.goto`) and clips (:meth:`MotionStage.play`) start from the
present reference, so a moving joint keeps its velocity.

A planned motion (a ``min_effort`` goto, a path around obstacles: :mod:`motiond.daemon.planner`)
is asked for by :meth:`MotionStage.plan` — it captures the start (the present reference), hands
the job to the planner and is ``planning`` under its motion id — and started by
:meth:`MotionStage.planned` when its plan arrives, if nothing changed meanwhile: a new motion on
its joints, a stop or an e-stop cancel it while it is planned, and a rig that moved away from
its start (more than :data:`PLAN_START_TOLERANCE`) fails it rather than lurch.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar, Protocol, cast

import numpy as np
import numpy.typing as npt

from motiond.controllers.esm import MotionFailed, MotionFinished
from motiond.controllers.motion import goto as goto_profiles
from motiond.controllers.motion.base import JointLimits, Motion
from motiond.controllers.motion.compose import BlendIn
from motiond.controllers.motion.goto import quintic_goto
from motiond.controllers.motion.tracking import TrackingStatus
from motiond.daemon.kinds import GOTO_PROFILES, PLANNED_GOTO_PROFILES, GotoProfile
from motiond.daemon.loop_events import LoopEvents
from motiond.daemon.loop_state import (
    ActiveMotion,
    JointStatus,
    LoopState,
    PendingPlan,
    finite_or_none,
)
from motiond.daemon.path_error import (
    PATH_CHECK_RATE,
    PathMonitor,
    blend_time_of,
    planned_clip_of,
)
from motiond.daemon.plan_jobs import PlanJobs
from motiond.daemon.planner import PlanDone, PlanJob, Planner
from motiond.daemon.service import CommandOutcome

__all__ = ["GOTO_BUILDERS", "PLAN_START_TOLERANCE", "GotoBuilder", "MotionStage"]

PLAN_START_TOLERANCE = 0.02
"""How far [rad or m] a joint's reference may be from where its plan starts when the plan
arrives; further and the plan fails ("the rig moved while it was planned")."""

PLAN_SHOWN_FOR = 120.0
"""How long [s] a plan shown before it runs waits for its start command; then it expires."""


class GotoBuilder(Protocol):
    """Builds a goto from rest: ``(start, goal, limits, duration) -> Motion`` (positions [rad
    or m], duration [s] or None for the shortest the limits allow)."""

    def __call__(
        self,
        start: npt.ArrayLike,
        goal: npt.ArrayLike,
        limits: JointLimits,
        duration: float | None = None,
    ) -> Motion: ...


def _builders() -> dict[GotoProfile, GotoBuilder]:
    """Each profile of :data:`~motiond.daemon.kinds.GotoProfile` → ``<profile>_goto`` of
    :mod:`motiond.controllers.motion.goto` (a profile without one fails the import)."""
    built = [p for p in GOTO_PROFILES if p not in PLANNED_GOTO_PROFILES]
    missing = [p for p in built if not callable(getattr(goto_profiles, f"{p}_goto", None))]
    if missing:
        raise ImportError(
            f"goto profiles {missing} (daemon/kinds.py GotoProfile) have no builder: add "
            f"{', '.join(f'{p}_goto' for p in missing)} to motiond/controllers/motion/goto.py"
        )
    return {p: cast("GotoBuilder", getattr(goto_profiles, f"{p}_goto")) for p in built}


GOTO_BUILDERS: Mapping[GotoProfile, GotoBuilder] = _builders()
"""The builder of each goto profile built in the tick, resolved once when the loop is imported
(the planned ones, :data:`~motiond.daemon.kinds.PLANNED_GOTO_PROFILES`, go to the planner)."""


class MotionStage:
    """The active motions of the loop: start, sample (the motions stage), finish, cancel.

    Args:
        state: the loop's state.
        events: where its ``motion`` events go.

    Attributes:
        planner: computes planned motions off the tick (None: none can be planned).
        jobs: builds the planner's jobs from the rig's model (None: the rig has no
            ``kinematics:``, so nothing can be planned).
    """

    reads: ClassVar[frozenset[str]] = frozenset(
        {
            "names",
            "index",
            "joints",
            "status",
            "nonfinite_open",
            "motion_limits",
            "dt",
            "tick_count",
            "q",
        }
    )
    writes: ClassVar[frozenset[str]] = frozenset(
        {"active", "hold", "ref", "ref_v", "ref_a", "esm_inputs", "plans"}
    )

    def __init__(self, state: LoopState, events: LoopEvents) -> None:
        self.state = state
        self.events = events
        self._finished: list[ActiveMotion] = []
        self.planner: Planner | None = None
        self.jobs: PlanJobs | None = None

    def not_ok(self, idx: npt.NDArray[np.intp]) -> str:
        """Of the joints ``idx``, those that cannot move, as "elbow is stale, head is
        disabled" ("" when all are ok)."""
        s = self.state
        return ", ".join(
            f"{s.names[i]} is {JointStatus(s.status[i]).name.lower()}"
            if s.status[i] != JointStatus.OK
            else f"{s.names[i]} holds after a non-finite command (see its non_finite fault)"
            for i in idx
            if s.status[i] != JointStatus.OK or s.nonfinite_open[i]
        )

    def start(
        self,
        motion: Motion,
        idx: npt.NDArray[np.intp],
        t: float,
        label: str,
        origin: str = "client",
        motion_id: int = 0,
        fact: str = "",
        extra: Mapping[str, object] | None = None,
    ) -> int:
        """Run ``motion`` on the joints ``idx`` from ``t`` [s], replacing what drove them;
        returns its motion id (``motion_id``, a planned motion's, or a new one)."""
        s = self.state
        self.cancel_on(idx, t, f"replaced by {label}")
        if not motion_id:
            motion_id = self.events.new_motion_id()
        active = ActiveMotion(motion, idx, t, label, origin, motion_id, fact=fact)
        active.monitor = self._path_monitor(motion)
        s.active.append(active)
        self.events.event(
            t,
            "motion",
            {
                "id": motion_id,
                "motion": label,
                "status": "started",
                "final": False,
                "origin": origin,
                "joints": [s.names[i] for i in idx],
                "duration": finite_or_none(motion.duration),  # None: no end of its own
                **(extra or {}),
            },
        )
        return motion_id

    def _path_monitor(self, motion: Motion) -> PathMonitor | None:
        """A path-error monitor for a Cartesian clip on this rig's model (else None)."""
        clip = planned_clip_of(motion)
        if clip is None or self.jobs is None:
            return None
        model = self.jobs.model.model
        try:
            dof = np.array([model.dof_index(n) for n in clip.joint_names], dtype=np.intp)
        except ValueError:  # planned on another model: nothing to compare with
            return None
        every = max(1, round(1.0 / (self.state.dt * PATH_CHECK_RATE)))
        return PathMonitor(clip, model, dof, every, after=blend_time_of(motion))

    def refused(self, label: str, origin: str, reason: str, t: float) -> int:
        """A motion that could not start (a joint not ok, no IK solution, …): a ``failed``
        event under a motion id of its own, so its sender can look it up; returns the id."""
        motion_id = self.events.new_motion_id()
        self.events.event(
            t,
            "motion",
            {
                "id": motion_id,
                "motion": label,
                "status": "failed",
                "final": True,
                "origin": origin,
                "reason": reason,
            },
        )
        return motion_id

    def cancel_on(self, idx: npt.NDArray[np.intp], t: float, why: str) -> None:
        """Cancel every motion on any of the joints ``idx``: they hold their reference, at
        rest; the network hears ``failed`` for the motions it started."""
        s = self.state
        keep: list[ActiveMotion] = []
        for a in s.active:
            if np.intersect1d(a.idx, idx).size:
                s.hold[a.idx] = s.ref[a.idx]
                s.ref_v[a.idx] = 0.0
                s.ref_a[a.idx] = 0.0
                self.events.event(
                    t,
                    "motion",
                    {
                        "id": a.id,
                        "motion": a.label,
                        "status": "cancelled",
                        "final": True,
                        "reason": why,
                    },
                )
                if a.origin in ("behaviour", "ik"):
                    s.esm_inputs.append(MotionFailed(a.fact or a.label, why))
            else:
                keep.append(a)
        s.active = keep
        if s.plans:
            self.cancel_plans_on(idx, t, why)

    def stop_all(self, t: float) -> None:
        """Cancel every motion: all joints hold where they are."""
        s = self.state
        self.cancel_on(np.arange(len(s.joints), dtype=np.intp), t, "stop")

    def step(self, t: float) -> None:
        """The motions stage: the reference (``ref``, ``ref_v``, ``ref_a``) at ``t`` [s] from
        the held positions and the active motions; finished ones are removed and reported."""
        s = self.state
        np.copyto(s.ref, s.hold)
        s.ref_v.fill(0.0)
        s.ref_a.fill(0.0)
        finished = self._finished  # reused: a tick allocates no list of its own
        for a in s.active:
            local = t - a.start
            if a.tracker is not None:
                a.tracker.step(s.dt)  # its sample() is this step's output; it is never done
            q, qd, qdd = a.motion.sample(local)
            s.ref[a.idx] = q
            s.ref_v[a.idx] = qd
            s.ref_a[a.idx] = qdd
            if a.monitor is not None:
                a.monitor.measure(s.q, a.idx, local)
            if a.tracker is not None:
                self._tracking_news(a, t)
            elif a.motion.done(local):
                finished.append(a)
        for a in finished:
            s.active.remove(a)
            s.hold[a.idx] = s.ref[a.idx]
            done: dict[str, object] = {
                "id": a.id,
                "motion": a.label,
                "status": "finished",
                "final": True,
            }
            if a.monitor is not None:
                done["path_error"] = a.monitor.report()
            self.events.event(t, "motion", done)
            if a.origin == "behaviour":
                s.esm_inputs.append(MotionFinished(a.label))
        finished.clear()

    def _tracking_news(self, a: ActiveMotion, t: float) -> None:
        """Report a tracker's status change: reached → ``finished(frame)``, unreachable →
        ``failed(frame)`` (it holds the last reachable pose and stays active: a new target
        resumes it)."""
        s = self.state
        assert a.tracker is not None
        status = a.tracker.status  # every tick: no report built unless there is news
        if status is TrackingStatus.TRACKING:
            if a.reported is TrackingStatus.REACHED:
                a.reported = TrackingStatus.TRACKING  # moving again: the next reach is news
            return  # after a failure, only a reach is news (a stream into the void: one failed)
        if status is a.reported:
            return
        report = a.tracker.report()
        a.reported = status
        if report.status is TrackingStatus.REACHED:
            self.events.event(
                t,
                "motion",
                {
                    "id": a.id,
                    "motion": a.label,
                    "status": "reached",
                    "final": False,  # it holds the goal and follows new ones
                    "error_mm": round(report.position_error * 1000.0, 3),
                },
            )
            if a.origin in ("behaviour", "ik"):
                s.esm_inputs.append(MotionFinished(a.fact))
        elif report.status is TrackingStatus.UNREACHABLE:
            self.events.event(
                t,
                "motion",
                {
                    "id": a.id,
                    "motion": a.label,
                    "status": "failed",
                    "final": False,  # it holds the last reachable pose; a new target resumes
                    "reason": report.reason,
                },
            )
            if a.origin in ("behaviour", "ik"):
                s.esm_inputs.append(MotionFailed(a.fact, report.reason))

    def goto(
        self,
        positions: Mapping[str, float],
        duration: float | None,
        profile: GotoProfile,
        t: float,
        label: str,
        origin: str,
    ) -> CommandOutcome:
        """A synchronised goto from the present reference (keeping its velocity if moving)."""
        s = self.state
        k = s.tick_count
        names = tuple(positions)
        idx = np.array([s.index[n] for n in names], dtype=np.intp)
        states = self.not_ok(idx)
        if states:
            return CommandOutcome(False, f"cannot move: {states}", k)
        goal = np.array([positions[n] for n in names])
        limits = s.motion_limits.subset(names)
        start = s.ref[idx]
        if profile in PLANNED_GOTO_PROFILES:
            if self.jobs is None:
                return CommandOutcome(
                    False,
                    f"a {profile} goto needs the rig's kinematics: (its inverse dynamics); "
                    "this rig has none — use minimum_jerk or quintic",
                    k,
                )
            job = self.jobs.goto(profile, names, start, goal, duration)
            return self.plan(job, idx, t, label, origin)
        if np.any(np.abs(s.ref_v[idx]) > 1e-9):
            motion: Motion = quintic_goto(
                start, goal, limits, duration, start_velocity=s.ref_v[idx]
            )
        else:
            motion = GOTO_BUILDERS[profile](start, goal, limits, duration)
        motion_id = self.start(motion, idx, t, label, origin)
        return CommandOutcome(
            True,
            "moving",
            k,
            {"duration": motion.duration, "motion_id": motion_id, "motion": label},
        )

    def play(self, motion: Motion, label: str, t: float, origin: str) -> CommandOutcome:
        """Start a clip (or any motion) blended in from the present reference."""
        s = self.state
        names = motion.joint_names
        missing = [n for n in names if n not in s.index]
        if missing:
            return CommandOutcome(False, f"the clip drives unknown joints: {', '.join(missing)}")
        idx = np.array([s.index[n] for n in names], dtype=np.intp)
        states = self.not_ok(idx)
        if states:
            return CommandOutcome(False, f"cannot move: {states}", s.tick_count)
        blended = BlendIn(motion, s.ref[idx], s.ref_v[idx], limits=s.motion_limits)
        motion_id = self.start(blended, idx, t, label, origin)
        return CommandOutcome(
            True,
            "playing",
            s.tick_count,
            {"duration": blended.duration, "motion_id": motion_id, "motion": label},
        )

    # --- planned motions -----------------------------------------------------------------

    def plan(
        self,
        job: PlanJob,
        idx: npt.NDArray[np.intp],
        t: float,
        label: str,
        origin: str,
        fact: str = "",
        *,
        show: bool = False,
        any_joints: bool = False,
    ) -> CommandOutcome:
        """Ask the planner for a motion of the joints ``idx`` starting at their present
        reference: ``planning`` under a new motion id.  It starts when the plan arrives — or,
        with ``show``, waits ``planned`` (its figures in its record) for :meth:`start_planned`.
        With ``any_joints`` (a clip) the plan chooses its joints among ``idx`` and is blended in
        from wherever they are when it arrives; they are checked then."""
        s = self.state
        k = s.tick_count
        states = "" if any_joints else self.not_ok(idx)
        if states:
            return CommandOutcome(False, f"cannot move: {states}", k)
        if not any_joints and np.any(np.abs(s.ref_v[idx]) > 1e-9):
            return CommandOutcome(
                False, "cannot plan while these joints move: stop or wait for the motion", k
            )
        if self.planner is None:
            return CommandOutcome(False, "this daemon has no planner", k)
        if not any_joints:
            self.cancel_plans_on(idx, t, f"replaced by {label}")
        motion_id = self.events.new_motion_id()
        s.plans[motion_id] = PendingPlan(
            idx, s.ref[idx].copy(), label, origin, fact, t, show=show, any_joints=any_joints
        )
        self.events.event(
            t,
            "motion",
            {
                "id": motion_id,
                "motion": label,
                "status": "planning",
                "final": False,
                "origin": origin,
                **({} if any_joints else {"joints": [s.names[i] for i in idx]}),
            },
        )
        why = self.planner.dispatch(motion_id, job)
        if why:
            s.plans[motion_id].origin = "refused"  # its asker hears the refusal (no fact here)
            self.plan_failed(motion_id, why, t)
            return CommandOutcome(False, why, k, {"motion_id": motion_id, "motion": label})
        return CommandOutcome(True, "planning", k, {"motion_id": motion_id, "motion": label})

    def plan_failed(self, plan_id: int, why: str, t: float, status: str = "failed") -> None:
        """End the planned motion ``plan_id`` (``failed`` or ``cancelled``) with ``why``; the
        network hears ``failed`` for the plans it asked for."""
        s = self.state
        plan = s.plans.pop(plan_id, None)
        if plan is None:
            return
        self.events.event(
            t,
            "motion",
            {"id": plan_id, "motion": plan.label, "status": status, "final": True, "reason": why},
        )
        if plan.origin == "behaviour":
            s.esm_inputs.append(MotionFailed(plan.fact or plan.label, why))

    def planned(self, done: PlanDone, t: float) -> None:
        """A plan arrived: start it (or, shown first, keep it ``planned``) — or fail it when
        planning failed, its joints cannot move, or the rig moved away from its start.  A plan
        cancelled meanwhile is dropped."""
        s = self.state
        plan = s.plans.get(done.plan_id)
        if plan is None:
            return  # cancelled while it was planned (its record says so)
        if done.motion is None:
            self.plan_failed(done.plan_id, done.reason, t)
            return
        motion = done.motion
        if plan.any_joints:  # a clip: the joints it drives, from where they are now
            unknown = [n for n in motion.joint_names if n not in s.index]
            if unknown:
                self.plan_failed(done.plan_id, f"it drives unknown joints: {unknown}", t)
                return
            plan.idx = np.array([s.index[n] for n in motion.joint_names], dtype=np.intp)
        names = tuple(s.names[i] for i in plan.idx)
        if tuple(motion.joint_names) != names and set(motion.joint_names) <= set(names):
            # the planner moves fewer joints than it was given (a joint that cannot move the
            # frame): those it does not move hold; its own are checked and started
            plan.start = plan.start[[names.index(n) for n in motion.joint_names]]
            plan.idx = np.array([s.index[n] for n in motion.joint_names], dtype=np.intp)
            names = tuple(motion.joint_names)
        if tuple(motion.joint_names) != names:
            self.plan_failed(
                done.plan_id,
                f"the planner answered for {', '.join(motion.joint_names)}, not for "
                f"{', '.join(names)} (a motiond bug: please report it)",
                t,
            )
            return
        why = self._unstartable(plan, motion)
        if why:
            self.plan_failed(done.plan_id, why, t)
            return
        plan.figures = {"plan": dict(done.figures), "planning_s": round(done.seconds, 4)}
        if plan.show:
            plan.motion = motion
            plan.planned_at = t
            self.events.event(
                t,
                "motion",
                {
                    "id": done.plan_id,
                    "motion": plan.label,
                    "status": "planned",
                    "final": False,
                    "duration": finite_or_none(motion.duration),
                    **plan.figures,
                },
            )
            return
        self._start_plan(done.plan_id, plan, motion, t)

    def start_planned(self, plan_id: int, t: float) -> CommandOutcome:
        """Start the shown plan ``plan_id`` (``planned``), if it still can from here."""
        s = self.state
        k = s.tick_count
        plan = s.plans.get(plan_id)
        if plan is None or not plan.show:
            return CommandOutcome(
                False, f"no plan {plan_id} waits to start (GET /v1/motions/{plan_id} says why)", k
            )
        if plan.motion is None:
            return CommandOutcome(False, f"plan {plan_id} is still being planned; wait", k)
        why = self._unstartable(plan, plan.motion)
        if why:
            self.plan_failed(plan_id, why, t)
            return CommandOutcome(False, why, k)
        self._start_plan(plan_id, plan, plan.motion, t)
        return CommandOutcome(
            True,
            "moving",
            k,
            {"duration": plan.motion.duration, "motion_id": plan_id, "motion": plan.label},
        )

    def expire_plans(self, t: float) -> None:
        """Shown plans nobody started within :data:`PLAN_SHOWN_FOR` expire."""
        s = self.state
        old = [p for p, plan in s.plans.items() if t - plan.planned_at > PLAN_SHOWN_FOR]
        for plan_id in old:  # NaN (not planned yet) never compares greater
            self.plan_failed(plan_id, f"not started within {PLAN_SHOWN_FOR:g} s", t, "cancelled")

    def _unstartable(self, plan: PendingPlan, motion: Motion) -> str:
        """Why ``plan`` cannot start from the present reference ("" when it can)."""
        s = self.state
        states = self.not_ok(plan.idx)
        if states:
            return f"cannot move: {states}"
        if plan.any_joints:
            return ""  # blended in from the present reference, as a clip is
        if np.any(np.abs(s.ref_v[plan.idx]) > 1e-9):
            return "its joints are moving: it was planned from rest; ask again"
        q0 = motion.sample(0.0)[0]
        moved = np.abs(s.ref[plan.idx] - q0)
        worst = int(np.argmax(moved))
        if moved[worst] > PLAN_START_TOLERANCE:
            name = s.names[plan.idx[worst]]
            return (
                f"the rig moved while it was planned ({name} by {moved[worst]:.3g}, "
                f"more than {PLAN_START_TOLERANCE:g}); ask again"
            )
        return ""

    def _start_plan(self, plan_id: int, plan: PendingPlan, motion: Motion, t: float) -> None:
        s = self.state
        del s.plans[plan_id]
        blended = BlendIn(motion, s.ref[plan.idx], s.ref_v[plan.idx], limits=s.motion_limits)
        self.start(blended, plan.idx, t, plan.label, plan.origin, plan_id, plan.fact, plan.figures)

    def cancel_plans(self, t: float, why: str, label: str | None = None) -> None:
        """Cancel the plans being computed (those named ``label``, or all)."""
        s = self.state
        for plan_id in [p for p, plan in s.plans.items() if label is None or plan.label == label]:
            self.plan_failed(plan_id, why, t, status="cancelled")

    def cancel_plans_on(self, idx: npt.NDArray[np.intp], t: float, why: str) -> None:
        """Cancel the plans being computed for any of the joints ``idx`` (a clip's, whose joints
        are not known yet, only when ``idx`` is every joint: a stop)."""
        s = self.state
        every = idx.size >= len(s.names)
        for plan_id in [
            p
            for p, plan in s.plans.items()
            if (every or not plan.any_joints) and np.intersect1d(plan.idx, idx).size
        ]:
            self.plan_failed(plan_id, why, t, status="cancelled")
