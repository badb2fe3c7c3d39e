"""A hand on a joint of the simulated rig: what a person does to a torque-off servo when they
move the joint themselves (calibrating it, teaching a motion).

The hand acts at the joint, in the joint frame (the kinematic model's ``q`` of that joint
[rad, or m for a prismatic joint], not the servo's shaft), as a generalised force in the
rig's dynamics, like gravity or a servo:

* **held at a position**: a stiff spring-damper from the hand's set point to the joint,
  ``τ = k·(p − q) + c·(ṗ − q̇)``, capped at the hand's ``strength`` [N·m or N]. The set point
  ``p`` moves from where the joint was when the hand took it toward the asked ``position`` at
  the hand's ``speed`` [rad/s or m/s] (a person moves a joint, they do not teleport it). The
  spring is scaled to the joint's effective inertia ``m = 1/(M⁻¹)ᵢᵢ`` (the tree as it is, the
  other joints free): ``k = m·ω²``, ``c = 2·m·ω`` with ``ω = 2π·HAND_BANDWIDTH`` — critically
  damped and well inside the 1 kHz integrator's stability whatever the link.
* **a torque**: an external torque [N·m or N] at the joint, added as given (no cap).

Both may act together. A torque-on servo resists the hand as its own position loop and
torque limit say: the hand's torque and the servo's meet in the dynamics, so a servo that
holds harder than the hand's strength is not moved beyond its loop's compliance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "DEFAULT_HAND_SPEED",
    "DEFAULT_HAND_STRENGTH",
    "HAND_BANDWIDTH",
    "Hand",
    "HandError",
]

HAND_BANDWIDTH = 15.0  # [Hz] the hand's spring: stiff against a joint, soft for 1 kHz Euler
DEFAULT_HAND_STRENGTH = 5.0  # [N·m or N] what a hand can push with (more than a hobby servo)
DEFAULT_HAND_SPEED = 1.5  # [rad/s or m/s] how fast a hand moves a joint


class HandError(ValueError):
    """A hand asked for what it cannot do (an unknown or locked joint, a bad value)."""


@dataclass
class Hand:
    """One hand on one joint (mutable: the set point moves each step).

    Attributes:
        joint: The joint's name in the kinematic model.
        index: Its index in the model's ``q``.
        position: Where the hand takes the joint [rad or m, joint frame]; ``None``: the hand
            only pushes with ``torque``.
        torque: External torque (force) at the joint on top of the spring [N·m or N].
        strength: Cap on the spring-damper's torque [N·m or N] (> 0).
        speed: How fast the set point moves toward ``position`` [rad/s or m/s] (> 0).
        set_point: The hand's present set point [rad or m] (starts at the joint's position).
        set_speed: The set point's velocity in the last step [rad/s or m/s].
    """

    joint: str
    index: int
    position: float | None
    torque: float
    strength: float
    speed: float
    set_point: float
    set_speed: float = 0.0

    def __post_init__(self) -> None:
        for name, value in (("torque", self.torque), ("set_point", self.set_point)):
            if not math.isfinite(value):
                raise HandError(f"hand on {self.joint}: {name} must be finite (got {value})")
        if self.position is not None and not math.isfinite(self.position):
            raise HandError(f"hand on {self.joint}: position must be finite (got {self.position})")
        if not (self.strength > 0.0 and math.isfinite(self.strength)):
            raise HandError(
                f"hand on {self.joint}: strength must be a finite torque > 0 [N·m] "
                f"(got {self.strength})"
            )
        if not (self.speed > 0.0 and math.isfinite(self.speed)):
            raise HandError(
                f"hand on {self.joint}: speed must be finite and > 0 [rad/s] (got {self.speed})"
            )

    @property
    def arrived(self) -> bool:
        """True when the set point has reached ``position`` (always, for a torque-only hand)."""
        return self.position is None or self.set_point == self.position

    def advance(self, dt: float) -> None:
        """Move the set point toward ``position`` by at most ``speed·dt`` [rad or m]."""
        if self.position is None:
            self.set_speed = 0.0
            return
        step = self.speed * dt
        gap = self.position - self.set_point
        if abs(gap) <= step:
            self.set_point = self.position
            self.set_speed = gap / dt if dt > 0.0 else 0.0
        else:
            self.set_point += math.copysign(step, gap)
            self.set_speed = math.copysign(self.speed, gap)

    def force(self, q: float, qd: float, inertia: float) -> float:
        """The hand's torque on the joint [N·m or N] at joint position ``q`` [rad or m] and
        velocity ``qd`` [rad/s or m/s], for the joint's effective ``inertia`` [kg·m² or kg]."""
        if self.position is None:
            return self.torque
        omega = 2.0 * math.pi * HAND_BANDWIDTH
        spring = inertia * omega * omega * (self.set_point - q)
        damper = 2.0 * inertia * omega * (self.set_speed - qd)
        held = max(-self.strength, min(self.strength, spring + damper))
        return held + self.torque
