"""What the API costs the daemon: request latency over the Unix socket, and the CPU the API
thread takes while clients stream telemetry (the control loop shares the interpreter with it).

The service is the real loop-side mailbox (:class:`motiond.daemon.loop_service.LoopService`) fed
by a stand-in loop thread that publishes a hand-sized snapshot (20 joints, the typed
:class:`~motiond.daemon.telemetry.Status` the loop builds) at 100 Hz and answers each tick's
commands. ``build_snapshot_us`` is what building it costs the loop per publish,
``encode_snapshot_us`` what encoding it costs the API once per tick however many streams send
it. Run ``python tests/bench/bench_api.py``; prints JSON.
"""

from __future__ import annotations

import json
import shutil
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from motiond.daemon.api import ApiServer, ApiSettings
from motiond.daemon.client import Client
from motiond.daemon.loop_service import LoopService
from motiond.daemon.service import CommandOutcome, JointInfo, RigInfo
from motiond.daemon.telemetry import JointState, LoopTiming, Percentiles, Status

JOINTS = 20
RATE_HZ = 100.0
STREAMS = 4
STREAM_RATE_HZ = 50.0
STREAM_SECONDS = 3.0
REQUESTS = 200


def _snapshot(tick: int) -> Status:
    joints = {
        f"j{i}": JointState(
            position=0.001 * tick + i,
            velocity=0.1,
            effort=0.02,
            goal=0.5,
            reference=0.5,
            feedforward=0.0,
            temperature=31.0,
            voltage=5.0,
            age=0.004,
            status="ok",
            derate=1.0,
        )
        for i in range(JOINTS)
    }
    timing = LoopTiming(achieved_rate_hz=RATE_HZ, deadline_misses=0, jitter_ms=Percentiles(p50=0.1))
    return Status(rig="bench", tick=tick, time=tick / RATE_HZ, joints=joints, timing=timing)


class _Loop(threading.Thread):
    """Publishes a snapshot and answers commands every 1/RATE_HZ s."""

    def __init__(self, service: LoopService) -> None:
        super().__init__(daemon=True)
        self.service = service
        self.halt = threading.Event()

    def run(self) -> None:
        tick = 0
        deadline = time.monotonic()
        while not self.halt.is_set():
            tick += 1
            for _, future in self.service.take_commands():
                future.set_result(CommandOutcome(True, "", tick))
            self.service.publish(_snapshot(tick))
            deadline += 1.0 / RATE_HZ
            self.halt.wait(max(0.0, deadline - time.monotonic()))


def _percentiles(samples: list[float]) -> dict[str, float]:
    ordered = sorted(samples)
    return {
        "p50_ms": round(1e3 * statistics.median(ordered), 3),
        "p99_ms": round(1e3 * ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))], 3),
    }


def _thread_cpu(thread: threading.Thread) -> float:
    assert thread.ident is not None
    return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))


def main() -> None:
    info = RigInfo(
        "bench", RATE_HZ, tuple(JointInfo(f"j{i}", -3.0, 3.0, 5.0) for i in range(JOINTS))
    )
    service = LoopService(info, lambda fmt: "")
    loop = _Loop(service)
    loop.start()
    tmp = Path(tempfile.mkdtemp(prefix="mtd-bench-"))
    result: dict[str, Any] = {"joints": JOINTS, "loop_rate_hz": RATE_HZ}
    try:
        start = time.perf_counter()
        for k in range(1000):
            _snapshot(k)
        result["build_snapshot_us"] = round(1e6 * (time.perf_counter() - start) / 1000, 1)
        start = time.perf_counter()
        for _ in range(1000):
            service.snapshot().model_dump_json()
        result["encode_snapshot_us"] = round(1e6 * (time.perf_counter() - start) / 1000, 1)
        with ApiServer(service, ApiSettings(socket=tmp / "bench.sock")) as server:
            api_thread = next(t for t in threading.enumerate() if t.name == "motiond-api")
            with Client(server.socket_path) as client:
                status: list[float] = []
                for _ in range(REQUESTS):
                    t0 = time.perf_counter()
                    client.status()
                    status.append(time.perf_counter() - t0)
                result["status_request"] = _percentiles(status)
                goto: list[float] = []
                for i in range(REQUESTS):
                    t0 = time.perf_counter()
                    client.goto({"j0": 0.001 * i})
                    goto.append(time.perf_counter() - t0)
                result["goto_round_trip_incl_next_tick"] = _percentiles(goto)

                counts = [0] * STREAMS
                done = threading.Event()

                def consume(k: int) -> None:
                    with client.telemetry(rate=STREAM_RATE_HZ) as stream:
                        while not done.is_set():
                            stream.receive(timeout=5)
                            counts[k] += 1

                readers = [threading.Thread(target=consume, args=(k,)) for k in range(STREAMS)]
                for r in readers:
                    r.start()
                while min(counts) == 0:  # every stream is flowing
                    done.wait(0.01)
                first = list(counts)
                cpu0, wall0 = _thread_cpu(api_thread), time.perf_counter()
                done.wait(STREAM_SECONDS)
                cpu1, wall1 = _thread_cpu(api_thread), time.perf_counter()
                received = [b - a for a, b in zip(first, counts, strict=True)]
                done.set()
                for r in readers:
                    r.join(10)
                seconds = wall1 - wall0
                result["telemetry"] = {
                    "streams": STREAMS,
                    "requested_rate_hz": STREAM_RATE_HZ,
                    "achieved_rate_hz_per_stream_min": round(min(received) / seconds, 1),
                    "api_thread_cpu_fraction_of_one_core": round((cpu1 - cpu0) / seconds, 4),
                }
    finally:
        loop.halt.set()
        loop.join(5)
        shutil.rmtree(tmp, ignore_errors=True)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
