"""``motiond servo`` (the inspector) against the simulator's control table, and read back
through the unmodified vendor SDKs: table, read, write, reboot; EEPROM with torque on refused,
values out of range and unknown items refused."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

import dynamixel_sdk as dxl
import pytest
import scservo_sdk as scs

from motiond import drivers
from motiond.daemon.commands.servo import Refused, inspect
from motiond.daemon.driver_bus import driver_bus_config, simulated_port
from motiond.daemon.rig_config import RigConfig
from motiond.sim_backend import SimulatedBus, VirtualClock
from tests.daemon.rig_support import load
from tests.sim_backend.conftest import DxlSimPort, ScsSimPort


def _args(action: str, target: str, item: str | None = None, value: str | None = None) -> Any:
    return argparse.Namespace(
        action=action, config="luxo", target=target, item=item, value=value, bus=None, json=False
    )


class Bench:
    """A rig's bus on the simulator, its servos at their factory table."""

    def __init__(self, rig: RigConfig) -> None:
        self.rig = rig
        self.clock = VirtualClock()
        self.line: SimulatedBus = simulated_port(rig, "main", self.clock)

    def make_bus(self, name: str) -> drivers.ServoBus:
        return drivers.ServoBus(
            driver_bus_config(self.rig, name), serial=self.line.port, clock=self.clock.now
        )

    def run(self, *args: str | None) -> list[dict[str, object]]:
        return inspect(self.rig, _args(*args), self.make_bus)  # type: ignore[arg-type]

    def sdk(self, factory: Callable[[str], Any], protocol: float | None) -> tuple[Any, Any]:
        port = factory("sim")
        port.bus = self.line
        port.baudrate = int(self.line.baudrate)
        assert port.openPort()
        handler = dxl.PacketHandler(protocol) if protocol else scs.PacketHandler(0)
        return port, handler


@pytest.fixture
def luxo() -> Bench:
    return Bench(load("luxo"))


def test_the_table_is_the_servos_as_the_simulator_has_it(luxo: Bench) -> None:
    rows = luxo.run("table", "shoulder")
    by_name = {str(r["item"]): r for r in rows}
    sim = luxo.line.servo(2).info.table  # the simulator's own table (from the e-Manual)
    shared = [n for n in by_name if n in sim.items]
    assert len(shared) > 40
    for name in shared:
        item = sim.items[name]
        assert (by_name[name]["address"], by_name[name]["size"]) == (item.address, item.size)
    goal = by_name["Goal Position"]
    assert (goal["area"], goal["access"], goal["unit"], goal["range"]) == ("RAM", "RW", "rad",
                                                                          [0, 4095])  # fmt: skip
    assert by_name["Homing Offset"]["area"] == "EEPROM"
    assert by_name["Present Position"]["access"] == "R"
    assert by_name["Return Delay Time"]["per_raw"] == pytest.approx(2e-6)


def test_read_and_write_against_the_control_table_and_the_sdk(luxo: Bench) -> None:
    (row,) = luxo.run("read", "2", "present_position")  # by servo ID, any spelling
    raw = luxo.line.servo(2).table.get("Present Position")
    assert row["raw"] == raw
    assert row["value"] == pytest.approx((raw - 2048) * 2 * math.pi / 4096)
    luxo.run("write", "shoulder", "torque_enable", "1")
    (row,) = luxo.run("write", "shoulder", "Goal Position", "30deg")
    expected = 2048 + round(math.radians(30) / (2 * math.pi / 4096))
    assert row["raw"] == expected == luxo.line.servo(2).table.get("Goal Position")
    port, sdk = luxo.sdk(DxlSimPort, 2.0)
    value, result, error = sdk.read4ByteTxRx(port, 2, 116)
    assert (value, result, error) == (expected, dxl.COMM_SUCCESS, 0)
    everything = luxo.run("read", "head")
    assert {r["item"] for r in everything} >= {"Model Number", "Homing Offset", "Goal Position"}


def test_eeprom_with_torque_on_is_refused_and_written_with_torque_off(luxo: Bench) -> None:
    servo = luxo.line.servo(3)
    luxo.run("write", "elbow", "torque_enable", "1")
    with pytest.raises(Refused, match="EEPROM and servo ID 3 \\(elbow\\) has torque on"):
        luxo.run("write", "elbow", "homing_offset", "100")
    assert servo.table.get("Homing Offset") == 0
    luxo.run("write", "elbow", "torque_enable", "0")
    (row,) = luxo.run("write", "elbow", "homing_offset", "100")
    assert row["raw"] == 100
    servo.reboot(luxo.clock.now())  # EEPROM: kept over a restart
    luxo.clock.advance(servo.motor.boot_time + 0.1)
    port, sdk = luxo.sdk(DxlSimPort, 2.0)
    value, result, _ = sdk.read4ByteTxRx(port, 3, 20)  # Homing Offset, e-Manual address 20
    assert (value, result) == (100, dxl.COMM_SUCCESS)


def test_out_of_range_unknown_and_read_only_are_refused(luxo: Bench) -> None:
    with pytest.raises(drivers.ConfigurationError, match=r"out of range \(raw 0..4095 = "):
        luxo.run("write", "head", "goal_position", "5000")
    with pytest.raises(drivers.ConfigurationError, match="out of range"):
        luxo.run("write", "head", "goal_position", "200deg")
    with pytest.raises(drivers.UnknownRegister, match="did you mean 'Homing Offset'"):
        luxo.run("read", "head", "homing_ofset")
    with pytest.raises(Refused, match="read-only"):
        luxo.run("write", "head", "present_position", "10")
    with pytest.raises(drivers.ConfigurationError, match="takes values in rad, not A"):
        luxo.run("write", "head", "goal_position", "1A")
    with pytest.raises(Refused, match="no joint 'knee'"):
        luxo.run("read", "knee")
    assert luxo.line.servo(4).table.get("Goal Position") == 2048  # nothing was written


def test_feetech_eeprom_is_written_through_its_lock_and_persists() -> None:
    bench = Bench(load("luxo-feetech"))
    servo = bench.line.servo(2)
    bench.run("write", "shoulder", "torque_enable", "1")
    with pytest.raises(Refused, match="torque on"):
        bench.run("write", "shoulder", "max_position_limit", "4000")
    bench.run("write", "shoulder", "torque_enable", "0")
    (row,) = bench.run("write", "shoulder", "max_position_limit", "4000")
    assert row["raw"] == 4000
    port, sdk = bench.sdk(ScsSimPort, None)
    assert sdk.read1ByteTxRx(port, 2, 55)[0] == 1  # Lock closed again after the write
    servo.reboot(bench.clock.now())
    bench.clock.advance(servo.motor.boot_time + 0.1)
    value, result, _ = sdk.read2ByteTxRx(port, 2, 11)
    assert (value, result) == (4000, scs.COMM_SUCCESS)  # persisted: Lock was opened for it


def test_reboot(luxo: Bench) -> None:
    luxo.run("write", "base_yaw", "torque_enable", "1")
    assert luxo.line.servo(1).torque_on
    (row,) = luxo.run("reboot", "base_yaw")
    assert row["rebooted"] == 1
    assert not luxo.line.servo(1).torque_on  # it restarted: RAM to its defaults
