"""Ports that let the unmodified vendor SDKs talk to a simulated bus.

Each is the tiniest ``PortHandler`` subclass: ``setupPort`` installs the bus's port object instead
of opening a device, and ``getCurrentTime`` returns the bus clock in [ms], so the SDKs' own
timeout logic runs unchanged on virtual time (PROTOCOL.md §7.3).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import dynamixel_sdk
import pytest
import scservo_sdk

from motiond.sim_backend import SimulatedBus

PortFactory = Callable[[SimulatedBus], Any]


def _port_class(base: type) -> type:
    class SimPortHandler(base):  # type: ignore[misc]
        """``PortHandler`` on a simulated bus (no device is opened)."""

        bus: SimulatedBus

        def setupPort(self, cflag_baud: int) -> bool:
            self.ser = self.bus.port
            self.bus.port.open()
            self.bus.port.baudrate = self.baudrate
            self.is_open = True
            self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
            return True

        def getCurrentTime(self) -> float:
            return self.bus.clock.now() * 1000.0

    return SimPortHandler


DxlSimPort = _port_class(dynamixel_sdk.PortHandler)
ScsSimPort = _port_class(scservo_sdk.PortHandler)


def _factory(cls: type) -> PortFactory:
    def make(bus: SimulatedBus) -> Any:
        port = cls("sim")
        port.bus = bus
        port.baudrate = int(bus.baudrate)
        assert port.openPort()
        return port

    return make


@pytest.fixture
def dxl_port() -> PortFactory:
    """Make an opened dynamixel_sdk ``PortHandler`` on a bus."""
    return _factory(DxlSimPort)


@pytest.fixture
def scs_port() -> PortFactory:
    """Make an opened scservo_sdk ``PortHandler`` on a bus."""
    return _factory(ScsSimPort)
