"""The grid potential: discrete harmonic closed forms, the Laplacian vanishing in free cells,
every method agreeing, and descent from every free cell reaching the goal (no local minima)."""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import pytest

from motiond.controllers.planning.grid import Grid, blocked_cells
from motiond.controllers.planning.obstacles import Box, Sphere
from motiond.controllers.planning.potential import relax_potential
from motiond.controllers.planning.scenes import trilha


def _mean_of_neighbours(P: np.ndarray, bound: float) -> np.ndarray:
    """Each cell's neighbours' mean, by explicit shifts (off-grid neighbours at ``bound``)."""
    d = P.ndim
    out = np.zeros_like(P)
    for ax in range(d):
        up = np.full_like(P, bound)
        down = np.full_like(P, bound)
        src = [slice(None)] * d
        dst = [slice(None)] * d
        src[ax], dst[ax] = slice(1, None), slice(0, -1)
        up[tuple(dst)] = P[tuple(src)]  # neighbour at +1
        down[tuple(src)] = P[tuple(dst)]  # neighbour at −1
        out += up + down
    mean: np.ndarray = out / (2 * d)
    return mean


def _rim(shape: tuple[int, ...]) -> np.ndarray:
    rim = np.zeros(shape, dtype=bool)
    for ax in range(len(shape)):
        for end in (0, -1):
            sl: list[slice | int] = [slice(None)] * len(shape)
            sl[ax] = end
            rim[tuple(sl)] = True
    return rim


HARMONIC: dict[int, Callable[..., np.ndarray]] = {
    2: lambda i, j: i * i - j * j + 3.0 * i - 2.0 * j + 0.5 * i * j,
    3: lambda i, j, k: i * i + j * j - 2.0 * k * k + i * k - j,
}


@pytest.mark.parametrize(
    ("shape", "method"),
    [
        ((40, 30), "direct"),
        ((40, 30), "multigrid"),
        ((40, 30), "cg"),
        ((24, 20), "gauss_seidel"),
        ((14, 12, 10), "multigrid"),
        ((14, 12, 10), "direct"),
    ],
)
def test_a_discrete_harmonic_function_is_reproduced_exactly(
    shape: tuple[int, ...], method: str
) -> None:
    """``x² − y² + …`` satisfies the 5-/7-point mean property exactly: held on the rim (the
    goal one rim cell at its value), every method must give it inside."""
    f = HARMONIC[len(shape)](*np.indices(shape).astype(float))
    rim = _rim(shape)
    goal = tuple(0 for _ in shape)
    field = relax_potential(
        rim, f, goal, goal_potential=float(f[goal]), method=method,
        tolerance=1e-11 if method == "gauss_seidel" else 1e-13, max_iterations=5_000,
        omega=1.8 if method == "gauss_seidel" else 1.0,
    )  # fmt: skip
    scale = float(np.max(np.abs(f)))
    assert np.max(np.abs(field.values - f)) <= 1e-9 * scale
    assert field.converged


def _trilha_held() -> tuple[np.ndarray, tuple[int, ...]]:
    scene = trilha()
    blocked, _, _ = blocked_cells(scene.grid, scene.obstacles, scene.body_radius)
    goal = scene.grid.nearest(scene.goal)
    assert goal is not None
    return blocked, goal


@pytest.mark.parametrize("method", ["direct", "multigrid", "cg"])
def test_the_laplacian_vanishes_in_every_free_cell_of_trilha(method: str) -> None:
    held, goal = _trilha_held()
    field = relax_potential(held, np.ones(held.shape), goal, method=method)
    free = ~field.held
    residual = field.values - _mean_of_neighbours(field.values, 1.0)
    assert np.max(np.abs(residual[free])) < 1e-9
    assert field.residual == pytest.approx(np.max(np.abs(residual[free])), abs=1e-12)
    assert np.all(field.values[field.held & ~held] == 0.0)  # the goal
    assert np.all(field.values[held] == 1.0)  # obstacles keep their value


def test_every_method_gives_the_same_field() -> None:
    held, goal = _trilha_held()
    ref = relax_potential(held, np.ones(held.shape), goal, method="direct").values
    for method, tol in (("multigrid", 1e-8), ("cg", 1e-8)):
        got = relax_potential(held, np.ones(held.shape), goal, method=method).values
        assert np.max(np.abs(got - ref)) < tol, method
    small = np.zeros((30, 30), dtype=bool)
    small[10:20, 12:14] = True
    direct = relax_potential(small, np.ones(small.shape), (2, 2), method="direct")
    gs = relax_potential(
        small, np.ones(small.shape), (2, 2), method="gauss_seidel", tolerance=1e-13,
        max_iterations=20_000,
    )  # fmt: skip
    assert gs.converged
    assert gs.iterations > 100
    assert np.max(np.abs(gs.values - direct.values)) < 1e-9  # … but it gets there


