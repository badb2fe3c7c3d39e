"""The planner's jobs: what the loop asks of :mod:`motiond.controllers.planning`, as data.

A job is a module-level function of this module and its arguments: everything it needs (the
rig's kinematic model with its payloads, the limits, the start captured in the tick) travels
with it to the planner's worker process by pickle, so a plan never reads the loop's state
while the loop runs.  :class:`PlanJobs` builds them from the rig.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from motiond.controllers.local import KinematicModel
from motiond.controllers.motion.base import JointLimits, MotionError
from motiond.controllers.motion.clip import KeyframeClip
from motiond.controllers.motion.feasibility import JointDrive, SampledClip, check_clip
from motiond.controllers.planning.obstacles import Obstacle
from motiond.daemon.effort_clips import with_min_effort
from motiond.daemon.feasibility import joint_drives
from motiond.daemon.kinds import GotoProfile
from motiond.daemon.loop_model import RigModel
from motiond.daemon.loop_state import FloatArray, LoopState
from motiond.daemon.planner import PlanJob, Planned

__all__ = ["PlanJobs", "clip_text", "min_effort_goto", "potential_path"]


def _servo_check(
    model: KinematicModel,
    drives: tuple[JointDrive, ...],
    motion: SampledClip,
    base: FloatArray,
    derate_temperature: float,
    what: str,
) -> None:
    """The check every clip of the config passes — the joints' rates, then the servos' speed,
    torque and temperature along it and holding its end — applied to a plan before any servo
    moves; the first finding as a :class:`MotionError` (the others counted)."""
    found = check_clip(model, list(drives), motion, base, (what,), derate_temperature, name=what)
    if found:
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        raise MotionError(f"{found[0].joint}: {found[0].problem}{more}", joint=found[0].joint)


def min_effort_goto(
    model: KinematicModel,
    names: tuple[str, ...],
    start: FloatArray,
    goal: FloatArray,
    limits: JointLimits,
    torque: FloatArray,
    duration: float | None,
    base: FloatArray,
    drives: tuple[JointDrive, ...] = (),
    derate_temperature: float = math.inf,
) -> Planned:
    """The minimum-effort goto of ``names`` from ``start`` to ``goal`` [rad or m] (thesis
    ch. 7), the other DOFs of ``model`` held at ``base``, checked against the servos
    (``drives``) like a clip; runs in the planner's worker.  Its figures: the method, its
    iterations, whether it converged, the effort and RMS / peak torques, the same for the
    min-jerk goto of the same duration, and the saving."""
    from motiond.controllers.planning.effort import plan_min_effort

    plan = plan_min_effort(model, names, start, goal, limits, torque, duration=duration, base=base)
    if drives:
        _servo_check(model, drives, plan, base, derate_temperature, "min_effort goto")
    figures: dict[str, Any] = {
        "planner": "min_effort",
        "method": plan.method,
        "iterations": plan.iterations,
        "converged": plan.converged,
        "duration": plan.duration,
        **plan.figures.as_dict(names),
        "min_jerk": plan.min_jerk.as_dict(names),
        "saving": plan.saving,
    }
    return Planned(plan, figures)


def potential_path(
    model: KinematicModel,
    frame: str,
    start: FloatArray,
    goal: FloatArray,
    obstacles: tuple[Obstacle, ...],
    limits: JointLimits,
    locked: tuple[str, ...],
    duration: float | None,
    drives: tuple[JointDrive, ...] = (),
    derate_temperature: float = math.inf,
    extra: tuple[Mapping[str, Any], ...] = (),
) -> Planned:
    """A path of ``frame`` from the configuration ``start`` (every DOF [rad or m]) to ``goal``
    [m] around ``obstacles`` (thesis ch. 8), moving the joints of ``limits``; runs in the
    planner's worker.  Its figures: the path (corners, length), the body's worst clearance,
    the potential's solve, the IK's work and the largest path error."""
    from motiond.controllers.planning.obstacles import obstacles_from_data
    from motiond.controllers.planning.path_plan import PathOptions, plan_path

    if extra:  # the request's (checked when it was accepted): parsed here, off the tick
        obstacles = (*obstacles, *obstacles_from_data(list(extra), where="POST /v1/plan"))
    options = PathOptions(duration=duration) if duration is not None else None
    plan = plan_path(
        model, frame, start, goal, obstacles, limits=limits, locked=locked, options=options
    )
    if drives:
        _servo_check(model, drives, plan, start, derate_temperature, f"path of {frame}")
    r = plan.report
    figures: dict[str, Any] = {
        "planner": "potential_field",
        "frame": frame,
        "goal": [float(x) for x in goal],
        "duration": plan.duration,
        "length": r.length,
        "corners": np.round(r.corners, 4).tolist(),
        "path_error": r.path_error,
        "grid_cells": r.free_cells,
        "potential": {
            "method": r.potential.method,
            "iterations": r.potential.iterations,
            "residual": r.potential.residual,
        },
        "ik_samples": r.ik_samples,
        "obstacles": len(obstacles),
    }
    if r.body is not None:
        figures["clearance"] = {
            "margin": r.body.margin,
            "capsule": r.body.capsule,
            "obstacle": r.body.obstacle,
            "distance": r.body.distance,
        }
    return Planned(plan, figures)


def clip_text(
    text: str,
    name: str,
    model: KinematicModel,
    limits: JointLimits,
    base: FloatArray,
    drives: tuple[JointDrive, ...],
    derate_temperature: float,
    speed: float,
) -> Planned:
    """A clip sent as text, planned (Cartesian keys: IK at every sample) and checked like the
    config's clips — positions, speeds, accelerations, then the servos' speed, torque and
    temperature — with the DOFs it does not move at ``base``; runs in the planner's worker."""
    from motiond.controllers.motion.clip_format import plan_clip_text

    clip = plan_clip_text(text, f"<api>/{name}", model, limits, base)
    if clip.effort == "min":
        by_joint = {d.joint: d.torque_limit for d in drives}
        torque = np.array([by_joint.get(n, np.inf) for n in clip.joint_names])
        clip = with_min_effort(clip, model, limits, base, torque)
    _servo_check(model, drives, clip, base, derate_temperature, name)
    motion: KeyframeClip = clip.time_scaled(1.0 / speed) if speed != 1.0 else clip
    figures: dict[str, Any] = {
        "planner": "clip",
        "clip": clip.name,
        "duration": motion.duration,
        "joints": list(motion.joint_names),
        "speed": speed,
    }
    return Planned(motion, figures)


