"""Commands from the API, applied at the start of the tick that takes them.

:meth:`CommandStage.step` takes the queued commands (the API thread never touches the
loop's state) and resolves each one's future with a
:class:`~motiond.daemon.service.CommandOutcome`: accepted, or rejected with the reason and
nothing changed.  A client event for the behaviour network is decided by the network's step in
the same tick (:mod:`motiond.daemon.loop_behaviour`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import ClassVar

import numpy as np

from motiond.controllers.esm import ClientEvent
from motiond.controllers.motion.base import Motion, MotionError
from motiond.controllers.motion.compose import Looped
from motiond.daemon.loop_behaviour import BehaviourStage
from motiond.daemon.loop_cartesian import CartesianTargets
from motiond.daemon.loop_events import LoopEvents
from motiond.daemon.loop_faults import FaultStage
from motiond.daemon.loop_motions import MotionStage
from motiond.daemon.loop_servos import ServoActions
from motiond.daemon.loop_shutdown import ShutdownStage
from motiond.daemon.loop_state import JointStatus, LoopPhase, LoopState
from motiond.daemon.loop_teach import TeachStage
from motiond.daemon.planner import PlanDone
from motiond.daemon.service import (
    ClipPlay,
    ClipText,
    Command,
    CommandOutcome,
    EStop,
    Goto,
    PlanPath,
    Pose,
    Reset,
    SendEvent,
    Shutdown,
    StartPlan,
    Stop,
    Teach,
    TeachStop,
    Torque,
)

__all__ = ["CommandSource", "CommandStage", "PlanSource"]

CommandSource = Callable[[], Sequence[tuple[Command, Future[CommandOutcome]]]]
"""Takes the commands queued since the last tick (the API's queue)."""

PlanSource = Callable[[], Sequence[PlanDone]]
"""Takes the plans that arrived since the last tick (the planner's outcomes)."""


class CommandStage:
    """The API commands of the loop: goto, play, pose, torque, stop, e-stop, reset, shutdown.

    Args:
        state: the loop's state.
        events: where rejections go.
        motions, cartesian, servos, faults, shutdown, network, teach: the stages the commands
            act through.

    Attributes:
        take_commands: where the commands come from (default: none; the runner sets the
            service's queue).
        take_plans: where the planner's outcomes come from (default: none; the runner sets
            the service's plan inbox).
    """

    reads: ClassVar[frozenset[str]] = frozenset(
        {
            "network",
            "tick_count",
            "rig",
            "joints",
            "names",
            "age",
            "supply_fault_at",
            "hardware_error",
            "teach",
        }
    )
    writes: ClassVar[frozenset[str]] = frozenset(
        {"esm_inputs", "client_waiting", "phase", "health", "status", "plans"}
    )

    def __init__(
        self,
        state: LoopState,
        events: LoopEvents,
        motions: MotionStage,
        cartesian: CartesianTargets,
        servos: ServoActions,
        faults: FaultStage,
        shutdown: ShutdownStage,
        network: BehaviourStage,
        teach: TeachStage,
    ) -> None:
        self.state = state
        self.events = events
        self.motions = motions
        self.cartesian = cartesian
        self.servos = servos
        self.faults = faults
        self.shutdown = shutdown
        self.network = network
        self.teach = teach
        self.take_commands: CommandSource = tuple
        self.take_plans: PlanSource = tuple

    def step(self, t: float) -> None:
        """The command stage: apply every queued command and resolve its future (a client
        event for the network waits for the network's step in this tick)."""
        s = self.state
        for done in self.take_plans():  # plans asked for in earlier ticks start first
            if s.phase is LoopPhase.RUNNING:
                self.motions.planned(done, t)
            else:
                self.motions.plan_failed(done.plan_id, f"the daemon is {s.phase.value}", t)
        if s.plans:
            self.motions.expire_plans(t)
        for command, future in self.take_commands():
            if (
                isinstance(command, SendEvent)
                and s.network
                and s.phase is LoopPhase.RUNNING
                and s.teach is None
            ):  # decided by the network's step in this tick
                event = ClientEvent(command.label, command.value)
                s.esm_inputs.append(event)
                s.client_waiting.append((event, future))
                continue
            try:
                outcome = self._apply(command, t)
            except MotionError as exc:
                outcome = CommandOutcome(False, str(exc), s.tick_count)
            if not outcome.accepted:
                self.events.event(
                    t, "rejected", {"command": type(command).__name__, "reason": outcome.reason}
                )
            if not future.done():
                future.set_result(outcome)

    def _apply(self, c: Command, t: float) -> CommandOutcome:
        """Apply one command: accepted, or rejected with the reason and nothing changed."""
        s = self.state
        k = s.tick_count
        if isinstance(c, Reset):
            self.teach.abort(t, "reset", rearm=True)
            return self._reset(t)
        if isinstance(c, Shutdown):  # the exit path of SIGTERM, asked for by a client
            self.teach.abort(t, "the daemon stops", rearm=True)  # the taught joints park too
            self.shutdown.request("shutdown command")
            then = s.rig.shutdown.then.replace("_", " ")
            return CommandOutcome(True, f"parking, then {then}; the daemon stops", k)
        if isinstance(c, EStop):
            self.servos.estop(t, "estop command")
            self.teach.abort(t, "e-stopped", rearm=False)
            return CommandOutcome(True, "e-stopped", k)
        if s.phase is LoopPhase.ESTOP:
            return CommandOutcome(False, "e-stopped: send reset first", k)
        if s.phase is not LoopPhase.RUNNING:
            return CommandOutcome(False, f"the daemon is {s.phase.value}", k)
        if isinstance(c, Teach):
            return self.teach.start(c, t)
        if isinstance(c, TeachStop):
            return self.teach.stop(c, t)
        if s.teach is not None and not isinstance(c, Stop):
            return CommandOutcome(
                False,
                f"teaching {', '.join(s.teach.names)} ({s.teach.mode}): the rig follows the "
                "hand; stop teaching first (POST /v1/teach/stop, or hold to drop the recording)",
                k,
            )
        if isinstance(c, Stop):
            self.teach.abort(t, "hold", rearm=True)
            self.motions.stop_all(t)
            return CommandOutcome(True, "holding", k)
        if isinstance(c, Torque):
            return self.servos.torque(c, t)
        if isinstance(c, Goto):
            return self.motions.goto(c.positions, c.duration, c.profile, t, "goto", "client")
        if isinstance(c, ClipPlay):
            clip = self.network.behaviour.clips.get(c.clip)
            if clip is None:
                return CommandOutcome(False, f"no clip {c.clip!r} in this rig", k)
            motion: Motion = clip.time_scaled(1.0 / c.speed) if c.speed != 1.0 else clip
            if c.loop:
                motion = Looped(motion)
            return self.motions.play(motion, c.clip, t, "client")
        if isinstance(c, Pose):
            return self.cartesian.pose(c, t)
        if isinstance(c, PlanPath):
            return self.cartesian.plan_path(c, t)
        if isinstance(c, ClipText):
            if self.motions.jobs is None:
                return CommandOutcome(False, "this rig has no kinematics: section to plan on", k)
            job = self.motions.jobs.clip(c.text, c.name, c.speed)
            every = np.arange(len(s.names), dtype=np.intp)
            label = c.name.rsplit(".", 1)[0]
            return self.motions.plan(job, every, t, label, "client", any_joints=True)
        if isinstance(c, StartPlan):
            return self.motions.start_planned(c.motion_id, t)
        assert isinstance(c, SendEvent)
        return CommandOutcome(False, "this rig has no behaviour network", k)

    def _reset(self, t: float) -> CommandOutcome:
        """Leave an e-stop and clear the reboot budgets; re-arm at the present pose the
        disabled, off and stale joints (every joint after an e-stop) whose data is fresh; a
        joint still reporting an error is rebooted (an input-voltage error alone: once its
        supply is back); a joint rebooting or waiting for its supply re-arms by itself when its
        servo answers; lost joints wait for their bus.  Refused, and nothing changed, while
        the supply reads out of range: the servos would latch their input-voltage error again
        and the next tick would e-stop the rig once more."""
        s = self.state
        k = s.tick_count
        if s.phase in (LoopPhase.PARKING, LoopPhase.STOPPED):
            return CommandOutcome(False, f"the daemon is {s.phase.value}", k)
        # The supply as read since it was last out of range: a reading from before the dip
        # says nothing about now.
        since = s.supply_fault_at
        supply = self.faults.measured_supply(since)
        safety = s.rig.safety
        band = f"{safety.voltage_low_shutdown:g}–{safety.voltage_high_shutdown:g} V"
        if math.isfinite(supply) and not self.faults.supply_in_range(supply):
            return CommandOutcome(
                False,
                f"the supply reads {supply:.2f} V, outside {band} (safety.voltage): restore "
                "the servos' power supply, then reset",
                k,
            )
        if math.isnan(supply) and math.isfinite(since) and s.phase is LoopPhase.ESTOP:
            return CommandOutcome(
                False,
                f"no servo has reported its supply since it left {band} at t = {since:.3f} s "
                "(health is read at loop.status_rate): check the servos' power, then reset "
                "again",
                k,
            )
        was = s.phase
        s.phase = LoopPhase.RUNNING
        rebooting: list[str] = []
        waiting: list[str] = []
        silent: list[str] = []
        lost: list[str] = []
        for i in range(len(s.joints)):
            s.health[i].reboots.clear()
            s.health[i].limp = False  # a reset re-arms, whatever torque-off came before
            js = s.status[i]
            name = s.names[i]
            if js == JointStatus.LOST:
                lost.append(name)
            elif js == JointStatus.REBOOTING:  # already on its way back
                (waiting if s.health[i].waiting_for_supply else rebooting).append(name)
            elif s.hardware_error[i] != 0:
                s.status[i] = JointStatus.OK
                self.faults.on_hardware_error(i, t)
                (waiting if s.health[i].waiting_for_supply else rebooting).append(name)
            elif js in (JointStatus.DISABLED, JointStatus.OFF, JointStatus.STALE) or (
                was is LoopPhase.ESTOP
            ):
                if s.age[i] <= s.rig.safety.stale_after:
                    self.servos.arm(i)
                elif js != JointStatus.STALE:  # a stale joint rejoins by itself
                    silent.append(name)
        self.events.event(t, "state", {"state": s.phase.value, "reason": "reset"})
        reason = "re-armed at the present pose"
        if rebooting:
            reason += f"; rebooting {', '.join(rebooting)} (re-armed once they answer)"
        if waiting:
            reason += f"; {', '.join(waiting)} wait for their supply before their reboot"
        if silent:
            reason += f"; not re-armed, no fresh data: {', '.join(silent)} (reset once they answer)"
        if lost:
            reason += f"; lost: {', '.join(lost)} (re-armed when their bus is back)"
        return CommandOutcome(True, reason, k)
