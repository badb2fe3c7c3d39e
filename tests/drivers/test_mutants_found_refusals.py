"""Start-up's refusal of another tool's calibration, worded for how many servos carry one
(docs/operations.md, "Respect what other tools left"): one servo — its own message, which
names it, what it carries and the fix; several — one message that counts them and lists each
servo's line, so the user sees every servo concerned at once.  The simulator's servos carry
what "another tool" left (``left_by_other_tool``); decided before anything is written.
"""

from __future__ import annotations

import pytest

from motiond.drivers import BusConfig, ConfigurationError, Protocol, ServoBus, ServoConfig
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
