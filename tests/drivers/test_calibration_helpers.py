"""drivers/calibration.py on simulated servos (each family's own Homing Offset semantics, in
the simulator written from the e-Manual and Feetech's memory table): the Homing Offset for a
joint's zero makes the servo read its centre there; EEPROM is written with torque off and, on
Feetech, through its Lock; another tool's frame goes back to the factory's."""

from __future__ import annotations

import math
from functools import partial

import pytest

from motiond import drivers
from motiond.drivers.calibration import frame_resets, homing_offset_for, shaft_angle, write_eeprom
from motiond.drivers.found_state import read_found_state
from motiond.drivers.startup import RegisterWrite
from motiond.sim_backend import ServoSpec, SimulatedBus, VirtualClock

CASES = [
    ("xl330_m288", "XL330-M288", drivers.Protocol.DYNAMIXEL_2),
    ("sts3215", "STS3215", drivers.Protocol.FEETECH),
]


def _bus(sim_model: str, model: str, protocol: drivers.Protocol, shaft: float,
         **spec: object) -> tuple[SimulatedBus, drivers.ServoBus]:  # fmt: skip
    clock = VirtualClock()
    line = SimulatedBus([ServoSpec(5, sim_model, position=shaft, return_delay_us=0, **spec)],  # type: ignore[arg-type]
                        clock=clock)  # fmt: skip
    cfg = drivers.BusConfig(port="sim", protocol=protocol, servos=(drivers.ServoConfig(5, model),))
    bus = drivers.ServoBus(cfg, serial=line.port, clock=clock.now)
    bus.open()
    return line, bus


@pytest.mark.parametrize(("sim_model", "model", "protocol"), CASES)
def test_the_homing_offset_for_a_zero_makes_the_servo_read_its_centre_there(
    sim_model: str, model: str, protocol: drivers.Protocol
) -> None:
    zero = 0.4  # [rad] the shaft's angle at the joint's zero
    line, bus = _bus(sim_model, model, protocol, zero)
    spec = bus.model(5)
    before = bus.read_register(5, "Present Position")
    assert shaft_angle(spec, before) == pytest.approx(zero, abs=2 * math.pi / 4096)
    h = homing_offset_for(spec, zero)
    assert abs(h) == round(zero * 4096 / (2 * math.pi))
    write_eeprom(bus, 5, [RegisterWrite("Homing Offset", h, "the joint's zero")])
    assert bus.read_register(5, "Present Position") == pytest.approx(spec.zero_ticks, abs=1)
    found = read_found_state(partial(bus.read_register, 5), spec, 5)
    assert found.homing_offset == h
    if protocol is drivers.Protocol.FEETECH:
        assert bus.read_register(5, "Lock") == 1  # closed again
        line.servo(5).reboot(line.clock.now())  # persisted: Lock was opened for the write
        line.clock.advance(line.servo(5).motor.boot_time + 0.1)
        assert bus.read_register(5, "Homing Offset") == h
    # the frame back to the factory's
    write_eeprom(bus, 5, frame_resets(found, spec))
    assert bus.read_register(5, "Present Position") == pytest.approx(before, abs=1)


def test_eeprom_writes_turn_torque_off_first() -> None:
    line, bus = _bus("xl330_m288", "XL330-M288", drivers.Protocol.DYNAMIXEL_2, 0.0)
    bus.write_register(5, "Torque Enable", 1)
    write_eeprom(bus, 5, [RegisterWrite("Homing Offset", 100, "test")])
    assert bus.read_register(5, "Torque Enable") == 0
    assert line.servo(5).table.get("Homing Offset") == 100


def test_a_zero_beyond_what_a_homing_offset_takes_is_refused() -> None:
    _, bus = _bus("xl330_m288", "XL330-M288", drivers.Protocol.DYNAMIXEL_2, 0.0)
    with pytest.raises(drivers.ConfigurationError, match="ignored in position mode"):
        homing_offset_for(bus.model(5), math.radians(100))  # 1138 ticks > 1024
