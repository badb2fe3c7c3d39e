"""Regular grids over a frame's workspace (2-D in a plane z = const, or 3-D), and occupancy.

Cells are addressed by integer indices ``(i, j)`` or ``(i, j, k)``; a cell's *centre* is
``origin + spacing · index`` on the grid's axes (world x, y[, z]).  A 2-D grid lies in the
plane ``z = origin[2]``: its centres are 3-D points with that z, so the same obstacles serve
both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .obstacles import Obstacle, point_margins

__all__ = ["Grid", "blocked_cells"]

Array = npt.NDArray[np.float64]
Index = tuple[int, ...]


@dataclass(frozen=True, eq=False)
class Grid:
    """A regular grid of cells.

    Attributes:
        origin: the centre of cell 0 in the world frame [m], (3,) (a 2-D grid's plane is
            ``z = origin[2]``).
        spacing: the distance between neighbouring centres [m] (> 0).
        shape: cells along x, y (and z): 2 or 3 entries, each ≥ 3.
    """

    origin: Array
    spacing: float
    shape: tuple[int, ...]

    def __post_init__(self) -> None:
        if len(self.shape) not in (2, 3) or min(self.shape) < 3:
            raise ValueError(f"a grid needs 2 or 3 axes of ≥ 3 cells (got shape {self.shape})")
        if not (math.isfinite(self.spacing) and self.spacing > 0.0):
            raise ValueError(f"grid spacing must be > 0 m (got {self.spacing!r})")

    @classmethod
    def covering(
        cls, lower: npt.ArrayLike, upper: npt.ArrayLike, spacing: float, *, dim: int = 3
    ) -> Grid:
        """The grid of ``spacing`` [m] whose centres cover the box ``lower``–``upper`` [m].

        For ``dim = 2`` the plane is ``z = lower[2]`` (``upper[2]`` is ignored).
        """
        lo = np.asarray(lower, dtype=np.float64).reshape(3)
        hi = np.asarray(upper, dtype=np.float64).reshape(3)
        counts = [max(3, math.ceil((hi[a] - lo[a]) / spacing - 1e-9) + 1) for a in range(dim)]
        origin = lo.copy()
        for a in range(dim):  # centre the cells on the box
            origin[a] = 0.5 * (lo[a] + hi[a]) - 0.5 * spacing * (counts[a] - 1)
        return cls(origin, float(spacing), tuple(counts))

    @property
    def dim(self) -> int:
        """2 or 3."""
        return len(self.shape)

    @property
    def size(self) -> int:
        """The number of cells."""
        return math.prod(self.shape)

    def centres(self) -> Array:
        """Every cell's centre [m], shape ``(*shape, 3)``."""
        axes = [self.origin[a] + self.spacing * np.arange(n) for a, n in enumerate(self.shape)]
        mesh = np.meshgrid(*axes, indexing="ij")
        out = np.empty((*self.shape, 3))
        for a in range(3):
            out[..., a] = mesh[a] if a < self.dim else self.origin[a]
        return out

    def point(self, index: Sequence[int]) -> Array:
        """The centre [m] of the cell ``index``."""
        p: Array = self.origin.copy()
        p[: self.dim] += self.spacing * np.asarray(index, dtype=np.float64)
        return p

    def points(self, indices: npt.NDArray[np.intp]) -> Array:
        """Centres [m] of cells ``indices`` (rows of 2 or 3 ints), shape (N, 3)."""
        out = np.repeat(self.origin[None, :], len(indices), axis=0)
        out[:, : self.dim] += self.spacing * indices
        return out

    def nearest(self, point: npt.ArrayLike) -> Index | None:
        """The cell whose centre is nearest ``point`` [m]; None when it lies off the grid."""
        p = np.asarray(point, dtype=np.float64).reshape(3)
        rel = np.rint((p[: self.dim] - self.origin[: self.dim]) / self.spacing).astype(int)
        if np.any(rel < 0) or np.any(rel >= np.array(self.shape)):
            return None
        return tuple(int(x) for x in rel)

    def contains(self, point: npt.ArrayLike) -> bool:
        """Whether ``point`` [m] lies within half a cell of the grid's centres (x, y[, z])."""
        return self.nearest(point) is not None


def blocked_cells(
    grid: Grid, obstacles: Sequence[Obstacle], radius: float
) -> tuple[npt.NDArray[np.bool_], Array, npt.NDArray[np.intp]]:
    """Which cells a ball of ``radius`` [m] may not occupy, with a margin for the edges.

    A cell is blocked when its centre is closer than ``clearance + radius + spacing·√d/2``
    to an obstacle: signed distance is 1-Lipschitz, so every point of an edge between two
    free neighbouring centres (each within ``spacing·√d/2`` of one of them) keeps
    ``clearance + radius`` — any path along free cells is clear.

    Returns:
        ``(blocked, margin, nearest)``: the mask (grid shape), each cell's least margin
        (signed distance − radius − clearance [m]) and the index of the obstacle it comes
        from (−1 without obstacles).
    """
    centres = grid.centres()
    margins = point_margins(obstacles, centres, radius)
    if margins.shape[0] == 0:
        margin = np.full(grid.shape, np.inf)
        return np.zeros(grid.shape, dtype=bool), margin, np.full(grid.shape, -1, dtype=np.intp)
    nearest = np.argmin(margins, axis=0).astype(np.intp)
    margin = np.min(margins, axis=0)
    edge = 0.5 * grid.spacing * math.sqrt(grid.dim)
    return margin < edge, margin, nearest
