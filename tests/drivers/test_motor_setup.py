"""Setting up one new servo (drivers/motor_setup.py) on the simulated bus, checked through the
unmodified vendor SDKs and the simulator's control tables.

Oracles: the servo's own control table read back by ``dynamixel_sdk``/``scservo_sdk`` (not the
drivers) at the new rate, after a power cycle (EEPROM kept); the simulator's Baud Rate tables
(sim_backend/baud.py, written from the e-Manual and LeRobot's Feetech table independently of the
drivers); the persisted EEPROM bytes for "nothing written".
"""

from __future__ import annotations

from typing import Any

import dynamixel_sdk as dxl
import pytest
import scservo_sdk as scs

from motiond.drivers import ConfigurationError, model_by_name
from motiond.drivers.motor_setup import (
    DXL2_BAUD_VALUE,
    FEETECH_BAUD_VALUE,
    MotorTarget,
    SetupRefused,
    baud_register_value,
    find_motor,
    full_search_seconds,
    set_up_motor,
)
from motiond.sim_backend import ServoSpec, SimulatedBus, VirtualClock
from motiond.sim_backend.baud import baud_of
from motiond.sim_backend.servo import SimServo
from tests.sim_backend.conftest import DxlSimPort, ScsSimPort

SIM = {"XL330-M288": "xl330_m288", "XL430-W250": "xl430_w250", "STS3215": "sts3215",
       "AX-12A": "ax12a"}  # fmt: skip
ADDRESS = {  # (ID, Baud Rate, Torque Enable) in the vendors' tables
    "XL330-M288": (7, 8, 64), "STS3215": (5, 6, 40), "AX-12A": (3, 4, 24),
}  # fmt: skip


def sdk_port(bus: SimulatedBus, model: str, baud: int) -> tuple[Any, Any]:
    """An unmodified SDK's port handler and packet handler on the bus at ``baud``."""
    port = (ScsSimPort if model == "STS3215" else DxlSimPort)("sim")
    port.bus = bus
    port.baudrate = baud
    assert port.openPort()
    if model == "STS3215":
        return port, scs.PacketHandler(0)
    return port, dxl.PacketHandler(1.0 if model == "AX-12A" else 2.0)


def factory_bus(*specs: tuple[int, str], baud: int = 1_000_000) -> SimulatedBus:
    """Servos fresh from the box, their shafts where they happen to be (0.1 rad apart)."""
    return SimulatedBus([ServoSpec(slot, SIM[m], factory=True, position=0.1 * k)
                         for k, (slot, m) in enumerate(specs)],
                        baudrate=baud, clock=VirtualClock())  # fmt: skip


def eeprom(servo: SimServo) -> bytes:
    """The EEPROM area as the servo holds it (ID, Baud Rate, limits, …)."""
    return bytes(servo.table.memory[: servo.info.table.eeprom_end])


def target(model: str, servo_id: int, baud: int, joint: str = "shoulder") -> MotorTarget:
    return MotorTarget(joint, model_by_name(model), servo_id, baud)


@pytest.mark.parametrize(
    ("model", "baud", "factory_baud"),
    [("XL330-M288", 1_000_000, 57_600), ("XL330-M288", 4_000_000, 57_600),
     ("STS3215", 500_000, 1_000_000), ("AX-12A", 1_000_000, 1_000_000)],
)  # fmt: skip
def test_a_factory_servo_gets_its_id_and_baud_and_keeps_them(
    model: str, baud: int, factory_baud: int
) -> None:
    bus = factory_bus((3, model), baud=baud)
    result = set_up_motor("sim", target(model, 3, baud), bus.port, clock=bus.clock.now)
    assert (result.found.servo_id, result.found.baud) == (1, factory_baud)
    assert result.found.model == model
    assert set(result.changed) == ({"ID", "Baud Rate"} if baud != factory_baud else {"ID"})
    servo = bus.servo_in_slot(3)
    servo.power(False, bus.clock.now())  # a power cycle: only what EEPROM kept survives
    servo.power(True, bus.clock.now())
    bus.step(servo.boot_until - bus.clock.now() + 0.01)  # booted
    port, ph = sdk_port(bus, model, baud)
    id_addr, baud_addr, torque_addr = ADDRESS[model]
    assert ph.read1ByteTxRx(port, 3, id_addr) == (3, 0, 0)
    value, comm, _ = ph.read1ByteTxRx(port, 3, baud_addr)
    assert comm == 0
    assert baud_of(servo.family, value) == pytest.approx(baud, rel=0.03)
    assert ph.read1ByteTxRx(port, 3, torque_addr) == (0, 0, 0)
    assert ph.ping(port, 1)[1] != 0  # nothing answers as ID 1 any more
    if model == "STS3215":
        assert ph.read1ByteTxRx(port, 3, 55) == (1, 0, 0)  # Lock set again after the writes


