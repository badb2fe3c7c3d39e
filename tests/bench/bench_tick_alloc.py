"""Benchmark: what one warm tick of the bus read/write path allocates (issue 13).

The drivers' group read into caller-owned buffers, the conversion to joint units, the gather
into loop order and the write, on the real drivers and the simulator (stepped clock), measured
with tracemalloc: bytes still held after 1000 warm ticks by allocations in the drivers and the
bus group (growth; the latest few scalars are always held), and the transient peak of one tick
(everything allocated and freed within it, the SDKs' packet lists and the simulator's side
included).  Also the host CPU per tick of the path without tracing.

Run: ``python tests/bench/bench_tick_alloc.py``; prints JSON.
"""

from __future__ import annotations

import gc
import json
import statistics
import time
import tracemalloc
from pathlib import Path
from typing import Any

from motiond.daemon.rig_loader import load_rig_file
from tests.daemon.tick_path import TickPath

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
OURS = ("/drivers/", "/daemon/bus_io.py", "/daemon/driver_bus.py")
TICKS = 1000


def _held(snapshot: tracemalloc.Snapshot) -> int:
    return sum(
        s.size
        for s in snapshot.statistics("filename")
        if any(part in s.traceback[0].filename for part in OURS)
    )


def bench(rig: str) -> dict[str, Any]:
    path = TickPath(load_rig_file(CONFIGS / f"{rig}.yaml"))
    for _ in range(200):
        path.tick()
    cpu = []
    for _ in range(TICKS):
        c0 = time.process_time()
        path.tick()
        cpu.append(time.process_time() - c0)
    gc.collect()
    tracemalloc.start(1)
    before = tracemalloc.take_snapshot()
    peaks = []
    for _ in range(TICKS):
        base = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        path.tick()
        peaks.append(tracemalloc.get_traced_memory()[1] - base)
    gc.collect()
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    path.close()
    return {
        "rig": rig,
        "servos": len(path.rig.actuated()),
        "ticks": TICKS,
        "held_growth_bytes": _held(after) - _held(before),
        "transient_peak_bytes_per_tick": {
            "median": statistics.median(peaks),
            "max": max(peaks),
        },
        "host_cpu_ms_per_tick_median": round(statistics.median(cpu) * 1e3, 3),
    }


def main() -> None:
    print(json.dumps({"rigs": [bench(r) for r in ("luxo", "arm", "hand")]}, indent=2))


if __name__ == "__main__":
    main()
