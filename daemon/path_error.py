"""How far a Cartesian clip's frames are from their planned paths while it plays.

A Cartesian clip (:class:`~motiond.controllers.motion.cartesian.PlannedClip`) keys the paths of
named frames — the arm's tool, the lamp's head.  While it plays, :class:`PathMonitor` measures
each keyed frame's position by forward kinematics of the **measured** joint positions (the
DOFs the servos do not drive — a virtual base — at their planned values, so the error is the
servos' part) against the frame's planned path at the same clip time, at a fraction of the
loop rate (:data:`PATH_CHECK_RATE`), from the end of the clip's blend-in on (before it, the
joints go from where they were to the clip); the published motion shows the latest error, and
the motion's ``finished`` event the RMS and the largest over the clip.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import KinematicModel, forward_kinematics, frame_pose
from motiond.controllers.motion.base import Motion
from motiond.controllers.motion.cartesian import PlannedClip
from motiond.controllers.motion.compose import BlendIn

__all__ = ["PATH_CHECK_RATE", "PathMonitor", "blend_time_of", "planned_clip_of"]

PATH_CHECK_RATE = 50.0
"""How often a playing Cartesian clip's frames are measured [Hz] (each is one FK)."""

FloatArray = npt.NDArray[np.float64]


def planned_clip_of(motion: Motion) -> PlannedClip | None:
    """The Cartesian clip ``motion`` plays (blended in or not), or None."""
    inner = motion.motion if isinstance(motion, BlendIn) else motion
    return inner if isinstance(inner, PlannedClip) else None


def blend_time_of(motion: Motion) -> float:
    """How long ``motion`` blends in from where the joints were [s] (0: not blended)."""
    return motion.blend_time if isinstance(motion, BlendIn) else 0.0


class PathMonitor:
    """The path error of one playing Cartesian clip.

    Args:
        clip: the clip (its keyed frames with positions are measured).
        model: the rig's kinematic model (the clip was planned on it).
        dof: per joint of the clip (``clip.joint_names``), its DOF index in ``model``.
        every: measure every ``every``-th call of :meth:`measure` (the loop calls it every
            tick).
        after: measure from this clip time on [s]: the end of the blend-in (before it the
            joints go from where they were to the clip, not along its path).

    Attributes:
        latest: per frame, the last measured error [m].
        samples: how many times the frames were measured.
    """

    def __init__(
        self,
        clip: PlannedClip,
        model: KinematicModel,
        dof: npt.NDArray[np.intp],
        every: int,
        after: float = 0.0,
    ) -> None:
        self.clip = clip
        self.after = after
        self.model = model
        self.dof = dof
        self.every = max(1, every)
        self.paths = [p for p in clip.paths if p.positions is not None]
        self.frames = tuple(p.frame for p in self.paths)
        self._spline = clip.full  # every DOF of the plan, virtual ones too (built with it)
        self._full = clip.base.copy()
        self._full_dof = np.array(
            [model.dof_index(n) for n in clip.full.joint_names], dtype=np.intp
        )
        self._count = 0
        self.samples = 0
        self._sum_sq = np.zeros(len(self.paths))
        self._max = np.zeros(len(self.paths))
        self.latest: dict[str, float] = {}

    def measure(self, q: FloatArray, idx: npt.NDArray[np.intp], t: float) -> None:
        """Every ``every``-th call: the frames' errors at clip time ``t`` [s] with the clip's
        joints measured at ``q[idx]`` [rad | m] (``q``: the loop's joints; ``idx``: the clip's,
        in ``clip.joint_names`` order).  The other calls only count (no work, no allocation)."""
        self._count += 1
        if (self._count - 1) % self.every or not self.paths or t < self.after:
            return
        q_measured = q[idx]
        if not np.all(np.isfinite(q_measured)):
            return  # a joint without a measurement: nothing to say this time
        tc = min(max(t, 0.0), self.clip.duration)
        full = self._full
        full[self._full_dof] = self._spline.sample(tc)[0]  # the plan, virtual DOFs too
        full[self.dof] = q_measured  # the servos' joints as measured
        q = full
        poses = forward_kinematics(self.model, q)
        for k, path in enumerate(self.paths):
            want = path.position_at(tc)
            got = frame_pose(self.model, poses, path.frame)[:3, 3]
            err = float(np.linalg.norm(got - want))
            self._sum_sq[k] += err * err
            self._max[k] = max(self._max[k], err)
            self.latest[path.frame] = err
        self.samples += 1

    def report(self) -> dict[str, Any]:
        """Per frame: RMS and largest error [mm] over the samples, and their count."""
        if not self.samples:
            return {}
        return {
            f: {
                "rms_mm": round(1000.0 * math.sqrt(self._sum_sq[k] / self.samples), 3),
                "max_mm": round(1000.0 * float(self._max[k]), 3),
                "samples": self.samples,
            }
            for k, f in enumerate(self.frames)
        }
