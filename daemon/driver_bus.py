"""The rig config's buses as the drivers see them, and their simulated lines (``--sim``).

:func:`driver_bus_config` hands each joint's calibration (offset, direction, gear ratio:
:class:`motiond.drivers.JointCalibration`, the config's convention) and calibrated stiffness to
the drivers, so every value that crosses the bus seam is in joint units.  Servos run in
position mode, so the torque feedforward goes out as a stiffness-compensated position offset
τ/K (:mod:`motiond.daemon.bus_io`).  See docs/drivers.md and docs/operations.md.
"""

from __future__ import annotations

import numpy as np

from motiond import drivers
from motiond.controllers.local import KinematicModel
from motiond.daemon.rig_config import RigConfig
from motiond.sim_backend.bus import SimulatedBus
from motiond.sim_backend.clock import Clock
from motiond.sim_backend.rig import RigJoint, SimulatedRig
from motiond.sim_backend.servo import ServoSpec

__all__ = ["RESTORE_SHARE", "driver_bus_config", "simulated_lines", "simulated_port"]

RESTORE_SHARE = 0.2
"""Share of a loop period a state read may spend restoring a rebooted servo's RAM settings
(``drivers.BusConfig.restore_budget``): a reboot must not make the rest of the rig stale."""


def driver_bus_config(rig: RigConfig, bus: str) -> drivers.BusConfig:
    """The drivers' view of config bus ``bus`` (servos in the loop's joint order, each with
    its joint's calibration and calibrated joint stiffness).

    The bus's ``timeout`` and ``latency`` go to the drivers as they are: every transaction waits
    its wire time, the servos' return delays and ``timeout`` (start-up also allows each status
    packet the longest Return Delay Time, the servos may be at factory settings).

    Raises:
        motiond.drivers.ConfigurationError: ``timeout`` does not exceed ``latency``.
    """
    b = rig.buses[bus]
    if b.family == "feetech":
        protocol = drivers.Protocol.FEETECH
    elif b.protocol == 1.0:
        protocol = drivers.Protocol.DYNAMIXEL_1
    else:
        protocol = drivers.Protocol.DYNAMIXEL_2
    servos = []
    for j in rig.joints_on(bus):
        assert j.servo is not None
        s = rig.servos[j.servo]
        servos.append(
            drivers.ServoConfig(
                s.id,
                s.model,
                joint=j.name,
                calibration=j.calibration,
                stiffness=j.stiffness,
                homing_offset=j.homing_offset,
            )
        )
    wd = rig.watchdog.bus_watchdog
    return drivers.BusConfig(
        port=b.port,
        protocol=protocol,
        servos=tuple(servos),
        baud=b.baud,
        name=bus,
        timeout=b.timeout,
        latency=b.latency,
        health_period=1.0 / rig.loop.status_rate,
        watchdog_period=wd if wd > 0 else None,
        restore_budget=RESTORE_SHARE / rig.loop.rate,
        echo=b.echo,
    )


def simulated_port(
    rig: RigConfig, bus: str, clock: Clock, initial: dict[int, float] | None = None
) -> SimulatedBus:
    """A simulated line with the bus's servos (shaft angles ``initial`` [rad] by ID)."""
    specs = []
    for j in rig.joints_on(bus):
        assert j.servo is not None
        s = rig.servos[j.servo]
        name = s.model.lower().replace("-", "_")
        specs.append(ServoSpec(s.id, name, position=(initial or {}).get(s.id, 0.0)))
    line = SimulatedBus(specs, baudrate=rig.buses[bus].baud, clock=clock)
    line.port.echo = rig.buses[bus].echo  # the config's adapter echoes: so does its simulation
    return line


def simulated_lines(
    rig: RigConfig, clock: Clock, model: KinematicModel | None = None
) -> dict[str, SimulatedBus]:
    """Every bus of ``rig`` as a simulated line; with ``model`` the servos drive a
    :class:`SimulatedRig` under gravity, starting at the joints' homes.

    ``model`` is the rig's ``kinematics:`` as :func:`motiond.daemon.behaviour.load_behaviour`
    builds it — with the ``payload:`` bodies merged into their links — so the simulated rig
    carries (and swings) the configured payload with its mass and inertia, exactly as the
    feedforward's model assumes.  A test may pass another model (a payload the config omits).
    """
    lines = {name: simulated_port(rig, name, clock) for name in rig.buses}
    if model is not None:
        order = list(lines)
        couplings = []
        for j in rig.actuated():
            assert j.servo is not None
            s = rig.servos[j.servo]
            couplings.append(
                RigJoint(j.name, s.id, order.index(s.bus), j.direction, j.offset, j.gear_ratio)
            )
        q0 = np.zeros(model.n)
        for name, joint in rig.joints.items():
            q0[model.dof_index(name)] = joint.home
        SimulatedRig(model, [lines[n] for n in order], couplings, q0=q0)
    return lines