def test_a_servo_with_torque_on_is_set_up_with_torque_off_first() -> None:
    bus = factory_bus((2, "XL330-M288"))
    port, ph = sdk_port(bus, "XL330-M288", 57_600)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (0, 0)  # torque on: EEPROM now refused
    assert ph.write1ByteTxRx(port, 1, 7, 2) == (0, 0x07)  # e-Manual: Access Error
    set_up_motor("sim", target("XL330-M288", 2, 1_000_000), bus.port, clock=bus.clock.now)
    port, ph = sdk_port(bus, "XL330-M288", 1_000_000)
    assert ph.read1ByteTxRx(port, 2, 64) == (0, 0, 0)
    assert ph.ping(port, 2) == (1200, 0, 0)


def test_a_servo_already_set_up_is_left_as_it_is() -> None:
    bus = SimulatedBus([ServoSpec(4, "sts3215")], baudrate=1_000_000, clock=VirtualClock())
    servo = bus.servo(4)
    before = eeprom(servo)
    result = set_up_motor("sim", target("STS3215", 4, 1_000_000), bus.port, clock=bus.clock.now)
    assert result.changed == ()
    assert (result.found.servo_id, result.found.baud) == (4, 1_000_000)
    assert eeprom(servo) == before


@pytest.mark.parametrize(("model", "factory_baud"), [("STS3215", 1_000_000),
                                                    ("XL330-M288", 57_600)])  # fmt: skip
def test_two_factory_servos_on_the_bus_are_refused_and_nothing_is_written(
    model: str, factory_baud: int
) -> None:
    """Both answer as ID 1: their replies collide (the line carries the AND of both)."""
    bus = factory_bus((1, model), (2, model))
    before = [eeprom(s) for s in bus.servos]
    with pytest.raises(SetupRefused, match=r"more than one motor answers") as err:
        set_up_motor("sim", target(model, 2, 1_000_000), bus.port, clock=bus.clock.now)
    assert f"more than one as ID 1 at {factory_baud} bit/s" in str(err.value)
    assert "Connect only the shoulder servo" in str(err.value)
    assert [eeprom(s) for s in bus.servos] == before
    assert not any(s.torque_on for s in bus.servos)


def test_two_motors_at_different_ids_are_named() -> None:
    bus = SimulatedBus([ServoSpec(1, "xl330_m288", factory=True), ServoSpec(3, "xl330_m288")],
                       baudrate=1_000_000, clock=VirtualClock())  # fmt: skip
    with pytest.raises(SetupRefused, match="more than one motor answers") as err:
        find_motor("sim", target("XL330-M288", 2, 1_000_000), bus.port, clock=bus.clock.now)
    text = str(err.value)
    assert "ID 3 at 1000000 bit/s (dynamixel2, XL330-M288)" in text
    assert "ID 1 at 57600 bit/s (dynamixel2, XL330-M288)" in text
    assert {(f.servo_id, f.baud) for f in err.value.found} == {(3, 1_000_000), (1, 57_600)}


def test_a_wrong_model_is_refused_naming_joint_expected_and_found() -> None:
    bus = factory_bus((2, "XL430-W250"))
    servo = bus.servo_in_slot(2)
    before = eeprom(servo)
    with pytest.raises(
        SetupRefused, match="the config says XL330-M288 but the servo connected"
    ) as err:
        set_up_motor("sim", target("XL330-M288", 2, 1_000_000, joint="elbow"), bus.port,
                     clock=bus.clock.now)  # fmt: skip
    assert str(err.value).startswith(
        "bus sim, servo ID 1: elbow: the config says XL330-M288 but the servo connected is "
        "XL430-W250, ID 1 at 57600 bit/s"
    )
    assert eeprom(servo) == before


