"""Benchmark: a rig left running in real time for minutes, cycling its behaviour's events.

What a user does with ``motiond --config RIG --sim`` (``--mode sim``, one process) or with the
real daemon on a ``motiond sim RIG`` pty (``--mode pty``, two processes, as on hardware): start
it, optionally leave it alone (``--idle-minutes``), then send each of the rig's client events
(``behaviour.inputs.client`` except ``stop``: each time the least often sent of those the
network takes in its present state, the next once the motion it started finished or its tracker
reached its goal; ``stop`` only where nothing else leads on), for ``--minutes``.  Meanwhile
once a second it reads the status and the event log; at the end it
stops the daemon with SIGTERM (its park sequence) and reports per rig:

- faults (the log's ``fault`` entries by kind; 0 unless injected) and reboots (hardware-error
  faults: each is a reboot), the first error lines the daemon printed;
- per servo the maximum and final temperature against the config's ``temperature.derate``;
- loop deadline misses, release jitter p50/p99 (the last 4096 ticks at the end, and the worst
  p99 of any such window seen);
- events sent / accepted / rejected, motions finished / reached / cancelled / failed;
- memory: RSS of the daemon process (and of the simulator in pty mode) after start and at
  the end.

Run: ``python tests/bench/bench_soak.py [--minutes=10] [--idle-minutes=0] [--mode=sim|pty]
[--rigs=luxo,luxo-feetech,arm,hand]``; prints JSON.  A clean run has no faults, no reboots,
every servo's maximum temperature below its derate point, and every accepted event finished.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import yaml

from motiond.daemon.client import Client, ClientError, CommandRejected
from motiond.daemon.rigs import bundled_configs

RIGS = ("luxo", "luxo-feetech", "arm", "hand")
READY_TIMEOUT = 90.0  # [s]
EVENT_TIMEOUT = 30.0  # [s] the longest a motion may take before the next event is sent
SETTLE = 1.0  # [s] held still between two events
SAMPLE_EVERY = 1.0  # [s]
TRANSITION = re.compile(r"^\s*(?P<source>\w+)\s*->\s*\w+\s+on\s+(?P<label>\w+)\s*(:|$)")


def _rss_kib(pid: int) -> int | None:
    """Resident set size [KiB] of process ``pid`` (``/proc/PID/status``), None if gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _quantity(text: Any) -> float:
    """``60 C`` → 60.0 (the safety section's numbers with their unit)."""
    return float(str(text).split()[0])


