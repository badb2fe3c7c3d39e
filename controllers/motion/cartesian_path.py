"""The path of one frame through its Cartesian keys: positions and orientations against time.

A frame keyed in a Cartesian clip has a pose at every key (given there, or kept from the
previous key).  Between keys it moves by the segment's interpolation (the kind given on the key
it arrives at, as for joint keys — :mod:`.clip`):

* **position** [m]: each coordinate interpolated exactly as a joint of a keyframe clip is
  (``linear``, ``min_jerk``, ``cubic``, ``pchip``) — so a ``min_jerk`` or ``linear`` segment is
  a straight line in space, and a run of ``cubic`` keys a C² curve through them, at rest at
  the run's ends;
* **orientation** (unit quaternion ``[w, x, y, z]``, world ← frame): a ``linear`` or
  ``min_jerk`` segment is the slerp from one key to the next, ``q(s) = q_k ⊗ exp(s·log(q_k⁻¹ ⊗
  q_{k+1}))`` along the shortest way, with ``s`` the segment's timing (``u`` or the smoothstep
  ``10u³ − 15u⁴ + 6u⁵``, ``u`` the fraction of the segment's time); a run of ``cubic`` or
  ``pchip`` keys interpolates the rotation vectors of its keys relative to the run's first key
  (``r_i = log(q_first⁻¹ ⊗ q_i)``) with that kind — a C² (C¹) turn through the keys, which is
  the slerp's path when the keys turn about one axis.

Pure computation; SI units.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .base import Vector
from .clip import Interpolation, KeyframeClip
from .quaternion import quaternion_conjugate, quaternion_log, quaternion_multiply

__all__ = ["FramePath", "quaternion_exp_batch", "quaternion_multiply_batch", "segment_timing"]

Array = npt.NDArray[np.float64]


def segment_timing(kind: Interpolation, u: Array) -> Array:
    """The fraction ``s`` of a ``linear`` or ``min_jerk`` segment covered at time fraction ``u``."""
    if kind is Interpolation.LINEAR:
        return u
    if kind is Interpolation.MIN_JERK:
        out: Array = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
        return out
    raise ValueError(f"segment_timing: {kind.value} is a spline run, not a single segment")


def quaternion_exp_batch(r: Array) -> Array:
    """Unit quaternions (M, 4) of rotation vectors ``r`` (M, 3) [rad]."""
    angle = np.linalg.norm(r, axis=-1)
    half = 0.5 * angle
    small = angle < 1e-12
    scale = np.where(small, 0.5, np.sin(half) / np.where(small, 1.0, angle))
    out: Array = np.concatenate([np.cos(half)[:, None], scale[:, None] * r], axis=-1)
    unit: Array = out / np.linalg.norm(out, axis=-1, keepdims=True)
    return unit


def quaternion_multiply_batch(a: Array, b: Array) -> Array:
    """Hamilton products ``a ⊗ b`` of (M, 4) (or (4,)) quaternions, broadcast."""
    aw, ax, ay, az = np.moveaxis(np.broadcast_to(a, np.broadcast_shapes(a.shape, b.shape)), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.broadcast_to(b, np.broadcast_shapes(a.shape, b.shape)), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _slerp_segment(q0: Vector, q1: Vector, s: Array) -> Array:
    w = quaternion_log(quaternion_multiply(quaternion_conjugate(q0), q1))
    return quaternion_multiply_batch(q0, quaternion_exp_batch(s[:, None] * w[None, :]))


@dataclass(frozen=True)
class FramePath:
    """One frame's keyed path.

    Attributes:
        frame: the frame's name.
        times: key times [s], strictly increasing, the first 0.
        interpolations: one kind per segment (``len(times) - 1``).
        positions: (keys, 3) the frame's origin at each key, world [m]; None: position free.
        orientations: (keys, 4) unit quaternions world ← frame at each key; None: free.
    """

    frame: str
    times: Array
    interpolations: tuple[Interpolation, ...]
    positions: Array | None
    orientations: Array | None

    @functools.cached_property
    def _position_clip(self) -> KeyframeClip:
        """The origin's path as a clip of x, y, z (built once: planning samples it first, so
        a monitor sampling it while the clip plays builds nothing in the control tick)."""
        assert self.positions is not None
        return KeyframeClip(
            ("x", "y", "z"), self.times, self.positions, self.interpolations, name=self.frame
        )

    def sample_positions(self, t: Array) -> Array:
        """The frame's origin (M, 3) [m] at times ``t`` (M,) [s]."""
        return self._position_clip.sample_grid(t)[0]

    def position_at(self, t: float) -> Vector:
        """The frame's origin (3,) [m] at time ``t`` [s] (one sample, a few µs)."""
        return self._position_clip.sample(t)[0]

    def sample_orientations(self, t: Array) -> Array:
        """The frame's orientation (M, 4) as unit quaternions ``[w, x, y, z]`` at ``t`` [s]."""
        assert self.orientations is not None
        Q = self.orientations
        tt = np.clip(np.asarray(t, dtype=np.float64), self.times[0], self.times[-1])
        seg = np.clip(np.searchsorted(self.times, tt, side="right") - 1, 0, self.times.size - 2)
        out = np.empty((tt.size, 4))
        kinds = self.interpolations
        k = 0
        while k < len(kinds):
            kind = kinds[k]
            if kind in (Interpolation.LINEAR, Interpolation.MIN_JERK):
                m = seg == k
                if np.any(m):
                    h = self.times[k + 1] - self.times[k]
                    u = (tt[m] - self.times[k]) / h
                    out[m] = _slerp_segment(Q[k], Q[k + 1], segment_timing(kind, u))
                k += 1
                continue
            end = k
            while end < len(kinds) and kinds[end] is kind:
                end += 1
            m = (seg >= k) & (seg < end)
            if np.any(m):
                first = Q[k]
                inv = quaternion_conjugate(first)
                r = np.array([quaternion_log(quaternion_multiply(inv, q)) for q in Q[k : end + 1]])
                run = KeyframeClip(
                    ("rx", "ry", "rz"),
                    self.times[k : end + 1] - self.times[k],
                    r,
                    kinds[k:end],
                    name=self.frame,
                )
                rr = run.sample_grid(tt[m] - self.times[k])[0]
                out[m] = quaternion_multiply_batch(first, quaternion_exp_batch(rr))
            k = end
        # q and −q are one rotation: keep consecutive samples in one hemisphere
        flips = np.where(np.sum(out[1:] * out[:-1], axis=-1) < 0.0, -1.0, 1.0)
        signs = np.concatenate([[1.0], np.cumprod(flips)])
        result: Array = out * signs[:, None]
        return result