def _descends_to_goal(values: np.ndarray, free: np.ndarray, goal: tuple[int, ...]) -> None:
    """From every free cell, stepping to the lowest 2·d neighbour reaches the goal.

    ``values`` is what is descended: −attraction = P − top, the potential with the precision
    it keeps far from the goal (P itself rounds to the obstacles' value there).  Every free
    cell but the goal having a strictly lower usable neighbour is the same statement (a
    strictly decreasing walk on finitely many cells ends, and only at the goal); the walk
    itself is also taken from a sample of cells."""
    d = values.ndim
    usable = free.copy()
    usable[goal] = True
    v = np.where(usable, values, np.inf)
    padded = np.pad(v, 1, constant_values=np.inf)
    lowest = np.full(values.shape, np.inf)
    core = [slice(1, -1)] * d
    for ax in range(d):
        for s in (-1, 1):
            sl = list(core)
            sl[ax] = slice(1 + s, padded.shape[ax] - 1 + s)
            lowest = np.minimum(lowest, padded[tuple(sl)])
    others = free.copy()
    others[goal] = False
    stuck = others & ~(lowest < values)
    assert not stuck.any(), f"local minima at {np.argwhere(stuck)[:5].tolist()}"
    rng = np.random.default_rng(7)
    cells = np.argwhere(others)
    offsets = [np.eye(d, dtype=int)[ax] * s for ax in range(d) for s in (-1, 1)]
    for start in cells[rng.choice(len(cells), size=min(25, len(cells)), replace=False)]:
        cell = tuple(int(x) for x in start)
        for _ in range(values.size):
            if cell == goal:
                break
            nbs = [tuple(int(x) for x in np.add(cell, o)) for o in offsets]
            nbs = [n for n in nbs if all(0 <= x < m for x, m in zip(n, v.shape, strict=True))]
            cell = min(nbs, key=lambda n: v[n])
        assert cell == goal


def test_descending_from_every_free_cell_of_trilha_reaches_the_goal() -> None:
    held, goal = _trilha_held()
    field = relax_potential(held, np.ones(held.shape), goal, method="direct")
    free = ~field.held
    # every free cell here is connected to the goal (the scene is one region)
    _descends_to_goal(-field.attraction, free, goal)
    assert np.all(field.attraction[free] > 0.0)
    assert field.values == pytest.approx(1.0 - field.attraction, abs=1e-15)
    # and the potential keeps between the goal's and the obstacles' (maximum principle)
    assert float(field.values[free].min()) > 0.0
    assert float(field.values[free].max()) <= 1.0


def _room() -> tuple[Grid, tuple[Box, Sphere]]:
    grid = Grid.covering([0, 0, 0], [0.3, 0.3, 0.3], 0.0125)
    return grid, (
        Box("wall", np.array([0.15, 0.12, 0.15]), np.array([0.04, 0.24, 0.3]), np.eye(3), 0.0),
        Sphere("ball", np.array([0.22, 0.22, 0.1]), 0.04, 0.0),
    )


def test_descending_works_in_3d() -> None:
    grid, obstacles = _room()
    blocked, _, _ = blocked_cells(grid, obstacles, 0.0)
    goal = grid.nearest([0.27, 0.03, 0.15])
    assert goal is not None
    field = relax_potential(blocked, np.ones(grid.shape), goal, method="multigrid", tolerance=1e-12)
    residual = field.values - _mean_of_neighbours(field.values, 1.0)
    assert np.max(np.abs(residual[~field.held])) < 1e-10
    _descends_to_goal(-field.attraction, ~field.held, goal)
    assert field.iterations < 40  # the multigrid preconditioner works (plain CG: hundreds)


def test_a_higher_obstacle_potential_raises_the_field_around_it() -> None:
    """Per-obstacle potentials (ch. 8: a higher potential keeps the actor further away): the
    field is the sum of each held set's harmonic measure times its value, so raising the
    ball's value raises P everywhere free, most near the ball — the cost αP then steers
    paths away from it.  (A descent of P can then end on a lower obstacle, not the goal:
    the no-local-minimum guarantee is for one value on every held cell but the goal.)"""
    grid, obstacles = _room()
    blocked, _, nearest = blocked_cells(grid, obstacles, 0.0)
    goal = grid.nearest([0.27, 0.03, 0.15])
    assert goal is not None
    one = relax_potential(blocked, np.ones(grid.shape), goal, tolerance=1e-13)
    values = np.where(blocked, np.array([1.0, 3.0])[np.maximum(nearest, 0)], 1.0)
    three = relax_potential(blocked, values, goal, tolerance=1e-13)
    free = ~one.held
    rise = three.values - one.values
    assert np.all(rise[free] > 0.0)
    centres = grid.centres()[free]
    near_ball = np.linalg.norm(centres - obstacles[1].centre, axis=1) < 0.07
    assert rise[free][near_ball].mean() > 5.0 * rise[free][~near_ball].mean()


def test_bad_requests_are_refused() -> None:
    held = np.zeros((5, 5), dtype=bool)
    with pytest.raises(ValueError, match="unknown method"):
        relax_potential(held, held, (1, 1), method="jacobi")
    with pytest.raises(ValueError, match="off the grid"):
        relax_potential(held, held, (5, 1))
    with pytest.raises(ValueError, match="2-D or 3-D"):
        relax_potential(np.zeros(5, dtype=bool), np.zeros(5), (1,))


def test_the_iteration_budget_is_honoured() -> None:
    held = np.zeros((60, 60), dtype=bool)
    field = relax_potential(held, held, (3, 3), method="gauss_seidel", max_iterations=7)
    assert field.iterations == 7
    assert not field.converged
    field = relax_potential(held, held, (3, 3), method="cg", max_iterations=3)
    assert field.iterations == 3
    assert not field.converged


def test_all_neighbour_offsets_exist() -> None:
    # a guard for the descent helper: 2·d offsets in 2-D and 3-D
    for d in (2, 3):
        offs = [o for o in itertools.product((-1, 0, 1), repeat=d) if sum(map(abs, o)) == 1]
        assert len(offs) == 2 * d
