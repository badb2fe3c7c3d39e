"""Rigid-body dynamics of a kinematic tree (thesis ch. 5–6).

Equation of motion (joint space)::

    M(q) q̈ + h(q, q̇) = τ + τ_passive(q, q̇) + Σ J_kᵀ w_k

``h = C(q, q̇) q̇ + g(q)`` (Coriolis/centrifugal and gravity), ``τ_passive`` the spring, damping,
limit and friction torques of §6.2, ``w_k`` external wrenches.

:func:`inverse_dynamics` is the recursive Newton–Euler algorithm (§5.5) written over the whole
tree at once: the outward recursion for ω, ω̇ and the accelerations of the joint origins is a
sum over each body's supporting joints (a product with the model's constant support matrix),
and the inward recursion sums each body's Newton–Euler force and moment over its subtree
(children summed at the parent, ch. 6) — so there is no Python loop over joints, and every
function broadcasts over leading batch dimensions (``q`` of shape ``(..., n)``).  Gravity enters
as the base acceleration ``v̇₀ = −g`` (5.5.1).  All quantities are in world axes inside.
A single state without external wrenches uses the plain-float recursion of
:mod:`~motiond.controllers.local.rnea_scalar` instead (numpy's per-call overhead dominates there).
M(q) is in :mod:`~motiond.controllers.local.mass_matrix`, the energies in
:mod:`~motiond.controllers.local.energy`.

Units: q [rad | m], q̇ [rad/s | m/s], q̈ [rad/s² | m/s²], τ [N·m | N].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.damped_solve import MAX_GENERATED, spd_solver
from motiond.controllers.local.frames import Array
from motiond.controllers.local.kinematics import (
    Kinematics,
    cross,
    forward_kinematics,
    frame_jacobian,
    frame_pose,
)
from motiond.controllers.local.mass_matrix import mass_matrix, world_com, world_rotations
from motiond.controllers.local.model import KinematicModel, as_joint_vector
from motiond.controllers.local.rnea_scalar import (
    mass_matrix_single,
    passive_single,
    rnea_columns,
    rnea_single,
    scalar_model,
)

__all__ = [
    "Wrench",
    "bias_torques",
    "coriolis_torques",
    "external_joint_torques",
    "forward_dynamics",
    "gravity_torques",
    "inverse_dynamics",
    "passive_torques",
]


@dataclass(frozen=True, init=False, eq=False)
class Wrench:
    """An external force/moment applied to the link carrying a named frame, at its origin.

    A payload of mass m hanging at a frame is ``Wrench(frame, force=m·g)``; a reaction a
    body exerts *on* the rig is the rig's external wrench.

    Attributes:
        frame: the named frame (its origin is the point of application).
        force: [N], world axes (or the frame's axes when ``local``), shape ``(..., 3)``.
        moment: [N·m], same axes.
        local: the vectors are in the frame's own axes.
    """

    frame: str
    force: Array
    moment: Array
    local: bool

    def __init__(
        self,
        frame: str,
        force: ArrayLike = (0.0, 0.0, 0.0),
        moment: ArrayLike = (0.0, 0.0, 0.0),
        local: bool = False,
    ) -> None:
        f = np.asarray(force, dtype=np.float64)
        m = np.asarray(moment, dtype=np.float64)
        if f.shape[-1:] != (3,) or m.shape[-1:] != (3,):
            raise ValueError(f"wrench at {frame!r}: force and moment need 3 components")
        object.__setattr__(self, "frame", frame)
        object.__setattr__(self, "force", f)
        object.__setattr__(self, "moment", m)
        object.__setattr__(self, "local", local)


def _const_matvec(A: Array, v: Array) -> Array:
    """``A_k v_k`` for per-body constant matrices ``A (n, 3, 3)`` and ``v (..., n, 3)``.

    Column sums: einsum broadcasting a constant operand over the batch is ~9× slower.
    """
    out: Array = A[:, :, 0] * v[..., 0:1] + A[:, :, 1] * v[..., 1:2] + A[:, :, 2] * v[..., 2:3]
    return out


def passive_torques(model: KinematicModel, q: ArrayLike, qd: ArrayLike) -> Array:
    """Spring, damping, limit-restoring and friction torques acting on the joints (§6.2).

    ``τ_p = −k(q − q_rest) − c q̇ − τ_limit − (F_c tanh(q̇/v_s) + b q̇)`` [N·m | N].
    """
    qa, qda = as_joint_vector(model, q, "q"), as_joint_vector(model, qd, "qd")
    tau = -model.stiffness * (qa - model.rest) - (model.damping + model.viscous) * qda
    below = np.minimum(qa - model.lower, 0.0)
    above = np.maximum(qa - model.upper, 0.0)
    outside = (below < 0.0) | (above > 0.0)
    tau = tau - model.limit_stiffness * (below + above) - model.limit_damping * qda * outside
    out: Array = tau - model.coulomb * np.tanh(qda / model.velocity_scale)
    return out


def _external(
    model: KinematicModel, kin: Kinematics, wrenches: Sequence[Wrench], F: Array, L: Array
) -> None:
    """Subtract external wrenches from the per-body force and moment-about-origin."""
    for w in wrenches:
        k = model.frame_index(w.frame)
        body = int(model.frame_body[k])
        if body < 0:
            continue  # applied to the fixed base: no joint feels it
        T = frame_pose(model, kin, k)
        f, m = w.force, w.moment
        if w.local:
            R = T[..., :3, :3]
            f = (R @ f[..., None])[..., 0]
            m = (R @ m[..., None])[..., 0]
        F[..., body, :] -= f
        L[..., body, :] -= m + cross(T[..., :3, 3], f)


def inverse_dynamics(
    model: KinematicModel,
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    *,
    external: Sequence[Wrench] = (),
    gravity: ArrayLike | None = None,
    passive: bool = True,
    kinematics: Kinematics | None = None,
) -> Array:
    """Joint torques that produce ``q̈`` at ``(q, q̇)`` — the recursive Newton–Euler algorithm.

    Args:
        model: the tree.
        q, qd, qdd: joint positions, velocities, accelerations, ``(..., n)``.
        external: wrenches applied to the rig (a payload's weight, a contact).
        gravity: override the model's gravity [m/s²] (``(0, 0, 0)`` to drop it).
        passive: also overcome the joint characteristics and friction (the torque the
            actuators must give); False gives the rigid-body torque ``M q̈ + h − Σ Jᵀw`` only.
        kinematics: reuse a :func:`forward_kinematics` result at ``q``.

    Returns:
        τ, ``(..., n)`` [N·m | N].
    """
    qa = as_joint_vector(model, q, "q")
    qda = as_joint_vector(model, qd, "qd")
    qdda = as_joint_vector(model, qdd, "qdd")
    g = model.gravity if gravity is None else np.asarray(gravity, dtype=np.float64)
    if qa.ndim == 1 and qda.ndim == 1 and qdda.ndim == 1 and not external:
        sm = scalar_model(model)
        ql, qdl = qa.tolist(), qda.tolist()
        t = rnea_single(sm, ql, qdl, qdda.tolist(), g.tolist())
        if passive and sm.has_passive:
            t = [a - b for a, b in zip(t, passive_single(sm, ql, qdl), strict=True)]
        return np.array(t)
    if not external:
        shape = np.broadcast_shapes(qa.shape, qda.shape, qdda.shape)
        states = math.prod(shape[:-1])
        if states >= COLUMNS_MIN_STATES:
            return _inverse_dynamics_columns(model, qa, qda, qdda, g, shape, passive)
    kin = kinematics if kinematics is not None else forward_kinematics(model, qa)
    z, o = kin.axes, kin.origins
    S = model.support
    rev, pri = model.revolute[:, None], model.prismatic[:, None]
    batch = qa.shape[:-1]
    n = model.n
    qd_ = qda[..., None]
    qdd_ = qdda[..., None]

    # Outward: angular velocity and acceleration of each body (sums over supporting joints).
    wz = z * (qd_ * rev)
    omega = S @ wz
    pad = np.zeros((*batch, n + 1, 3))
    pad[..., :n, :] = omega
    omega_p = pad[..., model.parent, :]
    wxz = cross(omega_p, z)
    omegadot = S @ (rev * (z * qdd_ + wxz * qd_))
    pad[..., :n, :] = omegadot
    omegadot_p = pad[..., model.parent, :]
    # Acceleration of joint origins: a_i = a_λ + ω̇_λ×r + ω_λ×(ω_λ×r) + prismatic terms.
    opad = np.zeros((*batch, n + 1, 3))
    opad[..., :n, :] = o
    r = o - opad[..., model.parent, :]
    rdd = cross(omegadot_p, r) + cross(omega_p, cross(omega_p, r))
    if model.has_prismatic:
        rdd += pri * (2.0 * wxz * qd_ + z * qdd_)
    a = S @ rdd - g
    # Newton–Euler per body, then sums over subtrees.
    R = world_rotations(kin)
    c = world_com(model, kin, R)
    rc = c - o
    ac = a + cross(omegadot, rc) + cross(omega, cross(omega, rc))
    F = model.mass[:, None] * ac
    # Euler (5.13) in body axes with the constant tensor, then back to world axes
    wb = np.einsum("...ji,...j->...i", R, omega)
    wdb = np.einsum("...ji,...j->...i", R, omegadot)
    Ic = model.inertia_com
    Nb = _const_matvec(Ic, wdb) + cross(wb, _const_matvec(Ic, wb))
    N = np.einsum("...ij,...j->...i", R, Nb)
    L = N + cross(c, F)  # moment about the world origin
    if external:
        _external(model, kin, external, F, L)
    D = S.T
    f = D @ F
    nm = D @ L - cross(o, f)
    moment = rev * nm + pri * f
    tau: Array = (
        z[..., 0] * moment[..., 0] + z[..., 1] * moment[..., 1] + z[..., 2] * moment[..., 2]
    )
    if passive and model.has_passive:
        tau = tau - passive_torques(model, qa, qda)
    return tau


COLUMNS_MIN_STATES = 128
"""From this many states on, the batch RNEA runs the scalar recursion on per-joint columns."""


def _inverse_dynamics_columns(
    model: KinematicModel,
    qa: Array,
    qda: Array,
    qdda: Array,
    g: Array,
    shape: tuple[int, ...],
    passive: bool,
) -> Array:
    """The batch RNEA as :func:`~motiond.controllers.local.rnea_scalar.rnea_columns`: each
    joint's values over all states contiguous, one numpy operation per scalar operation."""
    n = model.n

    def columns(x: Array) -> list[Array]:
        return list(np.ascontiguousarray(np.broadcast_to(x, shape).reshape(-1, n).T))

    t = rnea_columns(scalar_model(model), columns(qa), columns(qda), columns(qdda), g.tolist())
    tau: Array = np.stack(t, axis=-1).reshape(shape)
    if passive and model.has_passive:
        tau -= passive_torques(model, qa, qda)
    return tau


def gravity_torques(
    model: KinematicModel, q: ArrayLike, *, kinematics: Kinematics | None = None
) -> Array:
    """``g(q)``: torques that hold the rig still against gravity [N·m | N]."""
    qa = as_joint_vector(model, q, "q")
    zero = np.zeros_like(qa)
    return inverse_dynamics(model, qa, zero, zero, passive=False, kinematics=kinematics)


def coriolis_torques(
    model: KinematicModel, q: ArrayLike, qd: ArrayLike, *, kinematics: Kinematics | None = None
) -> Array:
    """``C(q, q̇) q̇``: Coriolis and centrifugal torques (no gravity) [N·m | N]."""
    qa = as_joint_vector(model, q, "q")
    return inverse_dynamics(
        model,
        qa,
        qd,
        np.zeros_like(qa),
        gravity=np.zeros(3),
        passive=False,
        kinematics=kinematics,
    )


def bias_torques(
    model: KinematicModel,
    q: ArrayLike,
    qd: ArrayLike,
    *,
    external: Sequence[Wrench] = (),
    passive: bool = True,
    kinematics: Kinematics | None = None,
) -> Array:
    """``h(q, q̇) − τ_passive − ΣJᵀw``: the torque needed for zero acceleration [N·m | N]."""
    qa = as_joint_vector(model, q, "q")
    return inverse_dynamics(
        model,
        qa,
        qd,
        np.zeros_like(qa),
        external=external,
        passive=passive,
        kinematics=kinematics,
    )


def forward_dynamics(
    model: KinematicModel,
    q: ArrayLike,
    qd: ArrayLike,
    tau: ArrayLike,
    *,
    external: Sequence[Wrench] = (),
    passive: bool = True,
    locked: Sequence[str] = (),
) -> Array:
    """Joint accelerations ``q̈ = M⁻¹(τ + τ_passive + ΣJᵀw − h)`` [rad/s² | m/s²], ``(..., n)``.

    Args:
        model: the tree.
        q, qd: the state, ``(..., n)``.
        tau: joint (actuator) torques ``(..., n)``; virtual joints take their generalised force.
        external: wrenches on the rig.
        passive: include the joint characteristics and friction.
        locked: joints held still (q̈ = 0; e.g. Luxo's virtual base translations when the lamp
            stands on a desk): the others move under the reduced system ``M_ff q̈_f = rhs_f``.
            Their velocity should be 0.
    """
    qa = as_joint_vector(model, q, "q")
    if qa.ndim == 1 and not external and not locked:
        fast = _forward_dynamics_single(model, qa, qd, tau, passive)
        if fast is not None:
            return fast
    # a single state without wrenches needs no FK: M and the bias take the scalar recursions
    kin = forward_kinematics(model, qa) if (qa.ndim > 1 or external) else None
    M = mass_matrix(model, qa, kinematics=kin)
    h = bias_torques(model, qa, qd, external=external, passive=passive, kinematics=kin)
    rhs = as_joint_vector(model, tau, "tau") - h
    if locked:
        free = np.ones(model.n, dtype=bool)
        for name in locked:
            free[model.dof_index(name)] = False
        idx = np.flatnonzero(free)
        qdd_locked = np.zeros(rhs.shape)
        Mf = M[..., idx[:, None], idx]
        qdd_locked[..., idx] = np.linalg.solve(Mf, rhs[..., idx, None])[..., 0]
        return qdd_locked
    qdd: Array = np.asarray(np.linalg.solve(M, rhs[..., None])[..., 0], dtype=np.float64)
    return qdd


def _forward_dynamics_single(
    model: KinematicModel, qa: Array, qd: ArrayLike, tau: ArrayLike, passive: bool
) -> Array | None:
    """One state, no wrenches, nothing locked: the scalar CRBA and RNEA, and a written-out
    Cholesky solve of M up to ``MAX_GENERATED`` DOF (LAPACK's LU above); None when the inputs
    are batches or M is not numerically positive definite (the caller's path then decides)."""
    qda = as_joint_vector(model, qd, "qd")
    taua = as_joint_vector(model, tau, "tau")
    if qda.ndim != 1 or taua.ndim != 1:
        return None
    sm = scalar_model(model)
    ql, qdl = qa.tolist(), qda.tolist()
    M = mass_matrix_single(sm, ql)
    h = rnea_single(sm, ql, qdl, [0.0] * model.n, model.gravity.tolist())
    rhs = [t - b for t, b in zip(taua.tolist(), h, strict=True)]
    if passive and sm.has_passive:
        rhs = [r + p for r, p in zip(rhs, passive_single(sm, ql, qdl), strict=True)]
    if model.n > MAX_GENERATED:  # LAPACK wins over a loop Cholesky at this size
        qdd: Array = np.linalg.solve(np.array(M), np.array(rhs))
        return qdd
    x = spd_solver(model.n)(M, rhs)
    return None if x is None else np.array(x)


def external_joint_torques(
    model: KinematicModel, kin: Kinematics, wrenches: Sequence[Wrench]
) -> Array:
    """``Σ J_kᵀ w_k`` for wrenches at frame origins (world axes unless ``local``) [N·m | N]."""
    out = np.zeros((*kin.q.shape[:-1], model.n))
    for w in wrenches:
        k = model.frame_index(w.frame)
        J = frame_jacobian(model, kin, k, local=w.local)
        wv = np.concatenate(
            [
                np.broadcast_to(w.force, (*kin.q.shape[:-1], 3)),
                np.broadcast_to(w.moment, (*kin.q.shape[:-1], 3)),
            ],
            axis=-1,
        )
        out += np.einsum("...ri,...r->...i", J, wv)
    return out
