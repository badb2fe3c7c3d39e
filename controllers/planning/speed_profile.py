"""The fastest speed along a fixed path within speed and acceleration limits (a trapezoid-like
profile ``ṡ(s)``), by the classic two-pass integration in ``x = ṡ²`` (Bobrow et al. 1985;
Pham 2014, "TOPP").

Along a path every limited quantity ``X(s)`` (a joint, the frame's position) moves with
``Ẋ = X'·ṡ`` and ``Ẍ = X'·s̈ + X''·ṡ²``: at each point of a dense grid in ``s`` a speed limit is a
cap on ``x = ṡ²`` and an acceleration limit bounds ``u = s̈`` between two values that depend on
``x``.  The backward pass, from rest at the end, caps each ``x`` by what can still be braked
away; the forward pass, from rest at the start, accelerates as hard as allowed under that
cap.  Between grid points ``s̈`` is constant (``x`` linear in ``s``), so the profile is exact
on the grid and its time follows as ``Δt = 2Δs/(ṡ_i + ṡ_{i+1})``.

The frame's own acceleration is limited in norm, tangential and centripetal together:
``s̈² + (κ ṡ²)² ≤ a²`` with κ the curvature.  The profile's ``s̈`` jumps (bang-bang): its jerk is
unbounded, unlike the minimum-jerk law's; the planners play it through a C² spline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["SpeedProfile", "fastest_profile"]

Array = npt.NDArray[np.float64]
_EPS = 1e-12


@dataclass(frozen=True, eq=False)
class SpeedProfile:
    """``s(t)``: constant ``s̈`` between knots.

    Attributes:
        s: knots [m], (N,), from 0 to the path's length.
        v: ``ṡ`` at the knots [m/s], 0 at both ends.
        t: the knots' times [s], from 0.
    """

    s: Array
    v: Array
    t: Array

    @property
    def duration(self) -> float:
        """The time at the last knot [s]."""
        return float(self.t[-1])

    def slowed(self, factor: float) -> SpeedProfile:
        """The same profile ``factor`` times as long (speeds / factor, accelerations / factor²)."""
        return SpeedProfile(self.s, self.v / factor, self.t * factor)

    def arc(self, t: npt.ArrayLike) -> tuple[Array, Array, Array]:
        """``s`` [m], ``ṡ`` [m/s], ``s̈`` [m/s²] at times ``t`` [s] (clamped)."""
        tt = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, self.t.size - 2)
        dt = self.t[i + 1] - self.t[i]
        acc = np.where(dt > 0, (self.v[i + 1] - self.v[i]) / np.where(dt > 0, dt, 1.0), 0.0)
        tau = tt - self.t[i]
        s = self.s[i] + self.v[i] * tau + 0.5 * acc * tau * tau
        sd = self.v[i] + acc * tau
        return np.minimum(s, self.s[-1]), np.maximum(sd, 0.0), acc


def _bounds(
    x: Array | float,
    kappa: Array,
    a_frame: float,
    c1: Array,
    c2: Array,
    a_joint: Array,
) -> tuple[Array, Array]:
    """The interval of ``s̈`` allowed at speed² ``x`` at each row (rows broadcast)."""
    xx = np.asarray(x, dtype=np.float64)
    room = np.maximum(a_frame * a_frame - (kappa * xx) ** 2, 0.0)
    lo = -np.sqrt(room)
    hi = np.sqrt(room)
    if c1.shape[-1]:
        with np.errstate(divide="ignore", invalid="ignore"):
            r = c2 * xx[..., None] if np.ndim(xx) else c2 * xx
            free = np.abs(c1) > _EPS
            b1 = np.where(free, (-a_joint - r) / np.where(free, c1, 1.0), -np.inf)
            b2 = np.where(free, (a_joint - r) / np.where(free, c1, 1.0), np.inf)
            lo = np.maximum(lo, np.max(np.minimum(b1, b2), axis=-1))
            hi = np.minimum(hi, np.min(np.maximum(b1, b2), axis=-1))
    return lo, hi


def fastest_profile(
    s: Array,
    speed_cap: Array,
    kappa: Array,
    a_frame: float,
    d1: Array,
    d2: Array,
    a_joint: Array,
) -> SpeedProfile:
    """The fastest rest-to-rest profile on the grid ``s`` (N,).

    Args:
        s: the grid [m], increasing, from 0 to the length.
        speed_cap: the largest ``ṡ`` at each point from speed limits [m/s] (the frame's, the
            joints' ``V/|X'|``), (N,).
        kappa: the path's curvature [1/m], (N,).
        a_frame: the frame's largest acceleration [m/s²] (inf: none).
        d1: ``X'`` of each acceleration-limited quantity at the points, (N, K).
        d2: ``X''`` there, (N, K).
        a_joint: their largest ``|Ẍ|``, (K,).
    """
    n = s.size
    ds = np.diff(s)
    # the largest x at each point where some s̈ is allowed at all (bisection, all at once)
    top = np.minimum(
        speed_cap**2, np.where(kappa > _EPS, a_frame / np.maximum(kappa, _EPS), np.inf)
    )
    top = np.where(np.isfinite(top), top, 1e6)
    good = np.zeros(n)
    bad = top.copy()
    lo, hi = _bounds(top, kappa, a_frame, d1, d2, a_joint)
    ok = lo <= hi
    good[ok] = top[ok]
    for _ in range(50):
        mid = np.where(ok, top, 0.5 * (good + bad))
        lo, hi = _bounds(mid, kappa, a_frame, d1, d2, a_joint)
        fine = lo <= hi
        good = np.where(fine, mid, good)
        bad = np.where(fine, bad, mid)
    cap = good
    # backward: from rest at the end, what can still be braked away
    x = np.zeros(n)
    for i in range(n - 2, -1, -1):
        c = float(cap[i])
        lo_i, _ = _bounds(c, kappa[i], a_frame, d1[i], d2[i], a_joint)
        if c + 2.0 * ds[i] * float(lo_i) <= x[i + 1]:
            x[i] = c
            continue
        a, b = 0.0, c
        for _ in range(40):
            m = 0.5 * (a + b)
            lo_m, _ = _bounds(m, kappa[i], a_frame, d1[i], d2[i], a_joint)
            if m + 2.0 * ds[i] * float(lo_m) <= x[i + 1]:
                a = m
            else:
                b = m
        x[i] = a
    # forward: from rest at the start, as hard as allowed under the backward cap
    fwd = np.zeros(n)
    for i in range(n - 1):
        _, hi_i = _bounds(fwd[i], kappa[i], a_frame, d1[i], d2[i], a_joint)
        fwd[i + 1] = min(x[i + 1], fwd[i] + 2.0 * ds[i] * max(float(hi_i), 0.0))
    fwd[-1] = 0.0
    v = np.sqrt(np.maximum(fwd, 0.0))
    dt = 2.0 * ds / np.maximum(v[:-1] + v[1:], _EPS)
    if not np.all(np.isfinite(dt)) or math.isinf(float(np.max(dt))):
        raise ValueError("no feasible speed along the path")
    return SpeedProfile(s.copy(), v, np.concatenate([[0.0], np.cumsum(dt)]))
