"""The planner's jobs: what the loop asks of :mod:`motiond.controllers.planning`, as data.

A job is a module-level function of this module and its arguments: everything it needs (the
rig's kinematic model with its payloads, the limits, the start captured in the tick) travels
with it to the planner's worker process by pickle, so a plan never reads the loop's state
while the loop runs.  :class:`PlanJobs` builds them from the rig.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from motiond.controllers.local import KinematicModel
from motiond.controllers.motion.base import JointLimits, MotionError
from motiond.daemon.kinds import GotoProfile
from motiond.daemon.loop_model import RigModel
from motiond.daemon.loop_state import FloatArray, LoopState
from motiond.daemon.planner import PlanJob, Planned

__all__ = ["PlanJobs", "min_effort_goto"]


def min_effort_goto(
    model: KinematicModel,
    names: tuple[str, ...],
    start: FloatArray,
    goal: FloatArray,
    limits: JointLimits,
    torque: FloatArray,
    duration: float | None,
    base: FloatArray,
) -> Planned:
    """The minimum-effort goto of ``names`` from ``start`` to ``goal`` [rad or m] (thesis
    ch. 7), the other DOFs of ``model`` held at ``base``; runs in the planner's worker.  Its
    figures: the method, its iterations, whether it converged, the effort and RMS / peak
    torques, the same for the min-jerk goto of the same duration, and the saving."""
    from motiond.controllers.planning.effort import plan_min_effort

    plan = plan_min_effort(model, names, start, goal, limits, torque, duration=duration, base=base)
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


class PlanJobs:
    """Builds the planner's jobs for one rig.

    Args:
        state: the loop's state (joint names, limits, the rig's configured torques).
        model: the rig's model as the loop maps it (virtual DOFs at home).
    """

    def __init__(self, state: LoopState, model: RigModel) -> None:
        self.state = state
        self.model = model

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
                s.motion_limits.subset(names),
                self._torque(names),
                duration,
                base,
            ),
            what=f"min-effort goto of {', '.join(names)}",
        )

    def path(
        self,
        frame: str,
        names: tuple[str, ...],
        position: tuple[float, float, float],
        duration: float | None,
    ) -> PlanJob:
        """A path of ``frame`` to ``position`` [m] around the rig's obstacles, moving the
        joints ``names``, in ``duration`` [s] (None: as fast as the limits allow)."""
        raise MotionError("path planning is not available in this build")
