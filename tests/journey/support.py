"""What a user runs, as processes: ``motiond sim`` serving a rig's buses on pseudo-terminals,
the real ``motiond`` on those ptys in real time, and ``motionctl`` for each command.

Nothing here reaches into a process: the simulator is read through its command line (stdin
``status``, one line per servo; faults typed as the user types them), the daemon through its
``$NOTIFY_SOCKET`` (``READY=1``, as systemd sees it), its printed output and its API, and each
``motionctl`` command through its printed output and exit code.  Waiting is on events with a
deadline (a line, a datagram, a status that holds), never a fixed sleep.
"""

from __future__ import annotations

import math
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence, Sized
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml

from motiond.daemon.client import Client, ClientError
from motiond.daemon.rigs import bundled_configs

__all__ = [
    "READY_TIMEOUT",
    "Daemon",
    "Motionctl",
    "Result",
    "ServoReading",
    "Simulator",
    "journey_config",
    "luxo_head_position",
    "rig_pair",
    "wait_for",
]

READY_TIMEOUT = 60.0  # [s] start-up on a shared 2-core host: imports, bring-up, API
ANSWER_TIMEOUT = 10.0  # [s] for one line from the simulator, one motionctl command
PYTHON_ENV = {"PYTHONUNBUFFERED": "1"}

T = TypeVar("T")

# Bring-up over a pty failed in most starts at this revision (issue 11: "did not answer ping …
# within 1.21 ms", "corrupt status packet"): until the drivers' start-up honours the bus
# timeout and matches replies to requests, the suite widens the adapter latency to 20 ms and
# runs the loop at normal priority (as tests/daemon/test_exit_signals.py does).  This is the
# one switch; set it False to run the bundled settings unchanged.
BRING_UP_WORKAROUND = False


def journey_config(rig: str, ports: Mapping[str, str], tmp: Path) -> Path:
    """The bundled ``rig`` config as a user edits it for the simulator's ptys: each bus's
    ``port:`` set to the path ``motiond sim`` printed, the API socket in ``tmp``.  Returns the
    written file.

    This is the only place the journey suite changes a bundled config beyond the port.
    """
    data = yaml.safe_load(bundled_configs()[rig].read_text(encoding="utf-8"))
    data["name"] = f"{data['name']}-journey"
    for name, bus in data["buses"].items():
        bus["port"] = ports[name]
        if BRING_UP_WORKAROUND:
            bus["latency"] = "20 ms"
    if BRING_UP_WORKAROUND:
        data["loop"]["priority"] = 0
    data["api"] = {"socket": str(tmp / "api.sock")}
    path = tmp / f"{rig}-journey.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


# --- the simulator ---------------------------------------------------------------------------

_SERVO_LINE = re.compile(
    r"^(?P<bus>\S+) id (?P<id>\d+) (?P<model>\S+): torque (?P<torque>on|off), "
    r"position (?P<position>[-+0-9.]+) rad, current (?P<current>[-+0-9.]+) A, "
    r"(?P<temperature>[-+0-9.]+) °C, (?P<voltage>[-+0-9.]+) V, "
    r"hardware error 0x(?P<error>[0-9a-f]+)(?P<tripped>, bus watchdog tripped)?$"
)


@dataclass(frozen=True)
class ServoReading:
    """One servo as ``motiond sim``'s ``status`` prints it (the servo's own registers and
    shaft, not what the daemon believes)."""

    bus: str
    id: int
    model: str
    torque: bool
    position: float  # [rad] shaft angle
    current: float  # [A]
    temperature: float  # [°C]
    voltage: float  # [V]
    hardware_error: int  # Hardware Error Status bits
    watchdog_tripped: bool

    @classmethod
    def parse(cls, line: str) -> ServoReading | None:
        """The reading on ``line``, or None if it is not a servo status line."""
        m = _SERVO_LINE.match(line)
        if m is None:
            return None
        return cls(
            bus=m["bus"],
            id=int(m["id"]),
            model=m["model"],
            torque=m["torque"] == "on",
            position=float(m["position"]),
            current=float(m["current"]),
            temperature=float(m["temperature"]),
            voltage=float(m["voltage"]),
            hardware_error=int(m["error"], 16),
            watchdog_tripped=m["tripped"] is not None,
        )


