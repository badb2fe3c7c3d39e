"""The rig behind the servos: each servo's output torque drives a joint of the kinematic tree,
integrated at 1 kHz with the local-control layer's dynamics (mass matrix, bias torques with
gravity, joint characteristics and external wrenches) by semi-implicit Euler.

Per step (``dt`` = the firmware's control period): each coupled servo sees its shaft state
``θ = offset + gear·direction·q`` (the rig config's convention), runs one control cycle, and applies
``τ_joint = gear·direction·(kt·i + τ_gearbox friction)``. The reflected rotor inertia
``J_rotor·gear²`` is added to the mass matrix diagonal. Joints outside their position limits
meet a hard stop (perfectly inelastic: the position is clamped and the outward velocity
dropped). Virtual joints (Luxo's base translations) and joints listed in ``locked`` stay still.

A hand (:meth:`SimulatedRig.hand`, :mod:`.hand`) moves a joint as a person would: held at a
position by a stiff, strength-capped spring, or pushed with a torque, in the joint frame; the
servos resist it as their loops and torque limits say.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import KinematicModel, Wrench, bias_torques, mass_matrix
from motiond.controllers.local.damped_solve import MAX_GENERATED, spd_solver
from motiond.controllers.local.energy import kinetic_energy, potential_energy
from motiond.controllers.local.rnea_scalar import (
    ScalarModel,
    mass_matrix_single,
    passive_single,
    rnea_single,
    scalar_model,
)

from .firmware import CONTROL_PERIOD
from .hand import DEFAULT_HAND_SPEED, DEFAULT_HAND_STRENGTH, Hand, HandError
from .reduced_tree import reduce_locked_root
from .servo import SimServo
from .tree_codegen import ForwardDynamics, forward_dynamics_function

if TYPE_CHECKING:
    from .bus import SimulatedBus

__all__ = ["RigJoint", "SimulatedRig"]

FloatArray = npt.NDArray[np.float64]
STICTION_SPEED = 0.05  # [rad/s] smoothing of the gearbox's Coulomb friction in the coupled model
HAND_INERTIA_STEPS = 10  # steps between updates of a held joint's effective inertia


@dataclass(frozen=True)
class RigJoint:
    """How one servo drives one joint.

    Attributes:
        joint: The joint's name in the kinematic model.
        servo_id: The servo's ID on the rig (``SimServo.slot``: the ID it answers to unless it
            came fresh from the factory, :attr:`.ServoSpec.factory`).
        bus: Index of its bus in :class:`SimulatedRig`'s ``buses``.
        direction: +1 or −1.
        offset: Servo shaft angle at joint zero [rad] (θ = 0 is the encoder's mid value).
        gear: Joint-to-servo ratio (servo turns per joint turn).
    """

    joint: str
    servo_id: int
    bus: int = 0
    direction: int = 1
    offset: float = 0.0
    gear: float = 1.0


class SimulatedRig:
    """A kinematic tree driven by simulated servos.

    Args:
        model: The tree (gravity, inertias, limits, joint characteristics).
        buses: The buses whose servos drive it; the rig attaches itself to each.
        joints: The servo-to-joint couplings.
        q0: Initial joint positions (``None``: zeros) [rad or m].
        payload: Wrenches held on the rig (e.g. a mass at the tip).
        locked: Extra joints to hold still (virtual joints are always held).
    """

    def __init__(
        self,
        model: KinematicModel,
        buses: Sequence[SimulatedBus],
        joints: Sequence[RigJoint],
        *,
        q0: npt.ArrayLike | None = None,
        payload: Sequence[Wrench] = (),
        locked: Sequence[str] = (),
    ) -> None:
        self.model = model
        self.buses = list(buses)
        self.joints = list(joints)
        self.payload = list(payload)
        self.q: FloatArray = (
            np.zeros(model.n) if q0 is None else np.array(q0, dtype=np.float64).reshape(model.n)
        )
        self.qd: FloatArray = np.zeros(model.n)
        self.t = self.buses[0].clock.now() if self.buses else 0.0
        virtual = [j.name for j in model.joints if getattr(j, "virtual", False)]
        self.locked = sorted({*virtual, *locked} & set(model.dof_names))
        free = np.ones(model.n, dtype=bool)
        for name in self.locked:
            free[model.dof_index(name)] = False
        self._free = np.flatnonzero(free)
        self._servos: list[tuple[int, RigJoint, SimServo]] = []
        self._armature = np.zeros(model.n)
        for j in self.joints:
            servo = self.buses[j.bus].servo_in_slot(j.servo_id)
            index = model.dof_index(j.joint)
            servo.firmware.coupled = True
            servo.firmware.driven_by_rig = True
            self._servos.append((index, j, servo))
            self._armature[index] += servo.motor.inertia * j.gear * j.gear
        by_name = {joint.name: joint for joint in model.joints}
        limits = [by_name[name].limits for name in model.dof_names]
        self._lower = np.array([lim.lower for lim in limits], dtype=np.float64)
        self._upper = np.array([lim.upper for lim in limits], dtype=np.float64)
        self._free_block = np.ix_(self._free, self._free)
        self._armature_free = np.diag(self._armature[self._free])
        # Plain-float path (one state, no payload wrench): the local-control layer's scalar
        # CRBA and RNEA, and a written-out Cholesky solve of the free block.
        self._free_list = [int(i) for i in self._free]
        self._armature_list = [float(a) for a in self._armature]
        self._gravity = [float(g) for g in model.gravity]
        self._solve = spd_solver(len(self._free_list))
        self._lower_list = [float(x) for x in self._lower]
        self._upper_list = [float(x) for x in self._upper]
        self._locked_list = [i for i in range(model.n) if i not in set(self._free_list)]
        self._reduced: ScalarModel | None = None
        self._reduced_at: list[float] = []
        self._generated: ForwardDynamics | None = None  # the free tree's q̈, generated code
        self._generated_for: ScalarModel | None = None
        # Per servo, what a step needs: joint index, gear·direction, offset, firmware, kt,
        # Coulomb and viscous friction.
        self._drive = [
            (index, j.gear * j.direction, j.offset, servo.firmware, servo.motor.kt,
             servo.motor.coulomb, servo.motor.viscous)
            for index, j, servo in self._servos
        ]  # fmt: skip
        self._hands: dict[int, Hand] = {}
        self._hand_inertia: dict[int, float] = {}
        self._hand_age = 0  # steps since the effective inertias were computed
        self._sync_servos()
        for bus in self.buses:
            bus.rig = self

    # -- the hand ------------------------------------------------------------------------
    def hand(
        self,
        joint: str | int,
        position: float | None = None,
        torque: float = 0.0,
        *,
        strength: float = DEFAULT_HAND_STRENGTH,
        speed: float = DEFAULT_HAND_SPEED,
        bus: int | None = None,
    ) -> Hand:
        """Put a hand on a joint (replacing the one there): take it to ``position`` [rad, or m
        for a prismatic joint — the joint frame, the model's ``q``, not the servo's shaft] at
        ``speed`` [rad/s or m/s] with at most ``strength`` [N·m or N], and/or push it with
        ``torque`` [N·m or N]. ``joint`` is the joint's name or the ID (slot) of the servo that
        drives it (``bus``: its bus index, when IDs repeat across buses). The hand stays until
        :meth:`release`; see :mod:`motiond.sim_backend.hand`.

        Raises:
            HandError: an unknown, virtual or locked joint, or a bad value.
        """
        index = self._hand_index(joint, bus)
        name = self.model.dof_names[index]
        previous = self._hands.get(index)
        start = previous.set_point if previous is not None else float(self.q[index])
        h = Hand(name, index, position, float(torque), float(strength), float(speed), start)
        self._hands[index] = h
        self._hand_age = HAND_INERTIA_STEPS  # compute the new joint's inertia at the next step
        return h

    def release(self, joint: str | int, *, bus: int | None = None) -> bool:
        """Take the hand off a joint (name or servo ID, as :meth:`hand`); False if none was on."""
        index = self._hand_index(joint, bus)
        self._hand_inertia.pop(index, None)
        return self._hands.pop(index, None) is not None

    @property
    def hands(self) -> dict[str, Hand]:
        """The hands on the rig now, by joint name."""
        return {h.joint: h for h in self._hands.values()}

    def _hand_index(self, joint: str | int, bus: int | None) -> int:
        if isinstance(joint, str):
            if joint not in self.model.dof_names:
                raise HandError(
                    f"no joint {joint!r} on the rig; its joints are "
                    + ", ".join(self.model.dof_names)
                )
            index = self.model.dof_index(joint)
        else:
            found = [
                self.model.dof_index(j.joint)
                for j in self.joints
                if j.servo_id == joint and (bus is None or j.bus == bus)
            ]
            if not found:
                ids = ", ".join(str(j.servo_id) for j in self.joints)
                raise HandError(f"no servo with ID {joint} drives a joint of the rig (IDs: {ids})")
            if len(found) > 1:
                raise HandError(f"servo ID {joint} is on several buses: say which (bus=)")
            index = found[0]
        name = self.model.dof_names[index]
        if name in self.locked:
            raise HandError(f"joint {name!r} is held still in the simulation (virtual or locked)")
        return index

    def _add_hands(self, taul: list[float], q: list[float], qd: list[float], dt: float) -> None:
        """Add the hands' torques at state ``q``, ``qd`` to ``taul`` (in place), moving their
        set points by ``dt`` [s]."""
        if self._hand_age >= HAND_INERTIA_STEPS:
            self._hand_inertia = self._effective_inertias(q)
            self._hand_age = 0
        self._hand_age += 1
        for index, h in self._hands.items():
            h.advance(dt)
            taul[index] += h.force(q[index], qd[index], self._hand_inertia[index])

    def _effective_inertias(self, q: list[float]) -> dict[int, float]:
        """``1/(M⁻¹)ᵢᵢ`` of each held joint over the free block (rotors included) [kg·m² or
        kg]: the inertia a hand feels there with the other joints free."""
        M = np.array(mass_matrix_single(scalar_model(self.model), q))
        Mf = M[self._free_block] + self._armature_free
        inverse = np.linalg.inv(Mf)
        where = {int(i): k for k, i in enumerate(self._free)}
        return {i: 1.0 / float(inverse[where[i], where[i]]) for i in self._hands}

    def _sync_servos(self) -> None:
        q, qd = self.q.tolist(), self.qd.tolist()  # plain floats: the firmware's math is scalar
        for index, j, servo in self._servos:
            fw = servo.firmware
            fw.position = j.offset + j.gear * j.direction * q[index]
            fw.velocity = j.gear * j.direction * qd[index]

    def servo_torques(self) -> FloatArray:
        """The joint torques the servos apply now [N·m or N]."""
        return np.array(self._servo_torques())

    def _servo_torques(self) -> list[float]:
        tau = [0.0] * self.model.n
        tanh = math.tanh
        for index, j, servo in self._servos:
            m = servo.motor
            fw = servo.firmware
            velocity = fw.velocity
            friction = -m.coulomb * tanh(velocity / STICTION_SPEED) - m.viscous * velocity
            tau[index] += j.gear * j.direction * (m.kt * fw.current + friction)
        return tau

    def update(self, t: float) -> None:
        """Run whole steps up to time ``t`` [s] (every bus calls this; it is idempotent)."""
        dt = CONTROL_PERIOD
        while self.t + dt <= t + 1e-12:
            self.t += dt
            self.step(dt)

    def step(self, dt: float) -> None:
        """One step: servo control cycles, then the tree's motion over ``dt`` [s]."""
        if self.payload:
            self._sync_servos()
            for _, _, servo in self._servos:
                fw = servo.firmware
                fw.t += dt
                fw.step(dt)
                fw.dirty = True
            taul = self._servo_torques()
            if self._hands:
                self._add_hands(taul, self.q.tolist(), self.qd.tolist(), dt)
        else:
            taul = self._step_floats(dt)
            if not taul:
                return
        tau = np.array(taul)
        # With payload wrenches (or a non-SPD free block): the array forms and LAPACK.
        qd = self.qd.copy()
        M = mass_matrix(self.model, self.q)
        h = bias_torques(self.model, self.q, self.qd, external=self.payload)
        Mf = M[self._free_block] + self._armature_free
        qd[self._free] += dt * np.linalg.solve(Mf, (tau - h)[self._free])
        q = self.q + dt * qd
        if (q < self._lower).any() or (q > self._upper).any():
            low, high = q < self._lower, q > self._upper
            q = np.where(low, self._lower, np.where(high, self._upper, q))
            qd = np.where((low & (qd < 0)) | (high & (qd > 0)), 0.0, qd)
        self.q, self.qd = q, qd
        self._sync_servos()

    def _step_floats(self, dt: float) -> list[float]:
        """:meth:`step` without payload wrenches, in plain floats: the same operations as
        :meth:`_sync_servos`, the control cycles and :meth:`_servo_torques`, per servo in one
        pass (each servo's cycle touches only its own state). Returns ``[]`` when done, or
        the joint torques when the free block of M is not numerically positive definite
        (the caller's LU path then moves the tree)."""
        q, qd = self.q.tolist(), self.qd.tolist()
        taul = [0.0] * self.model.n
        tanh = math.tanh
        for index, k, offset, fw, kt, coulomb, viscous in self._drive:
            fw.position = offset + k * q[index]
            velocity = fw.velocity = k * qd[index]
            fw.t += dt
            fw.step(dt)
            fw.dirty = True
            friction = -coulomb * tanh(velocity / STICTION_SPEED) - viscous * velocity
            taul[index] += k * (kt * fw.current + friction)
        if self._hands:
            self._add_hands(taul, q, qd, dt)
        qdd = self._free_accelerations(taul, q, qd)
        if qdd is None:
            return taul
        self._integrate_floats(qdd, dt, q, qd)  # q, qd: the new state
        for index, k, offset, fw, _, _, _ in self._drive:  # = _sync_servos
            fw.position = offset + k * q[index]
            fw.velocity = k * qd[index]
        return []

    def _integrate_floats(
        self,
        qdd: list[float],
        dt: float,
        q: list[float] | None = None,
        qd: list[float] | None = None,
    ) -> None:
        """Semi-implicit Euler of the free joints and the hard stops, in plain floats
        (``q``, ``qd``: the present state as lists, updated in place; default from the rig)."""
        if q is None or qd is None:
            q, qd = self.q.tolist(), self.qd.tolist()
        lower, upper = self._lower_list, self._upper_list
        for k, i in enumerate(self._free_list):
            v = qd[i] + dt * qdd[k]
            x = q[i] + dt * v
            if x < lower[i]:  # an inelastic stop: clamped, the outward velocity dropped
                x = lower[i]
                v = 0.0 if v < 0.0 else v
            elif x > upper[i]:
                x = upper[i]
                v = 0.0 if v > 0.0 else v
            q[i], qd[i] = x, v
        self.q, self.qd = np.array(q), np.array(qd)

    def _reduced_model(self, q: list[float]) -> ScalarModel | None:
        """The tree with the locked joints (at their present positions) folded into the first
        free bodies, or None (nothing locked, or a locked joint under a free one)."""
        if not self._locked_list:
            return None
        at = [q[i] for i in self._locked_list]
        if at != self._reduced_at:  # built once; again only if someone moved a locked joint
            self._reduced = reduce_locked_root(scalar_model(self.model), self._free_list, q)
            self._reduced_at = at
        return self._reduced

    def _free_accelerations(
        self, taul: list[float], ql: list[float] | None = None, qdl: list[float] | None = None
    ) -> list[float] | None:
        """``q̈`` of the free joints in plain floats (None if the free block of M is not
        numerically positive definite: the caller's LU path then decides).

        When the free joints form a tree of their own (nothing locked, or the locked joints
        at the root, folded away), this is one call of code generated for that tree
        (:mod:`.tree_codegen`); otherwise :meth:`_free_accelerations_generic`.
        """
        if ql is None or qdl is None:
            ql, qdl = self.q.tolist(), self.qd.tolist()
        free = self._free_list
        sm = self._reduced_model(ql) if self._locked_list else scalar_model(self.model)
        if sm is None:
            return self._free_accelerations_generic(taul)
        if self._generated_for is not sm:
            arm = [self._armature_list[i] for i in free]
            self._generated = forward_dynamics_function(sm, self._gravity, arm)
            self._generated_for = sm
        assert self._generated is not None
        if len(free) == self.model.n:
            return self._generated(ql, qdl, taul)
        return self._generated([ql[i] for i in free], [qdl[i] for i in free],
                               [taul[i] for i in free])  # fmt: skip

    def _free_accelerations_generic(self, taul: list[float]) -> list[float] | None:
        """:meth:`_free_accelerations` by the local-control layer's scalar CRBA and RNEA and a
        Cholesky solve of the free block (the reference the generated code is tested against)."""
        free, arm = self._free_list, self._armature_list
        ql, qdl = self.q.tolist(), self.qd.tolist()
        sm = self._reduced_model(ql)
        if sm is not None:  # the locked joints folded away: compute the free ones only
            ql, qdl, taul = [ql[i] for i in free], [qdl[i] for i in free], [taul[i] for i in free]
            arm = [arm[i] for i in free]
            free = list(range(len(free)))
        else:
            sm = scalar_model(self.model)
        M = mass_matrix_single(sm, ql)
        h = rnea_single(sm, ql, qdl, [0.0] * sm.n, self._gravity)
        rhs = [t - b for t, b in zip(taul, h, strict=True)]
        if sm.has_passive:
            rhs = [r + p for r, p in zip(rhs, passive_single(sm, ql, qdl), strict=True)]
        if len(free) == sm.n:  # nothing locked, or the locked joints folded away
            for i in free:
                M[i][i] += arm[i]
            Mf, b = M, rhs
        else:
            Mf = [[M[i][j] + (arm[i] if i == j else 0.0) for j in free] for i in free]
            b = [rhs[i] for i in free]
        if len(free) > MAX_GENERATED:  # LAPACK beats a Python-loop Cholesky at this size
            x: list[float] = np.linalg.solve(np.array(Mf), np.array(b)).tolist()
            return x
        return self._solve(Mf, b)

    def energy(self) -> float:
        """Kinetic (links + rotors) plus gravitational potential energy [J]."""
        rotor = 0.5 * float(np.sum(self._armature * self.qd * self.qd))
        return (
            float(kinetic_energy(self.model, self.q, self.qd))
            + rotor
            + float(potential_energy(self.model, self.q))
        )
