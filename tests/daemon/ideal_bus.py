"""An ideal servo bus at the daemon's :class:`ServoBus` seam, on a virtual clock, with faults.

Not a stand-in for the daemon under test: it is the far side of the seam — a small, real servo
model that the loop's commands act on.  Each servo tracks its goal with a first-order lag
(time constant ``tau`` [s]) limited to ``max_speed``, only while torque is on; its goal register
starts at ``stale_goal`` (as a servo's RAM may hold an old goal) so that a daemon enabling
torque before writing goal := present would make it leap (the jolt test).  Reads and writes
cost wire time on the virtual clock (1 Mbps, PROTOCOL.md §6 packet sizes).

Faults: ``silent`` (IDs whose replies are lost), ``hardware_error`` (bits per ID, cleared by a
reboot unless in ``persistent_error``), ``unplugged`` (every call raises :class:`BusLost`),
``temperature`` / ``voltage`` per ID, and the Bus Watchdog (no packet for longer than its
setting while torque is on → the servo stops and ignores goals until re-armed).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from motiond.daemon.hardware import BusLost, BusReading, ServoIdentity
from motiond.sim_backend.clock import VirtualClock

FloatArray = npt.NDArray[np.float64]


class IdealServoBus:
    """Servo-space ideal servos; satisfies :class:`motiond.daemon.hardware.ServoBus`."""

    def __init__(
        self,
        name: str,
        ids: tuple[int, ...],
        model: str,
        clock: VirtualClock,
        *,
        initial: FloatArray | None = None,
        stale_goal: float = 0.0,
        tau: float = 0.01,
        max_speed: float = 10.0,
        current_control: bool = True,
        baud: int = 1_000_000,
    ) -> None:
        n = len(ids)
        self._name = name
        self._ids = ids
        self.model = model
        self.clock = clock
        self.position = np.zeros(n) if initial is None else np.array(initial, dtype=np.float64)
        self.velocity = np.zeros(n)
        self.goal = np.full(n, stale_goal)
        self.current = np.zeros(n)
        self.torque_on = np.zeros(n, dtype=np.bool_)
        self.tau = tau
        self.max_speed = max_speed
        self._current_control = current_control
        self.byte_time = 10.0 / baud
        self.opened = False
        self.silent: set[int] = set()
        self.hardware_error: dict[int, int] = {}
        self.persistent_error: set[int] = set()
        self.unplugged = False
        self.temperature = np.full(n, 35.0)
        self.voltage = np.full(n, 5.0)
        self.bus_watchdog = 0.0
        self.watchdog_tripped = np.zeros(n, dtype=np.bool_)
        self.last_packet = 0.0
        self.reboots: list[int] = []
        self.writes = 0
        self.goal_log: list[FloatArray] = []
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
            raise BusLost(f"bus {self._name}: port unplugged")
        self.advance()
        self.clock.advance(nbytes * self.byte_time)
        self.advance()
        self.last_packet = self.clock.now()

    # --- ServoBus --------------------------------------------------------------------------------

    @property
    def name(self) -> str:
        return self._name

    @property
    def ids(self) -> tuple[int, ...]:
        return self._ids

    @property
    def current_control(self) -> tuple[bool, ...]:
        return (self._current_control,) * len(self._ids)

    @property
    def stiffness(self) -> tuple[float, ...]:
        return (5.0,) * len(self._ids)

    @property
    def torque_constant(self) -> tuple[float, ...]:
        return (0.35 if self._current_control else 0.0,) * len(self._ids)

    def open(self) -> None:
        if self.unplugged:
            raise BusLost(f"bus {self._name}: no such device")
        self.opened = True

    def verify(self) -> tuple[ServoIdentity, ...]:
        found = []
        for sid in self._ids:
            self._packet(24)
            if sid in self.silent:
                raise RuntimeError(f"bus {self._name}: servo ID {sid} does not answer ping")
            found.append(ServoIdentity(sid, self.model, 52))
        return tuple(found)

    def configure(self, bus_watchdog: float) -> None:
        self._packet(14 * len(self._ids))
        self.bus_watchdog = bus_watchdog
        self.watchdog_tripped[:] = False

    def read(self, reading: BusReading, now: float, slow: bool) -> None:
        n = len(self._ids)
        self._packet(14 + n + n * 21 + (n * 30 if slow else 0))
        for k, sid in enumerate(self._ids):
            if sid in self.silent:
                reading.ok[k] = False
                reading.errors[k] += 1
                reading.bus_errors[k] += 1
                continue
            reading.ok[k] = True
            reading.errors[k] = 0
            reading.position[k] = self.position[k]
            reading.velocity[k] = self.velocity[k]
            reading.effort[k] = self.current[k] * 0.35
            reading.stamp[k] = now
            if slow:
                reading.temperature[k] = self.temperature[k]
                reading.voltage[k] = self.voltage[k]
                reading.hardware_error[k] = self.hardware_error.get(sid, 0)
                reading.status_stamp[k] = now

    def write(
        self, goal: FloatArray, current: FloatArray | None, active: npt.NDArray[np.bool_]
    ) -> None:
        self._packet(14 + 5 * int(active.sum()))
        ok = active & self.torque_on & ~self.watchdog_tripped | (active & ~self.torque_on)
        for k, sid in enumerate(self._ids):
            if sid in self.hardware_error:
                ok[k] = False  # a servo in shutdown ignores goals
        self.goal[ok] = goal[ok]
        if current is not None:
            self.current[ok] = current[ok]
        self.writes += 1
        self.goal_log.append(self.goal.copy())

    def torque(self, index: int | None, enable: bool) -> None:
        self._packet(12)
        sel = slice(None) if index is None else index
        if enable:
            ks = range(len(self._ids)) if index is None else [index]
            for k in ks:
                if self._ids[k] not in self.hardware_error:
                    self.torque_on[k] = True
        else:
            self.torque_on[sel] = False

    def reboot(self, index: int) -> None:
        self._packet(10)
        sid = self._ids[index]
        self.reboots.append(sid)
        self.torque_on[index] = False
        if sid not in self.persistent_error:
            self.hardware_error.pop(sid, None)

    def close(self) -> None:
        self.opened = False

    # --- faults ----------------------------------------------------------------------------------

    def raise_error(self, sid: int, bits: int = 0x20, *, persistent: bool = False) -> None:
        """A hardware error (default: overload): torque drops, goals are ignored until reboot."""
        self.hardware_error[sid] = bits
        self.torque_on[self._ids.index(sid)] = False
        if persistent:
            self.persistent_error.add(sid)
