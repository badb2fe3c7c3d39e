"""What every motion is: the :class:`Motion` protocol, joint limits, and the layer's error.

A motion is a reference trajectory for a set of named joints, sampled by the control tick.
Time is always an argument: ``t`` [s] is the time since the motion started (the daemon
subtracts the start stamp of its monotonic clock); no motion has a clock of its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

__all__ = ["JointLimits", "Motion", "MotionError", "Vector", "as_vector"]

Vector = npt.NDArray[np.float64]
"""A float64 array: one value per joint, or a (samples, joints) grid."""


class MotionError(ValueError):
    """A motion cannot be built as asked: says what, which joint / keyframe, and what to do.

    Attributes:
        problem: the message.
        joint: the joint concerned, when one is.
        key: the index of the keyframe concerned, when one is.
    """

    def __init__(self, problem: str, *, joint: str | None = None, key: int | None = None) -> None:
        self.problem = problem
        self.joint = joint
        self.key = key
        super().__init__(problem)


def as_vector(values: npt.ArrayLike, n: int, what: str) -> Vector:
    """``values`` as a finite float64 vector of length ``n`` (a scalar is broadcast).

    Raises:
        MotionError: on a wrong length or a NaN/infinite entry, naming ``what``.
    """
    arr: Vector = np.array(values, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise MotionError(f"{what} must have {n} values (one per joint); got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MotionError(f"{what} must be finite; got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, in the order of ``names``.

    Attributes:
        names: joint names.
        lower: lowest position [rad] (or [m] for a prismatic joint).
        upper: highest position [rad].
        velocity: largest speed [rad/s] (> 0).
        acceleration: largest acceleration magnitude [rad/s²] (> 0).
    """

    names: tuple[str, ...]
    lower: Vector
    upper: Vector
    velocity: Vector
    acceleration: Vector

    @classmethod
    def build(
        cls,
        names: Sequence[str],
        lower: npt.ArrayLike,
        upper: npt.ArrayLike,
        velocity: npt.ArrayLike,
        acceleration: npt.ArrayLike,
    ) -> JointLimits:
        """Checked constructor (scalars broadcast to every joint).

        Raises:
            MotionError: on duplicate names, lower ≥ upper, or a non-positive rate limit.
        """
        names = tuple(names)
        n = len(names)
        if len(set(names)) != n:
            dup = sorted({x for x in names if names.count(x) > 1})
            raise MotionError(f"joint names must be unique; repeated: {', '.join(dup)}")
        lo = as_vector(lower, n, "lower limits")
        hi = as_vector(upper, n, "upper limits")
        vel = as_vector(velocity, n, "velocity limits")
        acc = as_vector(acceleration, n, "acceleration limits")
        for i, name in enumerate(names):
            if not lo[i] < hi[i]:
                raise MotionError(
                    f"joint {name}: lower limit {lo[i]:.6g} must be below upper {hi[i]:.6g}",
                    joint=name,
                )
            if not (vel[i] > 0 and acc[i] > 0):
                raise MotionError(
                    f"joint {name}: velocity and acceleration limits must be > 0 "
                    f"(got {vel[i]:.6g} rad/s, {acc[i]:.6g} rad/s²)",
                    joint=name,
                )
        for arr in (lo, hi, vel, acc):
            arr.flags.writeable = False
        return cls(names, lo, hi, vel, acc)

    def index(self, name: str) -> int:
        """The position of joint ``name``.

        Raises:
            MotionError: naming the unknown joint and listing the known ones.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise MotionError(
                f"unknown joint {name!r}; known joints: {', '.join(self.names)}", joint=name
            ) from None

    def subset(self, names: Sequence[str]) -> JointLimits:
        """The limits of ``names``, in that order (raises :class:`MotionError` on unknown)."""
        idx = [self.index(n) for n in names]
        return JointLimits.build(
            tuple(names),
            self.lower[idx],
            self.upper[idx],
            self.velocity[idx],
            self.acceleration[idx],
        )


@runtime_checkable
class Motion(Protocol):
    """A reference trajectory the control tick samples.

    ``t`` [s] is local time since the motion started.  Before 0 a motion gives its start
    state, after ``duration`` its end state.  A motion with no end has ``duration = inf``.
    """

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints this motion drives, in the order of the sampled vectors."""
        ...

    @property
    def duration(self) -> float:
        """Length [s] (``math.inf`` for an endless motion)."""
        ...

    def sample(self, t: float) -> tuple[Vector, Vector, Vector]:
        """Reference position [rad], velocity [rad/s] and acceleration [rad/s²] at ``t`` [s]."""
        ...

    def done(self, t: float) -> bool:
        """Whether the motion has finished at ``t`` [s] (raise motion-finished then)."""
        ...
