"""README "Setting up new servos", as a user does it with a bag of servos — on the simulator.

``motiond sim luxo --factory --unplugged`` stands for four XL330-M288s fresh from the box (all
ID 1 at 57 600 bit/s) with their cables out; its stdin ``plug``/``unplug`` lines are the user's
hands.  ``motiond setup-motors`` runs interactively, as typed: at each "connect only the X servo
… then press Enter" the servo is plugged in alone and Enter pressed.  The run is killed after the
second servo, and a rerun resumes; a servo plugged in with another is refused; then the real
daemon starts on the pty with every servo plugged in and arms them all at the config's IDs.
Oracles: what the processes print and their exit codes, and the simulator's own ``status`` (the
servos' registers, not the daemon's belief).  ``motiond ports`` on this host, which has no
adapter, says so and what to do.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.journey.support import (
    ANSWER_TIMEOUT,
    PYTHON_ENV,
    READY_TIMEOUT,
    Daemon,
    ServoReading,
    _as_hardware,
    journey_config,
)

pytestmark = [pytest.mark.journey, pytest.mark.flaky(reruns=1)]

JOINTS = ("base_yaw", "shoulder", "elbow", "head")
SETUP_TIMEOUT = 120.0  # [s] one servo's search and set-up over a pty on a loaded 2-core host


class Typed:
    """A process whose output is read as it comes, prompts without a newline included, and
    whose stdin is typed into."""

    def __init__(self, command: list[str], env: dict[str, str] | None = None) -> None:
        self.proc = subprocess.Popen(
            command,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env={**os.environ, **PYTHON_ENV, **(env or {})},
        )
        self.text = ""
        self.seen = 0  # where the next wait starts looking
        self._more = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        while chunk := os.read(fd, 4096):
            with self._more:
                self.text += chunk.decode(errors="replace")
                self._more.notify_all()
        with self._more:
            self._more.notify_all()

    def wait(self, pattern: str, timeout: float = ANSWER_TIMEOUT) -> re.Match[str]:
        """The first match of ``pattern`` in what was printed since the last wait."""
        regex = re.compile(pattern, re.MULTILINE)
        with self._more:
            found = self._more.wait_for(
                lambda: regex.search(self.text, self.seen) or self.proc.poll() is not None,
                timeout,
            )
            m = regex.search(self.text, self.seen)
        if m is None:
            state = "exited" if self.proc.poll() is not None else "still running"
            raise AssertionError(
                f"{pattern!r} not printed within {timeout:g} s ({state}, found={found!r}):\n"
                + self.text
            )
        self.seen = m.end()
        return m

    def type(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line.encode() + b"\n")
        self.proc.stdin.flush()

    def exit_code(self, timeout: float = 60.0) -> int:
        return self.proc.wait(timeout=timeout)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=30)
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()


class BagOfServos(Typed):
    """``motiond sim luxo --factory --unplugged`` behind a link in ``tmp``."""

    def __init__(self, tmp: Path) -> None:
        links = tmp / "sim-links"
        super().__init__([sys.executable, "-m", "motiond.daemon.cli", "sim", "luxo",
                          "--factory", "--unplugged", "--link-dir", str(links)])  # fmt: skip
        self.port = self.wait(r"^bus main: \S+ \(link (.+)\)$", SETUP_TIMEOUT).group(1)
        self.wait(r"^servos: all unplugged", READY_TIMEOUT)
        self.wait(r"^physics: ", READY_TIMEOUT)
        _as_hardware(self.proc.pid)

    def hands(self, line: str) -> None:
        """Type a plug command; wait for its answer."""
        self.type(line)
        self.wait(r"^(plugged in|unplugged): ")

    def readings(self) -> dict[int, ServoReading]:
        self.type("status")
        out: dict[int, ServoReading] = {}
        while len(out) < len(JOINTS):
            line = self.wait(r"^main id .*$").group(0)
            reading = ServoReading.parse(line)
            assert reading is not None, line
            out[reading.id] = reading
        return out

    def close(self) -> None:
        if self.proc.poll() is None:
            self.type("quit")
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=30)
        super().close()


@pytest.fixture
def bag(tmp_path: Path) -> Iterator[BagOfServos]:
    sim = BagOfServos(tmp_path)
    try:
        yield sim
    finally:
        sim.close()


def setup_motors(config: Path, tmp: Path) -> Typed:
    return Typed([sys.executable, "-m", "motiond.daemon.cli", "setup-motors", str(config)],
                 env={"XDG_STATE_HOME": str(tmp / "state")})  # fmt: skip


def connect_alone(bag: BagOfServos, run: Typed, joint: str, before: str | None) -> None:
    """At the prompt for ``joint``: the previous servo out, this one in, Enter."""
    run.wait(rf"connect only the {joint} servo \(XL330-M288, will become ID \d at 1000000 "
             r"bit/s\), then press Enter ", SETUP_TIMEOUT)  # fmt: skip
    if before is not None:
        bag.hands(f"unplug {before}")
    bag.hands(f"plug {joint}")
    run.type("")


def test_from_a_bag_of_factory_servos_to_the_daemon_running_the_lamp(
    bag: BagOfServos, tmp_path: Path
) -> None:
    config = journey_config("luxo", {"main": bag.port}, tmp_path)
    name = "luxo-journey"
    # First run: two servos, then the user's terminal dies (SIGKILL, no clean-up).
    run = setup_motors(config, tmp_path)
    try:
        connect_alone(bag, run, "base_yaw", None)
        run.wait(r"^base_yaw: found ID 1 at 57600 bit/s \(XL330-M288, firmware \d+\); wrote "
                 r"Baud Rate \(EEPROM, torque off\); now ID 1 at 1000000 bit/s, read back$",
                 SETUP_TIMEOUT)  # fmt: skip
        connect_alone(bag, run, "shoulder", "base_yaw")
        run.wait(r"^shoulder: found ID 1 at 57600 bit/s .*; wrote ID and Baud Rate .*now ID 2 at "
                 r"1000000 bit/s, read back$", SETUP_TIMEOUT)  # fmt: skip
        run.wait(r"connect only the elbow servo", SETUP_TIMEOUT)
        run.proc.send_signal(signal.SIGKILL)
        assert run.exit_code() == -signal.SIGKILL
    finally:
        run.close()
    # Second run: the two are remembered; the user leaves the head plugged in with the elbow.
    run = setup_motors(config, tmp_path)
    try:
        run.wait(r"^base_yaw: set up earlier \(ID 1 at 1000000 bit/s; .*setup-motors-"
                 rf"{name}\.json; --restart to do it again\)$", SETUP_TIMEOUT)  # fmt: skip
        run.wait(r"^shoulder: set up earlier")
        run.wait(r"connect only the elbow servo", SETUP_TIMEOUT)
        bag.hands("unplug shoulder")
        bag.hands("plug elbow")
        bag.hands("plug head")
        run.type("")
        run.wait(r"^elbow: refused: .*more than one motor answers: .*more than one as ID 1 at "
                 r"57600 bit/s \(their replies collide\)\. Connect only the elbow servo and try "
                 r"again; nothing was written$", SETUP_TIMEOUT)  # fmt: skip
        assert run.exit_code() == 1
    finally:
        run.close()
    # Third run: one servo at a time again, to the end.
    run = setup_motors(config, tmp_path)
    try:
        run.wait(r"connect only the elbow servo", SETUP_TIMEOUT)
        bag.hands("unplug head")
        run.type("")
        run.wait(r"^elbow: found ID 1 at 57600 bit/s .*now ID 3 at 1000000 bit/s, read back$",
                 SETUP_TIMEOUT)  # fmt: skip
        connect_alone(bag, run, "head", "elbow")
        run.wait(r"^head: found .*now ID 4 at 1000000 bit/s, read back$", SETUP_TIMEOUT)
        run.wait(rf"^every servo of {name} is set up: connect them all, then calibrate")
        assert run.exit_code() == 0, run.text
    finally:
        run.close()
    # All four daisy-chained: the real daemon on the pty arms them at the config's IDs.
    bag.hands("plug all")
    daemon = Daemon(config, tmp_path)
    try:
        daemon.wait_ready(SETUP_TIMEOUT)
        header = daemon.wait_printed("joint ")
        rows = {line.split()[0]: line.split() for line in daemon.output[header + 1 : header + 5]}
        assert {j: rows[j][1:4] for j in JOINTS} == {
            j: ["main", str(i), "XL330-M288"] for i, j in enumerate(JOINTS, start=1)
        }, daemon.text
        readings = bag.readings()
        assert sorted(readings) == [1, 2, 3, 4]
        assert all(r.torque and r.model == "xl330_m288" for r in readings.values()), readings
    finally:
        daemon.close()


def test_ports_on_a_host_without_an_adapter_says_what_to_do() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "motiond.daemon.cli", "ports"],
        capture_output=True, text=True, timeout=60, check=False,
        env={**os.environ, **PYTHON_ENV},
    )  # fmt: skip
    if "0 serial port" not in done.stdout and "serial port(s):" in done.stdout:
        pytest.skip("this host has a serial adapter: the fake-tree tests cover the checks")
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0] == (
        "warning: no USB serial adapter found (no ttyUSB*/ttyACM* device)"
    )
    assert "motiond ports --replug" in done.stdout
