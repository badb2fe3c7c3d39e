"""The tick budget (``BusConfig.tick_budget``: the time a state read may take) when the whole
bus is silent and each servo is asked alone: the READ after a failed one begins by waiting for
its late reply, and that wait counts (a state read overran its budget by up to that wait, ~5 ms,
before: budget 13.5 ms, read 18.3 ms).

Oracles: the stepped clock (the simulator's line moves it by each byte's wire time and each
wait) and the instruction packets the simulator counts.
"""

from __future__ import annotations

from motiond.sim_backend import Fault as SimFault
from motiond.sim_backend import FaultKind

from .conftest import build_rig


def test_a_state_read_that_asks_each_servo_alone_keeps_to_the_tick_budget() -> None:
    """``tick_budget`` is the time a state read may take (BusConfig); the first servo asked
    alone is always asked, the next only while its READ still ends within the budget.  A READ
    after one that failed begins by waiting for that one's late reply (the wire is suspect:
    up to one reply window, at least 5 ms, from the failure — drivers.md), and that wait is
    part of its cost.  The whole bus silent (a lost supply); for budgets from 5 to 30 ms the
    read that asks each servo alone either asks only the first or ends within its budget —
    and from some budget on it asks both (the stepped clock and the line are the oracles)."""
    asked_both = 0
    for budget_us in range(5_000, 30_001, 500):
        budget = budget_us * 1e-6
        rig = build_rig("XL330-M288", 2, fast_sync_read=False, health_period=10.0,
                        probe_period=10.0, tick_budget=budget)  # fmt: skip
        rig.sim.faults.add(SimFault(FaultKind.SILENT, at=rig.clock.now()))
        for _ in range(rig.bus.GROUP_SILENT_TICKS - 1):
            rig.bus.read_state()
        sent = rig.sim.packets
        t0 = rig.clock.now()
        rig.bus.read_state()
        took = rig.clock.now() - t0
        packets = rig.sim.packets - sent  # the Sync Read, then one READ per servo asked
        assert packets in (2, 3), packets
        if packets == 3:
            asked_both += 1
            assert took <= budget + 1e-9, (budget, took)
    assert asked_both > 5
