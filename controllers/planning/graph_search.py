"""The shortest path over a grid's free cells under the thesis' cost αP + βD (8.2).

The thesis costs a cell by ``C = α·P + β·D`` — its potential and its distance from the start —
and walks greedily from the goal to the cheapest unmarked neighbour, which only approximates
an optimal path (it can wander into dead ends).  Here the same two terms are a path integral,
``∫ (α·P + β) ds``: each step between neighbouring free cells (8-connected in 2-D,
26-connected in 3-D) costs its length times ``β + α·(P_u + P_v)/2``, and Dijkstra's algorithm
(:func:`scipy.sparse.csgraph.dijkstra`) finds the cheapest path exactly.  ``α = 0`` gives the
grid's shortest path; a larger α pays length to stay where the potential is low (away from
obstacles, towards the goal's side).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

__all__ = ["grid_graph", "shortest_path"]

Array = npt.NDArray[np.float64]
Mask = npt.NDArray[np.bool_]
Index = tuple[int, ...]


def _offsets(dim: int) -> list[tuple[int, ...]]:
    """Half of the neighbour offsets (the other half is their negation)."""
    out = []
    for off in itertools.product((-1, 0, 1), repeat=dim):
        first = next((x for x in off if x != 0), 0)
        if first > 0:
            out.append(off)
    return out


def grid_graph(
    free: Mask, potential: Array | None, spacing: float, alpha: float, beta: float
) -> tuple[sp.csr_matrix, npt.NDArray[np.intp]]:
    """The undirected graph of free cells with edge costs ``length·(β + α·mean P)``.

    Returns:
        ``(graph, number)``: the (upper-triangular) sparse graph over free cells and each
        cell's node number (−1 for blocked cells).
    """
    dim = free.ndim
    number = np.full(free.shape, -1, dtype=np.intp)
    nf = int(np.count_nonzero(free))
    number[free] = np.arange(nf, dtype=np.intp)
    P = np.zeros(free.shape) if potential is None else potential
    rows, cols, weights = [], [], []
    for off in _offsets(dim):
        src = tuple(slice(max(0, -o), n - max(0, o)) for o, n in zip(off, free.shape, strict=True))
        dst = tuple(slice(max(0, o), n - max(0, -o)) for o, n in zip(off, free.shape, strict=True))
        both = free[src] & free[dst]
        length = spacing * math.sqrt(sum(o * o for o in off))
        rows.append(number[src][both])
        cols.append(number[dst][both])
        weights.append(length * (beta + alpha * 0.5 * (P[src][both] + P[dst][both])))
    graph = sp.csr_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(nf, nf)
    )
    return graph, number


def shortest_path(
    free: Mask,
    start: Index,
    goal: Index,
    *,
    spacing: float,
    potential: Array | None = None,
    alpha: float = 1.0,
    beta: float = 1.0,
) -> tuple[list[Index] | None, float]:
    """The cheapest path of free cells from ``start`` to ``goal`` (both included).

    Args:
        free: the cells a path may use.
        start: the first cell; must be free.
        goal: the last cell; must be free.
        spacing: the distance between neighbouring centres [m].
        potential: P per cell (None: 0, a pure length search).
        alpha: the potential's weight α [1] (≥ 0).
        beta: the length's weight β [1] (> 0: every step costs something).

    Returns:
        ``(cells, cost)``: the cells in order and the path's cost (α·∫P ds + β·length, [m]);
        ``(None, inf)`` when no path of free cells joins them.

    Raises:
        ValueError: a start or goal that is not free, or weights out of range.
    """
    if not (alpha >= 0.0 and beta > 0.0 and math.isfinite(alpha) and math.isfinite(beta)):
        raise ValueError(f"need alpha ≥ 0 and beta > 0 (got alpha={alpha}, beta={beta})")
    for what, cell in (("start", start), ("goal", goal)):
        if not free[cell]:
            raise ValueError(f"the {what} cell {cell} is not free")
    graph, number = grid_graph(free, potential, spacing, alpha, beta)
    s, g = int(number[start]), int(number[goal])
    if s == g:
        return [tuple(start)], 0.0
    dist2, pred2 = dijkstra(graph, directed=False, indices=[s], return_predecessors=True)
    dist, pred = dist2[0], pred2[0]
    if not math.isfinite(float(dist[g])):
        return None, math.inf
    cells_flat = np.flatnonzero(free.ravel())
    chain = [g]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    coords = np.unravel_index(cells_flat[np.array(chain)], free.shape)
    path = [tuple(int(c[i]) for c in coords) for i in range(len(chain))]
    return path, float(dist[g])
