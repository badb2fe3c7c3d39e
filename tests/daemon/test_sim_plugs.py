"""``motiond sim``'s plug commands: servos unplugged until a line on stdin plugs them in.

Oracles: the bytes on the line (the e-Manual's Protocol 2.0 ping packet sent; a plugged-in
servo's reply is byte for byte that of a servo never unplugged, an unplugged one sends nothing);
the simulator's control tables; the rig config's names (read through ``read_sim_config``).
"""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from motiond.daemon.commands.sim import read_sim_config
from motiond.daemon.rigs import bundled_configs
from motiond.daemon.sim_plugs import PluggedServo, Plugs
from motiond.sim_backend import ServoSpec, SimulatedBus, VirtualClock

PING_1 = bytes.fromhex("ff ff fd 00 01 03 00 01 19 4e")  # e-Manual Protocol 2.0: ping ID 1


def reply(bus: SimulatedBus, packet: bytes) -> bytes:
    """What comes back on the line within 10 ms of ``packet``."""
    bus.port.reset_input_buffer()
    bus.port.write(packet)
    bus.step(0.01)
    return bus.port.read(4096)


def plugs_on(bus: SimulatedBus, names: list[tuple[str, str | None]]) -> Plugs:
    servos = [PluggedServo("main", servo, joint, s)
              for (servo, joint), s in zip(names, bus.servos, strict=True)]  # fmt: skip
    return Plugs(servos, {"main": bus}, threading.Lock())


def booted(bus: SimulatedBus) -> None:
    latest = max(s.boot_until for s in bus.servos)
    bus.step(max(0.0, latest - bus.clock.now()) + 0.01)


def test_a_servo_plugged_in_answers_byte_for_byte_as_one_never_unplugged() -> None:
    never = SimulatedBus([ServoSpec(1, "xl330_m288")], baudrate=57_600, clock=VirtualClock())
    bus = SimulatedBus([ServoSpec(1, "xl330_m288")], baudrate=57_600, clock=VirtualClock())
    plugs = plugs_on(bus, [("shoulder", "shoulder")])
    plugs.unplug_all()
    bus.step(1.0)
    assert reply(bus, PING_1) == b""  # its cable is out: nothing on the line
    assert plugs.line("plug shoulder") == "plugged in: shoulder"
    booted(bus)
    never.step(bus.clock.now() - never.clock.now())
    expected = reply(never, PING_1)
    assert expected[:8] == bytes.fromhex("ff ff fd 00 01 07 00 55")  # status, 7 bytes
    assert reply(bus, PING_1) == expected


def test_plug_and_unplug_by_joint_or_servo_name_and_all() -> None:
    bus = SimulatedBus([ServoSpec(1, "sts3215"), ServoSpec(2, "sts3215")], clock=VirtualClock())
    plugs = plugs_on(bus, [("base", "base_yaw"), ("shoulder", "shoulder")])
    plugs.unplug_all()
    assert not any(s.powered for s in bus.servos)
    assert plugs.line("plug base_yaw") == "plugged in: base_yaw"
    assert plugs.line("plug base") == "base: already plugged in"  # the servo's own name
    assert [s.powered for s in bus.servos] == [True, False]
    assert plugs.line("plug all") == "plugged in: shoulder"
    assert plugs.line("unplug shoulder") == "unplugged: shoulder"
    assert plugs.line("plugs") == (
        "main base_yaw (servo base, sts3215): plugged in, answers as ID 1\n"
        "main shoulder (servo shoulder, sts3215): unplugged, answers as ID 2"
    )
    assert plugs.line("plug nose") == (
        "error: no joint or servo 'nose'; the rig's are: base_yaw, shoulder (or all)"
    )
    assert plugs.line("plug") == "error: plug takes one joint or servo name, or all"


def test_the_adapter_unplug_fault_is_not_a_plug_command() -> None:
    bus = SimulatedBus([ServoSpec(1, "sts3215")], clock=VirtualClock())
    plugs = plugs_on(bus, [("head", None)])
    for fault in ("unplug", "unplug for=2", "unplug at=1 for=2", "unplug 1"):
        assert plugs.line(fault) is None
    assert plugs.line("silent 1 for=1") is None
    assert plugs.line("unplug head") == "unplugged: head"


def test_a_servo_set_up_while_plugged_keeps_its_id_when_plugged_in_again() -> None:
    """Plugging in is a power-up: EEPROM as the servo kept it, RAM defaults."""
    bus = SimulatedBus([ServoSpec(3, "xl330_m288", factory=True)], baudrate=57_600,
                       clock=VirtualClock())  # fmt: skip
    plugs = plugs_on(bus, [("elbow", "elbow")])
    servo = bus.servos[0]
    assert servo.write(7, bytes([3]), bus.clock.now()) is None  # ID 3, as set-up writes it
    assert servo.write(64, bytes([1]), bus.clock.now()) is None  # torque on (RAM)
    plugs.line("unplug elbow")
    plugs.line("plug elbow")
    booted(bus)
    assert (servo.id, servo.torque_on) == (3, False)


@pytest.mark.parametrize("rig", ["luxo", "arm"])
def test_a_rig_configs_servos_are_named_for_the_plug_commands(rig: str) -> None:
    config = read_sim_config(Path(bundled_configs()[rig]))
    names = [n for b in config.buses for n in b.names]
    assert len(names) == sum(len(b.servos) for b in config.buses)
    joints = dict(config.joint_servos)
    assert set(joints.values()) <= set(names)
    if rig == "luxo":
        assert names == ["base_yaw", "shoulder", "elbow", "head"]
