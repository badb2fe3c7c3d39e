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
  joints.  ``tests/controllers/planning/test_effort_dynamics.py`` checks them against the
  closed forms of a pendulum and against independent finite differences on the L-3.

Units: q [rad | m], q̇ [rad/s | m/s], q̈ [rad/s² | m/s²], τ [N·m | N].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from motiond.controllers.local.dynamics import inverse_dynamics
from motiond.controllers.local.mass_matrix import mass_matrix
from motiond.controllers.local.model import KinematicModel

__all__ = ["TorqueDerivatives", "torque_derivatives", "torques"]

Array = npt.NDArray[np.float64]

RELATIVE_STEP = 1e-6
"""Central-difference step relative to ``max(1, |x|)``."""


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
    hq = RELATIVE_STEP * np.maximum(1.0, np.abs(q[:, cols]))  # (M, m)
    hv = RELATIVE_STEP * np.maximum(1.0, np.abs(qd[:, cols]))
    # batch layout: [base, q+ (m), q- (m), qd+ (m), qd- (m)], each (M, n)
    Q = np.broadcast_to(q, (1 + 4 * m, M, n)).copy()
    V = np.broadcast_to(qd, (1 + 4 * m, M, n)).copy()
    A = np.broadcast_to(qdd, (1 + 4 * m, M, n))
    for c, j in enumerate(cols):
        Q[1 + c, :, j] += hq[:, c]
        Q[1 + m + c, :, j] -= hq[:, c]
        V[1 + 2 * m + c, :, j] += hv[:, c]
        V[1 + 3 * m + c, :, j] -= hv[:, c]
    tau_all = torques(model, Q.reshape(-1, n), V.reshape(-1, n), A.reshape(-1, n)).reshape(
        1 + 4 * m, M, n
    )
    tau = tau_all[0]
    dq = (tau_all[1 : 1 + m] - tau_all[1 + m : 1 + 2 * m]) / (2.0 * hq.T[:, :, None])
    dqd = (tau_all[1 + 2 * m : 1 + 3 * m] - tau_all[1 + 3 * m :]) / (2.0 * hv.T[:, :, None])
    Mq = np.asarray(mass_matrix(model, q), dtype=np.float64)  # (M, n, n)
    return TorqueDerivatives(
        tau=np.ascontiguousarray(tau),
        dq=np.ascontiguousarray(np.transpose(dq, (1, 2, 0))),
        dqd=np.ascontiguousarray(np.transpose(dqd, (1, 2, 0))),
        dqdd=np.ascontiguousarray(Mq[:, :, cols]),
    )
