"""Firmware behaviour: control modes against closed forms, profiles, limits, protections,
shutdown and reboot recovery, the Bus Watchdog, supply voltage."""

from __future__ import annotations

import math

import dynamixel_sdk as dxl
import pytest

from motiond.sim_backend import HardwareError, ServoSpec, SimulatedBus, VirtualClock
from motiond.sim_backend.motor import motor_params

from .conftest import PortFactory

TWO_PI = 2 * math.pi


def _bus(model: str = "xl330_m288", n: int = 1) -> SimulatedBus:
    specs = [ServoSpec(i, model, return_delay_us=0) for i in range(1, n + 1)]
    return SimulatedBus(specs, clock=VirtualClock())


def _set(bus: SimulatedBus, **items: int) -> None:
    table = bus.servo(1).table
    for name, value in items.items():
        table.set(name.replace("_", " "), value)


def test_torque_constant_from_the_datasheet() -> None:
    """Current mode on a held shaft: torque = kt · I with kt = stall torque / stall current."""
    bus = _bus("xm430_w350")
    servo = bus.servo(1)
    servo.firmware.coupled = True  # nothing moves the shaft
    _set(bus, Operating_Mode=0, Torque_Enable=1, Goal_Current=300)  # 300 × 2.69 mA
    bus.step(0.01)
    kt = 4.1 / 2.3
    assert servo.firmware.motor_torque() == pytest.approx(kt * 300 * 2.69e-3, rel=1e-9)
    assert servo.table.get("Present Current") == 300


def test_i2r_heating_follows_the_first_order_closed_form() -> None:
    bus = _bus("xm430_w350")
    servo = bus.servo(1)
    servo.firmware.coupled = True
    _set(bus, Operating_Mode=0, Torque_Enable=1, Goal_Current=700, Temperature_Limit=100)
    m = motor_params("xm430_w350")
    i = 700 * 2.69e-3
    power = i * i * m.resistance
    tau = m.thermal_resistance * m.thermal_capacity
    bus.step(20.0)
    expected = m.ambient + power * m.thermal_resistance * (1 - math.exp(-20.0 / tau))
    assert servo.firmware.temperature == pytest.approx(expected, rel=2e-3)
    assert servo.table.get("Present Temperature") == round(servo.firmware.temperature)


def test_pwm_mode_reaches_the_no_load_speed_closed_form() -> None:
    bus = _bus("xl430_w250")
    servo = bus.servo(1)
    _set(bus, Operating_Mode=16, Torque_Enable=1, Goal_PWM=885)
    bus.step(1.0)
    m = motor_params("xl430_w250")
    # kt (V - ke ω) / R = τc + b ω  at steady state.
    omega = (m.kt * m.voltage / m.resistance - m.coulomb) / (m.kt * m.ke / m.resistance + m.viscous)
    assert servo.firmware.velocity == pytest.approx(omega, rel=1e-3)
    assert servo.table.get("Present Velocity") == round(omega / (0.229 * TWO_PI / 60))


def test_velocity_mode_tracks_the_goal() -> None:
    bus = _bus()
    servo = bus.servo(1)
    _set(bus, Operating_Mode=1, Torque_Enable=1, Goal_Velocity=200)
    bus.step(1.0)
    assert servo.table.get("Present Velocity") == pytest.approx(200, abs=2)


def test_position_mode_settles_within_the_friction_band() -> None:
    bus = _bus("xm430_w350")
    servo = bus.servo(1)
    _set(bus, Torque_Enable=1, Goal_Position=3000)
    bus.step(1.0)
    m = motor_params("xm430_w350")
    # Static stiffness of the P loop [N·m/tick]: KPP/885 of the supply per tick, through R, kt.
    stiffness = 800 / 128 / 885 * m.voltage / m.resistance * m.kt
    band = m.coulomb / stiffness
    assert abs(servo.table.get("Present Position") - 3000) <= math.ceil(band) + 1
    assert servo.table.get("Moving") == 0


def test_trapezoidal_profile_timing() -> None:
    """Profile Velocity/Acceleration: the trajectory reaches the goal after d/v + v/a."""
    bus = _bus()
    servo = bus.servo(1)
    _set(bus, Torque_Enable=1, Profile_Velocity=100, Profile_Acceleration=50)
    _set(bus, Goal_Position=2048 + 2048)
    v = 100 * 0.229 * TWO_PI / 60
    a = 50 * 214.577 * TWO_PI / 3600
    d = math.pi
    total = d / v + v / a
    bus.step(total * 0.5)
    mid = servo.table.get("Velocity Trajectory")
    assert mid == pytest.approx(100, abs=1)
    bus.step(total * 0.5 - 0.02)
    assert servo.table.get("Position Trajectory") < 4096
    bus.step(0.04)
    assert servo.table.get("Position Trajectory") == 4096


