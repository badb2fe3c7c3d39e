"""A warm tick allocates nothing that stays: tracemalloc over 1000 ticks of the bus read/write
path (the drivers' group read into caller-owned buffers, the conversion to joint units, the
gather into loop order, the write) on the real drivers and the simulator.

Oracle: Python's own allocator trace.  Memory allocated in the drivers or the daemon's bus
group and still held after 1000 warm ticks is growth, and must be none (beyond the few latest
scalars); the SDKs' packet lists
and Python's numbers are temporaries (freed within the tick), which tracemalloc's snapshots do
not count as held.  The transient figure per tick is in ``tests/bench/bench_tick_alloc.py``.
"""

from __future__ import annotations

import gc
import tracemalloc

import pytest

from tests.daemon.rig_support import load
from tests.daemon.tick_path import TickPath

OURS = ("/drivers/", "/daemon/bus_io.py", "/daemon/driver_bus.py")


def _held(snapshot: tracemalloc.Snapshot) -> int:
    """Bytes held by allocations made in the drivers or the bus group."""
    return sum(
        stat.size
        for stat in snapshot.statistics("filename")
        if any(part in stat.traceback[0].filename for part in OURS)
    )


@pytest.mark.parametrize("rig", ["luxo", "arm"])  # Dynamixel 2.0 (Fast Sync Read), Feetech
def test_a_warm_tick_leaves_nothing_allocated_in_the_read_write_path(rig: str) -> None:
    path = TickPath(load(rig))
    try:
        for _ in range(100):
            path.tick()  # warm: first health reads, caches, the Fault flags' combinations
        gc.collect()
        tracemalloc.start(1)
        try:
            for _ in range(50):
                path.tick()
            gc.collect()
            before = tracemalloc.take_snapshot()
            for _ in range(1000):
                path.tick()
            gc.collect()
            after = tracemalloc.take_snapshot()
        finally:
            tracemalloc.stop()
        growth = _held(after) - _held(before)
        top = [
            str(s)
            for s in after.compare_to(before, "lineno")[:5]
            if any(part in s.traceback[0].filename for part in OURS)
        ]
        # A few scalars are held at any time (the latest clock readings and stamps, each a new
        # float object replacing the last): under 256 B whatever the number of ticks.  One
        # object kept per tick would be ≥ 32 kB here.
        assert growth < 256, f"{growth} B held after 1000 ticks: {top}"
        assert path.group.counters()  # the loop's view still reads
    finally:
        path.close()