class Soak:
    """One rig's run: the processes, the API client and what was counted."""

    def __init__(self, rig: str, mode: str, tmp: Path) -> None:
        self.rig = rig
        self.mode = mode
        self.config_data = yaml.safe_load(bundled_configs()[rig].read_text(encoding="utf-8"))
        self.sim: subprocess.Popen[str] | None = None
        self.output: list[str] = []
        self.sent: Counter[str] = Counter()
        self.accepted: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self.motions: Counter[str] = Counter()
        self.faults: Counter[str] = Counter()
        self.fault_examples: list[dict[str, Any]] = []
        self.reboots = 0
        self.reasons: Counter[str] = Counter()  # why events were refused, motions cancelled
        self.log_missed = 0
        self.waits_timed_out = 0
        self.seq = 0
        self.temperature: dict[str, list[float]] = {}
        self.worst_p99 = 0.0
        self.next_sample = 0.0
        data = dict(self.config_data)
        data["name"] = f"{data['name']}-soak"
        data["api"] = {"socket": str(tmp / "api.sock")}
        if mode == "pty":
            self.sim = subprocess.Popen(
                [sys.executable, "-m", "motiond.daemon.cli", "sim", rig],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            assert self.sim.stdout is not None
            for name in data["buses"]:
                line = self.sim.stdout.readline()
                if not line.startswith("bus "):
                    raise RuntimeError(f"motiond sim {rig}: {line!r}")
                bus, _, path = line[4:].partition(": ")
                data["buses"][bus]["port"] = path.split()[0]
                del name
            self.sim.stdout.readline()  # physics: …
        config = tmp / f"{rig}-soak.yaml"
        config.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
        notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        notify.bind(str(tmp / "notify"))
        command = [sys.executable, "-m", "motiond.daemon.cli", "--config", str(config)]
        if mode == "sim":
            command.append("--sim")
        self.daemon = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, "NOTIFY_SOCKET": str(tmp / "notify"), "PYTHONUNBUFFERED": "1"},
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        notify.settimeout(READY_TIMEOUT)
        try:
            while "READY=1" not in notify.recv(4096).decode().split("\n"):
                pass
        except TimeoutError:
            self.daemon.kill()
            raise RuntimeError(f"{rig}: no READY=1 within {READY_TIMEOUT:g} s") from None
        finally:
            notify.close()
        self.client = Client(tmp / "api.sock", timeout=10.0)
        self.rss_start = self.rss()
        servos = self.config_data["servos"]
        self.servo_of = {
            j: spec["servo"]
            for j, spec in self.config_data["joints"].items()
            if spec.get("servo") in servos
        }

    def rss(self) -> tuple[int | None, int | None]:
        """RSS [KiB] of the daemon and of the simulator (None: no such process)."""
        sim = _rss_kib(self.sim.pid) if self.sim is not None else None
        return _rss_kib(self.daemon.pid), sim

    def _read(self) -> None:
        assert self.daemon.stdout is not None
        for line in self.daemon.stdout:
            self.output.append(line.rstrip("\n"))

    def sample(self, force: bool = False) -> dict[str, Any] | None:
        """Once a second: temperatures, the timing window, the log since last time."""
        now = time.monotonic()
        if not force and now < self.next_sample:
            return None
        self.next_sample = now + SAMPLE_EVERY
        try:
            status = self.client.status().model_dump(mode="json")
            log = self.client.log(since=self.seq)
        except ClientError:
            return None
        for joint, j in status["joints"].items():
            if joint in self.servo_of and isinstance(j.get("temperature"), (int, float)):
                self.temperature.setdefault(self.servo_of[joint], []).append(j["temperature"])
        jitter = status.get("timing", {}).get("jitter_ms", {})
        if isinstance(jitter.get("p99"), (int, float)):
            self.worst_p99 = max(self.worst_p99, float(jitter["p99"]))
        self.log_missed += int(log.get("missed") or 0)
        for e in log["entries"]:
            self.seq = max(self.seq, int(e["seq"]))
            data = e["data"]
            if e["kind"] == "fault":
                self.faults[str(data.get("fault"))] += 1
                if data.get("fault") == "hardware_error":
                    self.reboots += 1
                if len(self.fault_examples) < 5:
                    self.fault_examples.append({"tick": e["tick"], **data})
            elif e["kind"] == "motion" and data.get("status") != "started":
                self.motions[str(data.get("status"))] += 1
                if data.get("status") in ("cancelled", "failed"):
                    why = f"{data.get('motion')} {data['status']}: {data.get('reason')}"
                    self.reasons[why] += 1
        return status

    def idle(self, seconds: float) -> None:
        """Leave the rig alone for ``seconds``, sampling."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.sample()
            time.sleep(0.1)

    def moving(self, after_tick: int) -> bool:
        """A motion is running that will end by itself (not a tracker holding its goal), in a
        status from after tick ``after_tick`` (the one that took the event)."""
        status = self.sample(force=True)
        if status is None or int(status["tick"]) <= after_tick:
            return True
        for m in status.get("motions", []):
            tracking = m.get("tracking")
            if tracking is None or tracking.get("status") not in ("reached", "failed"):
                return True
        return False

    def taken_now(self) -> set[str]:
        """The client events some machine takes in its present state (from the config's
        transitions ``Src -> Dst on label…`` and the status's ESM states)."""
        states = self.client.status().get("esm", {}).get("states", {})
        machines = self.config_data["behaviour"]["machines"]
        taken = set()
        for machine, spec in machines.items():
            for transition in spec["transitions"]:
                m = TRANSITION.match(transition)
                if m is not None and m["source"] == states.get(machine):
                    taken.add(m["label"])
        return taken

    def cycle(self, seconds: float) -> None:
        """Send the rig's client events in turn for ``seconds``."""
        events = [e for e in self.config_data["behaviour"]["inputs"]["client"] if e != "stop"]
        has_stop = "stop" in self.config_data["behaviour"]["inputs"]["client"]
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            taken = self.taken_now()
            # The least often sent of the events taken now (then the config's order): every
            # event gets its turn, whatever state the previous one left the network in.
            ready = [e for e in events if e in taken]
            label = min(ready, key=lambda e: (self.sent[e], events.index(e)), default=None)
            if label is None:
                # Only the network's own ``stop`` leads on (the arm tracking its target): send it.
                label = "stop" if has_stop and "stop" in taken else None
            if label is None:
                self.idle(SETTLE)
                continue
            self.sent[label] += 1
            tick = 0
            try:
                outcome = self.client.event(label)
                tick = outcome.tick
                if outcome.accepted:
                    self.accepted[label] += 1
                else:
                    self.rejected[label] += 1
                    self.reasons[f"event {label} refused: {outcome.reason}"] += 1
            except CommandRejected as exc:
                self.rejected[label] += 1
                self.reasons[f"event {label} refused: {exc.reason}"] += 1
            wait_end = time.monotonic() + EVENT_TIMEOUT
            while self.moving(tick):
                if time.monotonic() > wait_end:
                    self.waits_timed_out += 1
                    break
                time.sleep(0.05)
            self.idle(SETTLE)

    def finish(self) -> dict[str, Any]:
        """Stop the daemon (SIGTERM: park, torque off) and the simulator; the report."""
        status = self.sample(force=True) or self.client.status()
        rss_end = self.rss()
        self.client.close()
        self.daemon.send_signal(signal.SIGTERM)
        try:
            code = self.daemon.wait(60)
        except subprocess.TimeoutExpired:
            self.daemon.kill()
            code = self.daemon.wait(30)
        self._reader.join(10)
        if self.daemon.stdout is not None:
            self.daemon.stdout.close()
        if self.sim is not None:
            assert self.sim.stdin is not None
            self.sim.stdin.write("quit\n")
            self.sim.stdin.close()
            self.sim.wait(30)
            if self.sim.stdout is not None:
                self.sim.stdout.close()
        safety = self.config_data["safety"]["temperature"]
        derate, shutdown = _quantity(safety["derate"]), _quantity(safety["shutdown"])
        timing = status["timing"]
        errors = [
            line
            for line in self.output
            if "ERROR" in line or "Traceback" in line or "CRITICAL" in line or "failed" in line
        ]

        def mib(kib: int | None) -> float | None:
            return None if kib is None else round(kib / 1024, 1)

        return {
            "rig": self.rig,
            "mode": self.mode,
            "exit_code": code,
            "faults": sum(self.faults.values()),
            "faults_by_kind": dict(self.faults),
            "first_faults": self.fault_examples,
            "reboots": self.reboots,
            "temperature_c": {
                servo: {
                    "max": max(series),
                    "final": series[-1],
                    "derate": derate,
                    "shutdown": shutdown,
                    "margin_to_derate": round(derate - max(series), 1),
                }
                for servo, series in self.temperature.items()
            },
            "ticks": timing["ticks"],
            "deadline_misses": timing["deadline_misses"],
            "jitter_ms_last_window": {
                k: round(timing["jitter_ms"][k], 4) for k in ("p50", "p99", "max")
            },
            "jitter_p99_ms_worst_window": round(self.worst_p99, 4),
            "events_sent": dict(self.sent),
            "events_accepted": dict(self.accepted),
            "events_rejected": dict(self.rejected),
            "motions": dict(self.motions),
            "refused_or_cancelled_because": dict(self.reasons.most_common(10)),
            "waits_timed_out": self.waits_timed_out,
            "log_entries_missed": self.log_missed,
            "rss_mib": {
                "daemon_start": mib(self.rss_start[0]),
                "daemon_end": mib(rss_end[0]),
                "sim_start": mib(self.rss_start[1]),
                "sim_end": mib(rss_end[1]),
            },
            "error_lines": errors[:10],
        }


def soak(rig: str, mode: str, minutes: float, idle_minutes: float) -> dict[str, Any]:
    """One rig's soak; the report."""
    with tempfile.TemporaryDirectory(prefix=f"motiond-soak-{rig}-") as tmp:
        run = Soak(rig, mode, Path(tmp))
        try:
            run.idle(idle_minutes * 60.0)
            run.cycle(minutes * 60.0)
            report = run.finish()
        finally:
            for proc in (run.daemon, run.sim):
                if proc is not None and proc.poll() is None:
                    proc.kill()
                    proc.wait(30)
        report["minutes"] = minutes
        report["idle_minutes"] = idle_minutes
        return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="events cycled [min]")
    parser.add_argument("--idle-minutes", type=float, default=0.0, help="left alone first [min]")
    parser.add_argument("--mode", choices=("sim", "pty"), default="sim")
    parser.add_argument("--rigs", default=",".join(RIGS), help="comma-separated bundled rigs")
    args = parser.parse_args()
    results = [
        soak(r, args.mode, args.minutes, args.idle_minutes) for r in args.rigs.split(",") if r
    ]
    print(
        json.dumps(
            {
                "setup": (
                    "motiond --sim (one process)"
                    if args.mode == "sim"
                    else "motiond on the ptys of a motiond sim process"
                )
                + ", real time, the rig's client events cycled",
                "load_average_1min": round(os.getloadavg()[0], 2),
                "cpus": os.cpu_count(),
                "rigs": results,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
