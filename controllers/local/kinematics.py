"""Forward kinematics and geometric Jacobians of every frame of a tree (4.3).

All functions broadcast over leading batch dimensions: ``q`` of shape ``(..., n)`` gives poses
``(..., m, 4, 4)`` — one call evaluates a whole sampled trajectory.

Jacobian layout: ``J`` is ``(6, n)`` (batched ``(..., 6, n)``), rows ``[linear; angular]``:
``[v; ω] = J · q̇`` with v the velocity of the frame's *origin* and both in *world* axes
(:func:`frame_jacobian`), or both in the frame's own axes (``local=True``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.frames import Array
from motiond.controllers.local.kinematics_scalar import body_poses_single
from motiond.controllers.local.model import KinematicModel
from motiond.controllers.local.rnea_scalar import scalar_model

__all__ = [
    "Kinematics",
    "cross",
    "forward_kinematics",
    "frame_jacobian",
    "frame_pose",
    "frame_poses",
    "frames_jacobian",
    "link_transforms",
]


def cross(a: Array, b: Array) -> Array:
    """``a × b`` over the last axis (faster than ``np.cross`` for small stacks)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    x = a1 * b2
    x -= a2 * b1
    out = np.empty((*x.shape, 3))
    out[..., 0] = x
    np.multiply(a2, b0, out=out[..., 1])
    out[..., 1] -= a0 * b2
    np.multiply(a0, b1, out=out[..., 2])
    out[..., 2] -= a1 * b0
    return out


def link_transforms(model: KinematicModel, q: Array) -> Array:
    """Parent body ← body transforms at ``q``, shape ``(..., n, 4, 4)``."""
    qk = q + model.offset
    theta = qk * model.revolute
    c = np.cos(theta)[..., None]
    s = np.sin(theta)[..., None]
    Tb = model.T_before
    T = np.empty((*q.shape, 4, 4))
    x, y = Tb[:, :, 0], Tb[:, :, 1]
    T[..., 0] = x * c + y * s
    T[..., 1] = y * c - x * s
    T[..., 2] = Tb[:, :, 2]
    T[..., 3] = Tb[:, :, 3] + Tb[:, :, 2] * (qk * model.prismatic)[..., None]
    return T


@dataclass(frozen=True, eq=False)
class Kinematics:
    """Poses of all bodies at one (or a batch of) configuration(s).

    Attributes:
        q: the configuration(s), ``(..., n)``.
        body: world ← body transforms, ``(..., n + 1, 4, 4)``; index ``n`` (also −1) is the base.
    """

    q: Array
    body: Array

    @property
    def axes(self) -> Array:
        """World joint axes z_j, ``(..., n, 3)``."""
        return self.body[..., :-1, :3, 2]

    @property
    def origins(self) -> Array:
        """World joint-frame origins o_j [m], ``(..., n, 3)``."""
        return self.body[..., :-1, :3, 3]


def forward_kinematics(model: KinematicModel, q: ArrayLike) -> Kinematics:
    """World poses of every body at ``q`` [rad or m], shape ``(..., n)``."""
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape[-1:] != (model.n,):
        raise ValueError(
            f"q must have {model.n} values ({', '.join(model.dof_names)}); got shape {qa.shape}"
        )
    if qa.ndim == 1:  # one state: plain floats, one array at the end
        flat = body_poses_single(scalar_model(model), qa.tolist())
        return Kinematics(qa, np.array(flat).reshape(model.n + 1, 4, 4))
    local = link_transforms(model, qa)
    body = np.empty((*qa.shape[:-1], model.n + 1, 4, 4))
    body[..., -1, :, :] = np.eye(4)
    for idx, par in model.levels:
        body[..., idx, :, :] = body[..., par, :, :] @ local[..., idx, :, :]
    return Kinematics(qa, body)


def frame_poses(model: KinematicModel, kin: Kinematics) -> Array:
    """World ← frame transforms of every named frame, ``(..., m, 4, 4)`` (``model.frame_names``)."""
    return kin.body[..., model.frame_body, :, :] @ model.frame_offset


def frame_pose(model: KinematicModel, kin: Kinematics, frame: str | int) -> Array:
    """World ← frame transform of one named frame, ``(..., 4, 4)``."""
    k = frame if isinstance(frame, int) else model.frame_index(frame)
    T: Array = kin.body[..., model.frame_body[k], :, :] @ model.frame_offset[k]
    return T


def frame_jacobian(
    model: KinematicModel, kin: Kinematics, frame: str | int, *, local: bool = False
) -> Array:
    """Geometric Jacobian ``[linear; angular]`` of a frame's origin, ``(..., 6, n)``.

    Args:
        model: the model.
        kin: its forward kinematics (from :func:`forward_kinematics`).
        frame: the frame's name or index.
        local: express both parts in the frame's own axes instead of world axes.
    """
    k = frame if isinstance(frame, int) else model.frame_index(frame)
    T = frame_pose(model, kin, k)
    z = kin.axes
    d = T[..., None, :3, 3] - kin.origins
    mask = model.frame_support[k]
    J = np.empty((*kin.q.shape[:-1], 6, model.n))
    lin = cross(z, d) * (model.revolute * mask)[:, None] + z * (model.prismatic * mask)[:, None]
    J[..., :3, :] = np.swapaxes(lin, -1, -2)
    J[..., 3:, :] = np.swapaxes(z * (model.revolute * mask)[:, None], -1, -2)
    if local:
        Rt = np.swapaxes(T[..., :3, :3], -1, -2)
        J[..., :3, :] = Rt @ J[..., :3, :]
        J[..., 3:, :] = Rt @ J[..., 3:, :]
    return J


def frames_jacobian(
    model: KinematicModel, kin: Kinematics, frames: Sequence[str | int]
) -> tuple[Array, Array]:
    """Poses and world Jacobians of several frames at once (one vectorised evaluation).

    Returns:
        ``(T, J)``: poses ``(..., k, 4, 4)`` and Jacobians ``(..., k, 6, n)``, ``[linear;
        angular]`` in world axes, in the order of ``frames``.
    """
    ks = np.array(
        [f if isinstance(f, int) else model.frame_index(f) for f in frames], dtype=np.intp
    )
    T = kin.body[..., model.frame_body[ks], :, :] @ model.frame_offset[ks]
    z = kin.axes[..., None, :, :]  # (..., 1, n, 3)
    d = T[..., :, None, :3, 3] - kin.origins[..., None, :, :]  # (..., k, n, 3)
    mask = model.frame_support[ks]  # (k, n)
    rev = (model.revolute * mask)[..., None]
    pri = (model.prismatic * mask)[..., None]
    J = np.empty((*kin.q.shape[:-1], len(ks), 6, model.n))
    J[..., :3, :] = np.swapaxes(cross(z, d) * rev + z * pri, -1, -2)
    J[..., 3:, :] = np.swapaxes(np.broadcast_to(z, d.shape) * rev, -1, -2)
    return T, J
