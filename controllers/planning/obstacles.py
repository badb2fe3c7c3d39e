"""Obstacles: boxes, spheres and the desk plane, each with a clearance; signed distances.

An obstacle is a convex solid in the world frame (the rig's ``base``) with a *clearance* [m]:
the planner keeps every point of the body at least that far from its surface.  Distances are
*signed*: positive outside, negative inside, in metres.  Because each solid is convex its
signed distance is a convex function of the point, which makes the distance from a segment
(a capsule's axis) a one-dimensional convex minimisation — exact for spheres and planes,
golden-section search to 1e-9 of the segment for boxes.

The rig config's ``obstacles:`` section (and the API's plain dicts) is a list::

    obstacles:
      - {name: desk, type: plane, normal: [0, 0, 1], height: 0 m, clearance: 10 mm}
      - {name: mug, type: box, centre: [0.16, 0.04, 0.05], size: [0.06, 0.06, 0.10],
         yaw: 30 deg, clearance: 15 mm}
      - {name: ball, type: sphere, centre: [0.1, -0.1, 0.1], radius: 30 mm, clearance: 1 cm}

A plane keeps the side its normal points to (``normal · p ≥ height``).  A box is given by its
centre, full edge lengths and an optional rotation (``yaw`` about z, or ``rpy``: roll, pitch,
yaw about the fixed x, y, z axes).  ``potential`` (default 1) is the value the obstacle's
cells are held at in the potential field (ch. 8: a higher value keeps paths further away).
Errors are :class:`~motiond.controllers.config_source.ConfigError` ``file:line: key: what — what
to do``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..config_source import ConfigDocument, KeyPath, parse_quantity

__all__ = [
    "Box",
    "HalfSpace",
    "Obstacle",
    "Sphere",
    "nearest_obstacle",
    "obstacles_from_data",
    "parse_obstacles",
    "point_margins",
    "segment_margins",
]

Array = npt.NDArray[np.float64]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_SEGMENT_ITERATIONS = 46  # golden-section steps: 0.618^46 ≈ 2.5e-10 of the segment


@dataclass(frozen=True, eq=False)
class Sphere:
    """A ball.

    Attributes:
        name: how errors and reports name it.
        centre: its centre in the world frame [m], (3,).
        radius: [m] (> 0).
        clearance: the distance the body keeps from its surface [m] (≥ 0).
        potential: its cells' value in the potential field (> 0).
    """

    name: str
    centre: Array
    radius: float
    clearance: float
    potential: float = 1.0

    def distance(self, points: npt.ArrayLike) -> Array:
        """Signed distance [m] of ``points`` (..., 3) from the surface."""
        p = np.asarray(points, dtype=np.float64)
        out: Array = np.linalg.norm(p - self.centre, axis=-1) - self.radius
        return out

    def segment_distance(self, a: npt.ArrayLike, b: npt.ArrayLike) -> Array:
        """Least signed distance [m] over the segments ``a``–``b`` (..., 3) (exact)."""
        A, B = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
        ab = B - A
        den = np.einsum("...i,...i->...", ab, ab)
        t = np.einsum("...i,...i->...", self.centre - A, ab) / np.where(den > 0, den, 1.0)
        t = np.clip(np.where(den > 0, t, 0.0), 0.0, 1.0)
        return self.distance(A + t[..., None] * ab)


@dataclass(frozen=True, eq=False)
class Box:
    """An oriented box.

    Attributes:
        name: how errors and reports name it.
        centre: its centre in the world frame [m], (3,).
        size: full edge lengths along its own x, y, z [m], (3,), each > 0.
        rotation: world ← box rotation, (3, 3).
        clearance: the distance the body keeps from its surface [m] (≥ 0).
        potential: its cells' value in the potential field (> 0).
    """

    name: str
    centre: Array
    size: Array
    rotation: Array
    clearance: float
    potential: float = 1.0

    def distance(self, points: npt.ArrayLike) -> Array:
        """Signed distance [m] of ``points`` (..., 3) from the surface (exact)."""
        p = np.asarray(points, dtype=np.float64)
        local = (p - self.centre) @ self.rotation  # box axes: Rᵀ (p − c), row-wise
        d = np.abs(local) - 0.5 * self.size
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=-1)
        inside = np.minimum(np.max(d, axis=-1), 0.0)
        out: Array = outside + inside
        return out

    def segment_distance(self, a: npt.ArrayLike, b: npt.ArrayLike) -> Array:
        """Least signed distance [m] over the segments ``a``–``b`` (..., 3).

        The signed distance of a convex solid is convex along a line, so golden-section
        search finds the minimum (to ~2.5e-10 of the segment's length in its parameter).
        """
        A, B = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
        ab = B - A
        lo = np.zeros(A.shape[:-1])
        hi = np.ones(A.shape[:-1])
        x1 = hi - _GOLDEN * (hi - lo)
        x2 = lo + _GOLDEN * (hi - lo)
        f1 = self.distance(A + x1[..., None] * ab)
        f2 = self.distance(A + x2[..., None] * ab)
        for _ in range(_SEGMENT_ITERATIONS):
            left = f1 <= f2  # the minimum lies in [lo, x2]
            hi = np.where(left, x2, hi)
            lo = np.where(left, lo, x1)
            x2n = np.where(left, x1, lo + _GOLDEN * (hi - lo))
            x1n = np.where(left, hi - _GOLDEN * (hi - lo), x2)
            fnew = self.distance(A + np.where(left, x1n, x2n)[..., None] * ab)
            f1, f2 = np.where(left, fnew, f2), np.where(left, f1, fnew)
            x1, x2 = x1n, x2n
        ends = np.minimum(self.distance(A), self.distance(B))
        out: Array = np.minimum(np.minimum(f1, f2), ends)
        return out


@dataclass(frozen=True, eq=False)
class HalfSpace:
    """The solid below a plane — the desk: the free side is ``normal · p ≥ height``.

    Attributes:
        name: how errors and reports name it.
        normal: unit normal pointing to the free side, (3,).
        height: the plane's offset along the normal [m].
        clearance: the distance the body keeps from the plane [m] (≥ 0).
        potential: its cells' value in the potential field (> 0).
    """

    name: str
    normal: Array
    height: float
    clearance: float
    potential: float = 1.0

    def distance(self, points: npt.ArrayLike) -> Array:
        """Signed distance [m] of ``points`` (..., 3) from the plane (exact)."""
        p = np.asarray(points, dtype=np.float64)
        out: Array = p @ self.normal - self.height
        return out

    def segment_distance(self, a: npt.ArrayLike, b: npt.ArrayLike) -> Array:
        """Least signed distance [m] over the segments ``a``–``b`` (exact: an endpoint)."""
        out: Array = np.minimum(self.distance(a), self.distance(b))
        return out


Obstacle = Sphere | Box | HalfSpace
"""Any obstacle (all have ``name``, ``clearance``, ``potential``, ``distance``,
``segment_distance``)."""


def point_margins(
    obstacles: Sequence[Obstacle], points: npt.ArrayLike, radius: float = 0.0
) -> Array:
    """Each obstacle's margin at ``points``: signed distance − radius − clearance [m].

    Returns:
        Shape ``(len(obstacles), ...)``; ≥ 0 where a ball of ``radius`` at the point keeps
        the obstacle's clearance.
    """
    p = np.asarray(points, dtype=np.float64)
    if not obstacles:
        return np.zeros((0, *p.shape[:-1]))
    return np.stack([o.distance(p) - radius - o.clearance for o in obstacles])


def segment_margins(
    obstacles: Sequence[Obstacle],
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    radius: npt.ArrayLike = 0.0,
) -> Array:
    """Each obstacle's margin for the capsules ``a``–``b`` of ``radius`` [m].

    Returns:
        Shape ``(len(obstacles), ...)``: least signed distance over the segment − radius −
        clearance [m]; ≥ 0 where the capsule keeps the clearance.
    """
    A = np.asarray(a, dtype=np.float64)
    r = np.asarray(radius, dtype=np.float64)
    if not obstacles:
        return np.zeros((0, *A.shape[:-1]))
    return np.stack([o.segment_distance(A, b) - r - o.clearance for o in obstacles])


def nearest_obstacle(margins: Array) -> tuple[int, Array]:
    """The worst obstacle and its margins: ``(index, margins[index])`` of the least minimum."""
    k = int(np.argmin(margins.reshape(margins.shape[0], -1).min(axis=1)))
    return k, margins[k]


# ---------------------------------------------------------------------------- parsing

_COMMON = ("name", "type", "clearance", "potential")
_KEYS = {
    "box": (*_COMMON, "centre", "center", "size", "yaw", "rpy"),
    "sphere": (*_COMMON, "centre", "center", "radius"),
    "plane": (*_COMMON, "normal", "height"),
}
_TYPES = ", ".join(_KEYS)


_LARGEST = 1000.0  # [m] (or rad): no rig's workspace is a kilometre; larger is a typo


def _quantity(doc: ConfigDocument, path: KeyPath, kind: str) -> float:
    try:
        x = parse_quantity(doc.get(path), kind, where="value")
    except ValueError as exc:
        raise doc.error(path, str(exc)) from None
    if abs(x) > _LARGEST:
        unit = "rad" if kind == "angle" else "m"
        raise doc.error(path, f"must be within ±{_LARGEST:g} {unit} (got {x:.6g})")
    return x


def _vector(doc: ConfigDocument, path: KeyPath, kind: str, what: str) -> Array:
    value = doc.get(path)
    if not isinstance(value, list) or len(value) != 3:
        raise doc.error(path, f"must be {what}: a list of 3 values (got {value!r})")
    return np.array([_quantity(doc, (*path, i), kind) for i in range(3)])


def _rotation_rpy(roll: float, pitch: float, yaw: float) -> Array:
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    out: Array = Rz @ Ry @ Rx
    return out


def _positive(doc: ConfigDocument, path: KeyPath, kind: str, what: str) -> float:
    x = _quantity(doc, path, kind)
    if not x > 0.0:
        raise doc.error(path, f"{what} must be > 0 (got {x:.6g})")
    return x


def _one(doc: ConfigDocument, path: KeyPath, index: int) -> Obstacle:
    spec = doc.get(path)
    if not isinstance(spec, dict):
        raise doc.error(
            path, f"must be a mapping with a type ({_TYPES}) and a clearance (got {spec!r})"
        )
    kind = spec.get("type")
    if not isinstance(kind, str) or kind not in _KEYS:
        where = (*path, "type") if "type" in spec else path
        raise doc.error(where, f"needs a type: one of {_TYPES} (got {kind!r})")
    for key in spec:
        if key not in _KEYS[kind]:
            raise doc.error(
                (*path, str(key)),
                f"unknown key for a {kind}; expected one of: {', '.join(_KEYS[kind])}",
            )
    name = spec.get("name", f"obstacle {index}")
    if not isinstance(name, str) or not name:
        raise doc.error((*path, "name"), f"must be a non-empty string (got {name!r})")
    if "clearance" not in spec:
        raise doc.error(
            path, f"{kind} {name!r} needs a clearance [m] (e.g. clearance: 10 mm; 0 allowed)"
        )
    clearance = _quantity(doc, (*path, "clearance"), "length")
    if clearance < 0.0:
        raise doc.error((*path, "clearance"), f"must be ≥ 0 (got {clearance:.6g} m)")
    potential = 1.0
    if "potential" in spec:
        value = spec["potential"]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise doc.error((*path, "potential"), f"must be a number > 0 (got {value!r})")
        potential = float(value)
        if not (math.isfinite(potential) and potential > 0.0):
            raise doc.error((*path, "potential"), f"must be a number > 0 (got {value!r})")
    if kind == "plane":
        normal = (
            _vector(doc, (*path, "normal"), "length", "the plane's normal")
            if "normal" in spec
            else np.array([0.0, 0.0, 1.0])
        )
        norm = float(np.linalg.norm(normal))
        if not norm > 1e-9:
            raise doc.error((*path, "normal"), "must not be zero (e.g. [0, 0, 1] for a desk)")
        height = _quantity(doc, (*path, "height"), "length") if "height" in spec else 0.0
        return HalfSpace(name, normal / norm, height, clearance, potential)
    key = "centre" if "centre" in spec else "center"
    if key not in spec:
        raise doc.error(path, f"{kind} {name!r} needs a centre: [x, y, z] in the world frame")
    if "centre" in spec and "center" in spec:
        raise doc.error((*path, "center"), "give centre or center, not both")
    centre = _vector(doc, (*path, key), "length", "the centre [x, y, z]")
    if kind == "sphere":
        if "radius" not in spec:
            raise doc.error(path, f"sphere {name!r} needs a radius [m]")
        radius = _positive(doc, (*path, "radius"), "length", "the radius")
        return Sphere(name, centre, radius, clearance, potential)
    if "size" not in spec:
        raise doc.error(path, f"box {name!r} needs a size: [x, y, z] full edge lengths [m]")
    size = _vector(doc, (*path, "size"), "length", "the full edge lengths [x, y, z]")
    for i in range(3):
        if not size[i] > 0.0:
            raise doc.error((*path, "size", i), f"edge length must be > 0 (got {size[i]:.6g})")
    if "yaw" in spec and "rpy" in spec:
        raise doc.error((*path, "rpy"), "give yaw or rpy, not both")
    if "rpy" in spec:
        rpy = _vector(doc, (*path, "rpy"), "angle", "roll, pitch, yaw")
        rotation = _rotation_rpy(float(rpy[0]), float(rpy[1]), float(rpy[2]))
    elif "yaw" in spec:
        rotation = _rotation_rpy(0.0, 0.0, _quantity(doc, (*path, "yaw"), "angle"))
    else:
        rotation = np.eye(3)
    return Box(name, centre, size, rotation, clearance, potential)


def parse_obstacles(doc: ConfigDocument, path: KeyPath = ("obstacles",)) -> tuple[Obstacle, ...]:
    """The obstacles of a config's list at ``path`` (see the module docs for the format).

    Args:
        doc: the document (a rig config, or plain data wrapped by :func:`obstacles_from_data`).
        path: where the list is (``("obstacles",)`` in a rig config).

    Raises:
        ConfigError: ``file:line: obstacles[i].key: what — what to do`` (names repeated too).
    """
    data = doc.get(path) if path else doc.data
    if data is None:
        return ()
    if not isinstance(data, list):
        raise doc.error(
            path, f"must be a list of obstacles (box, sphere, plane) (got {type(data).__name__})"
        )
    out: list[Obstacle] = []
    for i in range(len(data)):
        obstacle = _one(doc, (*path, i), i)
        for other in out:
            if other.name == obstacle.name:
                raise doc.error(
                    (*path, i, "name"), f"obstacle name {obstacle.name!r} is used twice"
                )
        out.append(obstacle)
    return tuple(out)


def obstacles_from_data(data: Any, where: str = "request") -> tuple[Obstacle, ...]:
    """The obstacles of plain data (a list of dicts, e.g. from a JSON request).

    Args:
        data: the list (``None``: no obstacles).
        where: the name errors are reported under (no line numbers: the data has none).

    Raises:
        ConfigError: ``where: obstacles[i].key: what — what to do``.
    """
    return parse_obstacles(ConfigDocument(where, {"obstacles": data}, {}))