SIM_PRIORITY = 49  # SCHED_FIFO, one below the daemon's loop (loop.priority: auto → 50)


def _as_hardware(pid: int) -> None:
    """Give every thread of the simulator's process real-time priority where permitted.

    The servos it stands for are hardware with their own processors: they answer on time
    whatever else this host runs.  At normal priority a loaded CI host delays the simulator's
    replies past the bus ``timeout`` and the daemon — correctly — reports stale joints, which
    would make the journey a measurement of the host instead of the product.  Without the
    permission (no CAP_SYS_NICE) the simulator runs at normal priority, as before.
    """
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            os.sched_setscheduler(int(task), os.SCHED_FIFO, os.sched_param(SIM_PRIORITY))
    except (PermissionError, FileNotFoundError, ProcessLookupError):
        pass


class Simulator:
    """A ``motiond sim CONFIG`` process: its buses' ptys (behind symlinks in ``tmp``, like a
    udev rule's ``/dev/motiond-luxo``, so a simulated unplug and replug keeps the path) and its
    command line on stdin/stdout."""

    def __init__(self, rig: str, tmp: Path, faults: Sequence[str] = ()) -> None:
        self.rig = rig
        links = tmp / "sim-links"
        links.mkdir(exist_ok=True)
        command = [sys.executable, "-m", "motiond.daemon.cli", "sim", rig, "--link-dir", str(links)]
        for fault in faults:
            command += ["--fault", fault]
        self.proc = subprocess.Popen(
            command,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, **PYTHON_ENV},
        )
        self._lines: queue.Queue[str | None] = queue.Queue()
        self.other: list[str] = []  # lines that were not answers (replugs, …)
        threading.Thread(target=self._read, name="sim-stdout", daemon=True).start()
        self.ports: dict[str, str] = {}
        config = yaml.safe_load(bundled_configs()[rig].read_text(encoding="utf-8"))
        self.servos = len(config["servos"])
        while True:
            line = self._next(READY_TIMEOUT)
            if line.startswith("bus "):  # bus main: /dev/pts/3 (link /tmp/…/main)
                name, _, rest = line[4:].partition(": ")
                m = re.search(r"\(link (.+)\)$", rest)
                assert m is not None, line
                self.ports[name] = m.group(1)
            elif line.startswith("physics:"):
                break
        _as_hardware(self.proc.pid)

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._lines.put(line.rstrip("\n"))
        self._lines.put(None)

    def _next(self, timeout: float = ANSWER_TIMEOUT) -> str:
        try:
            line = self._lines.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"motiond sim said nothing for {timeout:g} s") from None
        if line is None:
            err = self.proc.stderr.read() if self.proc.stderr is not None else ""
            raise AssertionError(f"motiond sim exited ({self.proc.wait()}): {err}")
        return line

    def _send(self, text: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def readings(self) -> list[ServoReading]:
        """Every simulated servo's registers and shaft now, one per servo in the simulator's
        order (``status`` on stdin); two servos answering to one ID (``duplicate_id``) are two
        readings with that ID."""
        self._send("status")
        readings: list[ServoReading] = []
        while len(readings) < self.servos:
            line = self._next()
            reading = ServoReading.parse(line)
            if reading is None:
                self.other.append(line)
            else:
                readings.append(reading)
        return readings

    def status(self) -> dict[int, ServoReading]:
        """Every servo's registers and shaft now, by ID (``status`` on stdin)."""
        return {reading.id: reading for reading in self.readings()}

    def inject(self, fault: str) -> None:
        """Type ``fault`` (``silent 4 for=0.5``) on the simulator's command line; returns once
        it acknowledged it (``fault: …``)."""
        self._send(fault)
        while True:
            line = self._next()
            if line == f"fault: {fault}":
                return
            if line.startswith("error:"):
                raise AssertionError(f"motiond sim refused {fault!r}: {line}")
            self.other.append(line)

    def help(self) -> str:
        """What ``help`` prints."""
        self._send("help")
        while True:
            line = self._next()
            if line.startswith("commands:"):
                return line
            self.other.append(line)

    def close(self) -> None:
        """``quit``, then wait for the process."""
        if self.proc.poll() is None:
            try:
                self._send("quit")
                self.proc.wait(timeout=30)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(timeout=30)
        for stream in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            if stream is not None:
                stream.close()


# --- the daemon ------------------------------------------------------------------------------


class Daemon:
    """A ``motiond --config FILE [EXTRA…]`` process started as systemd starts it: our own
    ``$NOTIFY_SOCKET``, stdout and stderr to a pipe (not a terminal).  ``extra``: more of the
    command line (``--sim``: the simulated bus in the daemon's own process)."""

    def __init__(self, config: Path, tmp: Path, extra: Sequence[str] = ()) -> None:
        self.config = config
        self.socket = tmp / "api.sock"
        notify_path = tmp / "notify"
        notify_path.unlink(missing_ok=True)
        self._notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._notify.bind(str(notify_path))
        self.notifications: list[str] = []
        self.output: list[str] = []  # every line it printed, in order
        self._printed = threading.Condition()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "motiond.daemon.cli", "--config", str(config), *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, **PYTHON_ENV, "NOTIFY_SOCKET": str(notify_path)},
        )
        self._reader = threading.Thread(target=self._read, name="motiond-stdout", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._printed:
                self.output.append(line.rstrip("\n"))
                self._printed.notify_all()

    def wait_printed(self, text: str, timeout: float = ANSWER_TIMEOUT) -> int:
        """The index in :attr:`output` of the first line containing ``text``, once printed."""
        with self._printed:
            found = self._printed.wait_for(
                lambda: next((i for i, line in enumerate(self.output) if text in line), None),
                timeout,
            )
        if found is None:
            raise AssertionError(
                f"motiond did not print {text!r} within {timeout:g} s:\n{self.text}"
            )
        return found

    def wait_ready(self, timeout: float = READY_TIMEOUT) -> None:
        """Until ``READY=1`` arrives on our notify socket; fails with the daemon's output if it
        exits or stays silent."""
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                self.kill()
                raise AssertionError(f"motiond sent no READY=1 within {timeout:g} s:\n{self.text}")
            self._notify.settimeout(min(left, 0.5))
            try:
                message = self._notify.recv(4096).decode()
            except TimeoutError:
                if self.proc.poll() is not None:
                    self._reader.join(5)
                    raise AssertionError(
                        f"motiond exited with {self.proc.returncode} before READY=1:\n{self.text}"
                    ) from None
                continue
            self.notifications.append(message)
            if "READY=1" in message.split("\n"):
                return

    @property
    def text(self) -> str:
        """Everything it printed so far."""
        return "\n".join(self.output)

    def wait_exit(self, timeout: float = 60.0) -> int:
        """Its exit code, once it exited (and its output is read to the end)."""
        code = self.proc.wait(timeout=timeout)
        self._reader.join(10)
        return code

    def signal(self, sig: signal.Signals) -> None:
        """Send ``sig`` to the process."""
        self.proc.send_signal(sig)

    def kill(self) -> None:
        """SIGKILL if still running."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=30)

    def close(self) -> None:
        """SIGTERM (its park sequence) if still running, SIGKILL after 30 s; release the
        notify socket."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.kill()
        self._reader.join(10)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self._notify.close()

    def client(self) -> Client:
        """A Python client on its API socket (for polling; user commands go via motionctl)."""
        return Client(self.socket, timeout=ANSWER_TIMEOUT)


@dataclass(frozen=True)
class Result:
    """One ``motionctl`` run."""

    code: int
    out: str
    err: str


class Motionctl:
    """``motionctl --socket PATH …`` as a subprocess: what a user types and sees."""

    def __init__(self, socket_path: Path) -> None:
        self.socket = socket_path

    def command(self, *args: str) -> list[str]:
        """The full command line for ``args``."""
        ctl = [sys.executable, "-m", "motiond.daemon.motionctl"]
        return [*ctl, "--socket", str(self.socket), *args]

    def __call__(self, *args: str, timeout: float = 30.0) -> Result:
        """Run ``motionctl args…`` to completion."""
        done = subprocess.run(
            self.command(*args),
            capture_output=True,
            text=True,
            timeout=timeout,
            env={**os.environ, **PYTHON_ENV},
            check=False,
        )
        return Result(done.returncode, done.stdout, done.stderr)

    def popen(self, *args: str) -> subprocess.Popen[str]:
        """Start ``motionctl args…`` (for ``watch``)."""
        return subprocess.Popen(
            self.command(*args),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, **PYTHON_ENV},
        )


