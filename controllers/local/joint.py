"""Joints, their limits and characteristics, and named frames: the values a model is built from.

A :class:`Joint` moves about (revolute) or along (prismatic) the z axis of its joint frame,
placed in its parent's link frame by a :class:`~motiond.controllers.local.placement.Placement`,
and carries the inertia of its link; a :class:`Frame` is an extra named frame fixed to a link.
:class:`~motiond.controllers.local.model.KinematicModel` compiles them into a tree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from motiond.controllers.local.frames import Array
from motiond.controllers.local.inertia import Inertia
from motiond.controllers.local.placement import Placement

__all__ = [
    "BASE",
    "Frame",
    "Friction",
    "Joint",
    "JointCharacteristics",
    "JointKind",
    "JointLimits",
    "ModelError",
]

BASE = "base"
"""The name of the fixed base (world) frame."""


class ModelError(ValueError):
    """A kinematic model is inconsistent (names the joint or frame and what to do)."""


class JointKind(str, Enum):
    """How a joint moves: about z (revolute), along z (prismatic), or not at all (fixed)."""

    REVOLUTE = "revolute"
    PRISMATIC = "prismatic"
    FIXED = "fixed"


@dataclass(frozen=True)
class JointLimits:
    """Joint limits in joint units ([rad] or [m], per second, …); ±inf when absent.

    Attributes:
        lower, upper: position range.
        velocity: max |q̇| [rad/s or m/s].
        acceleration: max |q̈| [rad/s² or m/s²].
        effort: max |τ| [N·m or N].
    """

    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf
    acceleration: float = math.inf
    effort: float = math.inf

    def __post_init__(self) -> None:
        if math.isnan(self.lower) or math.isnan(self.upper) or self.lower > self.upper:
            raise ModelError(f"limits: lower {self.lower} must be ≤ upper {self.upper}")
        for name in ("velocity", "acceleration", "effort"):
            value = getattr(self, name)
            if not value > 0.0:
                raise ModelError(f"limits.{name} must be > 0 (got {value})")


@dataclass(frozen=True)
class JointCharacteristics:
    """Passive joint torques of thesis §6.2 (all ≥ 0; SI units of the joint).

    ``τ_passive = −k(q − q_rest) − c·q̇ − τ_limit`` where, outside ``[lower, upper]``,
    ``τ_limit = k_l·(q − bound) + c_l·q̇`` (a restoring spring-damper, Armstrong 1985).

    Attributes:
        stiffness: spring k [N·m/rad or N/m] (6.8).
        rest: spring rest position q_rest [rad or m].
        damping: c [N·m·s/rad or N·s/m] (6.9).
        limit_stiffness: k_l outside the position limits.
        limit_damping: c_l outside the position limits.
    """

    stiffness: float = 0.0
    rest: float = 0.0
    damping: float = 0.0
    limit_stiffness: float = 0.0
    limit_damping: float = 0.0

    def __post_init__(self) -> None:
        for name in ("stiffness", "damping", "limit_stiffness", "limit_damping"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ModelError(f"{name} must be finite and ≥ 0 (got {value})")


@dataclass(frozen=True)
class Friction:
    """Coulomb + viscous friction ``τ_f = −(F_c·tanh(q̇/v_s) + b·q̇)``.

    The Coulomb term is smoothed over ``velocity_scale`` v_s so that dynamics stay a smooth ODE;
    a small v_s is stiff (its slope ``F_c/v_s`` acts like damping).

    Attributes:
        coulomb: F_c [N·m or N].
        viscous: b [N·m·s/rad or N·s/m].
        velocity_scale: v_s [rad/s or m/s] (> 0).
    """

    coulomb: float = 0.0
    viscous: float = 0.0
    velocity_scale: float = 0.01

    def __post_init__(self) -> None:
        for name in ("coulomb", "viscous"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ModelError(f"friction.{name} must be finite and ≥ 0 (got {value})")
        if not (math.isfinite(self.velocity_scale) and self.velocity_scale > 0.0):
            raise ModelError(f"friction.velocity_scale must be > 0 (got {self.velocity_scale})")


@dataclass(frozen=True, eq=False)
class Joint:
    """One joint and the link it carries.

    Attributes:
        name: unique among joints and frames.
        kind: revolute, prismatic or fixed.
        placement: where the joint sits in the parent's link frame.
        parent: the parent joint's name, or None for the base.
        offset: added to q before the motion [rad or m] (the servo zero vs the model's zero).
        limits: position/velocity/acceleration/effort limits (in q, i.e. before the offset).
        inertia: the carried link's inertia, in this joint's link frame.
        characteristics: spring, damping and limit torques (§6.2).
        friction: Coulomb + viscous friction.
        virtual: a degree of freedom of the model that drives no servo (Luxo's base hops).
    """

    name: str
    kind: JointKind = JointKind.REVOLUTE
    placement: Placement = field(default_factory=Placement)
    parent: str | None = None
    offset: float = 0.0
    limits: JointLimits = field(default_factory=JointLimits)
    inertia: Inertia = field(default_factory=Inertia)
    characteristics: JointCharacteristics = field(default_factory=JointCharacteristics)
    friction: Friction = field(default_factory=Friction)
    virtual: bool = False


@dataclass(frozen=True, eq=False)
class Frame:
    """An extra named frame fixed to a link (a tip, a tool, a lamp's head).

    Attributes:
        name: unique among joints and frames.
        parent: the joint whose link carries it, or None for the base.
        transform: parent link ← frame (4×4).
    """

    name: str
    parent: str | None
    transform: Array = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        T = np.asarray(self.transform, dtype=np.float64)
        if T.shape != (4, 4):
            raise ModelError(f"frame {self.name!r}: transform must be 4×4 (got {T.shape})")
        object.__setattr__(self, "transform", Placement.from_transform(T).before)
