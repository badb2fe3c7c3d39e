"""The loop's view of one servo bus: the :class:`ServoBus` protocol and its reading buffers.

The control loop speaks to each bus through this small protocol, in servo-space SI units
(shaft angle [rad], [rad/s], [N·m], [A], [°C], [V]); the joint ↔ servo mapping (offset,
direction, gear) is the loop's.  Buffers are allocated once and filled in place every tick.
:mod:`motiond.daemon.driver_bus` adapts :mod:`motiond.drivers` to it (hardware or the
simulator's port).

Errors: a bus raises :class:`BusLost` when its port is gone (unplugged, closed); a failed read
of one servo is *not* an exception — that servo's ``ok`` flag is False and its stamp stays at its
last good read, so the loop can hold that joint and keep the others running.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

__all__ = [
    "TORQUE_LOST",
    "WATCHDOG_TRIPPED",
    "BusLost",
    "BusReading",
    "ServoBus",
    "ServoIdentity",
]

WATCHDOG_TRIPPED = 0x100
"""Set in :attr:`BusReading.hardware_error` (above the servos' own 8 bits) when a servo's Bus
Watchdog has tripped: it ignores goals until cleared, so the loop treats it as a hardware error
(reboot and re-arm at the present pose)."""

TORQUE_LOST = 0x200
"""Set in :attr:`BusReading.hardware_error` when a servo that had torque on came back from a
silence with torque off, unasked: it reset (its supply dipped below its logic's reset level,
a loose cable) and its RAM is at its defaults.  The loop treats it as a hardware error (reboot
to a known state, re-arm at the present pose); many at once are a brown-out (e-stop)."""

FloatArray = npt.NDArray[np.float64]


class BusLost(RuntimeError):
    """The bus's port is gone; every servo on it is unreachable until it is reopened."""


@dataclass(frozen=True)
class ServoIdentity:
    """What a ping/verify found at an ID.

    Attributes:
        id: bus ID.
        model: model name as the drivers know it.
        firmware: firmware version (0 when the servo does not report one).
    """

    id: int
    model: str
    firmware: int = 0


class BusReading:
    """One bus's latest reading, servo by servo in the bus's ID order (mutable buffers).

    Attributes:
        position: shaft angle [rad].
        velocity: shaft speed [rad/s].
        effort: shaft torque estimate [N·m] (from current or load).
        stamp: loop-clock time of each servo's last good fast read [s] (−inf before any).
        ok: whether the latest fast read of each servo succeeded.
        errors: consecutive failed reads per servo.
        hardware_error: the servo's hardware-error bits (0 = healthy), plus
            :data:`WATCHDOG_TRIPPED` and :data:`TORQUE_LOST`.
        temperature: [°C] (slow read).
        voltage: input voltage [V] (slow read).
        status_stamp: time of the last good slow read [s].
    """

    def __init__(self, n: int) -> None:
        self.position: FloatArray = np.zeros(n)
        self.velocity: FloatArray = np.zeros(n)
        self.effort: FloatArray = np.zeros(n)
        self.stamp: FloatArray = np.full(n, -np.inf)
        self.ok = np.zeros(n, dtype=np.bool_)
        self.errors = np.zeros(n, dtype=np.int64)
        self.bus_errors = np.zeros(n, dtype=np.int64)
        self.hardware_error = np.zeros(n, dtype=np.int64)
        self.temperature: FloatArray = np.full(n, np.nan)
        self.voltage: FloatArray = np.full(n, np.nan)
        self.status_stamp: FloatArray = np.full(n, -np.inf)


class ServoBus(Protocol):
    """One bus as the control loop drives it. Not thread-safe: one thread (its I/O worker)."""

    @property
    def name(self) -> str:
        """The bus's name from the config."""
        ...

    @property
    def ids(self) -> tuple[int, ...]:
        """The servo IDs, in the order of every array."""
        ...

    @property
    def current_control(self) -> tuple[bool, ...]:
        """Per servo: whether it takes a goal current (feedforward as current command)."""
        ...

    @property
    def stiffness(self) -> tuple[float, ...]:
        """Per servo: position-loop stiffness K [N·m/rad] (feedforward as offset τ/K)."""
        ...

    @property
    def torque_constant(self) -> tuple[float, ...]:
        """Per servo: torque per current [N·m/A] (0 without current control)."""
        ...

    def open(self) -> None:
        """Open the port. Raises :class:`BusLost` when it cannot."""
        ...

    def verify(self) -> tuple[ServoIdentity, ...]:
        """Ping every servo and check its model; raises ``RuntimeError`` naming the ID."""
        ...

    def configure(self, bus_watchdog: float) -> None:
        """Write each servo's settings (operating mode, return delay, Bus Watchdog [s], 0 = off)."""
        ...

    def read(self, reading: BusReading, now: float, slow: bool) -> None:
        """Group-read position/velocity/effort into ``reading`` (stamped ``now`` [s]); with
        ``slow`` also temperature, voltage and hardware error. Raises :class:`BusLost`."""
        ...

    def write(
        self, goal: FloatArray, current: FloatArray | None, active: npt.NDArray[np.bool_]
    ) -> None:
        """Group-write goal angles [rad] (and goal currents [A] where supported) to the servos
        flagged ``active``. Raises :class:`BusLost`."""
        ...

    def torque(self, index: int | None, enable: bool) -> None:
        """Torque on/off for the servo at ``index`` in :attr:`ids` (None: all)."""
        ...

    def reboot(self, index: int) -> None:
        """Reboot the servo at ``index`` (clears a latched hardware error; torque comes up off)."""
        ...

    def close(self) -> None:
        """Close the port (idempotent)."""
        ...
