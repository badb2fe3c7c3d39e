"""The free part of a kinematic tree whose locked joints are all at its root, in plain floats.

A lamp standing on a desk has its virtual base translations locked: they never move, so the
bodies above them hang from a fixed frame. Folding the locked root chain (at its held
positions) into the first free bodies' fixed transforms gives a smaller tree with the same
free-joint dynamics: ``M`` of the reduced tree is the free block of the full ``M``, and its
RNEA (with the world's gravity, the locked base being at rest) gives the free joints' bias
torques. The reduced tree is a :class:`~motiond.controllers.local.rnea_scalar.ScalarModel`
for the local-control layer's scalar CRBA and RNEA, so each physics step computes only the
free joints (4 of Luxo's 7).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from motiond.controllers.local.rnea_scalar import ScalarModel

__all__ = ["reduce_locked_root"]

Mat = list[list[float]]


def _matmul(a: Mat, b: Mat) -> Mat:
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def _before(sm: ScalarModel, i: int) -> Mat:
    R, p = sm.R[i], sm.p[i]
    return [[*R[0], p[0]], [*R[1], p[1]], [*R[2], p[2]], [0.0, 0.0, 0.0, 1.0]]


def _motion(sm: ScalarModel, i: int, q: float) -> Mat:
    """The joint's own transform at position ``q`` (about / along its local z axis)."""
    x = q + sm.offset[i]
    if sm.revolute[i]:
        c, s = math.cos(x), math.sin(x)
        return [[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    return [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, x], [0.0, 0.0, 0.0, 1.0]]


def reduce_locked_root(
    sm: ScalarModel, free: Sequence[int], q: Sequence[float]
) -> ScalarModel | None:
    """The tree of the ``free`` joints (ascending indices), the others held at ``q`` [rad | m].

    Returns ``None`` when a locked joint has a free ancestor (its body would have to be merged
    into a moving composite; the caller then takes the full tree).
    """
    free_set = set(free)
    chain: dict[int, Mat] = {}  # locked body -> world transform of its frame
    for i in range(sm.n):
        if i in free_set:
            continue
        par = sm.parent[i]
        if par >= 0 and par not in chain:
            return None  # a locked joint under a free one
        base = chain[par] if par >= 0 else None
        own = _matmul(_before(sm, i), _motion(sm, i, q[i]))
        chain[i] = _matmul(base, own) if base is not None else own
    new_index = {old: k for k, old in enumerate(free)}
    red = object.__new__(ScalarModel)
    red.n = len(free)
    red.parent = []
    red.R, red.p = [], []
    for old in free:
        par = sm.parent[old]
        T = _before(sm, old)
        if par >= 0 and par not in free_set:
            T = _matmul(chain[par], T)
            red.parent.append(-1)
        else:
            red.parent.append(new_index[par] if par >= 0 else -1)
        red.R.append([row[:3] for row in T[:3]])
        red.p.append([T[0][3], T[1][3], T[2][3]])
    red.revolute = [sm.revolute[i] for i in free]
    red.offset = [sm.offset[i] for i in free]
    red.mass = [sm.mass[i] for i in free]
    red.com = [list(sm.com[i]) for i in free]
    red.I = [[list(row) for row in sm.I[i]] for i in free]
    red.has_passive = sm.has_passive
    red.passive = [sm.passive[i] for i in free]
    red.children = [[] for _ in free]
    for k, par in enumerate(red.parent):
        if par >= 0:
            red.children[par].append(k)
    return red
