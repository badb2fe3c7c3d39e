"""Restart seeds for IK: a table of configurations whose task-frame poses are nearest the target.

A restart from a uniformly random configuration lands in the basin of the target's solution
with a probability that shrinks with the joint limits (the L-3's ±170° joints leave many local
minima).  A :class:`SeedTable` holds ``size`` configurations drawn uniformly within the limits
(seeded, so solves stay deterministic) with the poses of the task frames there, computed
once per model, frame set and seed; a solve ranks them by their weighted task-space distance
to its targets and restarts from the nearest ones first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from motiond.controllers.local.frames import Array
from motiond.controllers.local.kinematics import forward_kinematics
from motiond.controllers.local.model import KinematicModel

__all__ = ["SEED_TABLE_SIZE", "SeedTable", "seed_table"]

SEED_TABLE_SIZE = 512
"""Configurations per table (one batched FK of this many states, once per model)."""


def uniform_within_limits(
    model: KinematicModel, rng: np.random.Generator, shape: tuple[int, ...] = ()
) -> Array:
    """Configurations drawn uniformly within the limits (±π where a limit is infinite)."""
    lo = np.where(np.isfinite(model.lower), model.lower, -math.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, math.pi)
    out: Array = rng.uniform(lo, hi, (*shape, model.n))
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
        # a stream of its own: the restarts' uniform draws keep their own generator
        rng = np.random.default_rng([seed, 0x5EED])
        self.q = uniform_within_limits(model, rng, (size,))
        ks = np.array(frames, dtype=np.intp)
        T = forward_kinematics(model, self.q).body[:, model.frame_body[ks]] @ model.frame_offset[ks]
        self.positions: Array = np.ascontiguousarray(T[..., :3, 3])
        self.rotations: Array = np.ascontiguousarray(T[..., :3, :3])

    def nearest(
        self,
        targets: Array,
        position_weights: Sequence[float],
        orientation_weights: Sequence[float],
    ) -> NDArray[np.intp]:
        """Table indices, nearest first, by ``Σ_tasks w_p²|p − p*|² + w_o²‖R − R*‖_F²``
        (the Frobenius term is ``8 sin²(θ/2)``: the rotation angle's square for small θ)."""
        wp2 = np.square(np.asarray(position_weights, dtype=np.float64))
        wo2 = np.square(np.asarray(orientation_weights, dtype=np.float64))
        dp = self.positions - targets[:, :3, 3]
        dR = self.rotations - targets[:, :3, :3]
        d = np.square(dp).sum(axis=-1) @ wp2 + np.square(dR).sum(axis=(-1, -2)) @ wo2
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
