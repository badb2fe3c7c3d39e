"""A daemon on the simulator whose loop ticks exactly when a command waits for its answer.

For fuzzing the API deterministically: the API's own app stack (browser guard, body limits,
FastAPI app — :func:`motiond.daemon.api.server.listener_apps`) over the daemon's real
:class:`LoopService`, control loop, drivers and simulated servos (Luxo, virtual time). The only
difference from the daemon is *when* the loop ticks: inside :meth:`LockstepService.submit`,
until the command is decided, instead of every 5 ms on a thread of its own. So the same requests
always meet the same rig state, and between two requests the rig stands still: its state before
and after a refused request can be compared value for value.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import Literal

from starlette.types import ASGIApp

from motiond.daemon.api.server import ApiSettings, listener_apps
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.behaviour_live import BehaviourLive
from motiond.daemon.control_loop import ControlLoop, LoopPhase
from motiond.daemon.loop_service import LoopService
from motiond.daemon.rig_views import RigViews
from motiond.daemon.runner import rig_info
from motiond.daemon.scheduler import TickScheduler
from motiond.daemon.service import Command, CommandOutcome, EventLogEntry, RigInfo
from motiond.daemon.telemetry import MotionRecord, Status
from tests.daemon.rig_support import load
from tests.daemon.sim_support import SimRig, without_feedforward

__all__ = ["DECIDE_TICKS", "LockstepDaemon", "LockstepService"]

START = {1: 0.2, 2: -0.3, 3: 0.4, 4: 0.1}  # Luxo's shaft angles at power-up [rad]

DECIDE_TICKS = 20
"""Most ticks a command may take to be decided (the loop answers at the next tick: 1)."""


class LockstepDaemon:
    """Luxo's four servos on the simulator (no lamp to lift: feedforward off), its behaviour
    network and the daemon's mailbox; the loop is stepped by :meth:`step`."""

    def __init__(self) -> None:
        self.sim = SimRig(without_feedforward(load("luxo")), START)
        self.loop: ControlLoop
        self.scheduler: TickScheduler
        self.loop, self.scheduler = self.sim.bring_up()
        behaviour = load_behaviour(self.sim.rig)
        self.mailbox = LoopService(rig_info(self.sim.rig, behaviour), lambda fmt: f"{fmt}\n")
        self.loop.attach_behaviour(behaviour)
        self.mailbox.attach_behaviour_history(self.loop.network.history)  # as the daemon does
        self.mailbox.attach_rig_views(RigViews(self.sim.rig, behaviour))  # as runner.run does
        self.loop.publish = self.mailbox.publish
        self.loop.take_commands = self.mailbox.take_commands
        self.loop.log_event = self.mailbox.log
        self.service = LockstepService(self)
        self.step(10)

    def step(self, ticks: int = 1) -> None:
        """Run ``ticks`` ticks (virtual time: each moves the clock one period)."""
        for _ in range(ticks):
            self.loop.tick(self.scheduler.wait())

    @property
    def running(self) -> bool:
        """The loop has not stopped (it would still be serving)."""
        return self.loop.state.phase is not LoopPhase.STOPPED

    def apps(self, settings: ApiSettings | None = None) -> tuple[ASGIApp, ASGIApp]:
        """The (Unix socket, TCP) app stacks the daemon's API server serves."""
        return listener_apps(self.service, settings or ApiSettings(socket=None, host="127.0.0.1"))

    def servo_registers(self) -> dict[int, tuple[bool, int]]:
        """Each simulated servo's Torque Enable and Goal Position [ticks], read from its control
        table (the oracle of what reached the rig)."""
        out: dict[int, tuple[bool, int]] = {}
        for line in self.sim.lines.values():
            for servo in line.servos:
                out[servo.id] = (servo.torque_on, servo.table.get(servo.names.goal_position))
        return out


class LockstepService:
    """:class:`LoopService` whose :meth:`submit` runs the loop until the command is decided.

    Everything else is forwarded unchanged, ``motion`` (``GET /v1/motions/{id}``) included.
    """

    def __init__(self, daemon: LockstepDaemon) -> None:
        self._daemon = daemon
        self._inner = daemon.mailbox
        self.ticks_run = 0
        self.max_ticks = DECIDE_TICKS

    def rebind(self, daemon: LockstepDaemon) -> None:
        """Serve ``daemon`` from now on (an app stack built on this service keeps working: a
        fuzzer starts each example from a fresh daemon without rebuilding its schema)."""
        self._daemon = daemon
        self._inner = daemon.mailbox

    def info(self) -> RigInfo:
        return self._inner.info()

    def snapshot(self) -> Status:
        return self._inner.snapshot()

    def submit(self, command: Command) -> Future[CommandOutcome]:
        future = self._inner.submit(command)
        for _ in range(self.max_ticks):
            if future.done() or not self._daemon.running:
                break
            self._daemon.step()
            self.ticks_run += 1
        return future

    def events_since(self, seq: int) -> tuple[int, Sequence[EventLogEntry]]:
        return self._inner.events_since(seq)

    def motion(self, motion_id: int) -> MotionRecord | None:
        return self._inner.motion(motion_id)

    def diagram(self, fmt: Literal["mermaid", "dot"]) -> str:
        return self._inner.diagram(fmt)

    def behaviour_live(self, last: int = 20) -> BehaviourLive | None:
        return self._inner.behaviour_live(last)

    def rig_views(self) -> RigViews | None:
        return self._inner.rig_views()

    def add_publish_listener(self, listener: Callable[[], None]) -> Callable[[], None]:
        return self._inner.add_publish_listener(listener)
