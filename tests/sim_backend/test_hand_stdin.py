"""The hand on ``motiond sim``'s standard input (real time, a pty): typed lines move a joint
of a rig config's physics; the joint's angle is read back through the unmodified dynamixel_sdk
(Present Position, the rig's convention θ = offset + gear·direction·q with the config's
identity coupling)."""

from __future__ import annotations

import math
from collections.abc import Callable

import dynamixel_sdk as dxl
import pytest

from motiond.sim_backend.hand import DEFAULT_HAND_SPEED, HandError
from motiond.sim_backend.hand_spec import parse_hand_command

from .test_pty import PENDULUM, PatientDxlPort, Sim, sim  # noqa: F401  (the fixture)

TICKS_PER_RAD = 4096 / (2 * math.pi)


def test_hand_lines_parse_in_si() -> None:
    names = ["shoulder", "elbow"]
    c = parse_hand_command("hand shoulder 30deg speed=45", names)
    assert c is not None
    assert c.joint == "shoulder"
    assert c.position == pytest.approx(math.radians(30))
    assert c.speed == pytest.approx(math.radians(45))  # deg/s with a degree angle
    c = parse_hand_command("hand 2 0.5", names)  # a servo ID, radians
    assert c is not None
    assert (c.joint, c.position, c.speed) == (2, 0.5, DEFAULT_HAND_SPEED)
    c = parse_hand_command("hand elbow torque -0.2", names)
    assert c is not None
    assert (c.position, c.torque) == (None, -0.2)
    c = parse_hand_command("release elbow", names)
    assert c is not None
    assert (c.verb, c.joint) == ("release", "elbow")
    assert parse_hand_command("silent 2 for=1", names) is None  # a fault, not a hand line
    with pytest.raises(HandError, match="no joint 'wrist'; the joints are shoulder, elbow"):
        parse_hand_command("hand wrist 10deg", names)
    with pytest.raises(HandError, match="unknown 'force=2'"):
        parse_hand_command("hand elbow 10deg force=2", names)
    with pytest.raises(HandError, match="'abc' is not a number"):
        parse_hand_command("hand elbow abcdeg", names)


def test_a_hand_typed_on_stdin_moves_the_joint_and_lets_go(sim: Callable[..., Sim]) -> None:  # noqa: F811
    s = sim("", PENDULUM)
    port = PatientDxlPort(str(s.link))
    assert port.openPort()
    ph = dxl.PacketHandler(2.0)
    said = s.command("hand swing -30deg speed=90")
    assert said.startswith("hand on swing: to -30.00°"), said
    position = 0
    for _ in range(400):  # until the hand has it there (the SDK's own polling, no sleeps)
        position, result, _ = ph.read4ByteTxRx(port, 1, 132)
        if result == 0 and abs((position - 2048) / TICKS_PER_RAD - math.radians(-30)) < 0.02:
            break
    # held at -30° against gravity (the spring's offset under the link's weight is < 1°)
    assert (position - 2048) / TICKS_PER_RAD == pytest.approx(math.radians(-30), abs=0.02)
    assert s.command("hands").startswith("hand on swing: to -30.00°")
    assert s.command("release swing") == "released swing"
    assert s.command("release swing") == "no hand on swing"
    assert s.command("hand knee 1deg").startswith("error: no joint 'knee'")
    assert "hand JOINT ANGLE" in s.command("help")
    port.closePort()
