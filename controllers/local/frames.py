"""Frames and rigid transforms (thesis ch. 3).

Homogeneous 4×4 transforms ``A_T_B`` map coordinates in frame B to frame A:
``p_A = A_T_B · [p_B; 1]``.  Rotations are 3×3 orthonormal matrices whose columns are the
axes of the moved frame (the thesis' n, o, a).  Quaternions are Euler parameters
``(w, x, y, z)`` with ``w = cos(θ/2)`` (3.10).  Skew matrices use the standard convention
``skew(a) @ b == a × b`` (the thesis' "dual" matrix of 3.16 is its transpose).

All angles in [rad], lengths in [m].  Every function accepts plain sequences and returns new
``float64`` arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from motiond.controllers.local.checks import require_finite, require_rotation

__all__ = [
    "Array",
    "euler_xyz_from_rotation",
    "exp_so3",
    "inverse_transform",
    "log_so3",
    "point_velocity",
    "quaternion_from_axis_angle",
    "quaternion_from_rotation",
    "rotation_from_euler_xyz",
    "rotation_from_quaternion",
    "rotation_from_rpy",
    "rotation_x",
    "rotation_y",
    "rotation_z",
    "rpy_from_rotation",
    "skew",
    "transform",
    "translation",
    "vee",
]

Array = NDArray[np.float64]


def rotation_x(angle: float) -> Array:
    """Rotation about x by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_y(angle: float) -> Array:
    """Rotation about y by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_z(angle: float) -> Array:
    """Rotation about z by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def transform(rotation: ArrayLike | None = None, position: ArrayLike | None = None) -> Array:
    """The homogeneous transform ``[R p; 0 1]`` (identity parts when omitted)."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = np.asarray(rotation, dtype=np.float64)
    if position is not None:
        T[:3, 3] = np.asarray(position, dtype=np.float64)
    return T


def translation(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Array:
    """A pure translation by ``(x, y, z)`` [m]."""
    return transform(None, (x, y, z))


def inverse_transform(T: ArrayLike) -> Array:
    """The inverse ``[Rᵀ −Rᵀp; 0 1]`` of a rigid transform (3.5)."""
    M = np.asarray(T, dtype=np.float64)
    out = np.eye(4)
    Rt = M[:3, :3].T
    out[:3, :3] = Rt
    out[:3, 3] = -Rt @ M[:3, 3]
    return out


def rotation_from_euler_xyz(alpha: float, beta: float, gamma: float) -> Array:
    """XYZ Euler angles about the *moving* axes (3.9): ``R = Rx(α)·Ry(β)·Rz(γ)``."""
    return rotation_x(alpha) @ rotation_y(beta) @ rotation_z(gamma)


def euler_xyz_from_rotation(R: ArrayLike) -> tuple[float, float, float]:
    """Inverse of :func:`rotation_from_euler_xyz`; β in [−π/2, π/2] (γ = 0 at gimbal lock).
    Raises ``InputError`` when ``R`` is not a finite 3×3 rotation (:mod:`.checks`)."""
    M = require_rotation("R", R)
    beta = math.asin(max(-1.0, min(1.0, float(M[0, 2]))))
    if abs(M[0, 2]) < 1.0 - 1e-12:
        alpha = math.atan2(-float(M[1, 2]), float(M[2, 2]))
        gamma = math.atan2(-float(M[0, 1]), float(M[0, 0]))
    else:
        alpha = math.atan2(float(M[2, 1]), float(M[1, 1]))
        gamma = 0.0
    return alpha, beta, gamma


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> Array:
    """Roll-pitch-yaw about the *fixed* axes (URDF): ``R = Rz(yaw)·Ry(pitch)·Rx(roll)``."""
    return rotation_z(yaw) @ rotation_y(pitch) @ rotation_x(roll)


def rpy_from_rotation(R: ArrayLike) -> tuple[float, float, float]:
    """Inverse of :func:`rotation_from_rpy`; pitch in [−π/2, π/2].
    Raises ``InputError`` when ``R`` is not a finite 3×3 rotation (:mod:`.checks`)."""
    M = require_rotation("R", R)
    pitch = math.asin(max(-1.0, min(1.0, -float(M[2, 0]))))
    if abs(M[2, 0]) < 1.0 - 1e-12:
        roll = math.atan2(float(M[2, 1]), float(M[2, 2]))
        yaw = math.atan2(float(M[1, 0]), float(M[0, 0]))
    else:
        roll = math.atan2(-float(M[1, 2]), float(M[1, 1]))
        yaw = 0.0
    return roll, pitch, yaw


def quaternion_from_axis_angle(axis: ArrayLike, angle: float) -> Array:
    """Euler parameters of a rotation by ``angle`` [rad] about ``axis`` (3.10), ``(w,x,y,z)``.
    Raises ``NonFiniteInput`` for a NaN/inf axis entry or angle."""
    u = require_finite("axis", axis)
    require_finite("angle", angle)
    norm = float(np.linalg.norm(u))
    if norm == 0.0:
        raise ValueError("the rotation axis must be a non-zero vector (got zeros)")
    half = 0.5 * angle
    return np.concatenate(([math.cos(half)], math.sin(half) * u / norm))


def rotation_from_quaternion(quaternion: ArrayLike) -> Array:
    """The rotation matrix of Euler parameters ``(w, x, y, z)`` (3.11); normalised first.
    Raises ``NonFiniteInput`` for a NaN/inf entry."""
    qv = require_finite("quaternion", quaternion)
    norm = float(np.linalg.norm(qv))
    if norm == 0.0:
        raise ValueError("a quaternion must be non-zero (got zeros)")
    w, x, y, z = qv / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_rotation(R: ArrayLike) -> Array:
    """Euler parameters ``(w, x, y, z)`` of a rotation matrix, with ``w ≥ 0``.
    Raises ``InputError`` when ``R`` is not a finite 3×3 rotation (:mod:`.checks`)."""
    M = require_rotation("R", R)
    trace = float(M[0, 0] + M[1, 1] + M[2, 2])
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = np.array(
            [0.25 * s, (M[2, 1] - M[1, 2]) / s, (M[0, 2] - M[2, 0]) / s, (M[1, 0] - M[0, 1]) / s]
        )
    else:
        i = int(np.argmax(np.diag(M)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(0.0, 1.0 + M[i, i] - M[j, j] - M[k, k]))
        q = np.empty(4)
        q[0] = (M[k, j] - M[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (M[j, i] + M[i, j]) / s
        q[1 + k] = (M[k, i] + M[i, k]) / s
    if q[0] < 0.0:
        q = -q
    unit: Array = q / float(np.linalg.norm(q))
    return unit


def skew(v: ArrayLike) -> Array:
    """The skew matrix ``[v]×`` with ``skew(v) @ b == v × b`` (works on stacks ``(..., 3)``)."""
    a = np.asarray(v, dtype=np.float64)
    out = np.zeros((*a.shape[:-1], 3, 3))
    out[..., 0, 1] = -a[..., 2]
    out[..., 0, 2] = a[..., 1]
    out[..., 1, 0] = a[..., 2]
    out[..., 1, 2] = -a[..., 0]
    out[..., 2, 0] = -a[..., 1]
    out[..., 2, 1] = a[..., 0]
    return out


def vee(S: ArrayLike) -> Array:
    """The vector of the skew-symmetric part of ``S``: ``vee(skew(v)) == v``."""
    M = np.asarray(S, dtype=np.float64)
    return 0.5 * np.stack(
        (M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]),
        axis=-1,
    )


def exp_so3(omega: ArrayLike) -> Array:
    """Rotation by the rotation vector ``omega`` [rad] (Rodrigues)."""
    w = np.asarray(omega, dtype=np.float64)
    theta = float(np.linalg.norm(w))
    K = skew(w)
    if theta < 1e-9:
        return np.eye(3) + K + 0.5 * (K @ K)
    return np.eye(3) + (math.sin(theta) / theta) * K + ((1 - math.cos(theta)) / theta**2) * (K @ K)


def log_so3(R: ArrayLike) -> Array:
    """The rotation vector [rad] of ``R`` (angle in [0, π]); inverse of :func:`exp_so3`.
    Raises ``InputError`` when ``R`` is not a finite 3×3 rotation (:mod:`.checks`)."""
    M = require_rotation("R", R)
    cos_theta = max(-1.0, min(1.0, 0.5 * (float(M[0, 0] + M[1, 1] + M[2, 2]) - 1.0)))
    theta = math.acos(cos_theta)
    v = vee(M)
    if theta < 1e-6:
        return v * (1.0 + theta * theta / 6.0)
    if theta < math.pi - 1e-4:
        return v * (theta / math.sin(theta))
    # Near π the skew part vanishes: take the axis from the symmetric part.
    B = 0.5 * (M + np.eye(3))
    i = int(np.argmax(np.diag(B)))
    axis = B[:, i] / math.sqrt(max(float(B[i, i]), 1e-300))
    if float(axis @ v) < 0.0:
        axis = -axis
    return axis * theta


def point_velocity(
    frame_velocity: ArrayLike,
    frame_angular_velocity: ArrayLike,
    R: ArrayLike,
    point_in_frame: ArrayLike,
    point_velocity_in_frame: Sequence[float] | ArrayLike = (0.0, 0.0, 0.0),
) -> Array:
    """Velocity of a point moving in a moving, rotating frame (3.12–3.15).

    ``v = v_B + ω × (R p_B) + R ṗ_B`` (all world axes).

    Args:
        frame_velocity: velocity of the frame's origin [m/s], world axes.
        frame_angular_velocity: angular velocity ω of the frame [rad/s], world axes.
        R: the frame's orientation (world ← frame).
        point_in_frame: the point's coordinates in the frame [m].
        point_velocity_in_frame: the point's velocity relative to the frame, frame axes [m/s].

    Returns:
        The point's velocity in world axes [m/s].
    """
    Rm = np.asarray(R, dtype=np.float64)
    r = Rm @ np.asarray(point_in_frame, dtype=np.float64)
    w = np.asarray(frame_angular_velocity, dtype=np.float64)
    return (
        np.asarray(frame_velocity, dtype=np.float64)
        + np.cross(w, r)
        + Rm @ np.asarray(point_velocity_in_frame, dtype=np.float64)
    )
