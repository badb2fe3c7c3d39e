"""Benchmark: the potential-field planner (thesis ch. 8, issue 15 point 2).

Prints JSON:

* the grid potential relaxed on a 128² grid (the TRILHA region at 128 cells a side; target
  ≤ 50 ms) by each method — SuperLU direct, CG with the aggregation multigrid, plain CG, and
  the thesis' Gauss–Seidel (as SOR, ω = 1.9, a reference) — and on a 64³ grid (a room with a
  wall, a box and a ball; target ≤ 1 s) by multigrid and plain CG: wall-clock median and CPU
  time of ``relax_potential``, iterations and the Laplace residual (max |P − mean of
  neighbours| over the free cells);
* the TRILHA scene planned (search, shaping, timing);
* whole L-3 plans around the desk and the block of ``configs/arm.yaml`` within the soft
  limits (from a raised pose and from home to behind the block; from home to the desk's
  front, ``motionctl plan``'s example): time, grid, re-searches, length, duration, the body's
  worst margin.

OpenBLAS's threads are pinned to 1 before numpy loads (``OPENBLAS_NUM_THREADS``, unless
set): on a shared 2-core host its worker threads spin against the other processes and made
CG's vector products 10× slower (14 ms for a 12 000-value dot product).  The daemon's planner
worker should run the same way.

Run: ``python tests/bench/bench_potential.py`` (about a minute).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import json
import platform
import statistics
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from motiond.controllers.config_source import load_yaml_text, parse_quantity
from motiond.controllers.local import load_kinematics
from motiond.controllers.motion.base import JointLimits
from motiond.controllers.planning.grid import Grid, blocked_cells
from motiond.controllers.planning.obstacles import Box, Sphere, parse_obstacles
from motiond.controllers.planning.path_plan import plan_path
from motiond.controllers.planning.potential import PotentialField, relax_potential
from motiond.controllers.planning.scenes import plan_scene, trilha

ARM = Path(__file__).resolve().parents[2] / "configs" / "arm.yaml"


def _timed(fn: Callable[[], Any], repeats: int) -> tuple[Any, float, float]:
    """(last result, median wall [s], median CPU [s]) over ``repeats`` calls."""
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return out, statistics.median(walls), statistics.median(cpus)


def _field(f: PotentialField, wall: float, cpu: float, target: float | None) -> dict[str, Any]:
    out: dict[str, Any] = {
        "ms": round(1e3 * wall, 1),
        "cpu_ms": round(1e3 * cpu, 1),
        "iterations": f.iterations,
        "residual": f.residual,
        "converged": f.converged,
    }
    if target is not None:
        out["target_ms"] = target
        out["met"] = 1e3 * wall <= target
        out["met_in_cpu_time"] = 1e3 * cpu <= target  # what a host shared with others hides
    return out


def grid_2d() -> dict[str, Any]:
    scene = trilha()
    grid = Grid.covering([0.0, 0.0, 0.0], [1.0, 1.0, 0.0], 1.0 / 127, dim=2)
    blocked, _, _ = blocked_cells(grid, scene.obstacles, scene.body_radius)
    goal = grid.nearest(scene.goal)
    assert goal is not None
    ones = np.ones(grid.shape)
    out: dict[str, Any] = {"shape": list(grid.shape), "free": int((~blocked).sum())}
    for method, repeats, target in (
        ("direct", 7, 50.0),
        ("multigrid", 7, 50.0),
        ("cg", 5, None),
    ):
        f, wall, cpu = _timed(partial(relax_potential, blocked, ones, goal, method=method), repeats)
        out[method] = _field(f, wall, cpu, target)
    f, wall, cpu = _timed(
        lambda: relax_potential(
            blocked, ones, goal, method="gauss_seidel", omega=1.9, tolerance=1e-10,
            max_iterations=20_000,
        ),
        1,
    )  # fmt: skip
    out["gauss_seidel_sor_1.9"] = _field(f, wall, cpu, None)
    return out


def grid_3d() -> dict[str, Any]:
    grid = Grid.covering([0.0, 0.0, 0.0], [0.63, 0.63, 0.63], 0.01)
    obstacles = (
        Box("wall", np.array([0.3, 0.25, 0.315]), np.array([0.04, 0.5, 0.63]), np.eye(3), 0.01),
        Box("box", np.array([0.48, 0.45, 0.15]), np.array([0.12, 0.12, 0.3]), np.eye(3), 0.01),
        Sphere("ball", np.array([0.15, 0.45, 0.45]), 0.08, 0.01),
    )
    blocked, _, _ = blocked_cells(grid, obstacles, 0.0)
    goal = grid.nearest([0.55, 0.08, 0.3])
    assert goal is not None
    ones = np.ones(grid.shape)
    out: dict[str, Any] = {"shape": list(grid.shape), "free": int((~blocked).sum())}
    f, wall, cpu = _timed(lambda: relax_potential(blocked, ones, goal, method="multigrid"), 3)
    out["multigrid"] = _field(f, wall, cpu, 1000.0)
    f, wall, cpu = _timed(lambda: relax_potential(blocked, ones, goal, method="cg"), 1)
    out["cg"] = _field(f, wall, cpu, None)
    return out


def trilha_plan() -> dict[str, Any]:
    scene = trilha()
    plan, wall, cpu = _timed(lambda: plan_scene(scene), 3)
    return {
        "ms": round(1e3 * wall, 1),
        "cpu_ms": round(1e3 * cpu, 1),
        "grid": list(scene.grid.shape),
        "length_m": round(plan.timed.path.length, 4),
        "corners": len(plan.search.corners),
        "duration_s": round(plan.timed.duration, 2),
        "potential_method": plan.search.potential.method,
    }


def _soft_limits(doc: Any, names: tuple[str, ...]) -> JointLimits:
    lo, hi, vel, acc = [], [], [], []
    for name in names:
        j = doc.data["joints"][name]
        margin = parse_quantity(j["margin"], "angle")
        lim = j["limits"]
        lo.append(parse_quantity(lim["min"], "angle") + margin)
        hi.append(parse_quantity(lim["max"], "angle") - margin)
        vel.append(parse_quantity(lim["velocity"], "angular_velocity"))
        acc.append(parse_quantity(lim["acceleration"], "angular_acceleration"))
    return JointLimits.build(names, lo, hi, vel, acc)


def arm_plan(start_deg: tuple[float, ...], goal: tuple[float, float, float]) -> dict[str, Any]:
    doc = load_yaml_text(ARM.read_text(), str(ARM))
    model = load_kinematics(doc, name="arm")
    obstacles = parse_obstacles(doc)
    limits = _soft_limits(doc, ("waist", "shoulder", "elbow", "wrist_pitch", "wrist_roll"))
    start = np.radians([*start_deg, 0.0])
    plan, wall, cpu = _timed(
        lambda: plan_path(model, "tool", start, goal, obstacles, limits=limits), 3
    )
    r = plan.report
    return {
        "from_q_deg": list(start_deg),
        "goal_m": list(goal),
        "obstacles": [o.name for o in obstacles],
        "ms": round(1e3 * wall, 1),
        "cpu_ms": round(1e3 * cpu, 1),
        "grid": list(r.grid.shape),
        "free_cells": r.free_cells,
        "potential": {
            "method": r.potential.method,
            "iterations": r.potential.iterations,
            "residual": r.potential.residual,
        },
        "re_searches": r.repairs,
        "length_m": round(r.length, 4),
        "corners": len(r.corners),
        "ik_samples": r.ik_samples,
        "path_error_mm": round(1e3 * r.path_error, 4),
        "body_margin_mm": round(1e3 * r.body.margin, 2) if r.body else None,
        "closest": f"{r.body.capsule} / {r.body.obstacle}" if r.body else None,
        "checked_configurations": r.checks,
        "duration_s": round(plan.duration, 2),
    }


def main() -> dict[str, Any]:
    return {
        "host": platform.node(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "grid_128x128": grid_2d(),
        "grid_64x64x64": grid_3d(),
        "trilha": trilha_plan(),
        "arm_around_the_block": arm_plan((0, -45, 70, 0, 0), (0.13, -0.18, 0.10)),
        "arm_from_home_around_the_block": arm_plan((0, -80, 80, 40, 0), (0.13, -0.18, 0.10)),
        "arm_from_home_to_the_desk_front": arm_plan((0, -80, 80, 40, 0), (0.2, 0.0, 0.1)),
    }


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
