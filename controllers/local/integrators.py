"""Fixed-step integrators of the joint-space dynamics (thesis 6.6 "or, better, Runge–Kutta").

The state is ``(q, q̇)``; the torque is either an array held over the step (zero-order hold,
as a servo's output between two control ticks) or a function ``tau(q, qd)`` evaluated at each
stage.  Both integrators broadcast over batch dimensions like the dynamics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.dynamics import Wrench, forward_dynamics
from motiond.controllers.local.frames import Array
from motiond.controllers.local.model import KinematicModel

__all__ = ["TorqueInput", "rk4_step", "semi_implicit_euler_step"]

TorqueInput = ArrayLike | Callable[[Array, Array], Array]
"""A torque [N·m | N] held over the step, or ``tau(q, qd)`` evaluated at every stage."""


def _torque(tau: TorqueInput, q: Array, qd: Array) -> ArrayLike:
    return tau(q, qd) if callable(tau) else tau


def semi_implicit_euler_step(
    model: KinematicModel,
    q: ArrayLike,
    qd: ArrayLike,
    tau: TorqueInput,
    dt: float,
    *,
    external: Sequence[Wrench] = (),
    passive: bool = True,
    locked: Sequence[str] = (),
) -> tuple[Array, Array]:
    """One symplectic (semi-implicit) Euler step: ``q̇⁺ = q̇ + dt·q̈``, ``q⁺ = q + dt·q̇⁺``.

    Args:
        model: the tree.
        q, qd: the state.
        tau: joint torques (held) or ``tau(q, qd)``.
        dt: step [s].
        external: wrenches on the rig (held over the step).
        passive: include joint characteristics and friction.
        locked: joints held still (see :func:`forward_dynamics`).

    Returns:
        ``(q⁺, q̇⁺)``.
    """
    qa = np.asarray(q, dtype=np.float64)
    qda = np.asarray(qd, dtype=np.float64)
    qdd = forward_dynamics(
        model, qa, qda, _torque(tau, qa, qda), external=external, passive=passive, locked=locked
    )
    qd_next = qda + dt * qdd
    return qa + dt * qd_next, qd_next


def rk4_step(
    model: KinematicModel,
    q: ArrayLike,
    qd: ArrayLike,
    tau: TorqueInput,
    dt: float,
    *,
    external: Sequence[Wrench] = (),
    passive: bool = True,
    locked: Sequence[str] = (),
) -> tuple[Array, Array]:
    """One classical 4th-order Runge–Kutta step of ``(q, q̇)`` (4 forward-dynamics calls).

    Arguments as :func:`semi_implicit_euler_step`.
    """
    q0 = np.asarray(q, dtype=np.float64)
    v0 = np.asarray(qd, dtype=np.float64)

    def accel(qs: Array, vs: Array) -> Array:
        return forward_dynamics(
            model, qs, vs, _torque(tau, qs, vs), external=external, passive=passive, locked=locked
        )

    a1 = accel(q0, v0)
    q2, v2 = q0 + 0.5 * dt * v0, v0 + 0.5 * dt * a1
    a2 = accel(q2, v2)
    q3, v3 = q0 + 0.5 * dt * v2, v0 + 0.5 * dt * a2
    a3 = accel(q3, v3)
    q4, v4 = q0 + dt * v3, v0 + dt * a3
    a4 = accel(q4, v4)
    q_next = q0 + (dt / 6.0) * (v0 + 2.0 * v2 + 2.0 * v3 + v4)
    qd_next = v0 + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q_next, qd_next
