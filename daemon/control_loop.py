"""One control tick: read → faults → commands → behaviour → motions → feedforward → safety →
write → publish.

:class:`ControlLoop` owns the rig while the daemon runs.  It is driven from outside, one
:meth:`ControlLoop.tick` per release of the :class:`~motiond.daemon.scheduler.TickScheduler`,
so tests step it in virtual time and the runner drives it in real time with the same code.

The loop is its state — :class:`~motiond.daemon.loop_state.LoopState`, plain data allocated
once — and stage objects over it, composed here in the order :meth:`ControlLoop._tick` runs
them; each stage gets the state and the other parts it calls in its constructor, and declares
which fields of the state it reads and writes:

* :class:`~motiond.daemon.loop_read.ReadStage` — the buses' readings gathered in joint space;
* :class:`~motiond.daemon.loop_faults.FaultStage` — faults (joints, supply, ports) and the
  reactions (reboot and re-arm, disable, e-stop), the write guard's reaction, lost buses;
* :class:`~motiond.daemon.loop_commands.CommandStage` — the API's commands;
* :class:`~motiond.daemon.loop_behaviour.BehaviourStage` — the behaviour network's step and
  the dispatch of its outputs;
* :class:`~motiond.daemon.loop_teach.TeachStage` — teaching by demonstration: the taught
  joints limp or compliant under the hand, their positions recorded;
* :class:`~motiond.daemon.loop_motions.MotionStage` — the active motions: start, sample,
  finish, cancel; :class:`~motiond.daemon.loop_cartesian.CartesianTargets` — Cartesian
  targets through IK;
* :class:`~motiond.daemon.loop_model.FeedforwardStage` — τ_ff at the reference;
* :class:`~motiond.daemon.loop_safety.SafetyStage` — the command shaped by derating and limits;
* the write (the buses, :class:`~motiond.daemon.bus_io.BusGroup`);
* :class:`~motiond.daemon.loop_shutdown.ShutdownStage` — the exit sequence;
* :class:`~motiond.daemon.loop_publish.PublishStage` — the snapshot at the telemetry rate.

Events and faults are raised through one :class:`~motiond.daemon.loop_events.LoopEvents`;
servo operations (arm, torque, disable, e-stop) through
:class:`~motiond.daemon.loop_servos.ServoActions`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from motiond.daemon.behaviour import RigBehaviour
from motiond.daemon.bus_io import BusGroup
from motiond.daemon.loop_behaviour import BehaviourStage
from motiond.daemon.loop_cartesian import CartesianTargets
from motiond.daemon.loop_commands import CommandSource, CommandStage
from motiond.daemon.loop_events import EventSink, LoopEvents
from motiond.daemon.loop_faults import FaultStage
from motiond.daemon.loop_model import FeedforwardModel, FeedforwardStage, RigModel
from motiond.daemon.loop_motions import MotionStage
from motiond.daemon.loop_publish import PublishStage
from motiond.daemon.loop_read import ReadStage
from motiond.daemon.loop_safety import SafetyStage
from motiond.daemon.loop_servos import ServoActions
from motiond.daemon.loop_shutdown import ShutdownStage
from motiond.daemon.loop_state import JointStatus, LoopEvent, LoopPhase, LoopState
from motiond.daemon.loop_teach import TeachStage
from motiond.daemon.plan_jobs import PlanJobs
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.scheduler import Release
from motiond.daemon.telemetry import Status
from motiond.daemon.timing import TimingStats

__all__ = ["ControlLoop", "JointStatus", "LoopEvent", "LoopPhase", "LoopState"]


class ControlLoop:
    """The control loop of one rig.

    Args:
        rig: the validated config.
        buses: the rig's buses, opened, verified, configured and armed (see
            :mod:`motiond.daemon.startup`).
        now: the monotonic clock [s] (stage timings).
        log_event: appends to the event log (``tick, time, kind, data``); default: drop.

    Attributes:
        state: everything the stages share (:class:`LoopState`).
        stage_clock: the clock of the per-stage durations [s] (a benchmark in virtual time
            sets a CPU clock here).
    """

    def __init__(
        self,
        rig: RigConfig,
        buses: BusGroup,
        now: Callable[[], float],
        log_event: EventSink | None = None,
    ) -> None:
        self.rig = rig
        self.buses = buses
        self.stage_clock: Callable[[], float] = now
        n = len(rig.actuated())
        state = LoopState(rig, buses.offset_effort_bounds(n, rig.feedforward.max_offset))
        self.state = state
        self.timing = TimingStats(state.dt)
        self.events = LoopEvents(state, log_event)
        self.read = ReadStage(state, buses)
        self.motions = MotionStage(state, self.events)
        self.cartesian = CartesianTargets(state, self.motions)
        self.servos = ServoActions(state, buses, self.events, self.motions)
        self.shutdown = ShutdownStage(state, buses, self.events, self.motions)
        self.faults = FaultStage(
            state, buses, self.events, self.motions, self.servos, self.shutdown, self.read, now
        )
        self.network = BehaviourStage(state, self.events, self.motions, self.cartesian, self.servos)
        self.teach = TeachStage(state, self.events, self.motions, self.servos, self.cartesian)
        self.commands = CommandStage(
            state,
            self.events,
            self.motions,
            self.cartesian,
            self.servos,
            self.faults,
            self.shutdown,
            self.network,
            self.teach,
        )
        self.feedforward = FeedforwardStage(state)
        self.safety = SafetyStage(state)
        self.publisher = PublishStage(state, buses, self.timing)
        self._status_every = max(1, round(rig.loop.rate / rig.loop.status_rate))

    # --- wiring ----------------------------------------------------------------------------------

    def attach_behaviour(self, behaviour: RigBehaviour) -> None:
        """Use ``behaviour``'s clips, poses and kinematics (IK, inverse dynamics as the
        feedforward), and run its network (if any) every tick."""
        self.network.attach(behaviour)
        if behaviour.model is not None:
            model = RigModel(self.state, behaviour.model)
            self.cartesian.model = model
            self.feedforward.model = model.inverse_dynamics
            self.motions.jobs = PlanJobs(self.state, model, behaviour.obstacles)

    @property
    def behaviour(self) -> RigBehaviour:
        """The attached behaviour (clips, poses, targets, kinematics, network)."""
        return self.network.behaviour

    @property
    def publish(self) -> Callable[[Status], None]:
        """Where snapshots go (the service's ``publish``)."""
        return self.publisher.publish

    @publish.setter
    def publish(self, publish: Callable[[Status], None]) -> None:
        self.publisher.publish = publish

    @property
    def take_commands(self) -> CommandSource:
        """Where commands come from (the service's queue)."""
        return self.commands.take_commands

    @take_commands.setter
    def take_commands(self, source: CommandSource) -> None:
        self.commands.take_commands = source

    @property
    def log_event(self) -> EventSink:
        """The event log (``tick, time, kind, data -> seq``)."""
        return self.events.sink

    @log_event.setter
    def log_event(self, sink: EventSink) -> None:
        self.events.sink = sink

    @property
    def feedforward_model(self) -> FeedforwardModel:
        """τ_ff at a state (the rig model's inverse dynamics once attached)."""
        return self.feedforward.model

    @feedforward_model.setter
    def feedforward_model(self, model: FeedforwardModel) -> None:
        self.feedforward.model = model

    # --- start and stop --------------------------------------------------------------------------

    def arm_from_present(self, t: float) -> None:
        """Take the present pose as hold, reference and last command (goal := present)."""
        s = self.state
        self.buses.read(t, slow=True)
        self.read.gather(t)
        np.copyto(s.hold, s.q)
        np.copyto(s.ref, s.q)
        np.copyto(s.command_prev, s.q)
        np.copyto(s.command, s.q)
        s.time = t

    def request_shutdown(self, reason: str) -> None:
        """Start the exit sequence: park, then torque off or hold, within ``shutdown.timeout``."""
        self.shutdown.request(reason)

    def emergency_stop_now(self, reason: str) -> None:
        """Torque off every servo at once, ignoring bus errors (last resort of the runner)."""
        self.shutdown.emergency_stop_now(reason)

    def snapshot(self) -> Status:
        """The state as the typed snapshot clients read (allocates)."""
        return self.publisher.snapshot()

    # --- one tick --------------------------------------------------------------------------------

    def tick(self, release: Release) -> None:
        """Run one tick released at ``release`` (see the module docstring); a tick that raises
        still counts."""
        try:
            self._tick(release)
        finally:
            self.state.tick_count += 1

    def _tick(self, release: Release) -> None:
        s = self.state
        t = release.actual
        s.time = t
        clock = self.stage_clock
        t0 = clock()
        s.slow = s.force_slow or s.tick_count % self._status_every == 0
        s.force_slow = False
        lost = self.read.read(t)
        t1 = clock()
        for bus in lost:
            self.servos.bus_lost(bus, t)
        self.faults.step(t)
        self.commands.step(t)
        self.network.step(t)
        self.teach.step(t)
        self.motions.step(t)
        self.feedforward.step()
        self.safety.step()
        t2 = clock()
        for bus in self.buses.write(s.command, s.command_effort, s.status):
            self.servos.bus_lost(bus, t)
        self.faults.write_guard(t)  # the write guard's reaction: hold, cancel, fault
        t3 = clock()
        self.faults.retry_lost(t)
        self.shutdown.step(t)
        self.publisher.step()
        t4 = clock()
        self.timing.record(
            release.scheduled, release.lateness, t1 - t0, t2 - t1, t3 - t2, t4 - t0, release.missed
        )
