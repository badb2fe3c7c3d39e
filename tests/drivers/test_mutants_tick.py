"""Tick behaviours the mutation run found unchecked by bus_tick.py's fast tests (docs/testing.md):
an SCS0009's goal packed big-endian into the Sync Write, and a bus silent as a whole until each
servo is asked on its own: the retries it counts and the tick budget it keeps to; goal
currents taken from a 1-D array of one per servo, and one the register cannot hold refused
naming the servo, before anything is sent; a rebooted servo's restore done within one read
when ``restore_budget`` allows (bus_tick.py:521, :566, :193, run of seed 23).

Oracles: PROTOCOL.md §4 — an SCS servo stores its 16-bit fields big-endian and counts 1024 steps
over 300° about 512 — through the simulator's own packet parser and control table (written
independently of the drivers); for the retries, the READ
instructions on the simulated line (Protocol 2.0: Sync Read 0x82, READ 0x02) and the servos that
answered them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from motiond.drivers import CommandMode
from motiond.sim_backend import Fault as SimFault
from motiond.sim_backend import FaultKind

from .conftest import build_rig

SCS_STEP = math.radians(300.0) / 1024  # [rad] one SCS0009 count (PROTOCOL.md §4.4)
SCS_CENTRE = 512  # [counts] the joint's zero (the pot's mid-travel)


@pytest.mark.parametrize("goal", [[-0.5, 0.3], [0.0, 0.7], [0.002, -0.9]])
def test_an_scs0009_goal_reaches_its_servo_big_endian(goal: list[float]) -> None:
    # Every goal here is above 255 counts: both bytes of the register matter.
    rig = build_rig("SCS0009", 2)
    rig.bus.enable_torque()
    for _ in range(3):
        rig.bus.read_state()
        rig.bus.write_commands(np.array(goal))
        rig.sim.step(0.01)
    for i, sid in enumerate(rig.bus.ids):
        counts = SCS_CENTRE + round(goal[i] / SCS_STEP)
        assert counts > 255
        assert int(rig.sim.servo(sid).table.get("Goal_Position")) == counts, sid


def test_each_answer_after_a_group_silence_counts_as_one_retry() -> None:
    # Servo 1 is dead and its followers wait for it: for GROUP_SILENT_TICKS Sync Reads nobody
    # answers; then each servo is asked alone — servos 2 and 3 answer their own READ.
    rig = build_rig("XL330-M288", 3, fast_sync_read=False, health_period=10.0,
                    probe_period=10.0)  # fmt: skip
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=1, at=rig.clock.now()))
    assert rig.bus.stats.retries == 0
    for _ in range(rig.bus.GROUP_SILENT_TICKS - 1):
        assert not rig.bus.read_state().fresh.any()
        assert rig.bus.stats.retries == 0  # a silent group read is not retried
    state = rig.bus.read_state()
    last = list(rig.sim.port.written)[-4:]  # the Sync Read nobody answered, then the READs
    assert [(p[4], p[7]) for p in last] == [(0xFE, 0x82), (1, 0x02), (2, 0x02), (3, 0x02)]
    assert list(state.fresh) == [False, True, True]
    assert rig.bus.stats.retries == 2  # the two that answered
    rig.bus.read_state()  # servo 1 is out; 2 and 3 answer the group read again
    assert rig.bus.stats.retries == 2


@pytest.mark.parametrize(("budget", "asked"), [(1.0, [1, 2, 3, 4]), (1e-4, [1])])
def test_asking_each_servo_after_a_group_silence_keeps_to_the_tick_budget(
    budget: float, asked: list[int]
) -> None:
    # The whole bus is silent (a lost supply): at the GROUP_SILENT_TICKS-th read each servo
    # is asked alone, the first always, the next only while its READ (a full reply timeout
    # when nobody answers) still ends before t_request + tick_budget (drivers.md, "within the
    # tick budget"); those not asked wait for the next GROUP_SILENT_TICKS silent reads.
    rig = build_rig("XL330-M288", 4, fast_sync_read=False, health_period=10.0,
                    probe_period=10.0, tick_budget=budget)  # fmt: skip
    rig.sim.faults.add(SimFault(FaultKind.SILENT, at=rig.clock.now()))
    for _ in range(rig.bus.GROUP_SILENT_TICKS - 1):
        rig.bus.read_state()
    rig.bus.read_state()
    n = len(asked)
    last = list(rig.sim.port.written)[-(n + 1) :]
    assert [(p[4], p[7]) for p in last] == [(0xFE, 0x82)] + [(sid, 0x02) for sid in asked]


XM430_CURRENT_UNIT = 2.69e-3  # [A] Goal Current unit (PROTOCOL.md §3.5)


def test_goal_currents_are_taken_and_one_out_of_the_register_is_refused_naming_its_servo() -> None:
    rig = build_rig("XM430-W350", 2, servo_kwargs={"mode": CommandMode.CURRENT_BASED_POSITION})
    rig.bus.enable_torque()
    rig.bus.write_commands([0.0, 0.0], current=np.array([0.5, -0.25]))  # one per servo: taken
    goal = [rig.sim.servo(k).table.get("Goal Current") for k in (1, 2)]
    assert goal == [round(0.5 / XM430_CURRENT_UNIT), round(-0.25 / XM430_CURRENT_UNIT)]
    with pytest.raises(ValueError, match=r"current must have 2 entries"):
        rig.bus.write_commands([0.0, 0.0], current=[[0.5, 0.5]])
    sent = rig.sim.packets
    # 100 A is 37 175 units: Goal Current is a signed 16-bit register (-32768..32767)
    with pytest.raises(ValueError, match=r"^bus sim, servo ID 2: Goal Current: -?\d+ out of range"):
        rig.bus.write_commands([0.0, 0.0], current=[0.5, 100.0])
    assert rig.sim.packets == sent  # nothing sent
    assert [rig.sim.servo(k).table.get("Goal Current") for k in (1, 2)] == goal


@pytest.mark.parametrize("budget", [1.0, 0.0])
def test_a_rebooted_servos_restore_takes_one_read_when_its_budget_allows(budget: float) -> None:
    """``restore_budget`` is the time a state read may spend restoring a rebooted servo's RAM
    settings (at least one transaction): a second of it restores everything in the first read
    after the servo answers, and its health is read again at once; none (0) spreads the
    restore over one transaction a read, and its health waits for the last one."""
    rig = build_rig("XL330-M288", 2, health_period=0.001, restore_budget=budget)
    rig.bus.reboot(2)
    rig.sim.step(1.0)  # it boots: RAM at its defaults
    booted = rig.clock.now()
    reads = 0
    while True:
        reads += 1
        state = rig.bus.read_state()
        rig.sim.step(0.002)
        if state.health_stamp[1] > booted:  # a health reading taken since it booted
            break
        assert reads < 50
    if budget > 0.0:
        assert reads == 1
    else:
        assert reads > 3  # one transaction a read: the settings, the map, the watchdog ...
    assert state.voltage[1] == pytest.approx(float(rig.sim.servo(2).firmware.supply), abs=0.05)


def test_an_sts_reads_its_supply_in_the_state_block_at_a_tenth_of_a_volt() -> None:
    """STS memory table: Present Voltage (62) in 0.1 V — read with every state read (Feetech
    keeps health in the state block)."""
    rig = build_rig("STS3215", 2)
    for k, volts in ((1, 7.4), (2, 11.9)):
        rig.sim.servo(k).firmware.supply = volts
    rig.sim.step(0.002)
    state = rig.bus.read_state()
    assert state.voltage[0] == pytest.approx(7.4, abs=0.051)
    assert state.voltage[1] == pytest.approx(11.9, abs=0.051)
