"""From a grid path to a smooth, timed Cartesian path (thesis ch. 8, after the search).

1. **Shortcutting**: from each kept point, jump to the farthest later point whose straight
   segment keeps the clearance (checked exactly, :func:`~.obstacles.segment_margins`).
2. **Corner rounding**: each remaining corner ``P`` becomes a quadratic Bézier from
   ``P − d·u_in`` to ``P + d·u_out`` with control point ``P``.  The curve lies in the triangle
   of those three points, within ``d`` of ``P``: it is clear when ``d`` is at most ``P``'s own
   margin; larger ``d`` (smoother) are tried first and kept when dense sampling with a
   Lipschitz bound proves them clear.
3. **Arc length**: the curve resampled every ``step`` and interpolated by a C² cubic spline
   in its chord length ``s`` (:class:`CartesianPath`).
4. **Timing**: ``s(t) = L·f(t/T)`` with the minimum-jerk law ``f(τ) = 10τ³ − 15τ⁴ + 6τ⁵``
   (rest to rest).  Along a fixed geometric path every speed scales with ``1/T`` and every
   acceleration with ``1/T²``, so the shortest ``T`` within speed and acceleration limits —
   Cartesian ones here, joint ones in the planner — is found exactly on a dense τ grid
   (:func:`stretch_duration`).

The body's long axis along the path (ch. 8: "keep the object's largest axis in the direction
of the path"): :meth:`TimedPath.pose` gives a frame whose x axis is the path's tangent.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicSpline

from .obstacles import Obstacle, point_margins, segment_margins
from .speed_profile import SpeedProfile, fastest_profile

__all__ = [
    "CartesianPath",
    "TimedPath",
    "curvature",
    "fastest_timing",
    "min_jerk",
    "round_corners",
    "shortcut",
    "stretch_duration",
]

Array = npt.NDArray[np.float64]
SegmentCheck = Callable[[Array, Array], npt.NDArray[np.bool_]]

TAU = np.linspace(0.0, 1.0, 20001)
"""The τ grid the duration is stretched on: 5e-5 of the law apart (a corner's curvature, a
few mm of a path of metres, spans tens of points); the planners add 0.5–2 % to the duration
for what falls between."""


def min_jerk(tau: npt.ArrayLike) -> tuple[Array, Array, Array]:
    """``f(τ)``, ``f'(τ)``, ``f''(τ)`` of the minimum-jerk law (τ clipped to [0, 1])."""
    t = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    f = t**3 * (10.0 + t * (-15.0 + 6.0 * t))
    d1 = 30.0 * t**2 * (1.0 - t) ** 2
    d2 = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return f, d1, d2


def clearance_check(obstacles: Sequence[Obstacle], radius: float) -> SegmentCheck:
    """A segment check: True where the capsule ``a``–``b`` of ``radius`` keeps every
    obstacle's clearance."""

    def check(a: Array, b: Array) -> npt.NDArray[np.bool_]:
        m = segment_margins(obstacles, a, b, radius)
        out: npt.NDArray[np.bool_] = (
            np.all(m >= 0.0, axis=0)
            if m.shape[0]
            else np.ones(np.broadcast_shapes(a.shape, b.shape)[:-1], dtype=bool)
        )
        return out

    return check


def shortcut(points: Array, clear: SegmentCheck) -> Array:
    """The polyline through ``points`` (N, 3) with every corner that can be cut, cut.

    Consecutive input points must be joined by clear segments (grid edges are).
    """
    keep = [0]
    i = 0
    n = len(points)
    while i < n - 1:
        later = np.arange(i + 1, n)
        ok = clear(np.broadcast_to(points[i], (later.size, 3)), points[later])
        visible = later[ok]
        i = int(visible.max()) if visible.size else i + 1
        keep.append(i)
    return points[keep]


def _bezier(a: Array, p: Array, b: Array, count: int) -> Array:
    u = np.linspace(0.0, 1.0, count)[:, None]
    out: Array = (1 - u) ** 2 * a + 2 * u * (1 - u) * p + u**2 * b
    return out


