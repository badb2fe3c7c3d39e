"""Start-up's refusal of another tool's calibration, worded for how many servos carry one
(docs/operations.md, "Respect what other tools left"): one servo — its own message, which
names it, what it carries and the fix; several — one message that counts them and lists each
servo's line, so the user sees every servo concerned at once.  The simulator's servos carry
what "another tool" left (``left_by_other_tool``); decided before anything is written.  And
a refusal of a reply: an echoing adapter the config does not declare, its echo taken by the
SDK for a 1.0 / Feetech status packet, is named as such.
"""

from __future__ import annotations

import pytest

from motiond.drivers import (
    BusConfig,
    ConfigurationError,
    CorruptPacket,
    Protocol,
    ServoBus,
    ServoConfig,
)
from motiond.sim_backend import FaultInjector, ServoSpec, SimulatedBus, VirtualClock


def _bus(left: dict[int, tuple[tuple[str, int], ...]], n: int = 3) -> ServoBus:
    """``n`` XL330s (IDs 1..n), servo ``k`` carrying ``left[k]``."""
    clock = VirtualClock()
    specs = [
        ServoSpec(k, "xl330_m288", left_by_other_tool=left.get(k, ())) for k in range(1, n + 1)
    ]
    sim = SimulatedBus(specs, clock=clock, faults=FaultInjector())
    cfg = BusConfig(
        port="sim",
        protocol=Protocol.DYNAMIXEL_2,
        servos=tuple(ServoConfig(k, "XL330-M288", joint=f"j{k}") for k in range(1, n + 1)),
    )
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    return bus


def test_one_servo_carrying_another_tools_calibration_is_refused_in_its_own_words() -> None:
    # seed 29: bus_bring_up.py:345 'len(refused) > 1' -> '>= 1' (one servo summarised as many)
    bus = _bus({2: (("homing_offset", 700),)})
    with pytest.raises(ConfigurationError, match=r"^bus sim, servo ID 2: XL330-M288 \(j2\) "
                       r"carries another tool's calibration") as err:  # fmt: skip
        bus.configure()
    assert err.value.servo_id == 2
    assert "servos carry" not in str(err.value)


def test_several_servos_carrying_one_are_refused_in_one_message_naming_each() -> None:
    bus = _bus({1: (("homing_offset", 700),), 3: (("drive_mode", 1),)})
    with pytest.raises(ConfigurationError, match=r"^bus sim, servo ID 1: 2 servos carry "
                       r"another tool's calibration:\n") as err:  # fmt: skip
        bus.configure()
    lines = str(err.value).split("\n  ")[1:]
    assert len(lines) == 2
    assert lines[0].startswith("bus sim, servo ID 1: XL330-M288 (j1)")
    assert "Homing Offset = 700" in lines[0]
    assert lines[1].startswith("bus sim, servo ID 3: XL330-M288 (j3)")
    assert "Drive Mode = 1" in lines[1]


@pytest.mark.parametrize(
    ("model", "sim_name", "protocol", "address"),
    [("STS3215", "sts3215", Protocol.FEETECH, 56), ("AX-12A", "ax12a", Protocol.DYNAMIXEL_1, 36)],
)
def test_an_echoing_adapter_not_declared_is_named_when_its_echo_is_taken_for_the_reply(
    model: str, sim_name: str, protocol: Protocol, address: int
) -> None:
    """docs/drivers.md, adapter quirks: a half-duplex board that echoes its TX, on a bus not
    declared ``echo: true``.  The 1.0 / Feetech framing has no instruction byte in a status
    packet, so the SDK takes the echo of a READ for the servo's answer: the drivers see that
    the "reply" is the request itself and say so — not a servo's wrong value, not a plain
    checksum error — so the user knows to set ``echo: true``."""
    # seed 29: wire.py:444 'rx == tx' -> 'rx is tx' (the echo never recognised)
    clock = VirtualClock()
    sim = SimulatedBus([ServoSpec(1, sim_name)], clock=clock, faults=FaultInjector())
    sim.port.echo = True  # the board echoes; the config does not say so
    cfg = BusConfig(port="sim", protocol=protocol, servos=(ServoConfig(1, model, joint="j1"),))
    bus = ServoBus(cfg, serial=sim.port, clock=clock.now)
    bus.open()
    with pytest.raises(CorruptPacket, match=rf"^bus sim, servo ID 1: read 2 B @ {address}: the "
                       r"adapter echoed the request back \(a half-duplex board without echo "
                       r"suppression\)"):  # fmt: skip
        bus.read_register(1, "Present Position")
