"""README "Setting up new servos", as a user does it with a bag of servos — on the simulator.

``motiond sim luxo --factory --unplugged`` stands for four XL330-M288s fresh from the box (all
ID 1 at 57 600 bit/s) with their cables out; its stdin ``plug``/``unplug`` lines are the user's
hands, and ``hand JOINT ANGLE`` / ``release JOINT`` the hand that moves a torque-off joint.
The README's commands, in its order, each as typed:

1. ``motiond setup-motors`` interactively: at each "connect only the X servo … then press
   Enter" the previous servo is unplugged, this one plugged in alone, Enter pressed.  The run is
   killed after the second servo and a rerun resumes; a servo plugged in with another is
   refused.
2. ``motiond calibrate`` by hand, every joint: at each prompt the hand takes the joint to the
   person's zero pose (a few degrees off the simulator's own zero, as a horn mounted one spline
   tooth off is), then 20° in its positive direction, then to both hard stops and back.
3. ``motiond calibrate --guided --joint head``: zero and direction by hand, the range found by
   the servo itself under 30 % torque; the first file kept as ``.prev``.
4. ``motiond --config`` with that calibration: every servo armed at the config's ID; the joints'
   positions the daemon reports are the shafts' in the calibrated frame.
5. ``motionctl goto`` every joint to 0: each shaft at its calibrated zero (the offset the file
   holds, the angle the hand held it at).
6. ``motionctl event hop --wait``: the hop plays to its end, no fault.

Oracles: what the processes print and their exit codes, the calibration file's YAML (read as
YAML, not by motiond's reader), and the simulator's own ``status`` (the servos' shafts and
registers, not the daemon's belief).  A crash between writing and renaming the calibration is
tests/daemon/test_calibrate.py::test_a_crash_between_write_and_rename_leaves_the_previous_file_intact
(the rename made to fail: the previous file whole and readable, no temporary file left).
``motiond ports`` on this host, which has no adapter, says so and what to do.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from tests.journey.support import (
    ANSWER_TIMEOUT,
    PYTHON_ENV,
    READY_TIMEOUT,
    Daemon,
    Motionctl,
    ServoReading,
    _as_hardware,
    journey_config,
    wait_for,
)

pytestmark = [pytest.mark.journey, pytest.mark.flaky(reruns=1)]

JOINTS = ("base_yaw", "shoulder", "elbow", "head")
SETUP_TIMEOUT = 120.0  # [s] one servo's search and set-up over a pty on a loaded 2-core host
IDS = dict(zip(JOINTS, (1, 2, 3, 4), strict=True))
DIRECTION = {"base_yaw": 1, "shoulder": 1, "elbow": -1, "head": 1}  # luxo.yaml: shaft = d·q
STOPS = {"base_yaw": 150.0, "shoulder": 90.0, "elbow": 120.0, "head": 100.0}  # [°] ±, sim q
ZERO = {"base_yaw": 10.0, "shoulder": -8.0, "elbow": 12.0, "head": -6.0}  # [°] the person's
AT = math.radians(1.0)  # [rad] a hand's set point reached (its spring against gravity)
READ = math.radians(0.3)  # [rad] two readings of a shaft at rest (a few encoder ticks)
STILL = math.radians(0.1)  # [rad] a shaft at rest between two readings (one encoder tick)
HELD = math.radians(2.0)  # [rad] an XL330 holding against gravity, against its reference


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

    def hand(self, joint: str, degrees: float, stop: float | None = None) -> float:
        """``hand JOINT ANGLE``: the hand takes ``joint`` to ``degrees`` (the simulator's joint
        angle) — or pushes it past its hard stop at ``stop`` [°] — and this returns once the
        simulator's shaft is there and still (two readings in a row within :data:`STILL`):
        its angle [rad]."""
        self.type(f"hand {joint} {degrees:.3f}deg")
        self.wait(rf"^hand on {joint}: ")
        shaft = DIRECTION[joint] * math.radians(degrees if stop is None else stop)
        last = [math.inf]

        def there() -> float | None:
            position = self.readings()[IDS[joint]].position
            still = abs(position - last[0]) < STILL
            last[0] = position
            return position if still and abs(position - shaft) < AT else None

        return wait_for(f"the hand takes {joint} to {degrees:g}°", there, timeout=30.0)

    def release(self, joint: str) -> None:
        """``release JOINT``: the hand off."""
        self.type(f"release {joint}")
        self.wait(rf"^released {joint}$")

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


def calibrate(config: Path, tmp: Path, *args: str) -> Typed:
    return Typed([sys.executable, "-m", "motiond.daemon.cli", "calibrate", str(config), *args],
                 env={"XDG_STATE_HOME": str(tmp / "state")})  # fmt: skip


def zero_and_direction(bag: BagOfServos, run: Typed, joint: str) -> float:
    """The person at calibrate's first two prompts for ``joint``: its zero pose (``ZERO``),
    then 20° in its positive direction; the shaft angle [rad] the zero was held at."""
    run.wait(rf"Move {joint} to its zero pose, then press Enter $", SETUP_TIMEOUT)
    zero = bag.hand(joint, ZERO[joint])
    run.type("")
    run.wait(rf"Move {joint} a little in its positive direction \(at least 5°\), then press "
             "Enter $", SETUP_TIMEOUT)  # fmt: skip
    bag.hand(joint, ZERO[joint] + 20.0)
    run.type("")
    return zero


def whole_range(bag: BagOfServos, run: Typed, joint: str) -> None:
    """The person at calibrate's third prompt: ``joint`` to both hard stops, back to zero."""
    run.wait(rf"Move {joint} through its whole range, to both ends, then press Enter $",
             SETUP_TIMEOUT)  # fmt: skip
    end = STOPS[joint]
    bag.hand(joint, -end - 10.0, stop=-end)  # the hand pushes on the stop
    bag.hand(joint, end + 10.0, stop=end)
    bag.hand(joint, ZERO[joint])
    run.type("")


