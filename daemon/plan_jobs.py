"""The planner's jobs: what the loop asks of :mod:`motiond.controllers.planning`, as data.

A job is a module-level function of this module and its arguments: everything it needs (the
rig's kinematic model with its payloads, the limits, the start captured in the tick) travels
with it to the planner's worker process by pickle, so a plan never reads the loop's state
while the loop runs.  :class:`PlanJobs` builds them from the rig.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from motiond.controllers.local import KinematicModel
from motiond.controllers.motion.base import JointLimits, Motion, MotionError
from motiond.daemon.kinds import GotoProfile
from motiond.daemon.loop_model import RigModel
from motiond.daemon.loop_state import FloatArray, LoopState
from motiond.daemon.planner import PlanJob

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
) -> Motion:
    """The minimum-effort goto of ``names`` from ``start`` to ``goal`` [rad or m] (thesis
    ch. 7), the other DOFs of ``model`` held at ``base``; runs in the planner's worker."""
    from motiond.controllers.planning.effort import plan_min_effort

    plan = plan_min_effort(model, names, start, goal, limits, torque, duration=duration, base=base)
    return plan.motion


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
