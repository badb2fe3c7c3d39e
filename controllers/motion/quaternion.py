"""Unit quaternions ``[w, x, y, z]`` (scalar first): the few operations target smoothing needs."""

from __future__ import annotations

import math

import numpy as np

from motiond.controllers.local.frames import quaternion_from_rotation, rotation_from_quaternion

from .base import Vector

__all__ = [
    "quaternion_conjugate",
    "quaternion_exp",
    "quaternion_from_matrix",
    "quaternion_log",
    "quaternion_multiply",
    "quaternion_to_matrix",
]


def quaternion_multiply(a: Vector, b: Vector) -> Vector:
    """The Hamilton product ``a ⊗ b`` (rotation ``b`` then ``a``)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quaternion_conjugate(q: Vector) -> Vector:
    """The inverse of a unit quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quaternion_exp(rotation_vector: Vector) -> Vector:
    """The unit quaternion of a rotation vector [rad] (axis × angle)."""
    angle = math.sqrt(float(rotation_vector @ rotation_vector))
    if angle < 1e-12:
        small: Vector = np.array([1.0, *(0.5 * rotation_vector)]) / math.sqrt(1.0 + 0.25 * angle**2)
        return small
    half = 0.5 * angle
    return np.array([math.cos(half), *(math.sin(half) / angle * rotation_vector)])


def quaternion_log(q: Vector) -> Vector:
    """The rotation vector [rad] of a unit quaternion, angle in [0, π] (shortest way)."""
    w = float(q[0])
    v = q[1:] if w >= 0.0 else -q[1:]
    w = abs(w)
    s = math.sqrt(float(v @ v))
    if s < 1e-12:
        return 2.0 * v
    return (2.0 * math.atan2(s, w) / s) * v


# The matrix conversions are local control's (frames, thesis ch. 3), under the names used here.
quaternion_from_matrix = quaternion_from_rotation
"""The unit quaternion (w ≥ 0) of a 3×3 rotation matrix."""

quaternion_to_matrix = rotation_from_quaternion
"""The 3×3 rotation matrix of a quaternion (normalised first)."""
