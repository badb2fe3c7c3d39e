"""The joint-space inertia matrix ``M(q)`` of a tree, for one state or a batch.

``M = Σ_k m_k J_ckᵀ J_ck + J_ωkᵀ I_k J_ωk`` (J_ck, J_ωk: the Jacobians of body k's centre of mass
and angular velocity), evaluated for all bodies at once in one of two forms chosen per model:
dense over all (body, joint) pairs masked by the support matrix (chains), or sparse over the
(body, supporting joint) couples only (wide trees such as the hand, whose M is block diagonal).
A single state uses the plain-float composite-rigid-body algorithm of
:mod:`~motiond.controllers.local.rnea_scalar` instead; the tests check all three agree.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.frames import Array
from motiond.controllers.local.kinematics import Kinematics, cross, forward_kinematics
from motiond.controllers.local.model import KinematicModel, as_joint_vector
from motiond.controllers.local.rnea_scalar import mass_matrix_single, scalar_model

__all__ = ["mass_matrix", "world_com", "world_rotations"]


def world_rotations(kin: Kinematics) -> Array:
    """World ← body rotations as a contiguous ``(..., n, 3, 3)`` array (einsum is ~15× slower
    on the strided view into the 4×4 poses)."""
    return np.ascontiguousarray(kin.body[..., :-1, :3, :3])


def world_com(model: KinematicModel, kin: Kinematics, R: Array) -> Array:
    """World COM positions ``(..., n, 3)`` [m], given ``R = world_rotations(kin)``."""
    com = model.com
    c: Array = R[..., 0] * com[:, 0:1] + R[..., 1] * com[:, 1:2] + R[..., 2] * com[:, 2:3]
    return c + kin.origins


def mass_matrix(
    model: KinematicModel, q: ArrayLike, *, kinematics: Kinematics | None = None
) -> Array:
    """The joint-space inertia matrix ``M(q)``, ``(..., n, n)``, symmetric positive definite.

    ``M = Σ_k m_k J_ckᵀ J_ck + J_ωkᵀ I_k J_ωk`` with J_ck, J_ωk the Jacobians of body k's
    centre of mass and angular velocity, evaluated for all bodies at once.
    """
    qa = as_joint_vector(model, q, "q")
    if qa.ndim == 1:  # one state: the plain-float composite-rigid-body algorithm is cheaper
        return np.array(mass_matrix_single(scalar_model(model), qa.tolist()))
    kin = kinematics if kinematics is not None else forward_kinematics(model, qa)
    if model.sparse_mass_matrix:
        return _mass_matrix_sparse(model, qa, kin)
    return _mass_matrix_dense(model, qa, kin)


def _mass_matrix_dense(model: KinematicModel, qa: Array, kin: Kinematics) -> Array:
    """All (body, joint) pairs at once, masked by the support matrix (best for chains)."""
    z, o = kin.axes, kin.origins
    R = world_rotations(kin)
    c = world_com(model, kin, R)
    S = model.support[..., None]  # (k, j, 1)
    # Jv[k, j] = S[k, j] (rev_j z_j × (c_k − o_j) + pri_j z_j): shape (..., k, j, 3)
    d = c[..., :, None, :] - o[..., None, :, :]
    zj = z[..., None, :, :]
    Jv = S * (model.revolute[:, None] * cross(zj, d) + model.prismatic[:, None] * zj)
    Jw = S * (model.revolute[:, None] * zj)  # (..., k, j, 3)
    sm = np.sqrt(model.mass)[:, None, None]
    batch = qa.shape[:-1]
    n = model.n
    # Σ_k over (k, x) as one matrix product: (…, j, k·3) @ (…, k·3, i)
    A = np.swapaxes(Jv * sm, -3, -2).reshape(*batch, n, 3 * n)
    # rotational part Σ_k J_ωkᵀ R_k I_k R_kᵀ J_ωk, with J_ωk in body-k axes (u = R_kᵀ z_j)
    u = np.einsum("...kxi,...kjx->...kji", R, Jw)
    Ic = model.inertia_com[:, None, :, :]  # (k, 1, 3, 3)
    Iu = Ic[..., 0] * u[..., 0:1] + Ic[..., 1] * u[..., 1:2] + Ic[..., 2] * u[..., 2:3]
    B1 = np.swapaxes(Iu, -3, -2).reshape(*batch, n, 3 * n)
    B2 = np.swapaxes(u, -3, -2).reshape(*batch, n, 3 * n)
    M: Array = A @ np.swapaxes(A, -1, -2) + B1 @ np.swapaxes(B2, -1, -2)
    return M


def _mass_matrix_sparse(model: KinematicModel, qa: Array, kin: Kinematics) -> Array:
    """Only the (body, supporting joint) couples (best for wide trees such as a hand)."""
    z, o = kin.axes, kin.origins
    R = world_rotations(kin)
    c = world_com(model, kin, R)
    pk, pj = model.pair_body, model.pair_joint
    zj = z[..., pj, :]
    rev = model.revolute[pj][:, None]
    pri = model.prismatic[pj][:, None]
    # per (body k, supporting joint j): COM Jacobian column and ω column in body-k axes
    Jv = rev * cross(zj, c[..., pk, :] - o[..., pj, :]) + pri * zj
    wz = rev * zj
    Rk = R[..., pk, :, :]
    u = Rk[..., 0, :] * wz[..., 0:1] + Rk[..., 1, :] * wz[..., 1:2] + Rk[..., 2, :] * wz[..., 2:3]
    Ik = model.inertia_com[pk]
    Iu = Ik[:, :, 0] * u[..., 0:1] + Ik[:, :, 1] * u[..., 1:2] + Ik[:, :, 2] * u[..., 2:3]
    a, b = model.couple_first, model.couple_second
    Ja, Jb, ua, Iub = Jv[..., a, :], Jv[..., b, :], u[..., a, :], Iu[..., b, :]
    contrib = model.mass[pk[a]] * (
        Ja[..., 0] * Jb[..., 0] + Ja[..., 1] * Jb[..., 1] + Ja[..., 2] * Jb[..., 2]
    ) + (ua[..., 0] * Iub[..., 0] + ua[..., 1] * Iub[..., 1] + ua[..., 2] * Iub[..., 2])
    n = model.n
    M: Array = (contrib @ model.couple_scatter).reshape(*qa.shape[:-1], n, n)
    return M
