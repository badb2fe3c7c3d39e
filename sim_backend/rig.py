"""The rig behind the servos: each servo's output torque drives a joint of the kinematic tree,
integrated at 1 kHz with the local-control layer's dynamics (mass matrix, bias torques with
gravity, joint characteristics and external wrenches) by semi-implicit Euler.

Per step (``dt`` = the firmware's control period): each coupled servo sees its shaft state
``θ = offset + gear·direction·q`` (the rig config's convention), runs one control cycle, and applies
``τ_joint = gear·direction·(kt·i + τ_gearbox friction)``. The reflected rotor inertia
``J_rotor·gear²`` is added to the mass matrix diagonal. Joints outside their position limits
meet a hard stop (perfectly inelastic: the position is clamped and the outward velocity
dropped). Virtual joints (Luxo's base translations) and joints listed in ``locked`` stay still.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import KinematicModel, Wrench, bias_torques, mass_matrix
from motiond.controllers.local.energy import kinetic_energy, potential_energy

from .firmware import CONTROL_PERIOD
from .servo import SimServo

if TYPE_CHECKING:
    from .bus import SimulatedBus

__all__ = ["RigJoint", "SimulatedRig"]

FloatArray = npt.NDArray[np.float64]
STICTION_SPEED = 0.05  # [rad/s] smoothing of the gearbox's Coulomb friction in the coupled model


@dataclass(frozen=True)
class RigJoint:
    """How one servo drives one joint.

    Attributes:
        joint: The joint's name in the kinematic model.
        servo_id: The servo's bus ID.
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
            servo = self.buses[j.bus].servo(j.servo_id)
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
        self._sync_servos()
        for bus in self.buses:
            bus.rig = self

    def _sync_servos(self) -> None:
        for index, j, servo in self._servos:
            fw = servo.firmware
            fw.position = j.offset + j.gear * j.direction * self.q[index]
            fw.velocity = j.gear * j.direction * self.qd[index]

    def servo_torques(self) -> FloatArray:
        """The joint torques the servos apply now [N·m or N]."""
        tau = np.zeros(self.model.n)
        for index, j, servo in self._servos:
            m = servo.motor
            fw = servo.firmware
            friction = (
                -m.coulomb * math.tanh(fw.velocity / STICTION_SPEED) - m.viscous * fw.velocity
            )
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
        self._sync_servos()
        for _, _, servo in self._servos:
            fw = servo.firmware
            fw.t += dt
            fw.step(dt)
            fw.dirty = True
        tau = self.servo_torques()
        M = mass_matrix(self.model, self.q)
        h = bias_torques(self.model, self.q, self.qd, external=self.payload)
        free = self._free
        Mf = M[self._free_block] + self._armature_free
        qd = self.qd.copy()
        qd[free] += dt * np.linalg.solve(Mf, (tau - h)[free])
        q = self.q + dt * qd
        if (q < self._lower).any() or (q > self._upper).any():
            low, high = q < self._lower, q > self._upper
            q = np.where(low, self._lower, np.where(high, self._upper, q))
            qd = np.where((low & (qd < 0)) | (high & (qd > 0)), 0.0, qd)
        self.q, self.qd = q, qd
        self._sync_servos()

    def energy(self) -> float:
        """Kinetic (links + rotors) plus gravitational potential energy [J]."""
        rotor = 0.5 * float(np.sum(self._armature * self.qd * self.qd))
        return (
            float(kinetic_energy(self.model, self.q, self.qd))
            + rotor
            + float(potential_energy(self.model, self.q))
        )
