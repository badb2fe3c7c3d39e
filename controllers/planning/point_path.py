"""A point's (or a ball's) path through a grid around obstacles: ch. 8's method end to end.

:func:`search_path` is steps 1–3 of the planner (held cells, harmonic potential, cheapest
path, shortcut, rounded, splined and re-checked); :func:`plan_point_path` adds the timing, for
a free body such as the TRILHA scene's (:mod:`.scenes`).  The rig planner
(:mod:`.path_plan`) uses :func:`search_path` for its frame and then follows the path with
the joints.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from motiond.controllers.motion.base import MotionError

from .graph_search import shortest_path
from .grid import Grid, blocked_cells
from .obstacles import Obstacle, point_margins
from .path_shape import (
    TAU,
    CartesianPath,
    TimedPath,
    clearance_check,
    fastest_timing,
    min_jerk,
    round_corners,
    shortcut,
    stretch_duration,
)
from .potential import PotentialField, relax_potential

__all__ = ["GridPath", "PointPlan", "attach", "plan_point_path", "search_path"]

Array = npt.NDArray[np.float64]
Mask = npt.NDArray[np.bool_]
Index = tuple[int, ...]


def mm(x: float) -> str:
    """``0.0123`` → ``"12.3 mm"``."""
    return f"{1000.0 * x:.1f} mm"


def xyz(p: npt.ArrayLike) -> str:
    """A point as ``[x, y, z] m`` with mm resolution."""
    return "[" + ", ".join(f"{v:.3f}" for v in np.asarray(p).reshape(-1)) + "] m"


def attach(
    grid: Grid, free: Mask, point: Array, obstacles: Sequence[Obstacle], radius: float, what: str
) -> Index:
    """The free cell nearest ``point`` [m] that a clear straight segment joins to it.

    Raises:
        MotionError: when no free cell nearby can be reached in a straight line.
    """
    check = clearance_check(obstacles, radius)
    cell = grid.nearest(point)
    if cell is not None and free[cell] and check(point[None], grid.point(cell)[None])[0]:
        return cell
    idx = np.argwhere(free)
    if idx.size == 0:
        raise MotionError(f"no free cell in the grid for the {what}: the obstacles fill it")
    centres = grid.points(idx)
    order = np.argsort(np.linalg.norm(centres - point, axis=1))[:64]
    ok = check(np.broadcast_to(point, (order.size, 3)), centres[order])
    if not np.any(ok):
        raise MotionError(
            f"the {what} {xyz(point)} is boxed in: no clear straight way from it to the free "
            f"cells nearby (grid spacing {mm(grid.spacing)}) — move it away from the obstacles"
        )
    return tuple(int(x) for x in idx[order[int(np.argmax(ok))]])


@dataclass(frozen=True, eq=False)
class GridPath:
    """Steps 1–3 of the planner.

    Attributes:
        grid: the grid.
        free: the cells the point may occupy.
        start_cell: the cell the start joins.
        goal_cell: the cell the goal joins (held at 0 in the potential).
        potential: the relaxed field.
        grid_path: the search's cells' centres [m], (K, 3).
        cost: the search's cost ∫(αP + β) ds [m].
        corners: the shortcut polyline's corners [m] (start and goal included).
        path: the smoothed path.
    """

    grid: Grid
    free: Mask
    start_cell: Index
    goal_cell: Index
    potential: PotentialField
    grid_path: Array
    cost: float
    corners: Array
    path: CartesianPath


def search_path(
    grid: Grid,
    obstacles: Sequence[Obstacle],
    start: Array,
    goal: Array,
    *,
    radius: float = 0.0,
    alpha: float = 1.0,
    beta: float = 1.0,
    method: str = "auto",
    blend: float = 0.05,
    step: float = 0.002,
    extra_held: Mask | None = None,
    extra_radius: float = 0.0,
    what: str = "the point",
) -> GridPath:
    """The smoothed cheapest path of a ball of ``radius`` [m] from ``start`` to ``goal`` [m].

    Args:
        grid: the grid (2-D: ``start`` and ``goal`` lie in its plane).
        obstacles: the obstacles; cells within clearance + radius (+ half a cell diagonal)
            of one are held at its potential.
        start: the start point [m], (3,).
        goal: the goal point [m], (3,).
        radius: the ball's radius [m].
        alpha: the potential's weight in ∫(αP + β) ds.
        beta: the length's weight.
        method: the potential's solver.
        blend: the largest corner cut-back [m].
        step: the dense path's spacing [m].
        extra_held: more cells the point may not use (held at potential 1: out of reach,
            barred after a clash).
        extra_radius: more room [m] the path keeps from the obstacles than ``radius``
            (except where it joins the start and goal).
        what: how messages name the point.

    Raises:
        MotionError: no path, or start/goal boxed in.
    """
    # the search and the shaping keep a slack of a quarter step more than the clearance, so
    # that the spline through the dense points passes the final check (half a sample gap)
    slack = 0.25 * step
    inflated = radius + slack + extra_radius
    blocked, _, nearest = blocked_cells(grid, obstacles, inflated)
    held = blocked if extra_held is None else blocked | extra_held
    potentials = np.array([o.potential for o in obstacles] or [1.0])
    held_values = np.where(blocked, potentials[np.maximum(nearest, 0)], 1.0)
    free = ~held
    s_cell = attach(grid, free, start, obstacles, radius, "start")
    g_cell = attach(grid, free, goal, obstacles, radius, "goal")
    field_ = relax_potential(held, held_values, g_cell, method=method, max_iterations=2_000)
    cells, cost = shortest_path(
        free, s_cell, g_cell, spacing=grid.spacing, potential=field_.values, alpha=alpha,
        beta=beta,
    )  # fmt: skip
    if cells is None:
        names = ", ".join(o.name for o in obstacles) or "none"
        raise MotionError(
            f"no collision-free path for {what} from {xyz(start)} to {xyz(goal)} within the "
            f"grid at {xyz(grid.origin)}, {grid.shape} cells of {mm(grid.spacing)} (obstacles: "
            f"{names}) — widen the grid's margin or bounds, or choose another goal"
        )
    centres = grid.points(np.array(cells, dtype=np.intp))
    polyline = np.vstack([start, centres, goal])
    distinct = np.linalg.norm(np.diff(polyline, axis=0), axis=1) > 1e-12
    polyline = polyline[np.concatenate([[True], distinct])]
    corners = shortcut(polyline, clearance_check(obstacles, inflated))
    path = CartesianPath(round_corners(corners, obstacles, inflated, step=step, blend=blend))
    L = path.length
    pts = path.position(np.linspace(0.0, L, max(2, math.ceil(L / (0.25 * step)) + 1)))
    gap = float(np.max(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    pm = point_margins(obstacles, pts, radius)
    if pm.size and float(pm.min()) < 0.5 * gap:  # signed distance is 1-Lipschitz
        i = int(np.argmin(pm.min(axis=0)))
        raise MotionError(
            f"the smoothed path of {what} cuts a clearance at {xyz(pts[i])} (margin "
            f"{mm(float(pm.min()))}): plan with a finer resolution or a smaller blend"
        )
    return GridPath(grid, free, s_cell, g_cell, field_, centres, cost, corners, path)


@dataclass(frozen=True, eq=False)
class PointPlan:
    """A free body's timed path.

    Attributes:
        search: steps 1–3.
        timed: the path with the minimum-jerk law (:meth:`TimedPath.pose`: the body's long
            axis along the path).
    """

    search: GridPath
    timed: TimedPath


def plan_point_path(
    grid: Grid,
    obstacles: Sequence[Obstacle],
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    *,
    radius: float = 0.0,
    alpha: float = 1.0,
    beta: float = 1.0,
    method: str = "auto",
    max_speed: float = 0.25,
    max_acceleration: float = 0.5,
    duration: float | None = None,
    blend: float = 0.05,
    step: float = 0.002,
    timing: str = "fastest",
) -> PointPlan:
    """:func:`search_path`, then timed within ``max_speed`` [m/s] and ``max_acceleration``
    [m/s²] (tangential and centripetal), or over ``duration`` [s] when that is longer:
    ``timing="fastest"`` — the fastest speed profile (:mod:`.speed_profile`), or
    ``"min_jerk"`` — the minimum-jerk law, one duration for the whole path.

    Raises:
        MotionError: as :func:`search_path`; a start or goal off the grid's plane.
    """
    p0 = np.asarray(start, dtype=np.float64).reshape(-1)
    p1 = np.asarray(goal, dtype=np.float64).reshape(-1)
    for what, p in (("start", p0), ("goal", p1)):
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise MotionError(f"the {what} must be 3 finite numbers [m] (got {p.tolist()})")
        if grid.dim == 2 and abs(p[2] - grid.origin[2]) > 1e-9:
            raise MotionError(f"the {what} {xyz(p)} is off the grid's plane z = {grid.origin[2]}")
        if not grid.contains(p):
            raise MotionError(f"the {what} {xyz(p)} is off the grid")
    if timing not in ("fastest", "min_jerk"):
        raise MotionError(f"timing must be fastest or min_jerk (got {timing!r})")
    found = search_path(
        grid, obstacles, p0, p1, radius=radius, alpha=alpha, beta=beta, method=method,
        blend=blend, step=step,
    )  # fmt: skip
    path = found.path
    if timing == "fastest":
        # under the limits: the spline's parameter is chord length, not quite arc length
        # (|p'| ≈ 1, p'·p'' ≈ 0, the profile assumes both), and s̈ is constant over 1 mm cells
        profile = fastest_timing(path, 0.995 * max_speed, 0.98 * max_acceleration)
        if duration is not None and duration > profile.duration:
            profile = profile.slowed(duration / profile.duration)
        return PointPlan(found, TimedPath(path, profile.duration, profile))
    s_tau = path.length * min_jerk(TAU)[0]
    tv, ta = stretch_duration(
        path.derivative(s_tau, 1), path.derivative(s_tau, 2), max_speed, max_acceleration,
        path.length, vector=True,
    )  # fmt: skip
    return PointPlan(found, TimedPath(path, max(1.005 * max(tv, ta), duration or 0.0, 1e-3)))