def round_corners(
    corners: Array,
    obstacles: Sequence[Obstacle],
    radius: float,
    *,
    step: float,
    blend: float,
) -> Array:
    """Dense points (spacing ≤ ``step`` [m]) along the polyline ``corners`` with every corner
    replaced by a clear quadratic Bézier of cut-back up to ``blend`` [m]."""
    if len(corners) <= 2:
        count = max(2, math.ceil(float(np.linalg.norm(corners[-1] - corners[0])) / step) + 1)
        return np.linspace(corners[0], corners[-1], count)
    seg = np.diff(corners, axis=0)
    length = np.linalg.norm(seg, axis=1)
    unit = seg / length[:, None]
    own = point_margins(obstacles, corners, radius)
    own_margin = own.min(axis=0) if own.shape[0] else np.full(len(corners), np.inf)
    cut = np.zeros(len(corners))
    for k in range(1, len(corners) - 1):
        d = min(blend, 0.45 * length[k - 1], 0.45 * length[k])
        safe = max(0.0, float(own_margin[k]))
        while d > safe:
            a, b = corners[k] - d * unit[k - 1], corners[k] + d * unit[k]
            count = max(8, math.ceil(2.0 * d / (0.25 * step)) + 1)
            curve = _bezier(a, corners[k], b, count)
            gaps = np.linalg.norm(np.diff(curve, axis=0), axis=1)
            m = point_margins(obstacles, curve, radius)
            if not m.shape[0] or float(m.min()) >= 0.5 * float(gaps.max()):
                break  # clear between samples too: signed distance is 1-Lipschitz
            d *= 0.5
        cut[k] = d
    pieces: list[Array] = []
    start = corners[0]
    for k in range(1, len(corners)):
        end = corners[k] - cut[k] * unit[k - 1] if k < len(corners) - 1 else corners[k]
        span = float(np.linalg.norm(end - start))
        count = max(2, math.ceil(span / step) + 1)
        pieces.append(np.linspace(start, end, count)[:-1] if span > 0 else np.empty((0, 3)))
        if k < len(corners) - 1:
            a, b = end, corners[k] + cut[k] * unit[k]
            count = max(3, math.ceil(2.0 * cut[k] / step) + 1)
            pieces.append(_bezier(a, corners[k], b, count)[:-1] if cut[k] > 0 else a[None, :])
            start = b
    pieces.append(corners[-1][None, :])
    dense = np.concatenate([p.reshape(-1, 3) for p in pieces])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(dense, axis=0), axis=1) > 1e-12])
    out: Array = dense[keep]
    return out


class CartesianPath:
    """A C² path ``p(s)`` [m] through dense points, ``s`` their chord length [m].

    Attributes:
        points: the points it interpolates, (N, 3).
        knots: their ``s`` [m], (N,).
        length: ``L`` = the last knot [m].
    """

    def __init__(self, points: Array) -> None:
        if len(points) < 2:
            raise ValueError("a path needs at least 2 points")
        self.points = np.asarray(points, dtype=np.float64)
        gaps = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self.knots: Array = np.concatenate([[0.0], np.cumsum(gaps)])
        self.length = float(self.knots[-1])
        if len(points) == 2:
            self._spline = CubicSpline(self.knots, self.points, bc_type="natural")
        else:
            self._spline = CubicSpline(self.knots, self.points)

    def position(self, s: npt.ArrayLike) -> Array:
        """``p(s)`` [m], (..., 3); ``s`` clipped to [0, L]."""
        out: Array = self._spline(np.clip(s, 0.0, self.length))
        return out

    def derivative(self, s: npt.ArrayLike, order: int = 1) -> Array:
        """``dᵏp/dsᵏ`` at ``s`` (order 1: the unit-ish tangent)."""
        out: Array = self._spline(np.clip(s, 0.0, self.length), order)
        return out


