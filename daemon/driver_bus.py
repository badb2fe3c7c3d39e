"""The loop's :class:`~motiond.daemon.hardware.ServoBus` over :mod:`motiond.drivers`, on hardware
or on the simulator's port (``--sim``).

The drivers report shaft angles with the model's centre at 0 rad (no calibration); the loop
applies each joint's offset, direction and gear.  Servos run in position mode here, so the
torque feedforward goes out as a stiffness-compensated position offset τ_servo/K: K is each
servo's position-loop stiffness at its shaft, read after configuration from the drivers
(:meth:`motiond.drivers.ServoBus.position_stiffness`: the joint's calibrated ``stiffness:``
divided by gear_ratio², else derived from the model and its P gain; ``inf`` — no offset — for
a model without the figures).  See docs/operations.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from motiond import drivers
from motiond.controllers.local import KinematicModel
from motiond.daemon.hardware import (
    TORQUE_LOST,
    WATCHDOG_TRIPPED,
    BusLost,
    BusReading,
    ServoIdentity,
)
from motiond.daemon.rig_config import RigConfig
from motiond.sim_backend.bus import SimulatedBus
from motiond.sim_backend.clock import Clock
from motiond.sim_backend.rig import RigJoint, SimulatedRig
from motiond.sim_backend.servo import ServoSpec

__all__ = ["DriverBus", "driver_bus_config", "simulated_lines", "simulated_port"]

FloatArray = npt.NDArray[np.float64]


def driver_bus_config(rig: RigConfig, bus: str) -> drivers.BusConfig:
    """The drivers' view of config bus ``bus`` (servos in the loop's joint order).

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
        stiffness = None if j.stiffness is None else j.stiffness / (j.gear_ratio * j.gear_ratio)
        servos.append(drivers.ServoConfig(s.id, s.model, joint=j.name, stiffness=stiffness))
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
    return SimulatedBus(specs, baudrate=rig.buses[bus].baud, clock=clock)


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


