"""Clips with minimum-effort in-betweens (``effort: min``): the keys kept, the motion between
them planned on the rig's dynamics (thesis ch. 7; §10.6's "dynamically consistent").

The clip format (``controllers/motion``) cannot plan them — the planner builds on the motion
layer — so it marks such a clip (:attr:`KeyframeClip.effort`) and the daemon, which holds the
rig's model, replaces it here: at load for the config's clips, in the planner's worker for a
clip sent through the API.  The result is a dense joint trajectory clip (10 ms samples through
the plan, a C² spline) that passes every key, checked against the joints' limits like any clip.
"""

from __future__ import annotations

import numpy as np

from motiond.controllers.local import KinematicModel
from motiond.controllers.motion.base import JointLimits, MotionError
from motiond.controllers.motion.clip import KeyframeClip
from motiond.controllers.motion.trajectory_io import JointTrajectory, trajectory_clip

__all__ = ["EFFORT_STEP", "with_min_effort"]

EFFORT_STEP = 0.01
"""The sampling of a minimum-effort clip's plan [s]."""


def with_min_effort(
    clip: KeyframeClip,
    model: KinematicModel,
    limits: JointLimits,
    base: np.ndarray,
    torque_limits: np.ndarray | None = None,
) -> KeyframeClip:
    """``clip`` with minimum-effort in-betweens if it asks for them (``effort: min``), else
    ``clip`` itself.

    Args:
        clip: a parsed clip.
        model: the rig's model (its inverse dynamics give the effort).
        limits: the joints' soft limits and rates (a superset of the clip's joints).
        base: every DOF of ``model`` the clip does not move [rad | m].
        torque_limits: per joint of the clip [N·m | N]; None: the model's.

    Raises:
        MotionError: no minimum-effort motion through the keys within the limits (why, which
            joint, the figures).
    """
    if clip.effort != "min":
        return clip
    from motiond.controllers.planning.effort import min_effort_through_keys

    names = clip.joint_names
    plan = min_effort_through_keys(
        model, names, clip.times, clip.positions, limits, torque_limits, base=base
    )
    n = max(2, int(np.ceil(plan.duration / EFFORT_STEP - 1e-9)) + 1)
    t = np.linspace(0.0, plan.duration, n)
    t = np.union1d(t, clip.times)  # every key is a sample: the spline passes it exactly
    q = plan.sample_grid(t)[0]
    try:
        return trajectory_clip(
            JointTrajectory(names, t, q), file=f"<{clip.name}>", name=clip.name,
            limits=limits, loop=clip.loop,
        )  # fmt: skip
    except ValueError as exc:  # a limit the plan's samples exceed (a ConfigError of the CSV)
        raise MotionError(f"clip {clip.name}: minimum-effort in-betweens: {exc}") from None
