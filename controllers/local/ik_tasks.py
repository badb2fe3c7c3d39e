"""IK requests and results: tasks on named frames, solver options, the result value, and the
thesis' residual (4.7).  The solver is :func:`motiond.controllers.local.ik.solve_ik`."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.checks import (
    InputError,
    require_finite,
    require_finite_scalar,
    require_rotation,
)
from motiond.controllers.local.frames import Array

__all__ = ["FrameTask", "IKOptions", "IKResult", "IKStatus", "thesis_residual"]


@dataclass(frozen=True, init=False, eq=False)
class FrameTask:
    """Bring a named frame to a target pose, position or orientation.

    Raises :class:`~motiond.controllers.local.checks.InputError` (a ``ValueError``) naming the
    task and argument: a target with NaN/inf (``NonFiniteInput``), one whose rotation is not a
    rotation within 1e-6 when the orientation counts (``NotARotation``: scaled, sheared,
    reflected), a shape other than 4×4 (a point: 3, a rotation: 3×3).

    Attributes:
        frame: the frame's name.
        target: world ← frame target (4×4); for position-only tasks only its translation
            counts, for orientation-only only its rotation.
        position_weight: weight of the position error [1/m] (0: orientation only).
        orientation_weight: weight of the orientation error [1/rad] (0: position only).
    """

    frame: str
    target: Array
    position_weight: float
    orientation_weight: float

    def __init__(
        self,
        frame: str,
        target: ArrayLike,
        position_weight: float = 1.0,
        orientation_weight: float = 1.0,
    ) -> None:
        what = f"IK task {frame!r} target"
        T = np.asarray(target, dtype=np.float64)
        if T.shape != (4, 4):
            raise InputError(what, f"must be a 4×4 transform (got shape {T.shape})")
        require_finite(what, T)
        require_finite_scalar(f"IK task {frame!r} position_weight", position_weight)
        require_finite_scalar(f"IK task {frame!r} orientation_weight", orientation_weight)
        if orientation_weight > 0:  # position-only tasks ignore the rotation
            require_rotation(f"{what} rotation", T[:3, :3])
        if T[3].tolist() != [0.0, 0.0, 0.0, 1.0]:
            raise InputError(what, f"last row must be [0, 0, 0, 1] (got {T[3].tolist()})")
        if (
            position_weight < 0
            or orientation_weight < 0
            or (position_weight == 0 and orientation_weight == 0)
        ):
            raise ValueError(f"IK task {frame!r}: weights must be ≥ 0 and not both 0")
        object.__setattr__(self, "frame", frame)
        object.__setattr__(self, "target", T)
        object.__setattr__(self, "position_weight", float(position_weight))
        object.__setattr__(self, "orientation_weight", float(orientation_weight))

    @classmethod
    def pose(cls, frame: str, target: ArrayLike, orientation_weight: float = 1.0) -> FrameTask:
        """Full pose; ``orientation_weight`` [1/rad] trades rotation against position [1/m]."""
        return cls(frame, target, 1.0, orientation_weight)

    @classmethod
    def position(cls, frame: str, point: ArrayLike) -> FrameTask:
        """The frame's origin at ``point`` [m], any orientation."""
        P = require_finite(f"IK task {frame!r} point", point)
        if P.shape != (3,):
            raise InputError(f"IK task {frame!r} point", f"must be 3 values [m] (got {P.shape})")
        T = np.eye(4)
        T[:3, 3] = P
        return cls(frame, T, 1.0, 0.0)

    @classmethod
    def orientation(cls, frame: str, rotation: ArrayLike) -> FrameTask:
        """The frame's orientation ``rotation`` (world ← frame), any position."""
        T = np.eye(4)
        T[:3, :3] = require_rotation(f"IK task {frame!r} rotation", rotation)
        return cls(frame, T, 0.0, 1.0)


class IKStatus(str, Enum):
    """Why the solver stopped."""

    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    STALLED = "stalled"


@dataclass(frozen=True)
class IKOptions:
    """Solver settings.

    Attributes:
        method: ``"lm"`` (damped least squares) or ``"newton"`` (the thesis' method).
        max_iterations: per attempt.
        position_tolerance: success when every task's position error ≤ this [m].
        orientation_tolerance: … and every orientation error ≤ this [rad].
        damping: initial LM damping μ (relative to the weighted error scale).
        max_step: largest joint change per iteration [rad or m] (steps are scaled down).
        restarts: random restarts allowed after the first attempt fails.
        seed: seed of the restarts' random configurations.
        respect_limits: clamp q into the joint limits (and require it for success).
        locked: joints held at their ``q0`` value (e.g. Luxo's virtual base translations on
            the real lamp, which no servo can move).
        iteration_budget: stop restarting once this many iterations were spent in total
            (None: only ``restarts`` bounds the work) — a per-tick budget for the daemon.
    """

    method: str = "lm"
    max_iterations: int = 60
    position_tolerance: float = 1e-5
    orientation_tolerance: float = 1e-4
    damping: float = 1e-4
    max_step: float = 0.5
    restarts: int = 0
    seed: int = 0
    respect_limits: bool = True
    locked: tuple[str, ...] = ()
    iteration_budget: int | None = None

    def __post_init__(self) -> None:
        if self.method not in ("lm", "newton"):
            raise ValueError(f"IK method must be 'lm' or 'newton' (got {self.method!r})")
        if self.max_iterations < 1 or self.restarts < 0:
            raise ValueError("max_iterations must be ≥ 1 and restarts ≥ 0")
        if self.iteration_budget is not None and self.iteration_budget < 1:
            raise ValueError(f"iteration_budget must be ≥ 1 (got {self.iteration_budget})")


@dataclass(frozen=True, eq=False)
class IKResult:
    """The outcome of an IK solve (returned, never raised).

    Attributes:
        q: the best configuration found (within limits when they are respected).
        success: every task within tolerance and q within limits.
        status: why it stopped.
        iterations: total iterations over all attempts.
        attempts: 1 + restarts used.
        position_error: the largest task position error [m].
        orientation_error: the largest task orientation error [rad].
    """

    q: Array
    success: bool
    status: IKStatus
    iterations: int
    attempts: int
    position_error: float
    orientation_error: float


def thesis_residual(current: ArrayLike, target: ArrayLike) -> Array:
    """The residual (4.7) between the current tip pose (n,o,a,p)ᵏ and the target (n,o,a,p)ᶠ.

    ``r1..3 = (n, o, a)ᵏ · (pᶠ − pᵏ)``, ``r4 = (aᵏ·oᶠ − aᶠ·oᵏ)/2``, ``r5 = (nᵏ·aᶠ − nᶠ·aᵏ)/2``,
    ``r6 = (oᵏ·nᶠ − oᶠ·nᵏ)/2`` — the position error and (for small errors) the rotation
    vector from current to target, both in the current tip frame's axes.
    """
    Tk = np.asarray(current, dtype=np.float64)
    Tf = np.asarray(target, dtype=np.float64)
    n, o, a, p = Tk[:3, 0], Tk[:3, 1], Tk[:3, 2], Tk[:3, 3]
    nf, of, af, pf = Tf[:3, 0], Tf[:3, 1], Tf[:3, 2], Tf[:3, 3]
    d = pf - p
    return np.array(
        [
            n @ d,
            o @ d,
            a @ d,
            0.5 * (a @ of - af @ o),
            0.5 * (n @ af - nf @ a),
            0.5 * (o @ nf - of @ n),
        ]
    )
