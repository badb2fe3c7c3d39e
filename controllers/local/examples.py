"""The worked models of thesis ch. 10 (and two 7-DOF arms), built from Python.

These are the same models as the YAML examples in ``docs/local-control.md``; tests and the
benchmark use them, and rigs may start from them.  Dimensions are desk-rig scale [m, kg].
"""

from __future__ import annotations

import math

import numpy as np

from motiond.controllers.local.frames import transform, translation
from motiond.controllers.local.inertia import Inertia
from motiond.controllers.local.joint import (
    Frame,
    Friction,
    Joint,
    JointCharacteristics,
    JointKind,
    JointLimits,
)
from motiond.controllers.local.model import KinematicModel
from motiond.controllers.local.placement import Placement

__all__ = [
    "HAND_FINGERS",
    "PANDA_LIMITS",
    "hand",
    "luxo",
    "motoman_l3",
    "panda_like_arm",
    "seven_dof_arm",
]

DEG = math.pi / 180.0
R = JointKind.REVOLUTE
P = JointKind.PRISMATIC


def motoman_l3(l1: float = 0.12, l2: float = 0.10, tool: float = 0.04) -> KinematicModel:
    """The Yasukawa Motoman L-3 of §10.3: 5R in modified DH (Craig).

    Frames: ``j1..j5`` (the thesis' frames 1..5), ``tool`` at ``tool`` [m] along z5.
    """
    rows = [  # (a_{i-1}, α_{i-1}, d_i, θ_i)
        (0.0, 0.0, 0.0, 0.0),
        (0.0, -90 * DEG, 0.0, 0.0),
        (l1, 0.0, 0.0, 0.0),
        (l2, 0.0, 0.0, 0.0),
        (0.0, 90 * DEG, 0.0, 0.0),
    ]
    boxes = [
        (0.20, (0.04, 0.04, 0.04)),
        (0.15, (l1, 0.03, 0.03)),
        (0.10, (l2, 0.025, 0.025)),
        (0.05, (0.03, 0.03, 0.03)),
        (0.04, (0.02, 0.02, 0.03)),
    ]
    coms = [(0, 0, 0), (l1 / 2, 0, 0), (l2 / 2, 0, 0), (0.01, 0, 0), (0, 0, 0.01)]
    joints = []
    for i, ((a, alpha, d, theta), (m, size), com) in enumerate(zip(rows, boxes, coms, strict=True)):
        joints.append(
            Joint(
                f"j{i + 1}",
                R,
                Placement.modified_dh(a, alpha, d, theta),
                parent=f"j{i}" if i else None,
                limits=JointLimits(-170 * DEG, 170 * DEG, velocity=6.0, effort=2.0),
                inertia=Inertia.box(m, size, com),
                friction=Friction(coulomb=0.01, viscous=0.005),
            )
        )
    frames = [Frame("tool", "j5", translation(0.0, 0.0, tool))]
    return KinematicModel(joints, frames, name="motoman_l3")


