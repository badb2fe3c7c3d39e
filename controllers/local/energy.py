"""Kinetic and potential energy of a tree [J] (for one state or a batch).

The kinetic energy is ``½ q̇ᵀ M(q) q̇``; the potential is gravity's ``−Σ m_k g·c_k`` plus, when
asked, the joint springs' and limit springs' energy — so that ``dE/dt = τ·q̇`` plus the
dissipative passive torques' power (the power balance tested in the suite).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.frames import Array
from motiond.controllers.local.kinematics import forward_kinematics
from motiond.controllers.local.mass_matrix import mass_matrix, world_com, world_rotations
from motiond.controllers.local.model import KinematicModel, as_joint_vector

__all__ = ["kinetic_energy", "potential_energy", "total_energy"]


def kinetic_energy(model: KinematicModel, q: ArrayLike, qd: ArrayLike) -> Array:
    """``½ q̇ᵀ M(q) q̇`` [J], shape ``(...)``."""
    qda = as_joint_vector(model, qd, "qd")
    M = mass_matrix(model, q)
    K: Array = 0.5 * np.einsum("...i,...ij,...j->...", qda, M, qda)
    return K


def potential_energy(model: KinematicModel, q: ArrayLike, *, springs: bool = True) -> Array:
    """Gravitational potential ``−Σ m_k g·c_k`` [J], plus joint and limit springs' energy.

    Args:
        model: the tree.
        q: positions ``(..., n)``.
        springs: add ``½k(q − q_rest)²`` and the limit springs' ``½k_l(q − bound)²``.
    """
    qa = as_joint_vector(model, q, "q")
    kin = forward_kinematics(model, qa)
    c = world_com(model, kin, world_rotations(kin))
    U: Array = -np.einsum("k,...kx,x->...", model.mass, c, model.gravity)
    if springs:
        below = np.minimum(qa - model.lower, 0.0)
        above = np.maximum(qa - model.upper, 0.0)
        U = U + 0.5 * np.sum(
            model.stiffness * (qa - model.rest) ** 2
            + model.limit_stiffness * (below * below + above * above),
            axis=-1,
        )
    return U


def total_energy(model: KinematicModel, q: ArrayLike, qd: ArrayLike) -> Array:
    """Kinetic + potential energy (springs included) [J]."""
    return kinetic_energy(model, q, qd) + potential_energy(model, q)
