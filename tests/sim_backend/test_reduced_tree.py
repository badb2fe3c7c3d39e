"""Folding Luxo's locked virtual base into the free bodies: the reduced tree's mass matrix and
bias torques equal the free block of the full tree's, computed by the local layer's vectorised
(batch) forms — an independent path from the scalar recursions the simulator runs."""

from __future__ import annotations

import numpy as np
import pytest

from motiond.controllers.local import bias_torques, examples, mass_matrix
from motiond.controllers.local.rnea_scalar import (
    mass_matrix_single,
    passive_single,
    rnea_single,
    scalar_model,
)
from motiond.sim_backend.reduced_tree import reduce_locked_root


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reduced_luxo_matches_the_free_block_of_the_full_tree(seed: int) -> None:
    model = examples.luxo()
    rng = np.random.default_rng(seed)
    locked = [model.dof_index(n) for n in ("base_x", "base_y", "base_z")]
    free = [i for i in range(model.n) if i not in locked]
    q = rng.uniform(-1.0, 1.0, model.n)
    q[locked] = rng.uniform(-0.2, 0.2, 3)  # the base held somewhere on the desk
    qd = rng.uniform(-2.0, 2.0, model.n)
    qd[locked] = 0.0
    red = reduce_locked_root(scalar_model(model), free, q.tolist())
    assert red is not None
    assert red.n == 4
    ql, qdl = q[free].tolist(), qd[free].tolist()
    M_full = mass_matrix(model, q[None, :])[0]  # batch form: the vectorised CRBA
    h_full = bias_torques(model, q[None, :], qd[None, :])[0]
    M_red = np.array(mass_matrix_single(red, ql))
    h_red = np.array(rnea_single(red, ql, qdl, [0.0] * 4, model.gravity.tolist()))
    h_red -= np.array(passive_single(red, ql, qdl))
    np.testing.assert_allclose(M_red, M_full[np.ix_(free, free)], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(h_red, h_full[free], rtol=1e-10, atol=1e-12)


def test_a_locked_joint_under_a_free_one_is_not_folded() -> None:
    model = examples.luxo()
    sm = scalar_model(model)
    elbow = model.dof_index("elbow")
    free = [i for i in range(model.n) if i != elbow]
    assert reduce_locked_root(sm, free, [0.0] * model.n) is None
