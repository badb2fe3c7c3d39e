"""The simulator's hand (SimulatedRig.hand): a link on a vertical axis (no gravity torque) on one
XL330, geared and reversed, moved by a hand. Oracles: the pendulum ODE written out by hand and
integrated by scipy, the servo's position-loop stiffness in closed form from its gains, and
Present Position read back through the unmodified dynamixel_sdk."""

from __future__ import annotations

import math
from typing import Any

import dynamixel_sdk as dxl
import numpy as np
import numpy.typing as npt
import pytest
from scipy.integrate import solve_ivp

from motiond.controllers.local import KinematicModel
from motiond.controllers.local.inertia import Inertia
from motiond.controllers.local.joint import Joint, JointKind, JointLimits
from motiond.controllers.local.placement import Placement
from motiond.sim_backend import ServoSpec, SimulatedBus, VirtualClock
from motiond.sim_backend.hand import HandError
from motiond.sim_backend.motor import motor_params
from motiond.sim_backend.rig import STICTION_SPEED, RigJoint, SimulatedRig

from .conftest import PortFactory

MASS = 0.1  # [kg]
LENGTH = 0.1  # [m]
SIDE = 0.01  # [m]
GEAR = 2.0
DIRECTION = -1
OFFSET = 0.3  # [rad] shaft angle at joint zero
TICKS_PER_RAD = 4096 / (2 * math.pi)


def _turntable() -> KinematicModel:
    joint = Joint(
        "yaw",
        JointKind.REVOLUTE,
        Placement.general(axis=(0, 0, 1)),  # along gravity: no gravity torque
        limits=JointLimits(-1.0, 1.0),
        inertia=Inertia.box(MASS, (SIDE, SIDE, SIDE), (LENGTH, 0, 0)),
    )
    return KinematicModel([joint], [])


def _rig() -> tuple[SimulatedBus, SimulatedRig]:
    bus = SimulatedBus([ServoSpec(7, "xl330_m288", return_delay_us=0)], clock=VirtualClock())
    coupling = RigJoint("yaw", 7, direction=DIRECTION, offset=OFFSET, gear=GEAR)
    return bus, SimulatedRig(_turntable(), [bus], [coupling])


def _joint_from_ticks(ticks: int) -> float:
    shaft = (ticks - 2048) / TICKS_PER_RAD
    return (shaft - OFFSET) / (GEAR * DIRECTION)


def _sdk(bus: SimulatedBus, dxl_port: PortFactory) -> tuple[Any, Any]:
    port = dxl_port(bus)
    return port, dxl.PacketHandler(2.0)


def test_a_hand_takes_a_torque_off_joint_where_it_is_asked_at_its_speed(
    dxl_port: PortFactory,
) -> None:
    bus, rig = _rig()
    hand = rig.hand("yaw", 0.6, speed=1.0)
    peak = 0.0
    while bus.clock.now() < 0.3:
        bus.step(0.001)
        peak = max(peak, abs(float(rig.qd[0])))
    # Mid-move the set point has gone 1 rad/s x 0.3 s and the joint follows it closely
    assert hand.set_point == pytest.approx(0.3, abs=1.5e-3)
    assert rig.q[0] == pytest.approx(hand.set_point, abs=0.01)
    bus.run_until(1.5)
    assert hand.arrived
    assert rig.q[0] == pytest.approx(0.6, abs=2e-3)  # held against the gearbox's friction
    assert abs(rig.qd[0]) < 1e-2
    assert peak < 1.2  # the hand's speed (+ a critically damped spring's small overshoot)
    port, packet = _sdk(bus, dxl_port)
    ticks, result, error = packet.read4ByteTxRx(port, 7, 132)  # Present Position
    assert (result, error) == (dxl.COMM_SUCCESS, 0)
    assert _joint_from_ticks(ticks) == pytest.approx(0.6, abs=2e-3)
    # The shaft is where the rig's convention says: θ = offset + gear·direction·q
    assert bus.servo(7).firmware.position == pytest.approx(OFFSET - GEAR * 0.6, abs=5e-3)
    assert rig.release("yaw")
    assert not rig.release(7)  # by servo ID: the same joint, nothing on it any more
    assert rig.hands == {}