def stretch_duration(
    d1: Array,
    d2: Array,
    speed: npt.ArrayLike,
    acceleration: npt.ArrayLike,
    length: float,
    *,
    vector: bool = False,
    tau: Array = TAU,
) -> tuple[float, float]:
    """The shortest ``T`` [s] that keeps a quantity ``X(s)`` within its limits along
    ``s = L·f(t/T)``.

    Args:
        d1: ``dX/ds`` at ``s = L·f(τ)`` for each τ of ``tau``, (M, k).
        d2: ``d²X/ds²`` there, (M, k).
        speed: each column's largest |Ẋ| (inf: none), (k,) — one value when ``vector``.
        acceleration: each column's largest |Ẍ| (inf: none) — one value when ``vector``.
        length: ``L`` [m].
        vector: limit the Euclidean norm of the row (a point's speed) instead of each column.
        tau: the τ grid.

    Returns:
        ``(T_speed, T_acceleration)``: the durations the speed and acceleration limits need.
    """
    _, f1, f2 = min_jerk(tau)
    v_vec = d1 * (length * f1)[:, None]  # Ẋ·T
    a_vec = d2 * (length * f1)[:, None] ** 2 + d1 * (length * f2)[:, None]  # Ẍ·T²
    if vector:
        v_unit = np.linalg.norm(v_vec, axis=1, keepdims=True)
        a_unit = np.linalg.norm(a_vec, axis=1, keepdims=True)
    else:
        v_unit, a_unit = np.abs(v_vec), np.abs(a_vec)
    vmax = np.asarray(speed, dtype=np.float64)
    amax = np.asarray(acceleration, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        tv = np.where(np.isfinite(vmax), v_unit / vmax, 0.0)
        ta = np.where(np.isfinite(amax), a_unit / amax, 0.0)
    return float(np.max(tv, initial=0.0)), math.sqrt(float(np.max(ta, initial=0.0)))


@dataclass(frozen=True, eq=False)
class TimedPath:
    """A Cartesian path played rest to rest: the minimum-jerk law over ``duration``, or a
    speed profile (:mod:`.speed_profile`).

    Attributes:
        path: the geometric path.
        duration: ``T`` [s].
        profile: ``s(t)`` when not the minimum-jerk law (its duration is ``T``).
    """

    path: CartesianPath
    duration: float
    profile: SpeedProfile | None = None

    def arc(self, t: npt.ArrayLike) -> tuple[Array, Array, Array]:
        """``s`` [m], ``ṡ`` [m/s], ``s̈`` [m/s²] at times ``t`` [s] (clamped to [0, T])."""
        if self.profile is not None:
            return self.profile.arc(t)
        T = self.duration
        f, f1, f2 = min_jerk(np.asarray(t, dtype=np.float64) / T)
        L = self.path.length
        return L * f, L * f1 / T, L * f2 / (T * T)

    def sample(self, t: npt.ArrayLike) -> tuple[Array, Array, Array]:
        """Position [m], velocity [m/s] and acceleration [m/s²] at ``t`` [s], (..., 3) each."""
        s, sd, sdd = self.arc(t)
        d1 = self.path.derivative(s, 1)
        d2 = self.path.derivative(s, 2)
        return (
            self.path.position(s),
            d1 * sd[..., None],
            d2 * (sd**2)[..., None] + d1 * sdd[..., None],
        )

    def pose(self, t: float, up: npt.ArrayLike = (0.0, 0.0, 1.0)) -> Array:
        """world ← body (4×4) at ``t`` [s]: origin on the path, x axis (the body's long axis)
        along the tangent, z as near ``up`` as the tangent allows."""
        s = float(self.arc(t)[0])
        x = self.path.derivative(s, 1)
        x = x / max(float(np.linalg.norm(x)), 1e-12)
        u = np.asarray(up, dtype=np.float64)
        y = np.cross(u, x)
        if float(np.linalg.norm(y)) < 1e-9:  # tangent along up: any y ⟂ x
            y = np.cross(np.array([1.0, 0.0, 0.0]) if abs(x[0]) < 0.9 else np.eye(3)[1], x)
        y /= np.linalg.norm(y)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, np.cross(x, y), self.path.position(s)
        return T


def curvature(path: CartesianPath, s: Array) -> Array:
    """κ = |p' × p''| / |p'|³ [1/m] at arcs ``s``."""
    d1 = path.derivative(s, 1)
    d2 = path.derivative(s, 2)
    out: Array = np.linalg.norm(np.cross(d1, d2), axis=-1) / np.maximum(
        np.linalg.norm(d1, axis=-1) ** 3, 1e-12
    )
    return out


def fastest_timing(
    path: CartesianPath,
    max_speed: float,
    max_acceleration: float,
    *,
    step: float = 0.001,
    d1: Array | None = None,
    d2: Array | None = None,
    speed: Array | None = None,
    acceleration: Array | None = None,
    grid: Array | None = None,
) -> SpeedProfile:
    """The fastest rest-to-rest profile along ``path`` within the frame's ``max_speed``
    [m/s] and ``max_acceleration`` [m/s²] (tangential and centripetal) and, given ``d1``,
    ``d2`` (``X'``, ``X''`` on ``grid``, (N, K)) with ``speed`` and ``acceleration`` (K,), the
    limits of the quantities ``X`` (joints).  ``grid``: the arcs [m] (default every ``step``).
    """
    L = path.length
    s = grid if grid is not None else np.linspace(0.0, L, max(3, math.ceil(L / step) + 1))
    tangent = np.linalg.norm(path.derivative(s, 1), axis=-1)
    cap = max_speed / np.maximum(tangent, 1e-12)
    if d1 is None or d2 is None or speed is None or acceleration is None:
        d1 = np.zeros((s.size, 0))
        d2 = np.zeros((s.size, 0))
        acc = np.zeros(0)
    else:
        with np.errstate(divide="ignore"):
            joint_caps = np.where(np.isfinite(speed), speed / np.abs(d1), np.inf)
        cap = np.minimum(cap, np.min(joint_caps, axis=1, initial=np.inf))
        finite = np.isfinite(acceleration)
        d1, d2, acc = d1[:, finite], d2[:, finite], np.asarray(acceleration)[finite]
    # the curvature varies between grid points while s̈ is constant there: each point takes
    # the largest of its neighbourhood (two points each side), so the cell's far end holds too
    k = curvature(path, np.concatenate([s, 0.5 * (s[1:] + s[:-1])]))
    kappa = np.maximum(k[: s.size], np.concatenate([[0.0], k[s.size :]]))
    kappa = np.maximum(kappa, np.concatenate([k[s.size :], [0.0]]))
    for shift in (1, 2):
        kappa = np.maximum(kappa, np.concatenate([kappa[shift:], kappa[-shift:]]))
        kappa = np.maximum(kappa, np.concatenate([kappa[:shift], kappa[:-shift]]))
    return fastest_profile(s, cap, kappa, max_acceleration, d1, d2, acc)
