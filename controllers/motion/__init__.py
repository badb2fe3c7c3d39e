"""Motions for the local controllers: pure computation, SI units, time as an argument.

* :mod:`.base` — the :class:`Motion` protocol, :class:`JointLimits`, :class:`MotionError`.
* :mod:`.goto` — synchronised minimum-jerk / quintic point-to-point moves under limits.
* :mod:`.clip`, :mod:`.clip_format` — keyframe clips and their YAML format; shipped clips
  in ``clips/`` (Luxo's ``hop``, ``nod``, ``stretch``).
* :mod:`.cartesian`, :mod:`.cartesian_path`, :mod:`.cartesian_format` — Cartesian keyframe
  clips (AUTO_GEN): frame paths planned by IK into dense joint trajectories.
* :mod:`.trajectory_io` — joint trajectory CSV (JOINT.OUT) and link poses (MOTION.OUT).
* :mod:`.compose` — blending in from the present pose, looping.
* :mod:`.hold` — stopping from the present velocity within the acceleration limit.
* :mod:`.target_smoothing` — Cartesian point/pose targets under speed/acceleration bounds.
* Safety shaping: :mod:`.soft_limits`, :mod:`.rate_limit`, :mod:`.derating`.

See ``docs/motion.md``.
"""

from .base import JointLimits, Motion, MotionError, Vector
from .cartesian import CartesianError, PlannedClip, plan_cartesian
from .clip import Interpolation, KeyframeClip
from .clip_format import (
    builtin_clip_names,
    builtin_clip_text,
    load_clip_text,
    parse_clip,
    plan_clip_text,
)
from .compose import BlendIn, Looped, blend_time_for
from .derating import Derating, TorqueLimiter
from .goto import JointGoto, minimum_jerk_goto, quintic_goto
from .hold import HoldMotion
from .rate_limit import ReferenceRateLimiter, fhan
from .soft_limits import SoftJointLimits
from .target_smoothing import PointSmoother, PoseSmoother
from .trajectory_io import JointTrajectory, TrajectoryClip

__all__ = [
    "BlendIn",
    "CartesianError",
    "Derating",
    "HoldMotion",
    "Interpolation",
    "JointGoto",
    "JointLimits",
    "JointTrajectory",
    "KeyframeClip",
    "Looped",
    "Motion",
    "MotionError",
    "PlannedClip",
    "PointSmoother",
    "PoseSmoother",
    "ReferenceRateLimiter",
    "SoftJointLimits",
    "TorqueLimiter",
    "TrajectoryClip",
    "Vector",
    "blend_time_for",
    "builtin_clip_names",
    "builtin_clip_text",
    "fhan",
    "load_clip_text",
    "minimum_jerk_goto",
    "parse_clip",
    "plan_cartesian",
    "plan_clip_text",
    "quintic_goto",
]
