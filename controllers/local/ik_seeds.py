"""Restart seeds for IK: configurations spread within the limits, biased toward their middle,
and a table of them ranked by how near their task-frame poses are to the target.

A restart from a uniformly random configuration lands in the basin of the target's solution
with a probability that shrinks with the joint limits: on the Panda-like arm one LM attempt
from a uniform draw converges about half the time (local minima of the error against the
limits).  Two things raise it, both measured (``tests/bench/bench_ik.py``, 200 targets):

- **the nearest of many** — a :class:`SeedTable` of ``SEED_TABLE_SIZE`` configurations with
  the poses of the task frames there (computed once per model, frame set and seed), ranked by
  their weighted task-space distance to the target: 72 % from the nearest of 512 uniform
  draws, 78 % of 4096;
- **toward the middle** — seeds within the central ``SEED_SPREAD`` of each joint's range
  leave every joint room to move both ways: 96 % from the nearest of 4096 such seeds
  (Beta(2, 2)-distributed ones: 90 %; the limits' middle alone: 84 %).

Solutions near the limits, which such seeds reach less often, are left to the restarts
that alternate with the table's (:mod:`~motiond.controllers.local.ik`: a full-range
sequence).  A table half central, half full-range was tried: 85 % from its nearest entry,
and the same success and iterations in whole solves.

The draws are a scrambled Sobol sequence (:class:`scipy.stats.qmc.Sobol`, seeded): low
discrepancy, so the table covers the box evenly rather than in random clumps, and
deterministic.  The nearest entries are found with one matrix–vector product over
precomputed features (``‖p − p*‖² = |p|² − 2p·p* + |p*|²``, ``‖R − R*‖²_F = 6 − 2 R:R*``) and
a partial sort: ≈ 50–170 µs for 4096 entries on this loaded machine, against ≈ 1.3 ms for
the broadcast distance array and full sort it replaces (position-only tasks, the hand's five
tips, skip the rotation features).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.stats import qmc

from motiond.controllers.local.frames import Array
from motiond.controllers.local.kinematics import forward_kinematics
from motiond.controllers.local.model import KinematicModel

__all__ = [
    "SEED_SPREAD",
    "SEED_TABLE_SIZE",
    "SeedTable",
    "seed_table",
    "spread_within_limits",
    "uniform_within_limits",
]

SEED_TABLE_SIZE = 4096
"""Configurations per table (one batched FK of this many states, once per model: ≈ 30 ms for
7 joints), a power of two (Sobol's balance)."""

SEED_SPREAD = 0.7
"""Seeds lie within this central fraction of each joint's range (0.6: 94 %, 0.7: 96 %, 0.8:
91 %, 1.0: 79 % first-seed success on the Panda-like arm)."""


def _box(model: KinematicModel) -> tuple[Array, Array]:
    """Each joint's range, ±π where a limit is infinite."""
    lo = np.where(np.isfinite(model.lower), model.lower, -math.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, math.pi)
    return lo, hi


def uniform_within_limits(
    model: KinematicModel, rng: np.random.Generator, shape: tuple[int, ...] = ()
) -> Array:
    """Configurations drawn uniformly within the limits (±π where a limit is infinite)."""
    lo, hi = _box(model)
    out: Array = rng.uniform(lo, hi, (*shape, model.n))
    return out


def spread_within_limits(
    model: KinematicModel, seed: int, log2_count: int, spread: float = SEED_SPREAD
) -> Array:
    """``2**log2_count`` configurations of a scrambled Sobol sequence (seeded) within the
    central ``spread`` of each joint's range, ``(2**log2_count, n)``."""
    lo, hi = _box(model)
    mid, half = 0.5 * (lo + hi), 0.5 * spread * (hi - lo)
    u = qmc.Sobol(model.n, scramble=True, seed=np.random.default_rng([seed, 0x5EED]))
    out: Array = mid + half * (2.0 * u.random_base2(log2_count) - 1.0)
    return out


class SeedTable:
    """Seeded configurations and the poses of a set of frames there.

    Attributes:
        q: the configurations, ``(size, n)``.
        positions: the frames' origins, ``(size, k, 3)`` [m].
        rotations: the frames' rotations, ``(size, k, 3, 3)``.
    """

    def __init__(
        self, model: KinematicModel, frames: Sequence[int], seed: int, size: int = SEED_TABLE_SIZE
    ) -> None:
        log2 = max(0, round(math.log2(size)))
        if 2**log2 != size:
            raise ValueError(f"a seed table's size must be a power of two (got {size})")
        self.q = spread_within_limits(model, seed, log2)
        ks = np.array(frames, dtype=np.intp)
        T = forward_kinematics(model, self.q).body[:, model.frame_body[ks]] @ model.frame_offset[ks]
        self.positions: Array = np.ascontiguousarray(T[..., :3, 3])
        self.rotations: Array = np.ascontiguousarray(T[..., :3, :3])
        k = len(frames)
        # per task p (3) and R (9), and |p|²: one product per kind gives every distance
        self._p_features: Array = np.ascontiguousarray(self.positions.reshape(size, 3 * k))
        self._r_features: Array = np.ascontiguousarray(self.rotations.reshape(size, 9 * k))
        self._p2: Array = np.square(self.positions).sum(axis=-1)  # (size, k)

    def distances(
        self,
        targets: Array,
        position_weights: Sequence[float],
        orientation_weights: Sequence[float],
    ) -> Array:
        """``Σ_tasks w_p²|p − p*|² + w_o²‖R − R*‖_F²`` per entry, ``(size,)`` (the Frobenius
        term is ``8 sin²(θ/2)``: the rotation angle's square for small θ)."""
        wp2 = np.square(np.asarray(position_weights, dtype=np.float64))
        wo2 = np.square(np.asarray(orientation_weights, dtype=np.float64))
        p_star = targets[:, :3, 3]
        const = float(wp2 @ np.square(p_star).sum(axis=1) + 6.0 * wo2.sum())
        out: Array = self._p_features @ (-2.0 * wp2[:, None] * p_star).reshape(-1)
        out += self._p2 @ wp2 + const
        if wo2.any():  # position-only tasks (the hand's five tips) skip the rotations
            R_star = targets[:, :3, :3].reshape(-1, 9)
            out += self._r_features @ (-2.0 * wo2[:, None] * R_star).reshape(-1)
        return out

    def nearest(
        self,
        targets: Array,
        position_weights: Sequence[float],
        orientation_weights: Sequence[float],
        count: int | None = None,
    ) -> NDArray[np.intp]:
        """Table indices, nearest first (by :meth:`distances`); the first ``count`` only
        (a partial sort) when given, all otherwise."""
        d = self.distances(targets, position_weights, orientation_weights)
        if count is not None and count < len(d):
            part = np.argpartition(d, count)[:count]
            head: NDArray[np.intp] = part[np.argsort(d[part], kind="stable")].astype(np.intp)
            return head
        out: NDArray[np.intp] = np.argsort(d, kind="stable").astype(np.intp)
        return out


def seed_table(model: KinematicModel, frames: Sequence[int], seed: int) -> SeedTable:
    """The model's :class:`SeedTable` for these frames and seed, built on first use and kept
    in ``model.cache`` (bounded)."""
    tables = model.cache.get("ik_seed_tables")
    if not isinstance(tables, dict):
        tables = {}
        model.cache["ik_seed_tables"] = tables
    key = (tuple(frames), seed)
    table = tables.get(key)
    if not isinstance(table, SeedTable):
        if len(tables) >= 16:
            tables.clear()
        table = SeedTable(model, frames, seed)
        tables[key] = table
    return table
