"""The grid potential of the thesis' ch. 8: the discrete Laplace equation, relaxed.

Cells inside obstacles (and the region's bounds, outside the grid) are *held* at a high
potential, the goal cell at 0; every free cell takes the mean of its 2·d neighbours (8.1)::

    P[i,j] = (P[i−1,j] + P[i+1,j] + P[i,j−1] + P[i,j+1]) / 4        (2-D; 6 neighbours in 3-D)

The solution is *harmonic*: a discrete harmonic function takes its extremes on the held
cells only, so from every free cell some neighbour is lower, down to the goal — a descent
never stalls in a local minimum (the potential-field method's classic weakness).

Methods (``method=``):

- ``"direct"`` — the linear system ``(2d·I − adjacency) P_free = b`` (an M-matrix) factorised
  by SuperLU (:func:`scipy.sparse.linalg.splu`, minimum-degree ordering on Aᵀ+A);
- ``"multigrid"`` — conjugate gradients (:func:`scipy.sparse.linalg.cg`) preconditioned by
  one V-cycle of a smoothed-aggregation multigrid built on the grid's 2ᵈ blocks (damped
  Jacobi smoothing, Galerkin coarse operators, SuperLU at the coarsest level) — ~10
  iterations on a 64³ grid where plain CG needs ~250;
- ``"cg"`` — plain conjugate gradients (a reference);
- ``"gauss_seidel"`` — the thesis' relaxation (red-black ordering, optional over-relaxation
  ``omega``), the reference method: slow (iterations grow with the square of the side);
- ``"auto"`` (default) — direct on 2-D grids up to 40 000 free cells, multigrid otherwise
  (a 3-D factorisation fills in: 10 s for 30 000 cells where multigrid takes 0.05 s).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["METHODS", "PotentialField", "laplacian_residual", "relax_potential"]

Array = npt.NDArray[np.float64]
Mask = npt.NDArray[np.bool_]
METHODS = ("auto", "direct", "multigrid", "cg", "gauss_seidel")
_DIRECT_MAX = 40_000
_COARSEST = 600


@dataclass(frozen=True, eq=False)
class PotentialField:
    """A relaxed potential on a grid.

    Attributes:
        values: the potential P of every cell (held cells at their held value).
        attraction: ``top − P`` with ``top`` the highest held value (the goal's pull: 0 on
            the highest obstacles, largest at the goal), computed directly so that it keeps
            its relative precision where P rounds to ``top``; descend P by ascending it.
        held: cells whose value was fixed (obstacles and the goal).
        goal: the goal cell's index.
        bound_potential: the value held outside the grid (the region's bounds).
        method: the method used (``auto`` resolved).
        iterations: solver iterations (0 for the direct method).
        residual: the largest ``|P − mean of neighbours|`` over the free cells (the
            discrete Laplace equation's residual, in potential units).
        converged: whether the iterative method reached its tolerance.
    """

    values: Array
    attraction: Array
    held: Mask
    goal: tuple[int, ...]
    bound_potential: float
    method: str
    iterations: int
    residual: float
    converged: bool


def laplacian_residual(values: Array, held: Mask, bound_potential: float) -> Array:
    """``P − mean of the 2·d neighbours`` at every free cell (0 on held cells).

    Neighbours off the grid count as ``bound_potential``.
    """
    d = values.ndim
    padded = np.pad(values, 1, mode="constant", constant_values=bound_potential)
    total = np.zeros_like(values)
    core = tuple(slice(1, -1) for _ in range(d))
    for ax in range(d):
        for s in (-1, 1):
            sl = list(core)
            sl[ax] = slice(1 + s, padded.shape[ax] - 1 + s)
            total += padded[tuple(sl)]
    out: Array = np.where(held, 0.0, values - total / (2 * d))
    return out


def _numbering(free: Mask) -> tuple[npt.NDArray[np.intp], int]:
    number = np.full(free.shape, -1, dtype=np.intp)
    nf = int(np.count_nonzero(free))
    number[free] = np.arange(nf, dtype=np.intp)
    return number, nf


def _system(held: Mask, values: Array, bound: float) -> tuple[sp.csr_matrix, Array]:
    """The free cells' equations ``2d·P_i − Σ_free-neighbours P_j = Σ_held-neighbours P_k``."""
    d = held.ndim
    free = ~held
    number, nf = _numbering(free)
    rhs = np.zeros(nf)
    rows: list[npt.NDArray[np.intp]] = []
    cols: list[npt.NDArray[np.intp]] = []
    full: list[slice | int] = [slice(None)] * d
    for ax in range(d):
        for s in (-1, 1):
            src, dst, edge = list(full), list(full), list(full)
            src[ax], dst[ax] = (
                (slice(0, -1), slice(1, None)) if s == 1 else (slice(1, None), slice(0, -1))
            )
            edge[ax] = -1 if s == 1 else 0  # cells whose neighbour this way is off the grid
            f_src, f_dst = free[tuple(src)], free[tuple(dst)]
            n_src, n_dst = number[tuple(src)], number[tuple(dst)]
            both = f_src & f_dst
            rows.append(n_src[both])
            cols.append(n_dst[both])
            to_held = f_src & ~f_dst
            rhs += np.bincount(n_src[to_held], weights=values[tuple(dst)][to_held], minlength=nf)
            f_edge = free[tuple(edge)]
            rhs += bound * np.bincount(number[tuple(edge)][f_edge], minlength=nf)
    r = np.concatenate([*rows, np.arange(nf)])
    c = np.concatenate([*cols, np.arange(nf)])
    data = np.concatenate([-np.ones(r.size - nf), np.full(nf, 2.0 * d)])
    A = sp.csr_matrix((data, (r, c)), shape=(nf, nf))
    return A, rhs


class _Multigrid:
    """Smoothed aggregation on the grid's 2ᵈ blocks: a symmetric V-cycle preconditioner."""

    def __init__(self, A: sp.csr_matrix, free: Mask) -> None:
        self.levels: list[tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix, Array]] = []
        coords = np.array(np.nonzero(free))  # C order, like the numbering
        shape = np.array(free.shape)
        while A.shape[0] > _COARSEST:
            coarse = coords // 2
            cshape = (shape + 1) // 2
            key = np.ravel_multi_index(tuple(coarse), tuple(cshape))
            unique, aggregate = np.unique(key, return_inverse=True)
            n = A.shape[0]
            tentative = sp.csr_matrix(
                (np.ones(n), (np.arange(n), aggregate.ravel())), shape=(n, unique.size)
            )
            dinv = 1.0 / A.diagonal()
            # P = (I − ω D⁻¹A) P₀ with ω = 4/(3ρ), ρ(D⁻¹A) ≤ 2
            P = (tentative - (2.0 / 3.0) * sp.diags(dinv) @ (A @ tentative)).tocsr()
            R = P.T.tocsr()
            self.levels.append((A, P, R, dinv))
            A = (R @ A @ P).tocsr()
            coords = np.array(np.unravel_index(unique, tuple(cshape)))
            shape = cshape
        self.coarsest = spla.splu(A.tocsc())

    def cycle(self, b: Array, k: int = 0) -> Array:
        """One V-cycle from 0 for ``A x = b`` at level ``k`` (2 Jacobi sweeps each side)."""
        if k == len(self.levels):
            out: Array = self.coarsest.solve(b)
            return out
        A, P, R, dinv = self.levels[k]
        w = 2.0 / 3.0
        x = w * dinv * b
        x += w * dinv * (b - A @ x)
        x += P @ self.cycle(R @ (b - A @ x), k + 1)
        x += w * dinv * (b - A @ x)
        x += w * dinv * (b - A @ x)
        return x


def _iterative(
    A: sp.csr_matrix,
    b: Array,
    tolerance: float,
    max_iterations: int,
    preconditioner: Callable[[Array], Array] | None,
) -> tuple[Array, int, bool]:
    count = [0]

    def step(_: Array) -> None:
        count[0] += 1

    M = None if preconditioner is None else spla.LinearOperator(A.shape, matvec=preconditioner)
    x, info = spla.cg(A, b, rtol=tolerance, atol=0.0, maxiter=max_iterations, M=M, callback=step)
    return np.asarray(x, dtype=np.float64), count[0], info == 0


def _gauss_seidel(
    values: Array, held: Mask, bound: float, tolerance: float, max_iterations: int, omega: float
) -> tuple[Array, int, bool]:
    """Red-black (over-)relaxation of (8.1) until no free cell changes by more than
    ``tolerance``; returns the values, the sweeps and whether it converged."""
    d = values.ndim
    P = np.pad(values.astype(np.float64), 1, mode="constant", constant_values=bound)
    core = tuple(slice(1, -1) for _ in range(d))
    parity = np.add.reduce(np.indices(values.shape), axis=0) % 2
    colours = [(~held) & (parity == c) for c in (0, 1)]
    for sweep in range(1, max_iterations + 1):
        change = 0.0
        for colour in colours:
            total = np.zeros(values.shape)
            for ax in range(d):
                for s in (-1, 1):
                    sl = list(core)
                    sl[ax] = slice(1 + s, P.shape[ax] - 1 + s)
                    total += P[tuple(sl)]
            inner = P[core]
            new = (1.0 - omega) * inner + omega * total / (2 * d)
            delta = np.abs(new - inner)[colour]
            change = max(change, float(delta.max()) if delta.size else 0.0)
            inner[colour] = new[colour]
        if change < tolerance:
            return P[core].copy(), sweep, True
    return P[core].copy(), max_iterations, False


def relax_potential(
    held: npt.ArrayLike,
    held_values: npt.ArrayLike,
    goal: tuple[int, ...],
    *,
    bound_potential: float = 1.0,
    goal_potential: float = 0.0,
    method: str = "auto",
    tolerance: float = 1e-10,
    max_iterations: int = 10_000,
    omega: float = 1.0,
) -> PotentialField:
    """Solve the discrete Laplace equation (8.1) on a 2-D or 3-D grid.

    Args:
        held: cells with a fixed value (obstacles), grid-shaped booleans.
        held_values: their values (grid-shaped; read where ``held``).
        goal: the goal cell (held at ``goal_potential``).
        bound_potential: the value outside the grid (the region's bounds, ch. 8).
        goal_potential: the goal's value (below every other held value).
        method: one of :data:`METHODS` (see the module docs).
        tolerance: the iterative methods' stop: CG's relative residual ‖b − AP‖/‖b‖;
            Gauss–Seidel's largest change per sweep.
        max_iterations: the iterative methods' cap (their budget).
        omega: Gauss–Seidel's over-relaxation factor (1: the thesis; < 2).

    Raises:
        ValueError: an unknown method, a goal off the grid or a grid of other than 2–3 axes.
    """
    mask = np.array(held, dtype=bool)
    if mask.ndim not in (2, 3):
        raise ValueError(f"the potential needs a 2-D or 3-D grid (got {mask.ndim} axes)")
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    if len(goal) != mask.ndim or any(not 0 <= g < n for g, n in zip(goal, mask.shape, strict=True)):
        raise ValueError(f"goal cell {goal} is off the grid {mask.shape}")
    if not 0.0 < omega < 2.0:
        raise ValueError(f"omega must be in (0, 2) (got {omega})")
    values = np.where(mask, np.asarray(held_values, dtype=np.float64), 0.0)
    mask[goal] = True
    values[goal] = goal_potential
    free = ~mask
    nf = int(np.count_nonzero(free))
    if method == "auto":
        method = "direct" if mask.ndim == 2 and nf <= _DIRECT_MAX else "multigrid"
    # Solved as the goal's attraction w = top − P: far from the goal (down a corridor) P is
    # within 1e-16 of the obstacles' value and rounds to it, while w keeps its relative
    # precision there — the direct solve of this M-matrix system keeps w > 0 and ordered.
    top = max(float(np.max(values[mask])), bound_potential)
    w = np.where(mask, top - values, 0.0)
    iterations, converged = 0, True
    if nf == 0:
        pass
    elif method == "gauss_seidel":
        w, iterations, converged = _gauss_seidel(
            w, mask, top - bound_potential, tolerance, max_iterations, omega
        )
    else:
        A, b = _system(mask, w, top - bound_potential)
        if method == "direct":
            x: Array = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A").solve(b)
        elif method == "multigrid":
            x, iterations, converged = _iterative(
                A, b, tolerance, max_iterations, _Multigrid(A, free).cycle
            )
        else:
            x, iterations, converged = _iterative(A, b, tolerance, max_iterations, None)
        w[free] = x
    values = np.where(mask, values, top - w)
    residual = laplacian_residual(values, mask, bound_potential)
    return PotentialField(
        values,
        w,
        mask,
        tuple(int(g) for g in goal),
        float(bound_potential),
        method,
        iterations,
        float(np.max(np.abs(residual))) if nf else 0.0,
        converged,
    )