def test_a_servo_at_an_unusual_rate_and_id_is_found_by_the_full_search() -> None:
    """ID 9 at 115 200 bit/s (left so by another tool): not where set-up looks first."""
    bus = SimulatedBus([ServoSpec(9, "xl330_m288")], baudrate=115_200, clock=VirtualClock())
    said: list[str] = []
    result = set_up_motor("sim", target("XL330-M288", 2, 1_000_000), bus.port,
                          clock=bus.clock.now, say=said.append)  # fmt: skip
    assert (result.found.servo_id, result.found.baud) == (9, 115_200)
    assert said == ["searching every baud rate and ID (at most 14 s) …"]
    port, ph = sdk_port(bus, "XL330-M288", 1_000_000)
    assert ph.ping(port, 2) == (1200, 0, 0)


def test_an_x_servo_speaking_protocol_1_is_refused_with_the_fix() -> None:
    bus = SimulatedBus([ServoSpec(1, "xl330_m288", protocol=1)], baudrate=57_600,
                       clock=VirtualClock())  # fmt: skip
    with pytest.raises(SetupRefused, match=r"answers on dynamixel1 but the bus speaks dynamixel2"):
        set_up_motor("sim", target("XL330-M288", 1, 57_600), bus.port, clock=bus.clock.now)


def test_nothing_connected_says_what_to_check() -> None:
    bus = SimulatedBus([], baudrate=1_000_000, clock=VirtualClock())
    with pytest.raises(SetupRefused, match=r"no servo answered .*check its cable"):
        set_up_motor("sim", target("STS3215", 1, 1_000_000), bus.port, clock=bus.clock.now)


def test_the_full_search_costs_what_its_estimate_says() -> None:
    """On the stepped clock the search's time is the wire model's: within the estimate."""
    for model in ("STS3215", "XL330-M288"):
        bus = SimulatedBus([], baudrate=1_000_000, clock=VirtualClock())
        t0 = bus.clock.now()
        with pytest.raises(SetupRefused, match="no servo answered"):
            find_motor("sim", target(model, 1, 1_000_000), bus.port, clock=bus.clock.now)
        spent = bus.clock.now() - t0
        estimate = full_search_seconds(model_by_name(model))
        assert 0.7 * estimate < spent <= estimate, (model, spent, estimate)


def test_baud_values_are_the_servos_own() -> None:
    """Every value the drivers write selects that rate in the simulator's tables (written from
    the e-Manual / LeRobot independently); Protocol 1.0 by 2 Mbps / (n + 1)."""
    xl = model_by_name("XM430-W350")  # 4.5 Mbps capable
    for baud, value in DXL2_BAUD_VALUE.items():
        assert baud_register_value(xl, baud) == value
        assert baud_of("dxl2", value) == baud
    sts = model_by_name("STS3215")
    for baud, value in FEETECH_BAUD_VALUE.items():
        assert baud_register_value(sts, baud) == value
        assert baud_of("feetech", value) == baud
    ax = model_by_name("AX-12A")
    for baud in (1_000_000, 500_000, 115_200, 57_600, 9600):
        assert baud_of("dxl1", baud_register_value(ax, baud)) == pytest.approx(baud, rel=0.03)


def test_rates_a_model_has_not_are_refused() -> None:
    with pytest.raises(ConfigurationError, match=r"XL330-M288 runs at most 4000000 bit/s"):
        baud_register_value(model_by_name("XL330-M288"), 4_500_000)
    with pytest.raises(ConfigurationError, match=r"documents agree on .* 115200"):
        baud_register_value(model_by_name("STS3215"), 57_600)
    with pytest.raises(ConfigurationError, match=r"choose one of 9600, 57600"):
        baud_register_value(model_by_name("XL430-W250"), 250_000)
