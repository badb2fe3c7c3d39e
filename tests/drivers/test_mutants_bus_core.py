"""A scan pings every ID a servo may have, and only those (ServoBus.scan; the mutation run of
seed 23 changed bus_core.py's own default, which ServoBus never uses: tests/bench/
mutation_run.py EQUIVALENT).  A servo that reset during a silence and is armed again no longer
reports ``TORQUE_LOST`` (bus_core.py:490, seed 24: the flag stayed, the other bits went).
During bring-up a lost reply is retried for at least ``STARTUP_PATIENCE``, not only
``STARTUP_ATTEMPTS`` times (bus_core.py:422, seed 24).  A servo's Present Current is read in
amperes at its model's unit (bus_core.py:253, seed 24: every current read 0).

Oracles: the e-Manual's ID range — 0..252 are servo IDs; 253 (0xFD) is reserved (it is the
third header byte of Protocol 2.0) and 254 is the broadcast ID — counted on the simulated
line, whose parser sees each instruction packet; the stepped clock; the simulated servo's
power (a supply dip below its reset level: it boots with torque off) and its Torque Enable.
"""

from __future__ import annotations

import numpy as np
import pytest

from motiond.drivers import BusTimeout, Fault
from motiond.sim_backend import Fault as SimFault
from motiond.sim_backend import FaultKind

from .conftest import build_rig

PING = 0x01  # Protocol 2.0 instruction


def test_a_scan_pings_ids_0_to_252_once_each() -> None:
    rig = build_rig("XL330-M288", 2)
    seen: list[int] = []
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        if packet[7] == PING:  # FF FF FD 00 ID LEN_L LEN_H INST
            seen.append(packet[4])
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    found = rig.bus.scan()
    assert sorted(r.servo_id for r in found) == [1, 2]
    assert seen == list(range(253))


def test_a_servo_that_reset_and_is_armed_again_no_longer_reports_torque_lost() -> None:
    """drivers.md (silent servo): ``TORQUE_LOST`` stays set until torque is enabled again — and
    only until then: once the servo that reset holds torque again, a lost torque reported
    still would make the loop re-arm (or reboot) a servo that is fine."""
    rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=0.05,
                    probe_period=0.05)  # fmt: skip
    rig.bus.enable_torque()
    t = rig.clock.now()
    rig.sim.faults.add(SimFault(FaultKind.BROWNOUT, servo_id=2, at=t, until=t + 0.05,
                                voltage=1.0))  # fmt: skip
    while rig.clock.now() < t + 1.5:  # the simulated servo boots in 0.5 s
        state = rig.bus.read_state()
        rig.sim.step(0.01)
    assert state.fresh.all()
    assert state.faults[1] & Fault.TORQUE_LOST  # it came back with torque off
    assert not rig.sim.servo(2).torque_on
    for _ in range(3):  # health reads in between do not clear it
        state = rig.bus.read_state(health=True)
        rig.sim.step(0.01)
    assert state.faults[1] & Fault.TORQUE_LOST
    rig.bus.enable_torque([2])
    assert rig.sim.servo(2).torque_on
    for _ in range(3):
        state = rig.bus.read_state(health=True)
        rig.sim.step(0.01)
    assert state.fresh.all()
    assert state.faults[1] == Fault.NONE, repr(state.faults[1])
    assert state.faults[0] == Fault.NONE


STARTUP_PATIENCE = 0.25  # [s] drivers.md: bring-up retries for at least this long
STARTUP_ATTEMPTS = 3  # BringUp.STARTUP_ATTEMPTS


def _configure_with_servo_2_silent_from_packet_35(
    lost: int,
) -> tuple[BusTimeout | None, list[tuple[float, bytes]]]:
    """Configure two XL330s; servo 2 is silent for ``lost`` packets from the bus's 35th (its
    check of the Indirect Data address, as in test_conformance).  Returns the error (or None)
    and every instruction packet (time it was on the line [s], bytes)."""
    rig = build_rig("XL330-M288", 2, configure=False)
    rig.sim.faults.add(SimFault(FaultKind.SILENT, servo_id=2, at_packet=35, packets=lost))
    log: list[tuple[float, bytes]] = []
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        log.append((t, bytes(packet)))
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    try:
        rig.bus.configure()
    except BusTimeout as exc:
        log.append((rig.clock.now(), b""))  # when it gave up
        return exc, log
    assert rig.bus.read_register(2, "Return Delay Time") == 0  # configured
    return None, log


@pytest.mark.parametrize("lost", [STARTUP_ATTEMPTS + 1, 8, 16])
def test_a_servo_silent_for_less_than_the_startup_patience_is_configured(lost: int) -> None:
    """drivers.md: during bring-up a one-off transaction is retried for at least
    STARTUP_PATIENCE (0.25 s: a loaded host can stall a line for tens of milliseconds) —
    more tries than STARTUP_ATTEMPTS when they fit in it.  16 lost replies are ~0.16 s of
    retrying here (a reply window and the wait for its late reply each)."""
    err, log = _configure_with_servo_2_silent_from_packet_35(lost)
    assert err is None, err
    retried = [t for t, p in log if p == log[35][1]]  # the request met by the silence
    assert len(retried) == lost + 1
    assert retried[-1] - retried[0] < STARTUP_PATIENCE


def test_a_servo_silent_for_good_fails_start_up_after_the_startup_patience() -> None:
    err, log = _configure_with_servo_2_silent_from_packet_35(10_000)
    assert isinstance(err, BusTimeout)
    assert err.servo_id == 2
    gave_up = log[-1][0]
    retried = [t for t, p in log[:-1] if p == log[-2][1]]  # the request it gave up on
    assert len(retried) == err.attempts > STARTUP_ATTEMPTS
    assert gave_up - retried[0] >= STARTUP_PATIENCE - 0.001  # (its first try's own wire time)


XM430_CURRENT_UNIT = 2.69e-3  # [A] Present Current unit (e-Manual XM430-W350, PROTOCOL.md §3.5)


def test_present_current_is_read_in_amperes_at_the_models_unit() -> None:
    """Two XM430s holding against outside torques of opposite sign: each one's current is
    its Present Current register (signed, two's complement) × 2.69 mA, non-zero, and the
    two have opposite signs (the simulated motor pushes back)."""
    rig = build_rig("XM430-W350", 2, positions=[0.0, 0.0])
    rig.bus.enable_torque()
    rig.sim.servo(1).firmware.external_torque = 1.0  # [N·m]
    rig.sim.servo(2).firmware.external_torque = -0.5
    for _ in range(100):
        rig.bus.read_state()
        rig.bus.write_commands(np.zeros(2))
        rig.sim.step(0.005)
    state = rig.bus.read_state()
    raw = [rig.sim.servo(k).table.get("Present Current") for k in (1, 2)]
    assert raw[0] != 0
    assert raw[1] != 0
    assert (raw[0] > 0) != (raw[1] > 0)
    for k in (0, 1):
        assert state.current[k] == pytest.approx(raw[k] * XM430_CURRENT_UNIT, rel=1e-6), k
