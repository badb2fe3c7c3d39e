"""Bus fuzzing (issue 12 point 5): random, corrupt and truncated bytes from the servos never
become a wrong value.

hypothesis draws a mutation schedule per tick — bit flips at any offset (header, ID, length,
error byte, data, CRC/checksum; one or two per packet), truncation, random bytes inserted, the
packet duplicated, garbage before it, the packet dropped — applied by a byte-level fault layer
on the simulator's side of the line (:mod:`tests.drivers.bus_mutations`) to every status packet
of the drivers' tick (the group read of the state, the health read, retries, probes) on
Dynamixel 2.0 (Sync Read and Fast Sync Read), Dynamixel 1.0 and Feetech rigs.

Oracle: the simulated servos' own control tables. Every position the drivers call fresh equals
the Present Position the servo really sent in that tick; a servo whose answer was lost is
reported stale (not fresh) for the tick, with a communication fault; nothing but the drivers'
documented errors (:class:`~motiond.drivers.DriverError`) is raised. The one exception is
stated, measured and documented (docs/drivers.md, "Corrupt bytes"): on Protocol 1.0 and Feetech
the 8-bit checksum passes two compensating bit flips, and such a packet is indistinguishable
from a real answer; the layer detects those (a valid checksum over other bytes) and the test
counts them apart instead of checking them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motiond.drivers import DriverError, Fault

from .bus_mutations import MutatingFaults, Mutation
from .conftest import build_rig

TICKS = 12
RIGS = {
    "dynamixel-2.0": ("XL330-M288", False, 2),
    "dynamixel-2.0-fast": ("XL330-M288", True, 2),
    "dynamixel-1.0": ("AX-12A", False, 1),
    "feetech": ("STS3215", False, 1),
}
COMM = Fault.NO_REPLY | Fault.CORRUPT_REPLY

junk = st.binary(min_size=1, max_size=12)
offset = st.integers(0, 63)
mutations = st.one_of(
    st.builds(
        Mutation,
        op=st.just("flip"),
        offset=offset,
        mask=st.integers(1, 255),
        second=st.none() | st.tuples(offset, st.integers(1, 255)),
    ),
    st.builds(Mutation, op=st.just("truncate"), offset=offset),
    st.builds(Mutation, op=st.just("insert"), offset=offset, junk=junk),
    st.builds(Mutation, op=st.just("garbage"), junk=junk),
    st.builds(Mutation, op=st.just("reid"), mask=st.integers(1, 4)),  # checksum kept valid
    st.just(Mutation("duplicate")),
    st.just(Mutation("drop")),
)
schedules = st.lists(st.lists(st.none() | mutations, max_size=6), min_size=TICKS, max_size=TICKS)

totals: dict[str, dict[str, int]] = {}


def run_schedule(name: str, schedule: list[list[Mutation | None]]) -> dict[str, int]:
    model, fast, protocol = RIGS[name]
    faults = MutatingFaults(protocol)
    rig = build_rig(
        model,
        4,
        positions=[-0.5, 0.2, -1.0, 0.7],
        fast_sync_read=fast,
        health_period=0.02,
        probe_period=0.01,
    )
    rig.bus.enable_torque()
    rig.sim.faults = faults  # after bring-up: the fuzz is about the control tick
    goals = np.array([-0.4, 0.3, -0.9, 0.6])
    count = {"fresh": 0, "stale": 0, "undetectable": 0, "mutated": 0, "errors": 0}
    for per_tick in schedule:
        record = faults.start_tick(per_tick)
        try:
            state = rig.bus.read_state()
            rig.bus.write_commands(goals)
        except DriverError:
            count["errors"] += 1  # documented, and the bus goes on (next tick)
            continue
        forged = record.undetectable
        if 0xFE in forged:  # a Fast Sync Read packet with a valid CRC over other bytes
            forged = set(state.ids)
        count["mutated"] += record.mutated
        for i, sid in enumerate(state.ids):
            assert np.isfinite(state.position[i]) or not state.fresh[i]
            if not state.fresh[i]:
                count["stale"] += 1
                continue
            if sid in forged:
                count["undetectable"] += 1
                continue
            count["fresh"] += 1
            servo = rig.sim.servo(sid)
            truth = [servo.firmware.angle(raw) for raw in record.sent.get(sid, ())]
            assert any(abs(state.position[i] - x) < 1e-9 for x in truth), (
                f"{name}: servo {sid} reported {state.position[i]!r} rad, sent {truth}"
            )
        # a servo the tick got nothing valid from is stale with a communication fault
        for i, _sid in enumerate(state.ids):
            if not state.fresh[i]:
                assert state.faults[i] & COMM, state.faults[i]
    return count


@pytest.mark.parametrize("name", list(RIGS))
def test_mutated_bytes_never_become_a_wrong_value(name: str) -> None:
    seen = {"fresh": 0, "stale": 0, "undetectable": 0, "mutated": 0, "errors": 0}

    @settings(
        max_examples=25,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(schedule=schedules)
    def fuzz(schedule: list[list[Mutation | None]]) -> None:
        for key, value in run_schedule(name, schedule).items():
            seen[key] += value

    fuzz()
    totals[name] = seen
    assert seen["mutated"] >= 100, seen  # the layer really damaged packets
    assert seen["fresh"] >= 100, seen  # and good answers still got through
    assert seen["stale"] >= 10, seen  # and lost ones were reported
    if RIGS[name][2] == 2:
        assert seen["undetectable"] == 0, seen  # CRC-16 lets none of these mutations through


def test_two_compensating_flips_pass_an_8_bit_checksum() -> None:
    """The residual risk of Protocol 1.0 and Feetech, shown: +1 in one data byte and −1 in
    another leave the sum, so the packet is valid and its value wrong; CRC-16 catches it."""
    from .bus_mutations import _valid_packets

    good = bytes([0xFF, 0xFF, 2, 4, 0, 0x10, 0x02])
    packet = good + bytes([(~sum(good[2:])) & 0xFF])
    forged = bytearray(packet)
    forged[5] ^= 0x01  # 0x10 → 0x11 (+1)
    forged[6] ^= 0x03  # 0x02 → 0x01 (−1)
    assert _valid_packets(bytes(forged), 1) == [(2, bytes(forged))]


def test_report(capsys: Any) -> None:
    """Print what the fuzz runs measured (JSON-like, for the docs)."""
    with capsys.disabled():
        print("\nbus fuzz:", totals)


@pytest.mark.parametrize("name", ["dynamixel-1.0", "feetech"])
def test_an_answer_given_another_asked_id_is_never_taken_for_that_servo(name: str) -> None:
    """Servo 3's answer relabelled as servo 1 (ID byte and checksum both changed: valid by the
    checksum): it must not become servo 1's position. (On a Sync Read it arrives after servo
    1's real answer: a second answer from one ID makes both untrustworthy.)"""
    for victim in range(3):  # the 1st, 2nd, 3rd status packet of a tick
        schedule: list[Mutation | None] = [None] * victim + [Mutation("reid", mask=1)]
        count = run_schedule(name, [[] for _ in range(3)] + [schedule] + [[] for _ in range(5)])
        assert count["undetectable"] == 0
        assert count["fresh"] >= 30  # every value checked against what the servo sent


@pytest.mark.parametrize("name", ["dynamixel-1.0", "feetech"])
def test_compensating_data_errors_are_the_residual_risk(name: str) -> None:
    """+1 in one data byte and −1 in the next pass the 8-bit checksum: nothing in the packet
    tells it from a real answer (ID, length and timing are right), so the drivers take it.
    The layer flags it (undetectable) and this is what docs/drivers.md states as residual
    risk; on Dynamixel 2.0 the CRC-16 refuses it."""
    forged: list[Mutation | None] = [Mutation("compensate")]
    schedule: list[list[Mutation | None]] = [forged] * 4 + [[]] * 4
    count = run_schedule(name, schedule)
    assert count["undetectable"] >= 1, count
