"""The drivers on a clock that reads 10⁶ s — ``time.monotonic()`` eleven days after boot, the
production clock — rather than the 0 every other driver test starts at.

The wire's reply checks mix the SDK port's milliseconds (``getCurrentTime()``) and the drivers'
seconds: a conversion wrong by 0.1 % is 10 µs at t = 0.01 s, below anything a test at a clock
from 0 sees, and 1000 s at 10⁶ s — where it would take every too-early reply (a late answer to
an earlier request, or another servo's answer in a silent servo's slot) for this request's.

Oracles: the simulator's servos (their shaft angles, their control tables), and the wire time:
a status packet cannot be complete sooner than its bytes take to cross the line after the
request (10 bit-times a byte); the same checks at a clock from 0 (tests/drivers/
test_feetech_sync_read.py) give the same answers.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from motiond.drivers import BusConfig, Protocol, ServoBus, ServoConfig
from motiond.drivers.ports import FeetechPort
from motiond.drivers.timing import TimeoutBudget
from motiond.drivers.wire import FeetechWire
from motiond.sim_backend import FaultInjector, ServoSpec, SimulatedBus, VirtualClock

from .conftest import PROTOCOL, SIM_NAME

STARTS = [0.0, 1e6]  # [s] a clock from 0 (every other test) and eleven days of uptime


def _bus(model: str, n: int, start: float, **bus_kwargs: object) -> tuple[SimulatedBus, ServoBus]:
    """``n`` configured ``model`` servos on IDs 1..n, on a clock that starts at ``start`` [s]."""
    clock = VirtualClock(start)
    specs = [ServoSpec(i, SIM_NAME[model], position=0.05 * i) for i in range(1, n + 1)]
    sim = SimulatedBus(specs, clock=clock, faults=FaultInjector())
    cfg = BusConfig(
        port="sim",
        protocol=PROTOCOL.get(model, Protocol.DYNAMIXEL_2),
        servos=tuple(ServoConfig(i, model, joint=f"j{i}") for i in range(1, n + 1)),
        **bus_kwargs,  # type: ignore[arg-type]
    )
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    bus.configure()
    return sim, bus


@pytest.mark.parametrize("start", STARTS)
@pytest.mark.parametrize(
    ("model", "fast"), [("XL330-M288", True), ("XL330-M288", False), ("STS3215", False)]
)
def test_a_bus_on_a_late_clock_reads_the_servos_true_state(
    model: str, fast: bool, start: float
) -> None:
    kwargs = {"fast_sync_read": fast} if model.startswith("XL") else {}
    sim, bus = _bus(model, 3, start, **kwargs)
    assert sim.clock.now() > start  # bring-up took wire time from the late start
    bus.enable_torque()
    for _ in range(5):
        sim.step(0.005)
        state = bus.read_state()
        assert state.fresh.all()
        truth = [float(sim.servo(i).firmware.position) for i in (1, 2, 3)]
        np.testing.assert_allclose(state.position, truth, atol=2 * math.pi / 4096)
    assert (bus.stats.stray, bus.stats.corrupt, bus.stats.timeouts) == (0, 0, 0)


@pytest.mark.parametrize("start", STARTS)
def test_an_answer_sooner_than_the_wire_allows_is_dropped_at_any_clock(start: float) -> None:
    """Servo 2 ignores Sync Read (as an SCS does): servo 3's answer comes in 2's slot, sooner
    than a third status packet can cross the wire after the request — dropped, at t = 0 and
    at 10⁶ s alike; once 2 is read on its own, every answer is taken."""
    sim = SimulatedBus([ServoSpec(i, "sts3215") for i in (1, 2, 3)], faults=FaultInjector(),
                       clock=VirtualClock(start))  # fmt: skip
    port = FeetechPort("sim", TimeoutBudget(1_000_000, 0.0, 0.002), serial=sim.port,
                       clock=sim.clock.now)  # fmt: skip
    assert port.openPort()
    wire = FeetechWire(port, "sim")
    servo = sim.servo(2)
    servo.info = dataclasses.replace(servo.info, sync_read=False)
    for _ in range(3):
        assert wire.sync_read(56, 2, [1, 2, 3]).missing == [2, 3]
    assert wire.plan_group_read(56, 2, [1, 2, 3], ()) == [2]
    res = wire.sync_read(56, 2, [1, 2, 3])
    assert res.missing == []
    assert sorted(res.replies) == [1, 2, 3]
