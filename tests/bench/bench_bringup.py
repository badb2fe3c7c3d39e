"""Benchmark: bring-up of the real ``motiond`` process on ``motiond sim`` ptys, N starts per rig.

What a user does before buying servos: ``motiond sim <rig>`` serves the rig's buses on
pseudo-terminals (servo firmware, the wire model, the adapter's latency timer, the rig's physics,
in real time, in a process of its own), and ``motiond --config <copy>`` opens them like
``/dev/ttyUSB0``.  The copy is the BUNDLED config with only each bus's ``port:`` and the API
socket changed — default timing, default ``loop.priority: auto`` (SCHED_FIFO as root).

Per rig the simulator is started once; then the daemon is started ``--starts`` times, one after
the other: each start waits for ``READY=1`` on a ``$NOTIFY_SOCKET`` of ours (as systemd would),
sends SIGINT and waits for exit code 0 (park, torque off).  A start fails when the daemon exits
before it is ready, is not ready within ``--ready-timeout``, or does not exit 0 after SIGINT.

Run: ``python tests/bench/bench_bringup.py [--starts N] [--rigs luxo,arm,...]
[--ready-timeout S] [--priority N]`` (default 100 starts on each bundled rig; ``--priority``
overrides ``loop.priority`` — a diagnostic, 0 = normal scheduling); prints JSON: per rig the starts,
successes, failures (with each one's first error line) and time-to-ready p50/p99 [s] (from
process start to READY=1: imports, the API server, bring-up).  Done when (issue 11): 100/100
on luxo.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from motiond.daemon.rigs import bundled_configs

RIGS = ("luxo", "luxo-feetech", "arm", "hand")
EXIT_TIMEOUT = 60.0  # [s] park + torque off after SIGINT, on a shared host
_ERROR_WORDS = ("error", "fail", "did not", "cannot", "traceback", "refus", "not answer")


def start_sim(rig: str) -> tuple[subprocess.Popen[str], dict[str, str]]:
    """``motiond sim <bundled rig>``; returns the process and its pty per bus name."""
    sim = subprocess.Popen(
        [sys.executable, "-m", "motiond.daemon.cli", "sim", str(bundled_configs()[rig])],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    assert sim.stdout is not None
    ports: dict[str, str] = {}
    while True:
        line = sim.stdout.readline()
        if not line:
            raise RuntimeError(f"motiond sim {rig} exited with {sim.wait()}")
        if line.startswith("bus "):
            name, path = line[4:].split(":", 1)
            ports[name.strip()] = path.split()[0].strip()
        if line.startswith(("physics", "no physics")) or (
            ports and len(ports) == _bus_count(rig) and not _has_kinematics(rig)
        ):
            break
    # Nothing more is expected from the simulator; keep its pipe from ever filling up.
    threading.Thread(target=sim.stdout.read, daemon=True).start()
    return sim, ports


def _document(rig: str) -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(bundled_configs()[rig].read_text(encoding="utf-8"))
    return data


def _bus_count(rig: str) -> int:
    return len(_document(rig)["buses"])


def _has_kinematics(rig: str) -> bool:
    return "kinematics" in _document(rig)


def daemon_config(
    rig: str, ports: dict[str, str], api_socket: Path, out: Path, priority: int | None = None
) -> Path:
    """The bundled config with only each bus's ``port:`` and the API socket changed (and
    ``loop.priority`` when ``priority`` is given)."""
    data = _document(rig)
    for name, bus in data["buses"].items():
        bus["port"] = ports[name]
    if priority is not None:
        data.setdefault("loop", {})["priority"] = priority
    data["api"] = {**(data.get("api") or {}), "socket": str(api_socket)}
    out.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return out


def first_error_line(output: str) -> str:
    """The first line of the daemon's output that reads like an error (else its last line); for
    a traceback, also the exception it ends with."""
    lines = [line.strip() for line in output.splitlines() if line.strip()]
    for k, line in enumerate(lines):
        if not any(w in line.lower() for w in _ERROR_WORDS):
            continue
        rest = lines[k + 1 :]
        trace = next((j for j, r in enumerate(rest[:3]) if r.startswith("Traceback")), None)
        if line.startswith("Traceback") or trace is not None:
            start = 0 if trace is None or line.startswith("Traceback") else trace + 1
            end = next((j for j, r in enumerate(rest[start:]) if ":" in r and not
                        r.startswith(("File ", "Traceback", "^", "~"))), None)  # fmt: skip
            if end is not None:
                return f"{line} … {rest[start + end]}"
        if line.endswith(":") and rest:
            return f"{line} {rest[0]}"
        return line
    return lines[-1] if lines else "(no output)"


def start_once(config: Path, tmp: Path, ready_timeout: float) -> tuple[float | None, str]:
    """One start: ``(time to READY=1 [s], "")`` on success, ``(None, first error line)`` else."""
    notify_path = tmp / "notify"
    notify_path.unlink(missing_ok=True)
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(notify_path))
    notify.settimeout(0.2)
    t0 = time.monotonic()
    daemon = subprocess.Popen(
        [sys.executable, "-m", "motiond.daemon.cli", "--config", str(config)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "NOTIFY_SOCKET": str(notify_path), "PYTHONUNBUFFERED": "1"},
    )
    # The daemon's output is collected as it comes (a full pipe would block it).
    chunks: list[str] = []
    assert daemon.stdout is not None
    reader = threading.Thread(target=lambda: chunks.append(daemon.stdout.read()), daemon=True)  # type: ignore[union-attr]
    reader.start()
    ready: float | None = None
    try:
        while ready is None:
            try:
                message = notify.recv(4096).decode()
            except TimeoutError:
                message = ""
            if "READY=1" in message.split("\n"):
                ready = time.monotonic() - t0
                break
            if daemon.poll() is not None:
                break
            if time.monotonic() - t0 > ready_timeout:
                break
    finally:
        notify.close()
    if ready is None:
        if daemon.poll() is None:
            daemon.kill()
        daemon.wait()
        reader.join(timeout=10)
        out = "".join(chunks)
        why = f"exit {daemon.returncode}" if daemon.returncode != -9 else "no READY=1 in time"
        return None, f"{why}: {first_error_line(out)}"
    daemon.send_signal(signal.SIGINT)
    try:
        code = daemon.wait(timeout=EXIT_TIMEOUT)
    except subprocess.TimeoutExpired:
        daemon.kill()
        daemon.wait()
        reader.join(timeout=10)
        return None, f"ready, but no exit {EXIT_TIMEOUT:g} s after SIGINT"
    reader.join(timeout=10)
    if code != 0:
        return None, f"ready, then exit {code} after SIGINT: {first_error_line(''.join(chunks))}"
    return ready, ""


def bench_rig(
    rig: str, starts: int, ready_timeout: float, priority: int | None = None
) -> dict[str, Any]:
    """``starts`` consecutive starts of the daemon on one ``motiond sim`` of ``rig``."""
    with tempfile.TemporaryDirectory(prefix=f"bench-bringup-{rig}-") as d:
        tmp = Path(d)
        sim, ports = start_sim(rig)
        try:
            config = daemon_config(rig, ports, tmp / "api.sock", tmp / f"{rig}.yaml", priority)
            ready: list[float] = []
            failures: list[dict[str, Any]] = []
            for k in range(starts):
                t, why = start_once(config, tmp, ready_timeout)
                if t is None:
                    failures.append({"start": k + 1, "error": why})
                else:
                    ready.append(t)
        finally:
            if sim.stdin is not None:
                try:
                    sim.stdin.write("quit\n")
                    sim.stdin.flush()
                except BrokenPipeError:
                    pass
            try:
                sim.wait(timeout=30)
            except subprocess.TimeoutExpired:
                sim.kill()
                sim.wait()
    out: dict[str, Any] = {
        "starts": starts,
        "successes": len(ready),
        "failures": failures,
    }
    if ready:
        out["time_to_ready_s"] = {
            "p50": round(float(np.percentile(ready, 50)), 3),
            "p99": round(float(np.percentile(ready, 99)), 3),
            "max": round(max(ready), 3),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--starts", type=int, default=100, help="daemon starts per rig (100)")
    p.add_argument("--rigs", default=",".join(RIGS), help="comma-separated bundled rigs")
    p.add_argument("--ready-timeout", type=float, default=60.0, help="[s] per start (60)")
    p.add_argument("--priority", type=int, help="override loop.priority (diagnostic)")
    args = p.parse_args(argv)
    rigs = [r.strip() for r in args.rigs.split(",") if r.strip()]
    unknown = [r for r in rigs if r not in bundled_configs()]
    if unknown:
        p.error(f"unknown rig(s) {unknown}; bundled: {', '.join(sorted(bundled_configs()))}")
    result: dict[str, Any] = {
        "benchmark": "bringup",
        "host": {"cpus": os.cpu_count(), "root": os.geteuid() == 0},
        "priority": "bundled (auto)" if args.priority is None else args.priority,
        "rigs": {},
    }
    for rig in rigs:
        result["rigs"][rig] = bench_rig(rig, args.starts, args.ready_timeout, args.priority)
        print(json.dumps({rig: result["rigs"][rig]}), file=sys.stderr, flush=True)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