class DriverBus:
    """A :mod:`motiond.drivers` bus behind the loop's seam.

    Args:
        bus: the driver bus (not yet opened).
    """

    def __init__(self, bus: drivers.ServoBus) -> None:
        self._bus = bus
        self._ids = bus.ids
        self._rebooted: set[int] = set()  # indices rebooted, RAM settings not yet restored
        self._stiffness: tuple[float, ...] = (math.inf,) * len(self._ids)

    @property
    def name(self) -> str:
        """Bus name."""
        return self._bus.name

    @property
    def ids(self) -> tuple[int, ...]:
        """Servo IDs in array order."""
        return self._ids

    @property
    def current_control(self) -> tuple[bool, ...]:
        """Position mode: no goal current on this path."""
        return (False,) * len(self._ids)

    @property
    def stiffness(self) -> tuple[float, ...]:
        """Position-loop stiffness per servo at its shaft [N·m/rad] (``inf`` before
        :meth:`verify` or where unknown: no offset)."""
        return self._stiffness

    @property
    def torque_constant(self) -> tuple[float, ...]:
        """Unused in position mode."""
        return (0.0,) * len(self._ids)

    def _hint(self, exc: drivers.DriverError) -> str:
        """The drivers' message, with the config key to raise when a reply came too late."""
        text = str(exc)
        if isinstance(exc, drivers.BusTimeout) and "`timeout`" in text:
            text += f" (config key buses.{self.name}.timeout)"
        return text

    def _guard(self, action: Callable[[], object], what: str) -> object:
        try:
            return action()
        except drivers.PortLost as exc:
            raise BusLost(f"bus {self.name}: {what}: {exc}") from exc

    def open(self) -> None:
        """Open the port."""
        self._guard(self._bus.open, "open")

    def verify(self) -> tuple[ServoIdentity, ...]:
        """Ping, verify and configure every servo (the drivers do both in ``configure``), then
        read each one's position-loop stiffness."""
        try:
            report = self._bus.configure()
            self._stiffness = tuple(self._bus.position_stiffness(i) for i in self._ids)
        except drivers.PortLost as exc:
            raise BusLost(f"bus {self.name}: {exc}") from exc
        except drivers.DriverError as exc:
            raise RuntimeError(self._hint(exc)) from exc
        return tuple(ServoIdentity(s.servo_id, s.model, s.firmware) for s in report.servos)

    def configure(self, bus_watchdog: float) -> None:
        """(Re-)arm the Bus Watchdog at ``bus_watchdog`` [s], or disarm it with 0 (the other
        settings were written by :meth:`verify`). Servos without one are skipped."""
        raw = 0 if bus_watchdog <= 0.0 else max(1, min(127, round(bus_watchdog / 0.02)))
        try:
            for sid in self._ids:
                if not self._bus.capabilities(sid).bus_watchdog:
                    continue
                self._bus.write_register(sid, "Bus Watchdog", 0)  # also clears a trip
                if raw:
                    self._bus.write_register(sid, "Bus Watchdog", raw)
        except drivers.PortLost as exc:
            raise BusLost(f"bus {self.name}: {exc}") from exc
        except drivers.DriverError as exc:
            raise RuntimeError(self._hint(exc)) from exc

    def read(self, reading: BusReading, now: float, slow: bool) -> None:
        """One group read into ``reading`` (stamps translated to the loop clock)."""
        try:
            st = self._bus.read_state()
        except drivers.PortLost as exc:
            raise BusLost(f"bus {self.name}: {exc}") from exc
        fresh = st.fresh
        if self._rebooted:
            self._restore_rebooted(fresh)
        reading.ok[:] = fresh
        np.copyto(reading.position, st.position, where=fresh)
        np.copyto(reading.velocity, st.velocity, where=fresh)
        torque = np.nan_to_num(st.torque, nan=0.0)
        np.copyto(reading.effort, torque, where=fresh)
        # The drivers stamp on their clock; ages translate to the loop's.
        reading.stamp[:] = now - st.age
        reading.errors[~fresh] += 1
        reading.errors[fresh] = 0
        reading.bus_errors[~fresh] += 1
        reading.temperature[:] = st.temperature
        reading.voltage[:] = st.voltage
        reading.hardware_error[:] = st.hardware_error
        for k, faults in enumerate(st.faults):
            if faults & drivers.Fault.WATCHDOG_TRIPPED:
                reading.hardware_error[k] |= WATCHDOG_TRIPPED
            if faults & drivers.Fault.TORQUE_LOST:
                reading.hardware_error[k] |= TORQUE_LOST
        reading.status_stamp[:] = now - (st.time - st.health_stamp)

    def write(
        self, goal: FloatArray, current: FloatArray | None, active: npt.NDArray[np.bool_]
    ) -> None:
        """Sync-write goals; inactive servos get their present position (NaN is not allowed)."""
        if not np.any(active):
            return
        try:
            self._bus.write_commands(goal)
        except drivers.PortLost as exc:
            raise BusLost(f"bus {self.name}: {exc}") from exc

    def torque(self, index: int | None, enable: bool) -> None:
        """Torque on (goal := present first, in the driver) or off."""
        ids = None if index is None else [self._ids[index]]
        try:
            if enable:
                self._bus.enable_torque(ids)
            else:
                self._bus.disable_torque(ids)
        except drivers.PortLost as exc:
            raise BusLost(f"bus {self.name}: {exc}") from exc
        except drivers.DriverError as exc:
            raise RuntimeError(self._hint(exc)) from exc

    def reboot(self, index: int) -> None:
        """Reboot one servo; its RAM settings are restored once it answers again."""
        try:
            self._bus.reboot(self._ids[index])
        except drivers.DriverError as exc:
            raise RuntimeError(str(exc)) from exc
        self._rebooted.add(index)

    def _restore_rebooted(self, fresh: npt.NDArray[np.bool_]) -> None:
        """A reboot resets a servo's RAM (gains, profiles, the health read's Indirect Address
        map, the Bus Watchdog): put them back as soon as it answers, before it is re-armed.
        A servo that does not take them yet is tried again on the next read."""
        for index in sorted(self._rebooted):
            if not fresh[index]:
                continue
            try:
                self._bus.restore(self._ids[index])
            except drivers.PortLost as exc:
                raise BusLost(f"bus {self.name}: {exc}") from exc
            except drivers.DriverError:
                continue
            self._rebooted.discard(index)

    def close(self) -> None:
        """Close the port (the driver turns torque off first, best effort)."""
        if self._bus.port.is_open:
            self._bus.port.closePort()
