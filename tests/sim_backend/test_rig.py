"""The rig coupled to its servos: a pendulum link on one XL330 (closed forms), payload current,
hard stops, energy."""

from __future__ import annotations

import itertools
import math

import dynamixel_sdk as dxl
import numpy as np
import numpy.typing as npt
import pytest
from scipy.integrate import solve_ivp

from motiond.controllers.local import KinematicModel, Wrench
from motiond.controllers.local.frames import translation
from motiond.controllers.local.inertia import Inertia
from motiond.controllers.local.joint import Frame, Joint, JointKind, JointLimits
from motiond.controllers.local.placement import Placement
from motiond.sim_backend import ServoSpec, SimulatedBus, VirtualClock
from motiond.sim_backend.motor import motor_params
from motiond.sim_backend.rig import STICTION_SPEED, RigJoint, SimulatedRig

from .conftest import PortFactory

MASS = 0.1  # [kg]
LENGTH = 0.1  # [m] from the axis to the centre of mass
SIDE = 0.01  # [m] the link is a 1 cm cube
G = 9.81


def _pendulum(lower: float = -3.0, upper: float = 3.0) -> KinematicModel:
    joint = Joint(
        "swing",
        JointKind.REVOLUTE,
        Placement.general(axis=(0, 1, 0)),
        limits=JointLimits(lower, upper),
        inertia=Inertia.box(MASS, (SIDE, SIDE, SIDE), (LENGTH, 0, 0)),
    )
    return KinematicModel([joint], [Frame("tip", "swing", translation(2 * LENGTH, 0, 0))])


def _rig(model: KinematicModel, **kwargs: object) -> tuple[SimulatedBus, SimulatedRig]:
    bus = SimulatedBus([ServoSpec(1, "xl330_m288", return_delay_us=0)], clock=VirtualClock())
    rig = SimulatedRig(model, [bus], [RigJoint("swing", 1)], **kwargs)  # type: ignore[arg-type]
    return bus, rig


def _inertia() -> float:
    link = MASS * (LENGTH**2 + (SIDE**2 + SIDE**2) / 12)
    return link + motor_params("xl330_m288").inertia


def test_with_torque_off_the_link_falls_as_a_free_pendulum() -> None:
    """The coupled tree + servo against the 1-DOF pendulum ODE written out by hand
    (I + J_rotor) q̈ = m g l cos q − τ_c tanh(q̇ / v_s) − b q̇, integrated by scipy."""
    bus, rig = _rig(_pendulum())
    m = motor_params("xl330_m288")

    def ode(_: float, y: npt.NDArray[np.float64]) -> list[float]:
        q, qd = y
        torque = MASS * G * LENGTH * math.cos(q) - m.coulomb * math.tanh(qd / STICTION_SPEED)
        return [qd, (torque - m.viscous * qd) / _inertia()]

    expected = solve_ivp(ode, (0.0, 0.3), [0.0, 0.0], t_eval=[0.1, 0.2, 0.3], rtol=1e-9)
    for k, t in enumerate((0.1, 0.2, 0.3)):
        bus.run_until(t)
        # first-order (semi-implicit Euler) at 1 ms: within 2 %
        assert rig.q[0] == pytest.approx(expected.y[0][k], rel=0.02, abs=1e-3)
    assert bus.servo(1).table.get("Present Position") > 2048  # the servo sees the fall


def test_energy_never_grows_with_torque_off() -> None:
    bus, rig = _rig(_pendulum())
    energies = [rig.energy()]
    for _ in range(300):
        bus.step(0.005)
        energies.append(rig.energy())
    assert all(b <= a + 1e-6 for a, b in itertools.pairwise(energies))
    assert energies[-1] < energies[0] - 0.5 * MASS * G * LENGTH  # it swung down and lost some


def test_a_hard_stop_holds_the_falling_link() -> None:
    bus, rig = _rig(_pendulum(upper=0.5))
    bus.step(1.0)
    assert rig.q[0] == pytest.approx(0.5)
    assert rig.qd[0] == 0.0


def _hold(dxl_port: PortFactory, payload: float) -> tuple[SimulatedRig, int, int]:
    tip = [Wrench("tip", force=np.array([0.0, 0.0, -payload * G]))] if payload else []
    bus, rig = _rig(_pendulum(), payload=tip)
    port = dxl_port(bus)
    ph = dxl.PacketHandler(2.0)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (0, 0)  # goal = present (2048) at q = 0
    bus.step(2.0)
    current = ph.read2ByteTxRx(port, 1, 126)[0]
    position = ph.read4ByteTxRx(port, 1, 132)[0]
    return rig, current - (1 << 16) * (current >= 1 << 15), position


def test_with_torque_on_it_holds_and_draws_the_gravity_current(dxl_port: PortFactory) -> None:
    rig, current_ma, position = _hold(dxl_port, 0.0)
    m = motor_params("xl330_m288")
    torque = MASS * G * LENGTH  # horizontal link
    # P-only position loop: the sag is gravity torque / stiffness, give or take friction.
    stiffness = 400 / 128 / 885 * m.voltage / m.resistance * m.kt * 4096 / (2 * math.pi)
    assert abs(rig.q[0]) == pytest.approx(torque / stiffness, abs=m.coulomb / stiffness + 0.002)
    assert position > 2048  # it sags the way gravity pulls
    assert abs(current_ma) * 1e-3 * m.kt == pytest.approx(torque, abs=m.coulomb + 1e-3)


def test_a_payload_needs_more_current(dxl_port: PortFactory) -> None:
    _, bare, _ = _hold(dxl_port, 0.0)
    _, loaded, _ = _hold(dxl_port, 0.05)
    m = motor_params("xl330_m288")
    extra = 0.05 * G * 2 * LENGTH  # 50 g at the tip, 20 cm out
    assert (abs(loaded) - abs(bare)) * 1e-3 * m.kt == pytest.approx(extra, abs=2 * m.coulomb)


def test_gravity_feedforward_lowers_the_tracking_error(dxl_port: PortFactory) -> None:
    """Track a slow sine with and without a gravity feedforward sent as the stiffness-
    compensated goal offset τ_ff / K (ARCHITECTURE.md, position-only servos)."""
    from motiond.controllers.local import gravity_torques

    m = motor_params("xl330_m288")
    stiffness = 400 / 128 / 885 * m.voltage / m.resistance * m.kt * 4096 / (2 * math.pi)
    errors = []
    for feedforward in (False, True):
        model = _pendulum()
        bus, rig = _rig(model)
        port = dxl_port(bus)
        ph = dxl.PacketHandler(2.0)
        assert ph.write1ByteTxRx(port, 1, 64, 1) == (0, 0)
        worst = 0.0
        for k in range(400):  # 2 s at 200 Hz
            t = k * 0.005
            q_ref = 0.3 * math.sin(math.pi * t)
            offset = 0.0
            if feedforward:
                # g(q) of M q̈ + h = τ: the torque that holds the link against gravity.
                offset = float(gravity_torques(model, [q_ref])[0]) / stiffness
            goal = round((q_ref + offset) * 4096 / (2 * math.pi)) + 2048
            assert ph.write4ByteTxRx(port, 1, 116, goal) == (0, 0)
            bus.run_until(t + 0.005)
            if t > 0.5:
                worst = max(worst, abs(rig.q[0] - 0.3 * math.sin(math.pi * (t + 0.005))))
        errors.append(worst)
    without, with_ff = errors
    assert with_ff < 0.5 * without