# --- waiting ---------------------------------------------------------------------------------


def wait_for(
    what: str,
    probe: Callable[[], T | None],
    timeout: float = 15.0,
    every: float = 0.05,
    describe: Callable[[], object] | None = None,
) -> T:
    """Poll ``probe`` until it returns something other than None, False or empty; that value.

    Fails after ``timeout`` [s] with ``what`` and the last value seen.  ``every`` [s] is the
    polling period (a poll, not a wait for the thing to happen).
    """
    end = time.monotonic() + timeout
    last: object = None
    while True:
        try:
            value = probe()
        except ClientError as exc:  # e.g. the daemon busy rebooting a servo: try again
            value, last = None, exc
        empty = isinstance(value, Sized) and not value
        if value is not None and value is not False and not empty:
            return value
        if value is not None:
            last = value
        if time.monotonic() > end:
            more = f"; {describe()!r}" if describe is not None else ""
            raise AssertionError(f"{what}: not within {timeout:g} s (last: {last!r}{more})")
        time.sleep(every)


def luxo_head_position(shaft: Mapping[int, float]) -> tuple[float, float, float]:
    """The origin of Luxo's ``head`` frame [m] from the servos' shaft angles [rad] by ID, in
    closed form from luxo.yaml's modified DH parameters (base_yaw d = 0.03; shoulder α = −90°,
    θ = −90°: q = 0 upright, + leaning forward; elbow and head a = 0.15; elbow direction −1,
    no offsets; the virtual base at 0): the shoulder–elbow chain is planar, r = 0.15 (sin q2 +
    sin(q2 + q3)), z = 0.03 + 0.15 (cos q2 + cos(q2 + q3)), turned by the base yaw.  An oracle
    independent of motiond's kinematics."""
    yaw, q2, q3 = shaft[1], shaft[2], -shaft[3]
    r = 0.15 * (math.sin(q2) + math.sin(q2 + q3))
    z = 0.03 + 0.15 * (math.cos(q2) + math.cos(q2 + q3))
    return (r * math.cos(yaw), r * math.sin(yaw), z)


