"""Joint placements: standard DH, modified (Craig) DH and general xyz/rpy, one representation.

A joint moves about (revolute) or along (prismatic) the z axis of its *joint frame*.  A
:class:`Placement` says where that frame sits: ``before`` maps the joint frame (at zero motion)
into the parent's *link frame*, ``after`` maps the link frame of this joint into its joint
frame after the motion.  The link frame is the one users see (children, inertia, extra frames
are given in it):

``parent_link_T_link(q) = before · Motion_z(q + offset) · after``

- standard DH (4.2) ``Rz(θ)·Tz(d)·Tx(a)·Rx(α)``: ``before = Rz(θ)Tz(d)``, ``after = Tx(a)Rx(α)``
  (the link frame is DH frame *i*, whose z is the *next* joint's axis);
- modified DH (Craig) ``Rx(α)·Tx(a)·Rz(θ)·Tz(d)``: ``before = Rx(α)Tx(a)Rz(θ)Tz(d)``,
  ``after = E``;
- general: ``before = T(xyz)·R·A`` and ``after = Aᵀ`` where A turns z onto the given ``axis``
  (so the link frame keeps the orientation ``R`` and the joint moves about/along ``axis``).

Rz(θ) and Tz(d) commute with the motion, so for a revolute DH joint θ is its angle at q = 0,
and for a prismatic one d is its length at q = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.checks import InputError, require_finite, require_rotation
from motiond.controllers.local.frames import (
    Array,
    rotation_from_rpy,
    rotation_x,
    rotation_z,
    transform,
    translation,
)

__all__ = ["Placement", "rotation_taking_z_to"]


def rotation_taking_z_to(axis: ArrayLike) -> Array:
    """A rotation A with ``A @ e_z == axis/|axis|`` (the identity for +z, a half turn for −z)."""
    u = np.asarray(axis, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(u))
    if norm == 0.0 or not math.isfinite(norm):
        raise ValueError(f"a joint axis must be a finite non-zero vector (got {u.tolist()})")
    u = u / norm
    c = float(u[2])
    if c > 1.0 - 1e-15:
        return np.eye(3)
    if c < -1.0 + 1e-15:
        return np.diag([1.0, -1.0, -1.0])
    k = np.array([-u[1], u[0], 0.0]) / math.sqrt(u[0] ** 2 + u[1] ** 2)  # e_z × u, normalised
    s = math.sqrt(max(0.0, 1.0 - c * c))
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    out: Array = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    return out


def _rigid(T: ArrayLike, what: str) -> Array:
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4):
        raise InputError(what, f"must be a 4×4 transform (got shape {M.shape})")
    R = M[:3, :3]
    require_finite(what, M)
    require_rotation(f"{what} rotation", R)
    if not np.allclose(M[3], (0.0, 0.0, 0.0, 1.0)):
        raise InputError(what, f"last row must be [0, 0, 0, 1] (got {M[3].tolist()})")
    out: Array = M.copy()
    # Re-orthonormalise so long chains do not accumulate the config's rounding.
    u, _, vt = np.linalg.svd(R)
    out[:3, :3] = u @ vt
    return out


@dataclass(frozen=True, eq=False)
class Placement:
    """Where a joint sits in its parent's link frame (see the module docstring).

    Attributes:
        before: parent link frame ← joint frame at zero motion (4×4).
        after: joint frame after motion ← this joint's link frame (4×4).
    """

    before: Array = field(default_factory=lambda: np.eye(4))
    after: Array = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        object.__setattr__(self, "before", _rigid(self.before, "placement.before"))
        object.__setattr__(self, "after", _rigid(self.after, "placement.after"))

    @classmethod
    def dh(cls, a: float, alpha: float, d: float, theta: float) -> Placement:
        """Standard (distal) DH, eq. 4.2: ``Rz(θ)·Tz(d)·Tx(a)·Rx(α)`` [m, rad]."""
        before = transform(rotation_z(theta), (0.0, 0.0, d))
        after = translation(a) @ transform(rotation_x(alpha))
        return cls(before, after)

    @classmethod
    def modified_dh(cls, a: float, alpha: float, d: float, theta: float) -> Placement:
        """Modified (proximal, Craig) DH: ``Rx(α_{i−1})·Tx(a_{i−1})·Rz(θ_i)·Tz(d_i)``."""
        before = (
            transform(rotation_x(alpha)) @ translation(a) @ transform(rotation_z(theta))
        ) @ translation(0.0, 0.0, d)
        return cls(before, np.eye(4))

    @classmethod
    def general(
        cls,
        xyz: ArrayLike = (0.0, 0.0, 0.0),
        rotation: ArrayLike | None = None,
        *,
        rpy: ArrayLike | None = None,
        axis: ArrayLike = (0.0, 0.0, 1.0),
    ) -> Placement:
        """A fixed placement ``T(xyz)·R`` and a joint axis given in the resulting frame.

        Args:
            xyz: origin of the link frame in the parent link frame [m].
            rotation: a 3×3 rotation (parent ← link); exclusive with ``rpy``.
            rpy: roll, pitch, yaw about the fixed axes [rad] (URDF), ``Rz·Ry·Rx``.
            axis: the joint's axis in link-frame coordinates (default +z).
        """
        if rotation is not None and rpy is not None:
            raise ValueError("give either rotation or rpy, not both")
        R = np.eye(3)
        if rotation is not None:
            R = require_rotation("rotation", rotation)
        elif rpy is not None:
            r, p, y = (float(v) for v in np.asarray(rpy, dtype=np.float64).reshape(3))
            R = rotation_from_rpy(r, p, y)
        A = rotation_taking_z_to(axis)
        before = transform(R @ A, np.asarray(xyz, dtype=np.float64).reshape(3))
        return cls(before, transform(A.T))

    @classmethod
    def from_transform(cls, T: ArrayLike) -> Placement:
        """The joint frame is ``T`` (parent link ← joint), motion about its z."""
        return cls(np.asarray(T, dtype=np.float64), np.eye(4))
