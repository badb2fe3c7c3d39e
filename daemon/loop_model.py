"""The rig's kinematic model seen from the loop, and the feedforward stage.

The model (``kinematics:``) may have more degrees of freedom than the rig has servos: passive or
virtual joints that no servo drives.  :class:`RigModel` maps the actuated joints (loop order) to
the model's DOFs, keeps the virtual ones at their home position, and owns the scratch
configuration every solve writes into.  :class:`FeedforwardStage` computes τ_ff at the
reference each tick — by inverse dynamics (RNEA with gravity and passive torques) once the
model is attached, nothing before.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import KinematicModel, inverse_dynamics, prepare_restarts
from motiond.controllers.motion.tracking import with_joint_bounds
from motiond.daemon.loop_state import FloatArray, LoopState

__all__ = ["FeedforwardModel", "FeedforwardStage", "RigModel"]

FeedforwardModel = Callable[[FloatArray, FloatArray, FloatArray, FloatArray], None]
"""``(q, qd, qdd, out)``: τ_ff of the actuated joints at that state, written into ``out``
[N·m or N per joint]."""


class RigModel:
    """The kinematic model of the rig, mapped to the loop's joints.

    Args:
        state: the loop's state (its joint names, soft limits and home positions).
        model: the rig's kinematic model.

    Attributes:
        dof: per actuated joint, its DOF index in the model.
        virtual: the model's DOFs that no servo drives (locked in IK, at their home position).
        qm: scratch configuration of the whole model [rad or m per DOF].
        ik_model: the model with the soft joint limits as bounds (IK solutions stay within them).
    """

    def __init__(self, state: LoopState, model: KinematicModel) -> None:
        self.model = model
        self.dof: npt.NDArray[np.intp] = np.array(
            [model.dof_index(n) for n in state.names], dtype=np.intp
        )
        self.virtual = tuple(n for n in model.dof_names if n not in state.index)
        self.qm = np.zeros(model.n)
        self._qdm = np.zeros(model.n)
        self._qddm = np.zeros(model.n)
        for name in self.virtual:  # virtual joints rest at their home position
            j = state.rig.joints.get(name)
            self.qm[model.dof_index(name)] = j.home if j is not None else 0.0
        self.ik_model: KinematicModel = with_joint_bounds(model, state.motion_limits)
        prepare_restarts(self.ik_model)  # the goal checks' restarts: built here, not in a tick

    def at(self, q: FloatArray) -> FloatArray:
        """The scratch model configuration with the actuated joints at ``q`` (the virtual ones
        at home); overwritten by the next call."""
        self.qm[self.dof] = q
        return self.qm

    def inverse_dynamics(
        self, q: FloatArray, qd: FloatArray, qdd: FloatArray, out: FloatArray
    ) -> None:
        """τ_ff of the actuated joints: RNEA with gravity and passive torques at the reference."""
        self.qm[self.dof] = q
        self._qdm[self.dof] = qd
        self._qddm[self.dof] = qdd
        tau = inverse_dynamics(self.model, self.qm, self._qdm, self._qddm)
        out[:] = tau[self.dof]


def _none(q: FloatArray, qd: FloatArray, qdd: FloatArray, out: FloatArray) -> None:
    """No model: τ_ff stays as it is (zero)."""


class FeedforwardStage:
    """τ_ff at this tick's reference (``ref``, ``ref_v``, ``ref_a``) into ``feedforward``.

    Attributes:
        model: the feedforward model (default: none, τ_ff = 0; the rig model's inverse
            dynamics once attached; tests set their own).
    """

    reads: ClassVar[frozenset[str]] = frozenset({"ref", "ref_v", "ref_a"})
    writes: ClassVar[frozenset[str]] = frozenset({"feedforward"})

    def __init__(self, state: LoopState) -> None:
        self.state = state
        self.model: FeedforwardModel = _none

    def step(self) -> None:
        """Compute τ_ff at the reference."""
        s = self.state
        self.model(s.ref, s.ref_v, s.ref_a, s.feedforward)
