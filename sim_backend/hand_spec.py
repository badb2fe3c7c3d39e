"""The ``motiond sim`` stdin commands for the hand (:meth:`.SimulatedRig.hand`)::

    hand JOINT ANGLE [speed=V] [strength=T]   take JOINT to ANGLE: 30deg, 0.5rad, 0.5 (rad),
                                              12mm / 0.012m / 0.012 (m) for a prismatic joint
    hand JOINT torque T                       push JOINT with T [N·m] (N for a prismatic joint)
    release JOINT                             take the hand off
    hands                                     list the hands on the rig

JOINT is the joint's name or the ID of the servo that drives it; angles are in the joint frame
(the config's joint positions), ``speed`` in deg/s when the angle is in degrees (else rad/s or
m/s), ``strength`` in N·m (N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .hand import DEFAULT_HAND_SPEED, DEFAULT_HAND_STRENGTH, Hand, HandError

__all__ = ["HandCommand", "describe_hand", "parse_hand_command"]

HAND_HELP = (
    "'hand JOINT ANGLE' (30deg, 0.5rad; speed=, strength=) or 'hand JOINT torque N·m' moves a "
    "joint by hand (joint name or servo ID); 'release JOINT'; 'hands'"
)


@dataclass(frozen=True)
class HandCommand:
    """One parsed hand line.

    Attributes:
        verb: ``"hand"``, ``"release"`` or ``"hands"``.
        joint: The joint's name or its servo's ID (``None`` for ``hands``).
        position: Where to take it [rad or m], or ``None``.
        torque: Torque to push with [N·m or N].
        speed: [rad/s or m/s].
        strength: [N·m or N].
    """

    verb: str
    joint: str | int | None = None
    position: float | None = None
    torque: float = 0.0
    speed: float = DEFAULT_HAND_SPEED
    strength: float = DEFAULT_HAND_STRENGTH


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise HandError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise HandError(f"{what}: must be finite (got {text})")
    return value


def _length_or_angle(text: str) -> tuple[float, float]:
    """The value in SI [rad or m] and the factor its unit had (to read ``speed=`` alike)."""
    for suffix, factor in (("deg", math.pi / 180.0), ("rad", 1.0), ("mm", 1e-3), ("m", 1.0)):
        if text.endswith(suffix):
            return _number(text[: -len(suffix)], "angle") * factor, factor
    return _number(text, "angle"), 1.0


def parse_hand_command(line: str, joint_names: list[str]) -> HandCommand | None:
    """The hand command on ``line``, or ``None`` when the line is not one (a fault, say).

    Raises:
        HandError: a hand line that does not parse, saying what it expected.
    """
    words = line.split()
    if not words or words[0] not in ("hand", "release", "hands"):
        return None
    verb = words[0]
    if verb == "hands":
        if len(words) != 1:
            raise HandError("'hands' takes no arguments")
        return HandCommand("hands")
    if len(words) < 2:
        raise HandError(f"'{verb}' needs a joint (one of {', '.join(joint_names)}, or a servo ID)")
    name = words[1]
    joint: str | int = name
    if name not in joint_names:
        if not name.isdigit():
            raise HandError(f"no joint {name!r}; the joints are {', '.join(joint_names)}")
        joint = int(name)
    if verb == "release":
        if len(words) != 2:
            raise HandError("usage: release JOINT")
        return HandCommand("release", joint)
    if len(words) < 3:
        raise HandError("usage: hand JOINT ANGLE [speed=V] [strength=T], or hand JOINT torque T")
    if words[2] == "torque":
        if len(words) != 4:
            raise HandError("usage: hand JOINT torque T (N·m)")
        return HandCommand("hand", joint, torque=_number(words[3].removesuffix("Nm"), "torque"))
    position, factor = _length_or_angle(words[2])
    keys = {"speed": DEFAULT_HAND_SPEED / factor, "strength": DEFAULT_HAND_STRENGTH}
    for word in words[3:]:
        key, sep, value = word.partition("=")
        if not sep or key not in keys:
            raise HandError(f"hand: unknown {word!r} (keys: speed=, strength=)")
        keys[key] = _number(value, key)
    return HandCommand(
        "hand",
        joint,
        position=position,
        speed=keys["speed"] * factor,
        strength=keys["strength"],
    )


def describe_hand(hand: Hand) -> str:
    """One line about a hand, for ``hands``."""
    if hand.position is None:
        return f"hand on {hand.joint}: torque {hand.torque:+.3f} N·m"
    extra = f", torque {hand.torque:+.3f} N·m" if hand.torque else ""
    return (
        f"hand on {hand.joint}: to {math.degrees(hand.position):+.2f}° "
        f"(set point {math.degrees(hand.set_point):+.2f}°, speed "
        f"{math.degrees(hand.speed):.1f}°/s, strength {hand.strength:.2f} N·m){extra}"
    )
