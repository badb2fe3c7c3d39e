"""An ideal servo bus at the drivers' :class:`motiond.drivers.Bus` seam, on a virtual clock, with
faults.

Not a stand-in for the daemon under test: it is the far side of the seam — a small, real servo
model that the loop's commands act on, behind the same interface as the drivers (joint units in
and out, each servo's :class:`~motiond.drivers.JointCalibration` applied here as the drivers
apply it; readings into the caller's :class:`~motiond.drivers.BusState`).  Each servo tracks its
goal with a first-order lag (time constant ``tau`` [s]) limited to ``max_speed`` at the shaft,
only while torque is on; its goal register starts at ``stale_goal`` (as a servo's RAM may hold
an old goal).  Reads and writes cost wire time on the virtual clock (1 Mbps, PROTOCOL.md §6
packet sizes).  ``position``/``velocity``/``goal`` are the servos' own shaft values [rad].

Faults: ``silent`` (IDs whose replies are lost), ``hardware_error`` (bits per ID, cleared by a
reboot unless in ``persistent_error``), ``unplugged`` (every call raises
:class:`~motiond.drivers.PortLost`), ``temperature`` / ``voltage`` per ID, and the Bus Watchdog
(no packet for longer than its setting while torque is on → the servo stops and ignores goals
until re-armed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from motiond import drivers
from motiond.drivers import BusState, Fault, JointCalibration, ServoIdentity, StartupReport
from motiond.sim_backend.clock import VirtualClock

FloatArray = npt.NDArray[np.float64]


class IdealServoBus:
    """Ideal servos behind :class:`motiond.drivers.Bus` (joint units at the seam)."""

    def __init__(
        self,
        name: str,
        ids: tuple[int, ...],
        model: str,
        clock: VirtualClock,
        *,
        calibration: Sequence[JointCalibration] | None = None,
        initial: FloatArray | None = None,
        stale_goal: float = 0.0,
        tau: float = 0.01,
        max_speed: float = 10.0,
        baud: int = 1_000_000,
        bus_watchdog: float = 0.1,
        health_period: float = 0.2,
        stiffness: float = 5.0,
    ) -> None:
        n = len(ids)
        self._name = name
        self._ids = ids
        self.model = model
        self.clock = clock
        cal = list(calibration) if calibration is not None else [JointCalibration()] * n
        self._direction = np.array([float(c.direction) for c in cal])
        self._gear = np.array([c.gear_ratio for c in cal])
        self._offset = np.array([c.offset for c in cal])
        self.position = np.zeros(n) if initial is None else np.array(initial, dtype=np.float64)
        self.velocity = np.zeros(n)
        self.goal = np.full(n, stale_goal)
        self.current = np.zeros(n)
        self.torque_on = np.zeros(n, dtype=np.bool_)
        self.tau = tau
        self.max_speed = max_speed
        self.byte_time = 10.0 / baud
        self.opened = False
        self.silent: set[int] = set()
        self.hardware_error: dict[int, int] = {}
        self.persistent_error: set[int] = set()
        self.unplugged = False
        self.temperature = np.full(n, 35.0)
        self.voltage = np.full(n, 5.0)
        self.configured_watchdog = bus_watchdog
        self.bus_watchdog = 0.0
        self.watchdog_tripped = np.zeros(n, dtype=np.bool_)
        self.health_period = health_period
        self.stiffness = stiffness
        self._next_health = -math.inf
        self.last_packet = 0.0
        self.reboots: list[int] = []
        self.writes = 0
        self.goal_log: list[FloatArray] = []
        self._missed = np.zeros(n, dtype=np.int64)
        self._stamp = np.full(n, -np.inf)
        self._health_stamp = np.full(n, -np.inf)
        self._seen = np.zeros(n, dtype=np.bool_)
        self._t = clock.now()

    # --- the servo model -------------------------------------------------------------------------

    def advance(self) -> None:
        """Integrate the servos up to the clock's present time."""
        t = self.clock.now()
        dt = t - self._t
        if dt <= 0.0:
            return
        if self.bus_watchdog > 0.0 and t - self.last_packet > self.bus_watchdog:
            self.watchdog_tripped |= self.torque_on
        follow = self.torque_on & ~self.watchdog_tripped
        alpha = 1.0 - math.exp(-dt / self.tau)
        step = np.clip(
            (self.goal - self.position) * alpha, -self.max_speed * dt, self.max_speed * dt
        )
        step[~follow] = 0.0
        self.position += step
        self.velocity = step / dt
        self._t = t

    def _packet(self, nbytes: int) -> None:
        if self.unplugged:
            raise drivers.PortLost("port unplugged", bus=self._name)
        self.advance()
        self.clock.advance(nbytes * self.byte_time)
        self.advance()
        self.last_packet = self.clock.now()

    def _index(self, ids: Sequence[int] | None) -> list[int]:
        return list(range(len(self._ids))) if ids is None else [self._ids.index(i) for i in ids]

    # --- drivers.Bus -----------------------------------------------------------------------------

    @property
    def name(self) -> str:
        return self._name

    @property
    def ids(self) -> tuple[int, ...]:
        return self._ids

    def open(self) -> None:
        if self.unplugged:
            raise drivers.PortLost("cannot open port: no such device", bus=self._name)
        self.opened = True

    def close(self, *, torque_off: bool = True) -> None:
        if torque_off and not self.unplugged:
            self.torque_on[:] = False
        self.opened = False

    def configure(self) -> StartupReport:
        found = []
        for sid in self._ids:
            self._packet(24)
            if sid in self.silent:
                raise drivers.BusTimeout(
                    f"{self.model} did not answer ping", bus=self._name, servo_id=sid
                )
            found.append(ServoIdentity(sid, self.model, 0, 52))
        self.set_bus_watchdog(self.configured_watchdog)
        self._read(None, health=True)
        return StartupReport(tuple(found), False, self.bus_watchdog > 0.0, ())

    def set_bus_watchdog(self, period: float | None) -> None:
        self._packet(14 * len(self._ids))
        self.bus_watchdog = period or 0.0
        self.watchdog_tripped[:] = False

    def read_state(self, out: BusState | None = None, *, health: bool | None = None) -> BusState:
        out = BusState.empty(self._ids) if out is None else out
        self._read(out, health)
        return out

    def _read(self, out: BusState | None, health: bool | None) -> None:
        n = len(self._ids)
        slow = health or (health is None and self.clock.now() >= self._next_health)
        self._packet(14 + n + n * 21 + (n * 30 if slow else 0))
        t = self.clock.now()
        if slow:
            self._next_health = t + self.health_period
        for k, sid in enumerate(self._ids):
            if sid in self.silent:
                self._missed[k] += 1
                continue
            self._seen[k] = True
            self._stamp[k] = t
            if slow:
                self._health_stamp[k] = t
        if out is None:
            return
        out.time = t
        fresh = np.array([sid not in self.silent for sid in self._ids])
        d, g = self._direction, self._gear
        # the drivers' convention: q = direction · (θ − offset) / gear (motiond.drivers.units)
        np.copyto(out.position, d * (self.position - self._offset) / g, where=fresh)
        np.copyto(out.velocity, d * self.velocity / g, where=fresh)
        np.copyto(out.torque, d * self.current * 0.35 * g, where=fresh)
        np.copyto(out.position, np.nan, where=~self._seen)
        out.fresh[:] = fresh
        out.stamp[:] = self._stamp
        out.age[:] = t - self._stamp
        out.missed_reads[:] = self._missed
        for k, sid in enumerate(self._ids):
            out.faults[k] = Fault.NONE if fresh[k] else Fault.NO_REPLY
            if slow and fresh[k]:
                out.temperature[k] = self.temperature[k]
                out.voltage[k] = self.voltage[k]
                out.hardware_error[k] = self.hardware_error.get(sid, 0)
        out.health_stamp[:] = self._health_stamp

    def write_commands(self, position: npt.ArrayLike, current: npt.ArrayLike | None = None) -> None:
        q = np.asarray(position, dtype=np.float64)
        if current is not None:
            raise drivers.UnsupportedOperation("position mode takes no goal current", bus=self.name)
        if not np.isfinite(q).all():
            raise ValueError(f"bus {self._name}: goal positions must be finite (got {q})")
        n = len(self._ids)
        self._packet(14 + 5 * n)
        ok = ~(self.torque_on & self.watchdog_tripped)
        for k, sid in enumerate(self._ids):
            if sid in self.hardware_error:
                ok[k] = False  # a servo in shutdown ignores goals
        theta = self._direction * q * self._gear + self._offset
        self.goal[ok] = theta[ok]
        self.writes += 1
        self.goal_log.append(self.goal.copy())

    def enable_torque(self, ids: Sequence[int] | None = None) -> None:
        """Goal := present, then torque on (the drivers' contract)."""
        for k in self._index(ids):
            self._packet(12)
            if self._ids[k] not in self.hardware_error:
                self.goal[k] = self.position[k]
                self.torque_on[k] = True

    def disable_torque(self, ids: Sequence[int] | None = None) -> None:
        self._packet(12)
        for k in self._index(ids):
            self.torque_on[k] = False

    def reboot(self, servo_id: int) -> None:
        self._packet(10)
        index = self._ids.index(servo_id)
        self.reboots.append(servo_id)
        self.torque_on[index] = False
        if servo_id not in self.persistent_error:
            self.hardware_error.pop(servo_id, None)

    def position_stiffness(self, servo_id: int) -> float:
        """``stiffness`` at the shaft, times gear² at the joint (inf: an ideal position servo
        that no load deflects, so the loop sends no feedforward offset)."""
        g = float(self._gear[self._ids.index(servo_id)])
        return self.stiffness * g * g

    # --- faults ----------------------------------------------------------------------------------

    def raise_error(self, sid: int, bits: int = 0x20, *, persistent: bool = False) -> None:
        """A hardware error (default: overload): torque drops, goals are ignored until reboot."""
        self.hardware_error[sid] = bits
        self.torque_on[self._ids.index(sid)] = False
        if persistent:
            self.persistent_error.add(sid)