def luxo(l1: float = 0.15, l2: float = 0.15, head: float = 0.06) -> KinematicModel:
    """The Luxo lamp of §10.4: three virtual base translations, then base yaw, shoulder,
    elbow and head (modified DH).  Frames: ``head`` (the lamp head, ``head`` [m] along x4)."""
    virtual = [
        Joint(
            f"base_{ax}",
            P,
            Placement.general(axis=v),
            parent=par,
            virtual=True,
            limits=JointLimits(-1.0, 1.0),
        )
        for ax, v, par in (
            ("x", (1, 0, 0), None),
            ("y", (0, 1, 0), "base_x"),
            ("z", (0, 0, 1), "base_y"),
        )
    ]
    spring = JointCharacteristics(
        stiffness=0.05, rest=0.0, damping=0.01, limit_stiffness=5.0, limit_damping=0.05
    )
    arm = [
        Joint(
            "base_yaw",
            R,
            Placement.modified_dh(0, 0, 0.03, 0),
            parent="base_z",
            limits=JointLimits(-150 * DEG, 150 * DEG, velocity=5.0, effort=1.5),
            inertia=Inertia.box(0.30, (0.10, 0.10, 0.03), (0, 0, -0.015)),
        ),
        Joint(
            "shoulder",
            R,
            Placement.modified_dh(0, -90 * DEG, 0, 0),
            parent="base_yaw",
            limits=JointLimits(-120 * DEG, 30 * DEG, velocity=5.0, effort=1.5),
            inertia=Inertia.box(0.08, (l1, 0.02, 0.02), (l1 / 2, 0, 0)),
            characteristics=spring,
        ),
        Joint(
            "elbow",
            R,
            Placement.modified_dh(l1, 0, 0, 0),
            parent="shoulder",
            limits=JointLimits(-10 * DEG, 150 * DEG, velocity=5.0, effort=1.5),
            inertia=Inertia.box(0.06, (l2, 0.02, 0.02), (l2 / 2, 0, 0)),
            characteristics=spring,
        ),
        Joint(
            "head_tilt",
            R,
            Placement.modified_dh(l2, 0, 0, 0),
            parent="elbow",
            limits=JointLimits(-120 * DEG, 120 * DEG, velocity=5.0, effort=1.0),
            inertia=Inertia.box(0.10, (head, 0.05, 0.05), (head / 2, 0, 0)),
            friction=Friction(coulomb=0.005, viscous=0.002),
        ),
    ]
    frames = [Frame("head", "head_tilt", translation(head, 0.0, 0.0))]
    return KinematicModel([*virtual, *arm], frames, name="luxo")


HAND_FINGERS = ("little", "ring", "middle", "index", "thumb")
"""The hand's fingers D1..D5 (§10.6) in order; tips are ``<finger>_tip``."""


def hand(l1: float = 0.045, l2: float = 0.030, l3: float = 0.022) -> KinematicModel:
    """The hand of §10.6: a palm (fixed) carrying five 4R fingers; the thumb's first placement
    is rotated.  Joints ``<finger>_1..4``, tips ``<finger>_tip``."""
    palm = Joint(
        "palm",
        JointKind.FIXED,
        Placement.general((0, 0, 0.02)),
        inertia=Inertia.box(0.15, (0.09, 0.08, 0.02)),
    )
    bases = [(-0.03, 0.04), (-0.01, 0.045), (0.01, 0.047), (0.03, 0.045), (0.045, -0.01)]
    flex = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # 1T2 of §10.6
    thumb = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # 0T1(D5)
    joints = [palm]
    frames = []
    for name, (x0, y0) in zip(HAND_FINGERS, bases, strict=True):
        first = thumb if name == "thumb" else np.eye(3)
        scale = 0.8 if name in ("little", "thumb") else 1.0
        lengths = (l1 * scale, l2 * scale, l3 * scale)
        limits = [
            JointLimits(-25 * DEG, 25 * DEG),
            JointLimits(-10 * DEG, 90 * DEG),
            JointLimits(0.0, 100 * DEG),
            JointLimits(0.0, 80 * DEG),
        ]
        placements = [
            Placement.general((x0, y0, 0.0), first),
            Placement.general((0, 0, 0), flex),
            Placement.general((lengths[0], 0, 0)),
            Placement.general((lengths[1], 0, 0)),
        ]
        seg = [0.0, lengths[0], lengths[1], lengths[2]]
        masses = [0.002, 0.012, 0.008, 0.005]
        for k in range(4):
            size = (max(seg[k], 0.01), 0.016, 0.014)
            joints.append(
                Joint(
                    f"{name}_{k + 1}",
                    R,
                    placements[k],
                    parent="palm" if k == 0 else f"{name}_{k}",
                    limits=limits[k],
                    inertia=Inertia.box(masses[k], size, (seg[k] / 2, 0, 0)),
                    characteristics=JointCharacteristics(damping=1e-3),
                    friction=Friction(coulomb=1e-3, viscous=1e-4),
                )
            )
        frames.append(Frame(f"{name}_tip", f"{name}_4", translation(lengths[2])))
    return KinematicModel(joints, frames, name="hand")


