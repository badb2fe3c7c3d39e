"""The inverse dynamics along a trajectory and its derivatives, for the minimum-effort planner.

``τ = ID(q, q̇, q̈)`` (:func:`~motiond.controllers.local.dynamics.inverse_dynamics`, the
actuator torque: rigid body, gravity, springs, damping, friction, payload) at many states at
once, and the three partial derivatives the planner's Jacobians are built from:

* ``∂τ/∂q̈ = M(q)`` exactly (τ is affine in q̈): the mass matrix of
  :func:`~motiond.controllers.local.mass_matrix.mass_matrix`;
* ``∂τ/∂q`` and ``∂τ/∂q̇`` by central differences with a relative step ``h = 10⁻⁶·max(1, |x|)``
  (truncation ~h² ≈ 10⁻¹², rounding ~ε/h ≈ 10⁻¹⁰ of the torque scale), every perturbed
  state of every sample in *one* batched call — the batch RNEA costs about as much per state
  as the unperturbed evaluation, so the derivatives cost ``4·m`` evaluations for ``m`` moving
  joints — fewer on a branched tree, where joints of different branches are perturbed in the
  same state (:func:`perturbation_groups`: the hand's 20 joints in 4 groups).
  ``tests/controllers/planning/test_effort_derivatives.py`` checks them against the closed
  forms of a pendulum and against independent finite differences on the L-3 and the hand.

The optimiser sees the Coulomb friction smoothed over at least
:data:`PLANNING_VELOCITY_SCALE` (:func:`planning_model`): the model's ``F_c·tanh(q̇/v_s)``
with ``v_s = 0.01 rad/s`` is a step a quadratic model cannot follow (on the hand, whose
effort is mostly friction, the barrier method took 237 iterations, 17 s, with it and 21
with no Coulomb term).  The plan's figures and its limit checks use the model as it is.

Units: q [rad | m], q̇ [rad/s | m/s], q̈ [rad/s² | m/s²], τ [N·m | N].
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from motiond.controllers.local.dynamics import inverse_dynamics
from motiond.controllers.local.mass_matrix import mass_matrix
from motiond.controllers.local.model import KinematicModel

__all__ = [
    "PLANNING_VELOCITY_SCALE",
    "TorqueDerivatives",
    "perturbation_groups",
    "planning_model",
    "torque_derivatives",
    "torques",
]

Array = npt.NDArray[np.float64]

RELATIVE_STEP = 1e-6
"""Central-difference step relative to ``max(1, |x|)``."""

PLANNING_VELOCITY_SCALE = 0.1
"""The least Coulomb smoothing speed v_s [rad/s | m/s] the optimiser works with."""


def planning_model(model: KinematicModel) -> KinematicModel:
    """``model`` with every Coulomb term smoothed over at least :data:`PLANNING_VELOCITY_SCALE`
    (itself when none is sharper); cached in ``model.cache``."""
    key = "effort_planning_model"
    cached = model.cache.get(key)
    if isinstance(cached, KinematicModel):
        return cached
    sharp = [
        j.friction.coulomb > 0.0 and j.friction.velocity_scale < PLANNING_VELOCITY_SCALE
        for j in model.joints
    ]
    if not any(sharp):
        out = model
    else:
        joints = [
            replace(j, friction=replace(j.friction, velocity_scale=PLANNING_VELOCITY_SCALE))
            if s
            else j
            for j, s in zip(model.joints, sharp, strict=True)
        ]
        out = KinematicModel(joints, model.extra_frames, gravity=model.gravity, name=model.name)
    model.cache[key] = out
    return out


@dataclass(frozen=True)
class TorqueDerivatives:
    """τ and its partials at ``M`` states, for the joints ``columns`` (indices into q).

    Attributes:
        tau: ``(M, n)`` [N·m | N].
        dq: ``(M, n, m)``: ``dq[s, i, c] = ∂τ_i/∂q_columns[c]`` at state s.
        dqd: ``(M, n, m)``, w.r.t. the velocities.
        dqdd: ``(M, n, m)``, w.r.t. the accelerations (the mass matrix's columns).
    """

    tau: Array
    dq: Array
    dqd: Array
    dqdd: Array


def torques(model: KinematicModel, q: Array, qd: Array, qdd: Array) -> Array:
    """Actuator torques ``(M, n)`` at ``M`` states (passive torques included)."""
    return np.asarray(inverse_dynamics(model, q, qd, qdd, passive=True), dtype=np.float64)


def perturbation_groups(model: KinematicModel, columns: npt.ArrayLike) -> list[list[int]]:
    """Columns that can be perturbed in one state: no two move a common joint's torque.

    ``q_j`` changes ``τ_i`` only when i is j, an ancestor or a descendant (the subtree of an
    unrelated joint neither moves with j nor carries it), so joints of different branches —
    the hand's five fingers — share a perturbed state (Curtis–Powell–Reid compression:
    greedy colouring of the column intersection graph).  Returns positions into ``columns``.
    """
    cols = np.asarray(columns, dtype=np.intp)
    related = (model.support + model.support.T) > 0.0
    groups: list[list[int]] = []
    reach: list[npt.NDArray[np.bool_]] = []
    for c, j in enumerate(cols):
        rows = related[:, j]
        for g, r in zip(groups, reach, strict=True):
            if not np.any(r & rows):
                g.append(c)
                r |= rows
                break
        else:
            groups.append([c])
            reach.append(rows.copy())
    return groups


def torque_derivatives(
    model: KinematicModel, q: Array, qd: Array, qdd: Array, columns: npt.ArrayLike
) -> TorqueDerivatives:
    """τ and ``∂τ/∂q``, ``∂τ/∂q̇``, ``∂τ/∂q̈`` w.r.t. the joints ``columns`` at ``M`` states.

    Args:
        model: the tree.
        q, qd, qdd: ``(M, n)`` states.
        columns: indices (into the model's q) of the joints to differentiate by.
    """
    cols = np.asarray(columns, dtype=np.intp)
    M, n = q.shape
    m = cols.size
    groups = perturbation_groups(model, cols)
    k = len(groups)
    related = (model.support + model.support.T) > 0.0
    hq = RELATIVE_STEP * np.maximum(1.0, np.abs(q[:, cols]))  # (M, m)
    hv = RELATIVE_STEP * np.maximum(1.0, np.abs(qd[:, cols]))
    # batch layout: [base, q+ (k), q- (k), qd+ (k), qd- (k)] per group, each (M, n)
    Q = np.broadcast_to(q, (1 + 4 * k, M, n)).copy()
    V = np.broadcast_to(qd, (1 + 4 * k, M, n)).copy()
    A = np.broadcast_to(qdd, (1 + 4 * k, M, n))
    for g, members in enumerate(groups):
        for c in members:
            j = cols[c]
            Q[1 + g, :, j] += hq[:, c]
            Q[1 + k + g, :, j] -= hq[:, c]
            V[1 + 2 * k + g, :, j] += hv[:, c]
            V[1 + 3 * k + g, :, j] -= hv[:, c]
    tau_all = torques(model, Q.reshape(-1, n), V.reshape(-1, n), A.reshape(-1, n)).reshape(
        1 + 4 * k, M, n
    )
    dq = np.zeros((M, n, m))
    dqd = np.zeros((M, n, m))
    for g, members in enumerate(groups):
        sq = tau_all[1 + g] - tau_all[1 + k + g]
        sv = tau_all[1 + 2 * k + g] - tau_all[1 + 3 * k + g]
        for c in members:
            rows = related[:, cols[c]]
            dq[:, rows, c] = sq[:, rows] / (2.0 * hq[:, c : c + 1])
            dqd[:, rows, c] = sv[:, rows] / (2.0 * hv[:, c : c + 1])
    Mq = np.asarray(mass_matrix(model, q), dtype=np.float64)  # (M, n, n)
    return TorqueDerivatives(
        tau=np.ascontiguousarray(tau_all[0]),
        dq=dq,
        dqd=dqd,
        dqdd=np.ascontiguousarray(Mq[:, :, cols]),
    )
