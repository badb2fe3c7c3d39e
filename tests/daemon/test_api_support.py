"""A small, real in-memory :class:`RigService` (the fake at the seam) and a served API for the
API, client and motionctl tests. No tests here.

The fake behaves like the control loop as clients see it: it keeps joint positions, torque and
e-stop state, runs a two-state behaviour network (``idle`` ↔ ``nodding``), answers every command
through its future at its next "tick", and keeps a bounded event log. With ``hold = True`` the
futures stay pending until :meth:`FakeRig.tick` (a loop that is late or stuck).
"""

from __future__ import annotations

import math
import shutil
import tempfile
import threading
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import Future
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

from motiond.daemon.api import ApiServer, ApiSettings
from motiond.daemon.service import (
    ClipPlay,
    Command,
    CommandOutcome,
    EStop,
    EventLogEntry,
    Goto,
    JointInfo,
    Pose,
    Reset,
    RigInfo,
    SendEvent,
    Shutdown,
    Stop,
    Torque,
)
from motiond.daemon.telemetry import ActiveFault, EsmState, JointState, LoopTiming, Status

__all__ = ["TOKEN", "FakeRig", "serving", "short_tmp"]

TOKEN = "s3cret-token-for-tests-0123456789"

INFO = RigInfo(
    name="testrig",
    rate_hz=100.0,
    joints=(
        JointInfo("shoulder", -1.5, 1.5, 3.0),
        JointInfo("elbow", -2.0, 2.0, 3.0),
        JointInfo("slide", 0.0, 0.1, 0.2, kind="prismatic"),
    ),
    frames=("head",),
    clips=("hop", "nod"),
    events=("nod", "done", "look"),
)