def test_a_torque_hand_turns_a_torque_off_joint_as_the_ode_says() -> None:
    """J q̈ = τ − gear·(τ_c tanh(gear·q̇/v_s) + b·gear·q̇), J = link + J_rotor·gear²."""
    bus, rig = _rig()
    m = motor_params("xl330_m288")
    torque = 0.05  # [N·m] at the joint
    rig.hand(7, torque=torque)  # by the servo's ID
    inertia = MASS * (LENGTH**2 + (SIDE**2 + SIDE**2) / 12) + m.inertia * GEAR * GEAR

    def ode(_: float, y: npt.NDArray[np.float64]) -> list[float]:
        _, qd = y
        shaft_speed = GEAR * qd
        friction = m.coulomb * math.tanh(shaft_speed / STICTION_SPEED) + m.viscous * shaft_speed
        return [qd, (torque - GEAR * friction) / inertia]

    times = (0.1, 0.2, 0.3)
    expected = solve_ivp(ode, (0.0, 0.3), [0.0, 0.0], t_eval=times, rtol=1e-9)
    for k, t in enumerate(times):
        bus.run_until(t)
        # semi-implicit Euler at 1 ms from rest: q_n = a·dt²·n(n+1)/2, first order (1/n)
        assert rig.q[0] == pytest.approx(expected.y[0][k], rel=0.02, abs=1e-4)
    assert rig.q[0] > 0.05  # it did move


def test_a_holding_servo_gives_way_only_by_its_position_loops_compliance(
    dxl_port: PortFactory,
) -> None:
    """A hand weaker than the servo: the joint deflects by strength / (gear²·K), K the shaft's
    position-loop stiffness at rest from the gains: K = kt·V/R · (P/128)·ticks/rad / 885."""
    bus, rig = _rig()
    port, packet = _sdk(bus, dxl_port)
    assert packet.write1ByteTxRx(port, 7, 64, 1)[0] == dxl.COMM_SUCCESS  # Torque Enable
    goal = round(2048 + OFFSET * TICKS_PER_RAD)  # the shaft at the joint's zero
    assert packet.write4ByteTxRx(port, 7, 116, goal)[0] == dxl.COMM_SUCCESS
    bus.run_until(0.5)
    start = float(rig.q[0])
    strength = 0.03  # [N·m] at the joint, well under the servo's stall torque x gear
    rig.hand("yaw", 0.8, strength=strength)
    bus.run_until(3.0)
    fw = bus.servo(7).firmware
    m = motor_params("xl330_m288")
    p_gain = bus.servo(7).table.get("Position P Gain")
    stiffness = m.kt * fw.supply / m.resistance * (p_gain / 128.0) * TICKS_PER_RAD / 885.0
    deflection = strength / (GEAR * GEAR * stiffness)
    assert rig.q[0] - start == pytest.approx(deflection, rel=0.05)
    assert rig.q[0] < 0.1  # nowhere near the hand's 0.8 rad


def test_a_hand_stronger_than_the_servo_backdrives_it() -> None:
    bus, rig = _rig()
    servo = bus.servo(7)
    servo.write(64, bytes([1]), bus.clock.now())  # Torque Enable: holds the shaft where it is
    bus.run_until(0.2)
    stall = motor_params("xl330_m288").stall_torque * GEAR  # at the joint
    rig.hand("yaw", 0.5, strength=3.0 * stall)
    bus.run_until(2.0)
    assert rig.q[0] > 0.4


def test_a_hand_refuses_what_it_cannot_do() -> None:
    _, rig = _rig()
    with pytest.raises(HandError, match=r"no joint 'elbow'.*yaw"):
        rig.hand("elbow", 0.1)
    with pytest.raises(HandError, match=r"no servo with ID 3.*IDs: 7"):
        rig.hand(3, 0.1)
    with pytest.raises(HandError, match="strength must be"):
        rig.hand("yaw", 0.1, strength=0.0)
    with pytest.raises(HandError, match="position must be finite"):
        rig.hand("yaw", math.nan)
    assert rig.hands == {}
