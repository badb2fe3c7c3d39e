"""The bus read/write path of one control tick on the real drivers and the simulator, without
the rest of the loop: read → gather → write through :class:`~motiond.daemon.bus_io.BusGroup`,
holding every joint where it is (shared by the allocation test and its benchmark)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from motiond import drivers
from motiond.daemon.bus_io import BusGroup
from motiond.daemon.driver_bus import driver_bus_config, simulated_port
from motiond.daemon.rig_config import RigConfig
from motiond.sim_backend.clock import VirtualClock

FloatArray = npt.NDArray[np.float64]


class TickPath:
    """``rig``'s buses on simulated lines (stepped clock), configured, torque off, with the
    loop-order arrays a tick reads into and writes from."""

    def __init__(self, rig: RigConfig) -> None:
        self.rig = rig.with_sim()
        self.clock = VirtualClock()
        buses: dict[str, drivers.Bus] = {}
        for name in self.rig.buses:
            line = simulated_port(self.rig, name, self.clock)
            cfg = driver_bus_config(self.rig, name)
            bus = drivers.ServoBus(cfg, serial=line.port, clock=self.clock.now)
            bus.open()
            bus.configure()
            buses[name] = bus
        self.group = BusGroup(self.rig, buses)
        n = len(self.rig.actuated())
        self.q, self.qd, self.effort, self.age = (np.zeros(n) for _ in range(4))
        self.temperature, self.voltage, self.stamp = (np.zeros(n) for _ in range(3))
        self.hw = np.zeros(n, dtype=np.int64)
        self.command = np.zeros(n)
        self.feedforward = np.zeros(n)
        self.status = np.zeros(n, dtype=np.int64)
        self.period = self.rig.loop.period
        self._status_every = max(1, round(self.rig.loop.rate / self.rig.loop.status_rate))
        self.ticks = 0

    def tick(self) -> None:
        """One read → gather → write (goal := the present position), then the rest of the
        period on the stepped clock."""
        t = self.clock.now()
        slow = self.ticks % self._status_every == 0
        lost = self.group.read(t, slow)
        assert not lost
        self.group.gather(self.q, self.qd, self.effort, self.age, t)
        self.group.gather_status(self.temperature, self.voltage, self.hw, self.stamp)
        np.copyto(self.command, self.q)
        assert not self.group.write(self.command, self.feedforward, self.status)
        self.ticks += 1
        self.clock.advance_to(t + self.period)

    def close(self) -> None:
        """Close every port."""
        self.group.close()