class FakeRig:
    """An in-memory rig behind the :class:`RigService` seam.

    Args:
        log_size: event log entries retained (older ones are dropped, like the loop's).
    """

    def __init__(self, log_size: int = 64) -> None:
        self._lock = threading.Lock()
        self.positions = {j.name: 0.0 for j in INFO.joints}
        self.torque = {j.name: True for j in INFO.joints}
        self.estop = False
        self.shutting_down = False
        self.state = "idle"
        self.faults: list[ActiveFault] = []
        self.tick_count = 0
        self.commands: list[Command] = []
        self.hold = False
        self.submitted = threading.Event()
        self._pending: list[tuple[Command, Future[CommandOutcome]]] = []
        self._log: deque[EventLogEntry] = deque(maxlen=log_size)
        self._seq = 0

    # --- RigService ---------------------------------------------------------------------------

    def info(self) -> RigInfo:
        return INFO

    def snapshot(self) -> Status:
        with self._lock:
            joints = {
                name: JointState(
                    position=q,
                    velocity=0.0,
                    effort=0.01 * q,
                    goal=q,
                    reference=q,
                    feedforward=0.0,
                    # the slide's servo has no thermometer: not a number, published as null
                    temperature=math.nan if name == "slide" else 31.5,
                    voltage=5.0,
                    age=0.004,
                    status="ok" if self.torque[name] else "off",
                    derate=1.0,
                )
                for name, q in self.positions.items()
            }
            return Status(
                rig=INFO.name,
                tick=self.tick_count,
                time=self.tick_count / INFO.rate_hz,
                state="estop" if self.estop else "running",
                estop=self.estop,
                torque=any(self.torque.values()),
                joints=joints,
                esm=EsmState(tick=self.tick_count, states={"lamp": self.state}, variables={}),
                faults=list(self.faults),
                timing=LoopTiming(
                    ticks=self.tick_count, period_ms=10.0, achieved_rate_hz=INFO.rate_hz
                ),
            )

    def submit(self, command: Command) -> Future[CommandOutcome]:
        future: Future[CommandOutcome] = Future()
        with self._lock:
            self.commands.append(command)
            self._pending.append((command, future))
            hold = self.hold
        self.submitted.set()
        if not hold:
            self.tick()
        return future

    def events_since(self, seq: int) -> tuple[int, Sequence[EventLogEntry]]:
        with self._lock:
            return self._seq, tuple(e for e in self._log if e.seq > seq)

    def diagram(self, fmt: Literal["mermaid", "dot"]) -> str:
        if fmt == "mermaid":
            return "stateDiagram-v2\n    [*] --> idle\n    idle --> nodding: nod\n"
        return 'digraph lamp {\n  idle -> nodding [label="nod"];\n}\n'

    # --- the fake loop --------------------------------------------------------------------------

    def tick(self) -> None:
        """One loop tick: decide every pending command."""
        with self._lock:
            self.tick_count += 1
            pending, self._pending = self._pending, []
            outcomes = [(f, self._apply(c)) for c, f in pending]
        for future, outcome in outcomes:
            future.set_result(outcome)

    def raise_fault(self, joint: str, kind: str, message: str) -> int:
        """A driver fault on ``joint`` (as the loop would log it; the joint is disabled until
        a reset); returns its seq."""
        with self._lock:
            self.faults.append(ActiveFault(joint=joint, status="disabled", servo_id=1, bus="main"))
            return self._append("fault", {"joint": joint, "kind": kind, "message": message})

    def _append(self, kind: str, data: Mapping[str, Any]) -> int:
        self._seq += 1
        self._log.append(
            EventLogEntry(self._seq, self.tick_count, self.tick_count / 100, kind, data)
        )
        return self._seq

    def _transition(self, destination: str, event: str) -> None:
        data = {"machine": "lamp", "source": self.state, "destination": destination}
        self._append("transition", {**data, "event": event})
        self.state = destination

    def _apply(self, command: Command) -> CommandOutcome:
        t = self.tick_count
        if self.estop and not isinstance(command, (Reset, EStop, Stop)):
            return CommandOutcome(False, "e-stopped: send reset first", t)
        if isinstance(command, SendEvent):
            if command.label == "look":
                return CommandOutcome(True, "", t)
            allowed = {"idle": "nod", "nodding": "done"}[self.state]
            if command.label != allowed:
                return CommandOutcome(False, f"not accepted in states: lamp={self.state}", t)
            self._transition("nodding" if self.state == "idle" else "idle", command.label)
            return CommandOutcome(True, "", t)
        if isinstance(command, Goto):
            off = [n for n in command.positions if not self.torque[n]]
            if off:
                return CommandOutcome(False, f"torque is off on {', '.join(off)}", t)
            self.positions.update(command.positions)
            duration = command.duration if command.duration is not None else 0.5
            self._append("motion", {"motion": "goto", "event": "started"})
            return CommandOutcome(True, "", t, {"duration": duration})
        if isinstance(command, Pose):
            return CommandOutcome(True, "", t, {"frame": command.frame, "ik_error": 1e-6})
        if isinstance(command, ClipPlay):
            return CommandOutcome(True, "", t, {"duration": 1.2 / command.speed})
        if isinstance(command, Torque):
            for name in command.joints or tuple(self.torque):
                self.torque[name] = command.enable
            return CommandOutcome(True, "", t)
        if isinstance(command, Stop):
            return CommandOutcome(True, "holding", t)
        if isinstance(command, Shutdown):
            self.shutting_down = True
            return CommandOutcome(True, "parking, then torque off", t)
        if isinstance(command, EStop):
            self.estop = True
            self.torque = dict.fromkeys(self.torque, False)
            self._append("estop", {"source": "api"})
            return CommandOutcome(True, "torque off", t)
        # Reset
        self.estop = False
        for fault in self.faults:
            self._append("fault_cleared", {"joint": fault.joint})
        self.faults.clear()
        return CommandOutcome(True, "", t)


@contextmanager
def short_tmp() -> Iterator[Path]:
    """A short temporary directory (a Unix socket path must fit in 107 bytes)."""
    path = Path(tempfile.mkdtemp(prefix="mtd-"))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


@contextmanager
def serving(rig: FakeRig, **settings: Any) -> Iterator[ApiServer]:
    """The API of ``rig`` served on a Unix socket in a short temporary directory (and TCP with
    ``host=``/``port=``), started and listening, stopped afterwards."""
    with short_tmp() as tmp:
        server = ApiServer(rig, ApiSettings(socket=tmp / "rig.sock", **settings))
        server.start()
        try:
            yield server
        finally:
            server.stop()
