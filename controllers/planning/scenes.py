"""Planar planning scenes (YAML) and the thesis' TRILHA scene shipped with the package.

A scene is a region, obstacles and two points — what TRILHA.C defined in its source and
wrote to OBSTAC.OUT — planned by :func:`plan_scene` into what TRILHA.OUT held (the path) and
VISUAL showed (a body moving along it, its long axis along the path)::

    scene: trilha
    plane: 0 m                         # the region is the plane z = plane
    bounds: {lower: [0, 0], upper: [1.0, 1.0]}
    resolution: 10 mm
    alpha: 1                           # cost α·P + β·D (8.2)
    beta: 1
    body_radius: 40 mm                 # the moving body's half length
    start: [0.1, 0.1]
    goal: [0.9, 0.9]
    max_speed: 0.25 m/s
    max_acceleration: 0.5              # [m/s²]
    obstacles: [...]                   # as in a rig config (:mod:`.obstacles`)
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import numpy as np
import numpy.typing as npt

from ..config_source import ConfigDocument, ConfigError, KeyPath, load_yaml_text, parse_quantity
from .grid import Grid
from .obstacles import Obstacle, parse_obstacles
from .point_path import PointPlan, plan_point_path

__all__ = ["Scene", "load_scene_text", "plan_scene", "trilha", "trilha_text"]

Array = npt.NDArray[np.float64]
_KEYS = (
    "scene", "plane", "bounds", "resolution", "alpha", "beta", "body_radius", "start", "goal",
    "max_speed", "max_acceleration", "obstacles", "method",
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class Scene:
    """A planar scene.

    Attributes:
        name: the scene's name.
        grid: the region's grid (2-D, in the plane).
        obstacles: the obstacles.
        start: the start point [m], (3,) in the plane.
        goal: the goal point [m].
        body_radius: the moving body's half length [m].
        alpha: the potential's weight.
        beta: the length's weight.
        max_speed: [m/s].
        max_acceleration: [m/s²].
        method: the potential's solver.
    """

    name: str
    grid: Grid
    obstacles: tuple[Obstacle, ...]
    start: Array
    goal: Array
    body_radius: float
    alpha: float
    beta: float
    max_speed: float
    max_acceleration: float
    method: str


def _q(doc: ConfigDocument, path: KeyPath, kind: str, default: float | None = None) -> float:
    if default is not None and path[-1] not in doc.data:
        return default
    try:
        return parse_quantity(doc.get(path), kind, where="value")
    except ValueError as exc:
        raise doc.error(path, str(exc)) from None


def _point2(doc: ConfigDocument, path: KeyPath, plane: float) -> Array:
    value = doc.get(path)
    if not isinstance(value, list) or len(value) != 2:
        raise doc.error(path, f"must be [x, y] in the plane (got {value!r})")
    return np.array([_q(doc, (*path, 0), "length"), _q(doc, (*path, 1), "length"), plane])


def load_scene_text(text: str, file: str = "<scene>") -> Scene:
    """Parse a scene (see the module docs).

    Raises:
        ConfigError: ``file:line: key: what — what to do``.
    """
    doc = load_yaml_text(text, file)
    if not isinstance(doc.data, dict):
        raise ConfigError(file, 0, "(top level)", "a scene is a mapping (scene:, bounds:, ...)")
    for key in doc.data:
        if key not in _KEYS:
            raise doc.error((str(key),), f"unknown key; expected one of: {', '.join(_KEYS)}")
    for key in ("scene", "bounds", "start", "goal"):
        if key not in doc.data:
            raise doc.error((), f"missing {key!r}")
    plane = _q(doc, ("plane",), "length", 0.0)
    bounds = doc.get(("bounds",))
    if not isinstance(bounds, dict) or set(bounds) != {"lower", "upper"}:
        raise doc.error(("bounds",), "must be {lower: [x, y], upper: [x, y]}")
    lo = _point2(doc, ("bounds", "lower"), plane)
    hi = _point2(doc, ("bounds", "upper"), plane)
    if not np.all(lo[:2] < hi[:2]):
        raise doc.error(("bounds", "upper"), "must be above lower in x and y")
    spacing = _q(doc, ("resolution",), "length", 0.01)
    if not spacing > 0.0:
        raise doc.error(("resolution",), "must be > 0")
    grid = Grid.covering(lo, hi, spacing, dim=2)
    out = []
    for key, kind, default in (
        ("alpha", "length", 1.0),
        ("beta", "length", 1.0),
        ("body_radius", "length", 0.0),
        ("max_speed", "velocity", 0.25),
        ("max_acceleration", "length", 0.5),
    ):
        x = _q(doc, (key,), kind, default)
        if x < 0.0 or (x == 0.0 and key in ("beta", "max_speed", "max_acceleration")):
            raise doc.error((key,), f"must be {'≥' if key in ('alpha', 'body_radius') else '>'} 0")
        out.append(x)
    method = doc.data.get("method", "auto")
    return Scene(
        str(doc.data["scene"]),
        grid,
        parse_obstacles(doc),
        _point2(doc, ("start",), plane),
        _point2(doc, ("goal",), plane),
        out[2],
        out[0],
        out[1],
        out[3],
        out[4],
        str(method),
    )


def plan_scene(scene: Scene) -> PointPlan:
    """The scene's path, timed (:func:`~.point_path.plan_point_path`)."""
    return plan_point_path(
        scene.grid, scene.obstacles, scene.start, scene.goal, radius=scene.body_radius,
        alpha=scene.alpha, beta=scene.beta, method=scene.method, max_speed=scene.max_speed,
        max_acceleration=scene.max_acceleration, blend=0.1, step=0.005,
    )  # fmt: skip


def trilha_text() -> tuple[str, str]:
    """The shipped TRILHA scene's text and the name errors are reported under."""
    path = resources.files("motiond.controllers.planning.examples") / "trilha.yaml"
    return path.read_text(encoding="utf-8"), "planning/examples/trilha.yaml"


def trilha() -> Scene:
    """The thesis' TRILHA scene (``examples/trilha.yaml``)."""
    return load_scene_text(*trilha_text())
