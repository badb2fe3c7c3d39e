"""read_state's conversion to joint units, end to end on the simulator.

Oracle: the servo's own Present Position register in the simulator and the calibration's closed
form, written out here (θ = unwrap(ticks − 2048) · 2π/4096, q = direction · (θ − offset) / gear),
not the drivers' converter; and the caller's buffers are the ones filled (no new arrays).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motiond.drivers import (
    BusConfig,
    BusState,
    CommandMode,
    JointCalibration,
    Protocol,
    ServoBus,
    ServoConfig,
)
from motiond.drivers import Fault as DriverFault
from motiond.sim_backend import Fault, FaultInjector, FaultKind, ServoSpec, SimulatedBus

TICK = 2.0 * math.pi / 4096


def _closed_form(ticks: int, cal: JointCalibration, multi_turn: bool) -> float:
    d = ticks - 2048
    if not multi_turn:
        d = (d + 2048) % 4096 - 2048  # (−2048, 2048]: the seam folded away from the centre
        if d == -2048:
            d = 2048
    theta = d * TICK
    return cal.direction * (theta - cal.offset) / cal.gear_ratio


calibrations = st.builds(
    JointCalibration,
    offset=st.floats(-3.0, 3.0),
    direction=st.sampled_from([1, -1]),
    gear_ratio=st.sampled_from([1.0, 2.0, 0.5, 3.7]),
)


@settings(max_examples=15, deadline=None)
@given(
    cals=st.lists(calibrations, min_size=3, max_size=3),
    shafts=st.lists(st.floats(-3.1, 3.1), min_size=3, max_size=3),
    model=st.sampled_from(
        [
            ("XL330-M288", "xl330_m288", Protocol.DYNAMIXEL_2),
            ("STS3215", "sts3215", Protocol.FEETECH),
        ]
    ),
)
def test_positions_are_the_closed_form_of_each_servos_register(
    cals: list[JointCalibration], shafts: list[float], model: tuple[str, str, Protocol]
) -> None:
    name, sim_name, proto = model
    sim = SimulatedBus([ServoSpec(i + 1, sim_name, position=p) for i, p in enumerate(shafts)])
    cfg = BusConfig("sim", proto, tuple(
        ServoConfig(i + 1, name, calibration=c) for i, c in enumerate(cals)
    ), health_period=1e9)  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=sim.clock.now)
    bus.open()
    bus.configure()
    state = BusState.empty(bus.ids)
    buffers = [id(a) for a in (state.position, state.velocity, state.stamp, state.fresh)]
    for _ in range(3):
        assert bus.read_state(state) is state
    assert buffers == [id(a) for a in (state.position, state.velocity, state.stamp, state.fresh)]
    for k, servo in enumerate(sim.servos):
        ticks = servo.table.get(servo.names.present_position)
        assert state.position[k] == _approx(_closed_form(ticks, cals[k], False))
    assert state.fresh.all()
    assert np.all(state.age >= 0.0)
    assert np.all(state.age < 0.01)
    bus.close()


def _approx(x: float) -> object:
    return pytest.approx(x, rel=0, abs=1e-12)


def test_multi_turn_reads_are_not_folded_and_a_stale_servo_keeps_its_values() -> None:
    sim = SimulatedBus([ServoSpec(1, "xl330_m288"), ServoSpec(2, "xl330_m288", position=0.3)],
                       faults=FaultInjector())  # fmt: skip
    cal = JointCalibration(offset=0.25, direction=-1, gear_ratio=2.0)
    cfg = BusConfig("sim", Protocol.DYNAMIXEL_2, (
        ServoConfig(1, "XL330-M288", mode=CommandMode.EXTENDED_POSITION, calibration=cal),
        ServoConfig(2, "XL330-M288", mode=CommandMode.EXTENDED_POSITION),
    ), health_period=1e9)  # fmt: skip
    bus = ServoBus(cfg, serial=sim.port, clock=sim.clock.now)
    bus.open()
    bus.configure()
    state = bus.read_state()
    bus.enable_torque()
    # three and a half turns out: the goal is a joint position, read back as such
    goal = _closed_form(2048 + 3 * 4096 + 2048, cal, True)
    for _ in range(5000):
        bus.read_state(state)
        bus.write_commands(np.array([goal, 0.0]))
        if abs(state.position[0] - goal) < 0.01 and state.velocity[0] == 0.0:
            break  # arrived and at rest: the register does not move under the next read
    bus.read_state(state)
    ticks = sim.servos[0].table.get(sim.servos[0].names.present_position)
    assert ticks > 4096 * 3  # beyond one turn: not folded
    assert state.position[0] == _approx(_closed_form(ticks, cal, True))
    before = state.position.copy()
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=2, at=sim.clock.now()))
    bus.read_state(state)
    assert list(state.fresh) == [True, False]
    assert state.position[1] == before[1]  # the last good value, not NaN or zero
    assert state.age[1] > 0.0
    assert state.faults[1] & DriverFault.NO_REPLY
    bus.close()