PLAN_RATE_MARGIN = 0.99
"""Plans are asked to keep within this fraction of the joints' velocity and acceleration limits:
a planner meets its limits at its own collocation points, and the servo check samples densely
in between (a spline may overshoot a limit it touches by a fraction of a percent)."""


def _inside(limits: JointLimits) -> JointLimits:
    """``limits`` with the velocity and acceleration limits times :data:`PLAN_RATE_MARGIN`."""
    return dataclasses.replace(
        limits,
        velocity=limits.velocity * PLAN_RATE_MARGIN,
        acceleration=limits.acceleration * PLAN_RATE_MARGIN,
    )


class PlanJobs:
    """Builds the planner's jobs for one rig.

    Args:
        state: the loop's state (joint names, limits, the rig's configured torques).
        model: the rig's model as the loop maps it (virtual DOFs at home).
    """

    def __init__(
        self, state: LoopState, model: RigModel, obstacles: tuple[Obstacle, ...] = ()
    ) -> None:
        self.state = state
        self.model = model
        self.obstacles = obstacles
        self.drives = tuple(joint_drives(state.rig))

    def _torque(self, names: Sequence[str]) -> FloatArray:
        joints = self.state.rig.joints
        return np.array([joints[n].limits.torque for n in names])

    def goto(
        self,
        profile: GotoProfile,
        names: tuple[str, ...],
        start: FloatArray,
        goal: FloatArray,
        duration: float | None,
    ) -> PlanJob:
        """A planned goto of ``names`` from ``start`` to ``goal`` [rad or m] in ``duration``
        [s] (None: the planner chooses)."""
        if profile != "min_effort":
            raise MotionError(f"no planner for the goto profile {profile!r}")
        s = self.state
        base = self.model.at(s.ref).copy()
        return PlanJob(
            min_effort_goto,
            (
                self.model.model,
                names,
                np.array(start, dtype=np.float64),
                np.array(goal, dtype=np.float64),
                _inside(s.motion_limits.subset(names)),
                self._torque(names),
                duration,
                base,
                self.drives,
                s.rig.safety.temperature_derate,
            ),
            what=f"min-effort goto of {', '.join(names)}",
        )

    def path(
        self,
        frame: str,
        names: tuple[str, ...],
        position: tuple[float, float, float],
        duration: float | None,
        extra: tuple[Mapping[str, Any], ...] = (),
    ) -> PlanJob:
        """A path of ``frame`` to ``position`` [m] around the rig's obstacles (and ``extra``
        ones, as plain data), moving the joints ``names``, in ``duration`` [s] (None: as fast
        as the limits allow)."""
        s = self.state
        full = self.model.at(s.ref).copy()
        return PlanJob(
            potential_path,
            (
                self.model.model,
                frame,
                full,
                np.array(position, dtype=np.float64),
                self.obstacles,
                _inside(s.motion_limits.subset(names)),
                self.model.virtual,
                duration,
                self.drives,
                s.rig.safety.temperature_derate,
                tuple(dict(o) for o in extra),
            ),
            what=f"path of {frame} to [{', '.join(f'{x:.3f}' for x in position)}] m",
        )

    def clip(self, text: str, name: str, speed: float) -> PlanJob:
        """A clip sent as text (``name``: its file name, ``.yaml`` or ``.csv``), planned with
        the joints it does not move where they are now, played at ``speed``."""
        s = self.state
        return PlanJob(
            clip_text,
            (
                text,
                name,
                self.model.model,
                s.motion_limits,
                self.model.at(s.ref).copy(),
                self.drives,
                s.rig.safety.temperature_derate,
                speed,
            ),
            what=f"clip {name}",
        )