def seven_dof_arm(scale: float = 0.5) -> KinematicModel:
    """A 7R anthropomorphic arm (KUKA-iiwa-like standard DH, lengths × ``scale``) with limits.

    Frames: ``j1..j7`` (standard DH frames 1..7) and ``tool`` 0.05 m along z7.
    """
    rows = [  # standard DH (a, α, d, θ)
        (0.0, -90 * DEG, 0.34 * scale, 0.0),
        (0.0, 90 * DEG, 0.0, 0.0),
        (0.0, 90 * DEG, 0.40 * scale, 0.0),
        (0.0, -90 * DEG, 0.0, 0.0),
        (0.0, -90 * DEG, 0.40 * scale, 0.0),
        (0.0, 90 * DEG, 0.0, 0.0),
        (0.0, 0.0, 0.126 * scale, 0.0),
    ]
    lim = [170, 120, 170, 120, 170, 120, 175]
    joints = [
        Joint(
            f"j{i + 1}",
            R,
            Placement.dh(*row),
            parent=f"j{i}" if i else None,
            limits=JointLimits(-lim[i] * DEG, lim[i] * DEG, velocity=3.0, effort=5.0),
            inertia=Inertia.box(0.4 - 0.04 * i, (0.05, 0.05, 0.08), (0, 0, -0.02)),
        )
        for i, row in enumerate(rows)
    ]
    frames = [Frame("tool", "j7", transform(None, (0.0, 0.0, 0.05)))]
    return KinematicModel(joints, frames, name="seven_dof_arm")


PANDA_LIMITS = (
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
)
"""Franka Emika Panda's published joint position limits [rad], joints 1..7 (the robot's
datasheet / ``franka_ros`` ``joint_limits.yaml``): tight and asymmetric — joint 4 may not
straighten (q4 < −4°) and joint 6 barely passes zero (q6 > −1°)."""


def panda_like_arm(scale: float = 1.0) -> KinematicModel:
    """A 7R arm with Franka Emika Panda's modified-DH geometry (Craig; lengths × ``scale``)
    and its published tight, asymmetric limits (:data:`PANDA_LIMITS`) — the hard case for IK
    under joint limits.  Link masses are the right order, not Franka's identified values.

    Frames: ``j1..j7`` (the link frames) and ``flange`` 0.107 m along z7 (× ``scale``).
    """
    rows = [  # modified DH (a_{i-1}, α_{i-1}, d_i, θ_i), Franka's documentation
        (0.0, 0.0, 0.333, 0.0),
        (0.0, -90 * DEG, 0.0, 0.0),
        (0.0, 90 * DEG, 0.316, 0.0),
        (0.0825, 90 * DEG, 0.0, 0.0),
        (-0.0825, -90 * DEG, 0.384, 0.0),
        (0.0, 90 * DEG, 0.0, 0.0),
        (0.088, 90 * DEG, 0.0, 0.0),
    ]
    masses = [4.0, 4.0, 3.0, 3.0, 2.5, 1.5, 0.5]
    efforts = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
    velocities = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
    joints = [
        Joint(
            f"j{i + 1}",
            R,
            Placement.modified_dh(a * scale, alpha, d * scale, theta),
            parent=f"j{i}" if i else None,
            limits=JointLimits(lo, hi, velocity=velocities[i], effort=efforts[i]),
            inertia=Inertia.box(
                masses[i] * scale**3, (0.1 * scale, 0.1 * scale, 0.15 * scale), (0, 0, 0)
            ),
        )
        for i, ((a, alpha, d, theta), (lo, hi)) in enumerate(zip(rows, PANDA_LIMITS, strict=True))
    ]
    frames = [Frame("flange", "j7", translation(0.0, 0.0, 0.107 * scale))]
    return KinematicModel(joints, frames, name="panda_like_arm")