def connect_alone(bag: BagOfServos, run: Typed, joint: str, before: str | None) -> None:
    """At the prompt for ``joint``: the previous servo out, this one in, Enter."""
    run.wait(rf"connect only the {joint} servo \(XL330-M288, will become ID \d at 1000000 "
             r"bit/s\), then press Enter ", SETUP_TIMEOUT)  # fmt: skip
    if before is not None:
        bag.hands(f"unplug {before}")
    bag.hands(f"plug {joint}")
    run.type("")


def test_from_a_bag_of_factory_servos_to_a_calibrated_lamp_that_hops(
    bag: BagOfServos, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))  # the daemon's too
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
    # All four daisy-chained, torque off: calibrate by hand, every joint (README: lines on
    # stdin, the hand on the simulator's).
    bag.hands("plug all")
    run = calibrate(config, tmp_path)
    zeros: dict[str, float] = {}
    try:
        for joint in JOINTS:
            run.wait(rf"^— {joint} —$", SETUP_TIMEOUT)
            zeros[joint] = zero_and_direction(bag, run, joint)
            whole_range(bag, run, joint)
        path = Path(run.wait(r"^calibration written to (\S+); `motiond --config .+` uses it$",
                             SETUP_TIMEOUT).group(1))  # fmt: skip
        assert run.exit_code() == 0, run.text
    finally:
        run.close()
    assert path == tmp_path / "state" / "motiond" / f"{name}.calibration.yaml"
    first = path.read_text(encoding="utf-8")
    written = yaml.safe_load(first)
    assert (written["rig"], written["method"], list(written["joints"])) == (
        name,
        "hand",
        list(JOINTS),
    )
    for joint in JOINTS:
        got = written["joints"][joint]
        z, end = math.radians(ZERO[joint]), math.radians(STOPS[joint])
        assert got["offset"] == pytest.approx(zeros[joint], abs=READ), joint  # where it was held
        assert got["offset"] == pytest.approx(DIRECTION[joint] * z, abs=AT), joint
        assert got["direction"] == DIRECTION[joint], joint
        assert got["range"] == pytest.approx([-end - z, end - z], abs=2 * AT), joint  # stops
        assert (got["servo"]["id"], got["servo"]["model"]) == (IDS[joint], "XL330-M288"), joint
    # The guided way, for the head: zero and direction by hand, the range by the servo itself.
    run = calibrate(config, tmp_path, "--guided", "--joint", "head")
    try:
        zeros["head"] = zero_and_direction(bag, run, "head")
        run.wait(r"Let go of head and keep clear: it moves by itself to both ends under 30% "
                 r"torque; press Enter $", SETUP_TIMEOUT)  # fmt: skip
        bag.release("head")
        run.type("")
        run.wait(r"^calibration written to ", SETUP_TIMEOUT)
        assert run.exit_code() == 0, run.text
    finally:
        run.close()
    assert path.with_name(path.name + ".prev").read_text(encoding="utf-8") == first
    written = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert written["method"] == "guided"
    assert list(written["joints"]) == list(JOINTS)  # the other joints kept
    head, z, end = written["joints"]["head"], math.radians(ZERO["head"]), math.radians(100.0)
    assert head["offset"] == pytest.approx(zeros["head"], abs=READ)
    assert head["range"] == pytest.approx([-end - z, end - z], abs=2 * AT)
    offsets = {j: float(written["joints"][j]["offset"]) for j in JOINTS}
    bag.hand("head", ZERO["head"])  # the person holds the lamp until the servos do
    # The real daemon on the pty with that calibration: every servo armed at the config's ID,
    # the joints' positions in the calibrated frame.
    daemon = Daemon(config, tmp_path)
    try:
        daemon.wait_ready(SETUP_TIMEOUT)
        header = daemon.wait_printed("joint ")
        rows = {line.split()[0]: line.split() for line in daemon.output[header + 1 : header + 5]}
        assert {j: rows[j][1:4] for j in JOINTS} == {
            j: ["main", str(i), "XL330-M288"] for i, j in enumerate(JOINTS, start=1)
        }, daemon.text
        for joint in JOINTS:
            bag.release(joint)
        readings = bag.readings()
        assert all(r.torque and r.model == "xl330_m288" for r in readings.values()), readings

        seen: dict[str, object] = {}

        def calibrated_frame() -> dict[str, float] | None:
            """The joints the daemon reports, once the lamp is at rest in the servos' hold
            (the feedforward fades in over 1 s) and they are the shafts' in the file's frame:
            direction · (shaft − offset)."""
            before = bag.readings()
            with daemon.client() as client:
                joints = client.status().model_dump(mode="json")["joints"]
            after = bag.readings()
            seen.update(daemon=joints, shafts={j: after[IDS[j]].position for j in JOINTS})
            for joint in JOINTS:
                shaft = after[IDS[joint]].position
                if abs(shaft - before[IDS[joint]].position) > STILL:
                    return None  # still moving
                expected = DIRECTION[joint] * (shaft - offsets[joint])
                if (
                    joints[joint]["status"] != "ok"
                    or abs(joints[joint]["position"] - expected) > READ
                ):
                    return None
            return {j: joints[j]["position"] for j in JOINTS}

        wait_for("the daemon's joints in the calibrated frame", calibrated_frame, timeout=30.0,
                 describe=lambda: seen)  # fmt: skip
        ctl = Motionctl(daemon.socket)
        goto = ctl("goto", *(f"{j}=0" for j in JOINTS), "--duration", "2", "--wait", "30s",
                   timeout=60.0)  # fmt: skip
        assert goto.code == 0, goto.err
        readings = bag.readings()
        for joint in JOINTS:  # every shaft at its calibrated zero
            shaft = readings[IDS[joint]].position
            assert shaft == pytest.approx(offsets[joint], abs=HELD), (joint, math.degrees(shaft))
        hop = ctl("event", "hop", "--wait", timeout=90.0)
        assert hop.code == 0, hop.err
        assert re.search(r"^motion \d+ hop: finished", hop.out, re.MULTILINE), hop.out
        faults = ctl("faults")
        assert faults.out.startswith("no active faults"), faults.out
        with daemon.client() as client:
            status = client.status().model_dump(mode="json")
        assert all(j["status"] == "ok" for j in status["joints"].values()), status["joints"]
        assert status["state"] == "running"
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