# --- a rig: the two processes ----------------------------------------------------------------


@dataclass
class DaemonRig:
    """A running daemon and motionctl pointed at it."""

    daemon: Daemon
    ctl: Motionctl

    def status(self) -> dict[str, Any]:
        """``GET /v1/status`` (the same snapshot ``motionctl --json status`` prints)."""
        with self.daemon.client() as c:
            return c.status().model_dump(mode="json")

    def log(self, since: int = 0) -> list[dict[str, Any]]:
        """The daemon's event log entries after sequence number ``since``."""
        with self.daemon.client() as c:
            entries: list[dict[str, Any]] = c.log(since=since)["entries"]
            return entries

    def last_seq(self) -> int:
        """The newest event log sequence number (0 if none)."""
        entries = self.log()
        return int(entries[-1]["seq"]) if entries else 0


@dataclass
class RigPair(DaemonRig):
    """A simulator, the daemon on its ptys, and motionctl pointed at the daemon."""

    sim: Simulator


@contextmanager
def rig_pair(rig: str, tmp: Path, sim_faults: Sequence[str] = ()) -> Iterator[RigPair]:
    """``motiond sim RIG`` and ``motiond --config`` on its ptys, up to READY=1; both ended
    afterwards (the daemon by SIGTERM if still running, the simulator by ``quit``)."""
    sim = Simulator(rig, tmp, sim_faults)
    daemon: Daemon | None = None
    try:
        daemon = Daemon(journey_config(rig, sim.ports, tmp), tmp)
        daemon.wait_ready()
        yield RigPair(daemon, Motionctl(daemon.socket), sim)
    finally:
        if daemon is not None:
            daemon.close()
        sim.close()
