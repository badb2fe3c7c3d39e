"""The simulator on a clock that does not start at 0: ``time.monotonic()`` reads about 10⁶ s
eleven days after boot, and a driver test that wants to see a unit error in the drivers' clock
arithmetic (ms ↔ s) needs a clock that large.  Before, every servo integrated its control
cycles from t = 0, so a bus on such a clock ran 10⁹ cycles before its first reply (a hang).

Past ~10⁷ s a nanosecond is below a float's step: the simulated port's wait for the next byte
(at least 1 ns) left the clock where it was, and the unmodified SDK's read spun for ever.

Oracles: the same simulation on a clock that starts at 0 (time-translation invariance: nothing
in a servo depends on when the clock started), which the rest of tests/sim_backend checks
against closed forms; the e-Manual's Realtime Tick (120, "0 ~ 32,767 ms", counting from power-on)
and Bus Watchdog (98, 20 ms units); the pendulum ODE of test_rig.py.
"""

from __future__ import annotations

import math

import dynamixel_sdk as dxl
import pytest

from motiond.sim_backend import ServoSpec, SimulatedBus, VirtualClock
from motiond.sim_backend.rig import RigJoint, SimulatedRig

from .conftest import PortFactory
from .test_rig import _pendulum

LATE = [1e6, 3.2e7]  # [s] eleven days, a year of uptime
ADDR_TORQUE, ADDR_WATCHDOG, ADDR_GOAL, ADDR_TICK, ADDR_PRESENT = 64, 98, 116, 120, 132


def _bus(start: float) -> SimulatedBus:
    return SimulatedBus(
        [ServoSpec(1, "xl330_m288", return_delay_us=0, position=0.2)], clock=VirtualClock(start)
    )


def _step_response(dxl_port: PortFactory, start: float) -> list[int]:
    """Present Position every 10 ms for 0.4 s after a 300-count goal step, read by the SDK."""
    bus = _bus(start)
    port = dxl_port(bus)
    ph = dxl.PacketHandler(2.0)
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (0, 0)
    here, _, _ = ph.read4ByteTxRx(port, 1, ADDR_PRESENT)
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL, here + 300) == (0, 0)
    trace = []
    for _ in range(40):
        bus.step(0.01)
        value, result, error = ph.read4ByteTxRx(port, 1, ADDR_PRESENT)
        assert (result, error) == (dxl.COMM_SUCCESS, 0)
        trace.append(value)
    return trace


@pytest.mark.parametrize("start", LATE)
def test_a_servo_on_a_late_clock_moves_as_on_a_clock_from_zero(
    dxl_port: PortFactory, start: float
) -> None:
    reference = _step_response(dxl_port, 0.0)
    assert reference[-1] - reference[0] > 100  # it moved: the comparison says something
    late = _step_response(dxl_port, start)
    # The same cycles at the same offsets from power-on; the clock's rounding at 10⁶ s (1e-10 s)
    # may shift a packet across a cycle boundary: one count at most.
    assert max(abs(a - b) for a, b in zip(late, reference, strict=True)) <= 1


@pytest.mark.parametrize("start", [0.0, *LATE])
def test_the_realtime_tick_counts_milliseconds_from_power_on(
    dxl_port: PortFactory, start: float
) -> None:
    bus = _bus(start)
    port = dxl_port(bus)
    ph = dxl.PacketHandler(2.0)
    for elapsed in (0.25, 40.0):  # 40 s: past the 32 767 ms wrap
        bus.step(start + elapsed - bus.clock.now())
        tick, result, _ = ph.read2ByteTxRx(port, 1, ADDR_TICK)
        assert result == dxl.COMM_SUCCESS
        # the read itself lands a few tens of µs later: the last whole cycle is the same
        assert tick == round(elapsed * 1000) % 32768, elapsed


@pytest.mark.parametrize("start", LATE)
def test_the_bus_watchdog_trips_after_its_time_on_a_late_clock(
    dxl_port: PortFactory, start: float
) -> None:
    bus = _bus(start)
    port = dxl_port(bus)
    ph = dxl.PacketHandler(2.0)
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (0, 0)
    assert ph.write1ByteTxRx(port, 1, ADDR_WATCHDOG, 5) == (0, 0)  # 5 × 20 ms
    for _ in range(5):  # a host that talks every 50 ms keeps it fed
        bus.step(0.05)
        assert ph.write4ByteTxRx(port, 1, ADDR_GOAL, 2100) == (0, 0)
    bus.step(0.095)
    assert bus.servo(1).firmware.watchdog_tripped is False
    bus.step(0.010)
    assert bus.servo(1).firmware.watchdog_tripped is True
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL, 2200) == (0, 0x04)  # goals refused: Range Error


def test_a_servo_put_on_a_bus_later_powers_on_then() -> None:
    """Plugged in 5 s into the run: it counts its cycles from then, not from the clock's 0."""
    bus = _bus(0.0)
    bus.step(5.0)
    late = bus.add(ServoSpec(2, "xl330_m288", return_delay_us=0))
    assert late.firmware.power_on == 5.0
    bus.step(0.5)
    assert late.firmware.cycles == 500
    assert bus.servo(1).firmware.cycles == 5500


def test_a_rig_on_a_late_clock_falls_as_the_pendulum_from_zero() -> None:
    """The rig runs its servos' cycles itself: on a late clock a torque-off pendulum falls as
    it does from 0 (test_rig.py checks that fall against the ODE)."""
    falls = []
    for start in (0.0, 1e6):
        bus = _bus(start)
        rig = SimulatedRig(_pendulum(), [bus], [RigJoint("swing", 1)])
        bus.step(0.3005)  # mid-cycle: the clock's rounding cannot move a step
        falls.append((rig.q[0], bus.servo(1).table.get("Present Position")))
    (q0, p0), (q1, p1) = falls
    assert q0 > 0.1  # it fell
    assert q1 == pytest.approx(q0, rel=1e-9)
    assert p1 == p0


def test_a_power_on_time_must_be_finite() -> None:
    bus = _bus(0.0)
    with pytest.raises(ValueError, match=r"servo 1: power-on time must be finite \(got nan s\)"):
        bus.servo(1).firmware.power_on_at(math.nan)
