"""Every exit path of a real ``motiond`` process, on servos simulated by a ``motiond sim``
process (pseudo-terminals, real time), seen from the servos' side.

The daemon opens the pty like ``/dev/ttyUSB0`` (real drivers, pyserial, real clock) and tells a
``$NOTIFY_SOCKET`` we own when it is ready, as it tells systemd; the test then signals it and
asks the simulator what the servos did: SIGINT and SIGTERM park and turn torque off; SIGKILL
leaves torque on, and the servos' own Bus Watchdog stops them 100 ms after the last packet.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from motiond.daemon.rigs import bundled_configs

READY_TIMEOUT = 60.0  # [s] start-up on this shared host (imports, bring-up)


@dataclass
class Servos:
    """The ``motiond sim`` process and its command line on stdin/stdout."""

    proc: subprocess.Popen[str]
    port: str

    def status(self) -> list[str]:
        """One line per servo: ``main id 2 XL330-M288: torque on, position …``."""
        assert self.proc.stdin is not None
        assert self.proc.stdout is not None
        self.proc.stdin.write("status\n")
        self.proc.stdin.flush()
        return [self.proc.stdout.readline().strip() for _ in range(4)]


@pytest.fixture
def servos(tmp_path: Path) -> Iterator[Servos]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "motiond.daemon.commands.sim", "luxo", "--duration", "300"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("bus main: /dev/pts/"), line
    assert proc.stdout.readline().startswith("physics:")
    yield Servos(proc, line.split()[2])
    assert proc.stdin is not None
    proc.stdin.write("quit\n")
    proc.stdin.flush()
    proc.wait(timeout=30)
    for stream in (proc.stdin, proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


def _start_daemon(servos: Servos, tmp: Path) -> subprocess.Popen[str]:
    """``motiond --config`` on the simulator's pty; returns once it sent READY=1."""
    data = yaml.safe_load(bundled_configs()["luxo"].read_text(encoding="utf-8"))
    data["name"] = "luxo-exit"
    data["buses"]["main"]["port"] = servos.port  # bundled timing and loop.priority (auto)
    data["api"] = {"socket": str(tmp / "api.sock")}
    config = tmp / "luxo-exit.yaml"
    config.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp / "notify"))
    notify.settimeout(READY_TIMEOUT)
    daemon = subprocess.Popen(
        [sys.executable, "-m", "motiond.daemon.cli", "--config", str(config)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "NOTIFY_SOCKET": str(tmp / "notify"), "PYTHONUNBUFFERED": "1"},
    )
    try:
        while True:
            try:
                message = notify.recv(4096).decode()
            except TimeoutError:
                daemon.kill()
                out = daemon.communicate()[0]
                pytest.fail(f"motiond sent no READY=1 within {READY_TIMEOUT:g} s:\n{out}")
            if "READY=1" in message.split("\n"):
                return daemon
    finally:
        notify.close()


def _torque(lines: list[str]) -> list[bool]:
    return ["torque on" in line for line in lines]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_park_then_turn_torque_off(
    servos: Servos, tmp_path: Path, sig: signal.Signals
) -> None:
    daemon = _start_daemon(servos, tmp_path)
    assert _torque(servos.status()) == [True] * 4  # armed and holding
    daemon.send_signal(sig)
    out = daemon.communicate(timeout=60)[0]
    assert daemon.returncode == 0, out
    assert f"stopped ({sig.name})" in out
    assert "'state': 'parking'" in out  # the park motion ran first
    after = servos.status()
    assert _torque(after) == [False] * 4, after
    assert not any("watchdog tripped" in line for line in after)  # an orderly stop


def test_sigkill_leaves_the_servos_to_their_bus_watchdog(servos: Servos, tmp_path: Path) -> None:
    daemon = _start_daemon(servos, tmp_path)
    assert not any("watchdog tripped" in line for line in servos.status())
    daemon.kill()  # nothing in the process runs: no park, no torque off
    daemon.communicate(timeout=30)
    assert daemon.returncode == -signal.SIGKILL
    # The watchdog is 100 ms (watchdog.bus_watchdog in luxo.yaml); allow this host 5 s.
    deadline = time.monotonic() + 5.0
    while True:
        lines = servos.status()
        if all("bus watchdog tripped" in line for line in lines):
            break
        assert time.monotonic() < deadline, lines
    assert _torque(lines) == [True] * 4  # the servos hold where they stopped, torque still on
