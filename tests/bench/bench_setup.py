"""Benchmark: how long ``motiond setup-motors`` takes per servo, on the wire and on the host.

For each model family (XL330-M288 from 57 600 to 1 Mbps, STS3215 at 1 Mbps, AX-12A at 1 Mbps)
one servo fresh from the box is set up on the in-process simulated line (drivers/motor_setup.py,
the unmodified SDKs): the *bus time* is the stepped clock's (the wire model: every byte at the
baud rate, each reply's Return Delay Time, each unanswered ping's wait) — what the same search
costs on real servos behind an adapter without latency — and the *host time* is the wall clock
of this process (the SDKs' and the simulator's Python).  Then the full search of a line with no
servo (every rate, protocol and ID), against :func:`full_search_seconds`' estimate.

Run: ``python tests/bench/bench_setup.py [--repeat N]``; prints JSON.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time

from motiond.drivers import model_by_name
from motiond.drivers.motor_setup import (
    MotorTarget,
    SetupRefused,
    find_motor,
    full_search_seconds,
    set_up_motor,
)
from motiond.sim_backend import ServoSpec, SimulatedBus, VirtualClock

CASES = (("XL330-M288", "xl330_m288", 1_000_000), ("STS3215", "sts3215", 1_000_000),
         ("AX-12A", "ax12a", 1_000_000))  # fmt: skip


def one(model: str, sim: str, baud: int) -> tuple[float, float]:
    """(bus time, host time) [s] of setting up one factory servo to ID 3 at ``baud``."""
    bus = SimulatedBus([ServoSpec(3, sim, factory=True)], baudrate=baud, clock=VirtualClock())
    target = MotorTarget("joint", model_by_name(model), 3, baud)
    t0, w0 = bus.clock.now(), time.perf_counter()
    set_up_motor("bench", target, bus.port, clock=bus.clock.now)
    return bus.clock.now() - t0, time.perf_counter() - w0


def full(model: str) -> tuple[float, float]:
    """(bus time, host time) [s] of the full search of an empty line."""
    bus = SimulatedBus([], baudrate=1_000_000, clock=VirtualClock())
    target = MotorTarget("joint", model_by_name(model), 1, 1_000_000)
    t0, w0 = bus.clock.now(), time.perf_counter()
    with contextlib.suppress(SetupRefused):
        find_motor("bench", target, bus.port, clock=bus.clock.now)
    return bus.clock.now() - t0, time.perf_counter() - w0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    out: dict[str, object] = {"repeat": args.repeat, "set_up_one": {}, "full_search": {}}
    for model, sim, baud in CASES:
        runs = [one(model, sim, baud) for _ in range(args.repeat)]
        out["set_up_one"][model] = {  # type: ignore[index]
            "bus_s": round(min(r[0] for r in runs), 4),
            "host_s_min": round(min(r[1] for r in runs), 3),
            "host_s_max": round(max(r[1] for r in runs), 3),
        }
        bus_s, host_s = full(model)
        out["full_search"][model] = {  # type: ignore[index]
            "bus_s": round(bus_s, 3),
            "estimate_s": round(full_search_seconds(model_by_name(model)), 3),
            "host_s": round(host_s, 3),
        }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