def test_current_limit_caps_the_current() -> None:
    bus = _bus()
    servo = bus.servo(1)
    servo.firmware.coupled = True
    _set(bus, Current_Limit=500, Torque_Enable=1, Goal_Position=4000)
    bus.step(0.05)
    assert abs(servo.table.get("Present Current")) <= 500
    assert servo.table.get("Present Current") == 500


def test_mode_change_resets_profile_and_goal_limits() -> None:
    bus = _bus()
    servo = bus.servo(1)
    _set(bus, Profile_Velocity=50, Goal_PWM=100)
    assert servo.write(11, bytes([1]), bus.clock.now()) is None
    assert servo.table.get("Profile Velocity") == 0
    assert servo.table.get("Goal PWM") == servo.table.get("PWM Limit")


def test_overload_shuts_down_and_only_reboot_recovers(dxl_port: PortFactory) -> None:
    bus = _bus()
    port = dxl_port(bus)
    ph = dxl.PacketHandler(2.0)
    servo = bus.servo(1)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (0, 0)
    servo.firmware.external_torque = -0.8  # more than the 0.52 N·m stall torque
    assert ph.write4ByteTxRx(port, 1, 116, 2048 + 400) == (0, 0)
    bus.step(5.0)
    value, result, error = ph.read1ByteTxRx(port, 1, 70)
    assert (value, result) == (HardwareError.OVERLOAD, 0)
    assert error == 0x80  # the Alert bit, in every status packet
    assert ph.read1ByteTxRx(port, 1, 64) == (0, 0, 0x80)  # torque was cut
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (0, 0x80)
    assert ph.read1ByteTxRx(port, 1, 64)[0] == 0  # and cannot come back
    servo.firmware.external_torque = 0.0
    assert ph.reboot(port, 1) == (0, 0x80)
    bus.step(0.6)
    assert ph.read1ByteTxRx(port, 1, 70) == (0, 0, 0)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (0, 0)


def test_overheat_shutdown() -> None:
    bus = _bus()
    servo = bus.servo(1)
    servo.firmware.coupled = True
    servo.firmware.temperature = 66.0  # a servo that has worked hard already
    _set(bus, Operating_Mode=0, Torque_Enable=1, Goal_Current=1100)  # below overload
    for _ in range(600):
        bus.step(0.1)
        if not servo.torque_on:
            break
    assert servo.firmware.hardware_error & HardwareError.OVERHEATING
    assert not servo.torque_on
    assert servo.firmware.temperature == pytest.approx(70, abs=0.1)  # cut at the limit
    bus.step(10.0)
    assert servo.firmware.temperature < 70  # cooling with no current


def test_bus_watchdog_trips_when_the_host_goes_silent(dxl_port: PortFactory) -> None:
    bus = _bus()
    port = dxl_port(bus)
    ph = dxl.PacketHandler(2.0)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (0, 0)
    assert ph.write1ByteTxRx(port, 1, 98, 5) == (0, 0)  # 5 × 20 ms
    for _ in range(10):  # a host that talks every 50 ms keeps it fed
        bus.step(0.05)
        assert ph.write4ByteTxRx(port, 1, 116, 2100) == (0, 0)
    last = bus.clock.now()
    bus.step(0.099)
    assert bus.servo(1).firmware.watchdog_tripped is False
    bus.step(0.003)
    assert bus.servo(1).firmware.watchdog_tripped is True
    assert bus.clock.now() - last > 0.100
    assert ph.read1ByteTxRx(port, 1, 98) == (0xFF, 0, 0)  # reads -1
    assert ph.write4ByteTxRx(port, 1, 116, 2200) == (0, 0x04)  # goals read-only: Range Error
    assert ph.write1ByteTxRx(port, 1, 98, 0) == (0, 0)  # clear
    assert ph.write4ByteTxRx(port, 1, 116, 2200) == (0, 0)
    assert ph.write1ByteTxRx(port, 1, 98, 5) == (0, 0)  # re-arm


def test_the_watchdog_sleeps_while_torque_is_off() -> None:
    bus = _bus()
    _set(bus, Bus_Watchdog=5)
    bus.step(1.0)
    assert bus.servo(1).firmware.watchdog_tripped is False


def test_low_supply_sets_the_voltage_error_and_xl330_shuts_down() -> None:
    bus = _bus()
    servo = bus.servo(1)
    _set(bus, Torque_Enable=1)
    servo.firmware.supply = 3.2  # below Min Voltage Limit 3.5 V
    bus.step(0.01)
    assert servo.firmware.hardware_error & HardwareError.INPUT_VOLTAGE
    assert servo.table.get("Present Input Voltage") == 32
    assert not servo.torque_on  # XL330's Shutdown (53) includes the voltage bit


def test_torque_off_lets_the_shaft_coast_under_load() -> None:
    bus = _bus()
    servo = bus.servo(1)
    servo.firmware.external_torque = 0.1
    bus.step(0.5)
    assert servo.firmware.velocity > 0.0
    assert servo.table.get("Present Current") == 0
