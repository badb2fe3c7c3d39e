"""The bus: one group read and one group write per tick, every servo's health, bounded time.

:class:`ServoBus` implements :class:`~motiond.drivers.bus.Bus` for Dynamixel 2.0, Dynamixel 1.0
and Feetech through :mod:`motiond.drivers.wire`.  Its parts: shared state and register access
(:mod:`.bus_core`), the tick (:mod:`.bus_tick`), start-up (:mod:`.bus_bring_up`) and recovery
(:mod:`.bus_recovery`).
"""

from __future__ import annotations

from .bus_recovery import Recovery

__all__ = ["ServoBus"]


class ServoBus(Recovery):
    """A servo bus (see :class:`~motiond.drivers.bus.Bus` for the contract).

    Args:
        config: The bus and its servos.
        serial: An already-open pyserial-compatible object (the simulator's port, or a
            ``serial.Serial``); if None the port is opened by path.
        serial_factory: ``(path, baud) -> serial object`` used when ``serial`` is None.
        clock: Monotonic clock [s] (``time.monotonic`` on hardware, the simulator's otherwise).
    """
