"""Joint velocity and acceleration of a sampled trajectory by finite differences (5.1–5.2).

``q̇_k ≈ (q_{k+1} − q_{k−1}) / 2Δt`` and ``q̈_k ≈ (q_{k+1} − 2q_k + q_{k−1}) / Δt²`` inside,
second-order one-sided formulas at the ends, so both are O(Δt²) everywhere.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.frames import Array

__all__ = ["sampled_acceleration", "sampled_velocity"]


def _samples(q: ArrayLike, dt: float, minimum: int) -> Array:
    qa = np.asarray(q, dtype=np.float64)
    if qa.ndim == 0 or qa.shape[0] < minimum:
        raise ValueError(f"need at least {minimum} samples along axis 0 (got shape {qa.shape})")
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be > 0 s (got {dt})")
    return qa


def sampled_velocity(q: ArrayLike, dt: float) -> Array:
    """Velocity of samples ``q`` (axis 0 = time, step ``dt`` [s]) [unit/s], same shape."""
    qa = _samples(q, dt, 3)
    v = np.empty_like(qa)
    v[1:-1] = (qa[2:] - qa[:-2]) / (2.0 * dt)
    v[0] = (-3.0 * qa[0] + 4.0 * qa[1] - qa[2]) / (2.0 * dt)
    v[-1] = (3.0 * qa[-1] - 4.0 * qa[-2] + qa[-3]) / (2.0 * dt)
    return v


def sampled_acceleration(q: ArrayLike, dt: float) -> Array:
    """Acceleration of samples ``q`` (axis 0 = time, step ``dt`` [s]) [unit/s²], same shape."""
    qa = _samples(q, dt, 4)
    a = np.empty_like(qa)
    a[1:-1] = (qa[2:] - 2.0 * qa[1:-1] + qa[:-2]) / (dt * dt)
    a[0] = (2.0 * qa[0] - 5.0 * qa[1] + 4.0 * qa[2] - qa[3]) / (dt * dt)
    a[-1] = (2.0 * qa[-1] - 5.0 * qa[-2] + 4.0 * qa[-3] - qa[-4]) / (dt * dt)
    return a
