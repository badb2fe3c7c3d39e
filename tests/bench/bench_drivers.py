"""Benchmark of the drivers on the simulated bus (wire-time model, stepped clock).

Prints JSON: for N = 4, 6, 20 servos at 1 Mbps, return delay 0 — ticks/s of one read + one
write (bus clock) against the theoretical bus budget of PROTOCOL.md §6, host CPU time per tick,
and the cost of one silent servo (the tick that meets the silence, and steady state after),
next to what the unmodified SDK's default path costs for the same silent servo.

Run: ``python tests/bench/bench_drivers.py`` (add ``--quick`` for fewer ticks).
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import dynamixel_sdk
import numpy as np

from motiond.drivers import BusConfig, Protocol, ServoBus, ServoConfig
from motiond.drivers.timing import dxl2_tick_time, feetech_tick_time
from motiond.sim_backend import Fault, FaultInjector, FaultKind, ServoSpec, SimulatedBus

BAUD = 1_000_000


class TimedPort:
    """Wraps the simulator's port and adds up the host CPU time spent inside it (that is the
    simulator's cost, not the driver's), so the driver's own CPU per tick can be reported."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.cpu = 0.0

    def _timed(self, name: str, *args: Any) -> Any:
        c0 = time.process_time()
        try:
            return getattr(self.inner, name)(*args)
        finally:
            self.cpu += time.process_time() - c0

    @property
    def is_open(self) -> bool:
        return bool(self.inner.is_open)

    @property
    def baudrate(self) -> float:
        return float(self.inner.baudrate)

    @baudrate.setter
    def baudrate(self, value: float) -> None:
        self.inner.baudrate = value

    @property
    def in_waiting(self) -> int:
        return int(self._timed("__getattribute__", "in_waiting"))

    def write(self, data: bytes) -> int:
        return int(self._timed("write", data))

    def read(self, size: int = 1) -> bytes:
        return bytes(self._timed("read", size))

    def reset_input_buffer(self) -> None:
        self._timed("reset_input_buffer")

    def flush(self) -> None:
        self._timed("flush")

    def close(self) -> None:
        self.inner.close()

    def open(self) -> None:
        self.inner.open()


def make(
    model: str, sim_model: str, protocol: Protocol, n: int, fast: bool
) -> tuple[Any, Any, TimedPort]:
    sim = SimulatedBus(
        [ServoSpec(i + 1, sim_model, position=0.01 * i) for i in range(n)],
        baudrate=BAUD,
        faults=FaultInjector(),
    )
    cfg = BusConfig(
        port="sim",
        protocol=protocol,
        servos=tuple(ServoConfig(i + 1, model) for i in range(n)),
        baud=BAUD,
        fast_sync_read=fast,
        health_period=1e9,  # measure the state tick alone (health is a separate, slower read)
        probe_period=0.1,
    )
    port = TimedPort(sim.port)
    bus = ServoBus(cfg, serial=port, clock=sim.clock.now)
    bus.open()
    bus.configure()
    bus.enable_torque()
    return sim, bus, port


def run_ticks(sim: Any, bus: Any, port: TimedPort, ticks: int) -> tuple[float, float, float, float]:
    """(bus-clock s/tick, driver host CPU s/tick, simulator CPU s/tick, packets/tick), the
    daemon's way: one caller-owned BusState filled in place by every read."""
    state = bus.read_state()
    t0, c0, p0, s0 = sim.clock.now(), time.process_time(), sim.packets, port.cpu
    for _ in range(ticks):
        bus.read_state(state)
        bus.write_commands(state.position)
    dt = (sim.clock.now() - t0) / ticks
    sim_cpu = (port.cpu - s0) / ticks
    cpu = (time.process_time() - c0) / ticks - sim_cpu
    return dt, cpu, sim_cpu, (sim.packets - p0) / ticks


