"""Fixtures of the driver conformance suite: a simulated bus (motiond.sim_backend, written from
the protocol documents, independently of the drivers) with a ServoBus on its port."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import pytest

from motiond.drivers import BusConfig, Protocol, ServoBus, ServoConfig
from motiond.sim_backend import FaultInjector, ServoSpec, SimulatedBus, VirtualClock

SIM_NAME = {
    "XL330-M288": "xl330_m288",
    "XC330-M288": "xc330_m288",
    "XL430-W250": "xl430_w250",
    "XM430-W350": "xm430_w350",
    "XM430-W210": "xm430_w210",
    "STS3215": "sts3215",
    "SCS0009": "scs0009",
    "AX-12A": "ax12a",
}
PROTOCOL = {
    "STS3215": Protocol.FEETECH,
    "SCS0009": Protocol.FEETECH,
    "AX-12A": Protocol.DYNAMIXEL_1,
}


@dataclass
class Rig:
    """A simulated bus and the driver bus on its port."""

    sim: SimulatedBus
    bus: ServoBus
    clock: VirtualClock

    def truth(self, servo_id: int) -> float:
        """The simulated shaft angle [rad] (0 = the encoder's mid value)."""
        return float(self.sim.servo(servo_id).firmware.position)

    def packets(self) -> int:
        """Instruction packets the servos have received."""
        return int(self.sim.packets)


RigFactory = Callable[..., Rig]


def build_rig(
    model: str | Sequence[str],
    n: int = 4,
    *,
    positions: Sequence[float] | None = None,
    sim_kwargs: dict[str, Any] | None = None,
    servo_kwargs: dict[str, Any] | None = None,
    configure: bool = True,
    sim_firmware: int | None = None,
    **bus_kwargs: Any,
) -> Rig:
    """``n`` servos of ``model`` (or one per entry of a list) on IDs 1..n."""
    models = [model] * n if isinstance(model, str) else list(model)
    clock = VirtualClock()
    specs = [
        ServoSpec(
            i + 1,
            SIM_NAME[m],
            position=positions[i] if positions is not None else 0.05 * (i + 1),
            firmware=sim_firmware,
        )
        for i, m in enumerate(models)
    ]
    sim = SimulatedBus(specs, clock=clock, faults=FaultInjector(), **(sim_kwargs or {}))
    cfg = BusConfig(
        port="sim",
        protocol=PROTOCOL.get(models[0], Protocol.DYNAMIXEL_2),
        servos=tuple(
            ServoConfig(i + 1, m, joint=f"j{i + 1}", **(servo_kwargs or {}))
            for i, m in enumerate(models)
        ),
        **bus_kwargs,
    )
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    if configure:
        bus.configure()
    return Rig(sim, bus, clock)


@pytest.fixture
def rig_factory() -> RigFactory:
    """``rig_factory(model, n, **bus_config)`` → a configured :class:`Rig`."""
    return build_rig
