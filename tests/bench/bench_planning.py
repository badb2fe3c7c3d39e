"""Benchmark: what planning costs the control loop, on the real daemon in real time.

``motiond --config arm --sim`` runs as a process (the loop at SCHED_FIFO where permitted, the
planner's worker process at normal priority, nice +10).  For ``seconds`` the rig holds (the
idle window), then for as long again it plays minimum-effort gotos back and forth, each
planned in the worker while the loop runs.  Printed (JSON): per window the loop's deadline
misses and release jitter (p50 / p99 / max over the window, from the daemon's own timing
statistics), and for the plans their planning time (as the worker measured it), their cost
against min-jerk's, and the time from the request to the motion's start.

Run: ``python tests/bench/bench_planning.py [seconds]`` (default 20 s per window).  The loop's
statistics window is 4096 ticks (20 s at 200 Hz): a window shorter than that mixes in the
previous one's tail, so keep ``seconds`` ≥ 20 for clean percentiles.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from motiond.daemon.client import Client

GOALS = ({"shoulder": 0.3, "elbow": -0.2}, {"shoulder": -0.1, "elbow": 0.25})


def _timing(c: Client) -> dict[str, float]:
    t = c.status().timing
    return {
        "ticks": t.ticks,
        "misses": t.deadline_misses,
        "jitter_p50_ms": t.jitter_ms.p50,
        "jitter_p99_ms": t.jitter_ms.p99,
        "jitter_max_ms": t.jitter_ms.max,
    }


def _window(before: dict[str, float], after: dict[str, float], seconds: float) -> dict[str, Any]:
    return {
        "seconds": round(seconds, 2),
        "ticks": int(after["ticks"] - before["ticks"]),
        "deadline_misses": int(after["misses"] - before["misses"]),
        "jitter_p50_ms": after["jitter_p50_ms"],
        "jitter_p99_ms": after["jitter_p99_ms"],
        "jitter_max_ms": after["jitter_max_ms"],
    }


def main(seconds: float) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "XDG_RUNTIME_DIR": tmp}
        proc = subprocess.Popen(
            [sys.executable, "-m", "motiond.daemon.cli", "--config", "arm", "--sim"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            sock = Path(tmp) / "motiond" / "arm.sock"
            end = time.monotonic() + 60.0
            while not sock.exists():
                if proc.poll() is not None or time.monotonic() > end:
                    raise SystemExit("the daemon did not start")
                time.sleep(0.2)
            with Client(sock, timeout=30.0) as c:
                while c.status().state != "running" or c.status().tick < 400:
                    time.sleep(0.2)
                c.goto(GOALS[1], duration=2.0)
                time.sleep(3.0)
                idle0, t0 = _timing(c), time.monotonic()
                time.sleep(seconds)
                idle = _window(idle0, _timing(c), time.monotonic() - t0)
                plan0, t0 = _timing(c), time.monotonic()
                plans: list[dict[str, Any]] = []
                k = 0
                while time.monotonic() - t0 < seconds:
                    asked = time.monotonic()
                    out = c.goto(GOALS[k % 2], duration=2.0, profile="min_effort")
                    assert out.motion_id is not None
                    started = c.wait_motion(out.motion_id, 60.0, until=("started",))
                    to_start = time.monotonic() - asked
                    record = c.wait_motion(out.motion_id, 60.0)
                    if record.status != "finished" or record.plan is None:
                        raise SystemExit(f"a plan did not finish: {record}")
                    plans.append(
                        {
                            "planning_s": record.planning_s,
                            "to_start_s": to_start,
                            "cost": record.plan["cost"],
                            "min_jerk_cost": record.plan["min_jerk"]["cost"],
                            "iterations": record.plan["iterations"],
                            "started": started.status,
                        }
                    )
                    k += 1
                planning = _window(plan0, _timing(c), time.monotonic() - t0)
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    times = [p["planning_s"] for p in plans]
    return {
        "rig": "arm",
        "idle": idle,
        "planning": {
            **planning,
            "plans": len(plans),
            "planning_s_median": statistics.median(times),
            "planning_s_max": max(times),
            "request_to_start_s_median": statistics.median(p["to_start_s"] for p in plans),
            "cost_over_min_jerk_median": statistics.median(
                p["cost"] / p["min_jerk_cost"] for p in plans
            ),
            "iterations_median": statistics.median(p["iterations"] for p in plans),
        },
    }


if __name__ == "__main__":
    print(json.dumps(main(float(sys.argv[1]) if len(sys.argv) > 1 else 20.0), indent=2))