def one_silent(sim: Any, bus: Any, port: TimedPort, ticks: int) -> dict[str, float]:
    state = bus.read_state()
    bus.write_commands(state.position)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=2, at=sim.clock.now()))
    t0 = sim.clock.now()
    state = bus.read_state()
    bus.write_commands(np.nan_to_num(state.position))
    first = sim.clock.now() - t0
    after, _cpu, _sim, _pk = run_ticks(sim, bus, port, ticks)
    return {"first_tick_ms": first * 1e3, "steady_tick_ms": after * 1e3}


class _SdkDefaultPort(dynamixel_sdk.PortHandler):  # type: ignore[misc]
    """The SDK's PortHandler as shipped (≈34 ms timeout), only on the simulator's clock."""

    def __init__(self, sim: Any) -> None:
        super().__init__("sim")
        self.sim = sim
        self.ser = sim.port
        self.is_open = True
        self.baudrate = BAUD
        self.tx_time_per_byte = 10_000.0 / BAUD

    def getCurrentTime(self) -> float:
        return float(self.sim.clock.now() * 1000.0)


def sdk_default_silent_cost(n: int) -> float:
    """Bus-clock cost [ms] of one GroupSyncRead.txRxPacket with one silent servo, unmodified SDK."""
    sim = SimulatedBus(
        [ServoSpec(i + 1, "xl330_m288") for i in range(n)], baudrate=BAUD, faults=FaultInjector()
    )
    for s in sim.servos:
        s.table.set("Return Delay Time", 0)
    sim.faults.add(Fault(FaultKind.SILENT, servo_id=2))
    port = _SdkDefaultPort(sim)
    ph = dynamixel_sdk.PacketHandler(2.0)
    group = dynamixel_sdk.GroupSyncRead(port, ph, 126, 10)
    for i in range(n):
        group.addParam(i + 1)
    t0 = sim.clock.now()
    group.txRxPacket()
    return float((sim.clock.now() - t0) * 1e3)


def main() -> None:
    quick = "--quick" in sys.argv
    ticks = 100 if quick else 400
    rows = []
    cases = [
        ("XL330-M288", "xl330_m288", Protocol.DYNAMIXEL_2, True),
        ("XL330-M288", "xl330_m288", Protocol.DYNAMIXEL_2, False),
        ("STS3215", "sts3215", Protocol.FEETECH, False),
    ]
    for model, sim_model, proto, fast in cases:
        for n in (4, 6, 20):
            sim, bus, port = make(model, sim_model, proto, n, fast)
            dt, cpu, sim_cpu, pk = run_ticks(sim, bus, port, ticks)
            if proto is Protocol.FEETECH:
                theory = feetech_tick_time(n, BAUD)
            else:
                theory = dxl2_tick_time(n, BAUD, 0.0, fast=fast)
            sim2, bus2, port2 = make(model, sim_model, proto, n, fast)
            silent = one_silent(sim2, bus2, port2, ticks // 4)
            rows.append(
                {
                    "model": model,
                    "n": n,
                    "read": "fast_sync_read" if fast else "sync_read",
                    "ticks_per_s": round(1.0 / dt, 1),
                    "budget_ticks_per_s": round(1.0 / theory, 1),
                    "fraction_of_budget": round(theory / dt, 4),
                    "packets_per_tick": pk,
                    "driver_cpu_ms_per_tick": round(cpu * 1e3, 4),
                    "simulator_cpu_ms_per_tick": round(sim_cpu * 1e3, 4),
                    "silent_servo_first_tick_ms": round(silent["first_tick_ms"], 3),
                    "silent_servo_steady_tick_ms": round(silent["steady_tick_ms"], 3),
                    "healthy_tick_ms": round(dt * 1e3, 3),
                }
            )
    out = {
        "baud": BAUD,
        "return_delay_s": 0.0,
        "latency_margin_s": 0.002,
        "clock": "simulated (stepped); CPU from time.process_time, the simulator's share "
        "(time inside its port) subtracted; includes the SDKs' packet code and polling",
        "rows": rows,
        "sdk_default_silent_servo_sync_read_ms": {
            str(n): round(sdk_default_silent_cost(n), 3) for n in (4, 20)
        },
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
