"""Command modes, EEPROM rules and the other protocol paths against the simulated bus."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from motiond.drivers import CommandMode, Fault, ServoBus
from motiond.sim_backend import Fault as SimFault
from motiond.sim_backend import FaultKind

from .conftest import Rig, build_rig

FOUR_K = 2 * math.pi / 4096


def test_current_based_position_writes_goal_current_and_position() -> None:
    rig = build_rig("XM430-W350", 2, servo_kwargs={"mode": CommandMode.CURRENT_BASED_POSITION,
                                                    "current_limit": 2.0})  # fmt: skip
    assert rig.bus.read_register(1, "Operating Mode") == 5
    assert rig.bus.read_register(1, "Current Limit") == round(2.0 / 2.69e-3)
    rig.bus.enable_torque()
    rig.bus.read_state()
    rig.bus.write_commands([0.5, -0.5], current=[0.8, math.nan])
    table = rig.sim.servo(1).table
    assert table.get("Goal Current") == round(0.8 / 2.69e-3)
    assert table.get("Goal Position") == 2048 + round(0.5 / FOUR_K)
    # NaN current → the configured current limit
    assert rig.sim.servo(2).table.get("Goal Current") == round(2.0 / 2.69e-3)


def test_a_goal_current_not_given_costs_one_current_limit_read_per_servo_not_one_a_tick() -> None:
    """Current-based position with no ``current_limit`` configured and no goal current: the
    Goal Current sent is each servo's own Current Limit register, read from the servo once —
    after that a write is one Sync Write, one instruction packet on the bus (the simulator
    counts the packets it receives)."""
    rig = build_rig("XM430-W350", 4, servo_kwargs={"mode": CommandMode.CURRENT_BASED_POSITION})
    for k in (1, 2, 3, 4):
        assert rig.sim.servo(k).table.get("Current Limit") > 0
    rig.bus.enable_torque()
    rig.bus.read_state()
    before = rig.sim.packets
    rig.bus.write_commands(np.zeros(4))
    assert rig.sim.packets - before == 1 + 4  # the first write reads each servo's limit
    for k in (1, 2, 3, 4):
        servo = rig.sim.servo(k).table
        assert servo.get("Goal Current") == servo.get("Current Limit")
    before = rig.sim.packets
    for _ in range(10):
        rig.bus.write_commands(np.zeros(4))
    assert rig.sim.packets - before == 10  # one Sync Write each


def test_current_mode_takes_only_current() -> None:
    rig = build_rig("XL330-M288", 1, servo_kwargs={"mode": CommandMode.CURRENT})
    rig.bus.enable_torque()
    rig.bus.write_commands([0.0], current=[0.1])
    assert rig.sim.servo(1).table.get("Goal Current") == 100  # 1 mA units


def test_feetech_limits_go_through_the_lock() -> None:
    rig = build_rig("STS3215", 2, configure=False,
                    servo_kwargs={"min_position": -1.0, "max_position": 1.5})  # fmt: skip
    rig.bus.configure()
    for sid in (1, 2):
        assert rig.bus.read_register(sid, "Min Position Limit") == 2048 - round(1.0 / FOUR_K)
        assert rig.bus.read_register(sid, "Max Position Limit") == 2048 + round(1.5 / FOUR_K)
        assert rig.bus.read_register(sid, "Lock") == 1  # closed again after the EEPROM writes


def test_goals_are_clamped_to_the_configured_joint_limits() -> None:
    rig = build_rig("XL330-M288", 1, servo_kwargs={"min_position": -0.5, "max_position": 0.5})
    rig.bus.enable_torque()
    rig.bus.write_commands([2.0])
    assert rig.sim.servo(1).table.get("Goal Position") == 2048 + round(0.5 / FOUR_K)


def test_protocol_1_ax12a_reads_and_writes() -> None:
    rig = build_rig("AX-12A", 3)
    rig.bus.enable_torque()
    state = rig.bus.read_state()
    assert all(state.fresh)
    rig.bus.write_commands(state.position + 0.1)
    step = math.radians(300) / 1024
    for i, sid in enumerate(rig.bus.ids):
        goal = int(rig.sim.servo(sid).table.get("Goal Position"))
        assert goal == 512 + round((state.position[i] + 0.1) / step)


def test_feetech_recovery_after_an_overload() -> None:
    rig = build_rig("STS3215", 2, health_period=10.0)
    rig.bus.enable_torque()
    rig.bus.read_state()
    rig.sim.faults.add(SimFault(FaultKind.HARDWARE_ERROR, servo_id=2, bits=0x20,
                                at=rig.clock.now()))  # fmt: skip
    state = rig.bus.read_state()
    assert state.faults[1] & Fault.OVERLOAD
    assert rig.bus.recover(2)
    state = rig.bus.read_state()
    assert state.faults[1] == Fault.NONE
    assert rig.bus.read_register(2, "Torque Enable") == 1


def _run(rig: Rig, goals: np.ndarray, errors: list[BaseException]) -> None:
    try:
        rig.bus.enable_torque()
        while rig.clock.now() < 0.6:
            rig.bus.read_state()
            rig.bus.write_commands(goals)
    except BaseException as exc:  # reported by the main thread
        errors.append(exc)


def test_two_families_on_two_buses_in_two_threads() -> None:
    rigs = [build_rig("STS3215", 3), build_rig("XL330-M288", 3)]
    goals = np.array([0.4, -0.2, 0.1])
    errors: list[BaseException] = []
    threads = [threading.Thread(target=_run, args=(r, goals, errors)) for r in rigs]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for rig in rigs:
        state = rig.bus.read_state()
        assert all(state.fresh)
        assert state.position == pytest.approx(goals, abs=0.05)
        for i, sid in enumerate(rig.bus.ids):
            assert state.position[i] == pytest.approx(rig.truth(sid), abs=2 * FOUR_K)


def test_bus_rejects_a_model_of_another_protocol() -> None:
    from motiond.drivers import BusConfig, ConfigurationError, Protocol, ServoConfig

    with pytest.raises(ConfigurationError, match="speaks feetech"):
        ServoBus(BusConfig("p", Protocol.DYNAMIXEL_2, (ServoConfig(1, "STS3215"),)))


def test_sts_and_scs_buses_in_one_process_keep_their_byte_orders() -> None:
    """STS (little-endian) and SCS (big-endian) side by side; scservo_sdk's process-global
    endianness flag is never consulted."""
    import scservo_sdk

    sts = build_rig("STS3215", 2)
    scs = build_rig("SCS0009", 2)
    scservo_sdk.PacketHandler(1)  # what another library would do for its SCS bus
    for rig in (sts, scs):
        rig.bus.enable_torque()
    step_scs = math.radians(300) / 1024
    for _ in range(20):
        for rig in (sts, scs):
            state = rig.bus.read_state()
            rig.bus.write_commands(state.position)
    s_state, c_state = sts.bus.read_state(), scs.bus.read_state()
    for i, sid in enumerate(sts.bus.ids):
        assert s_state.position[i] == pytest.approx(sts.truth(sid), abs=2 * FOUR_K)
    for i, sid in enumerate(scs.bus.ids):
        ticks = int(scs.sim.servo(sid).table.get("Present_Position"))
        assert c_state.position[i] == pytest.approx((ticks - 512) * step_scs)
    assert sts.bus.read_register(1, "Model Number") == 777
    assert scs.bus.read_register(1, "Model Number") == 1284
    scservo_sdk.PacketHandler(0)


def test_status_return_level_is_restored_so_writes_can_be_checked() -> None:
    rig = build_rig("XL330-M288", 2, configure=False)
    rig.sim.servo(2).table.set("Status Return Level", 1)  # reads answered, writes silent
    rig.bus.configure()
    assert rig.bus.read_register(2, "Status Return Level") == 2
    rig.bus.enable_torque()  # acknowledged writes work again
    assert rig.bus.read_register(2, "Torque Enable") == 1


def test_4_5_mbps_works_although_the_sdk_whitelist_lacks_it() -> None:
    rig = build_rig("XM430-W350", 2, baud=4_500_000, sim_kwargs={"baudrate": 4_500_000})
    state = rig.bus.read_state()
    assert all(state.fresh)
    assert rig.sim.port.baudrate == 4_500_000


def test_a_port_left_busy_by_a_lone_sdk_txpacket_does_not_block_the_bus() -> None:
    import dynamixel_sdk

    rig = build_rig("XL330-M288", 2)
    group = dynamixel_sdk.GroupSyncRead(rig.bus.port, dynamixel_sdk.PacketHandler(2.0), 126, 10)
    group.addParam(1)
    group.txPacket()  # leaves port.is_using = True (PROTOCOL.md §7.4)
    assert rig.bus.port.is_using
    state = rig.bus.read_state()
    assert all(state.fresh)


def test_a_dead_id_costs_its_wire_time_plus_the_margin_not_34_ms() -> None:
    from motiond.drivers import BusTimeout

    rig = build_rig("XL330-M288", 2, timeout=0.001, latency=0.0)
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at=rig.clock.now()))
    t0 = rig.clock.now()
    # 10 B out + the 11 B the SDK expects back, at 10 µs each, + 1 ms timeout
    with pytest.raises(BusTimeout, match=r"within 1\.21 ms"):
        rig.bus.ping(2)
    assert rig.clock.now() - t0 < 1.5e-3
