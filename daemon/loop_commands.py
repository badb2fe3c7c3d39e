"""Commands from the API, applied at the start of the tick that takes them.

:meth:`LoopCommands._commands` takes the queued commands (the API thread never touches the
loop's state) and resolves each one's future with a
:class:`~motiond.daemon.service.CommandOutcome`: accepted, or rejected with the reason and
nothing changed.  A client event for the behaviour network is decided by the network's step in
the same tick (:mod:`motiond.daemon.loop_behaviour`).
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from motiond.controllers.esm import ClientEvent
from motiond.controllers.motion.base import Motion, MotionError
from motiond.controllers.motion.compose import Looped
from motiond.daemon.loop_core import JointStatus, LoopState
from motiond.daemon.loop_faults import LoopFaults
from motiond.daemon.service import (
    ClipPlay,
    Command,
    CommandOutcome,
    EStop,
    Goto,
    Pose,
    Reset,
    SendEvent,
    Shutdown,
    Stop,
    Torque,
)

__all__ = ["LoopCommands"]


class LoopCommands(LoopFaults):
    """The API commands of the loop: goto, play, pose, torque, stop, e-stop, reset, shutdown."""

    def _commands(self, t: float) -> None:
        """The command stage: apply every queued command and resolve its future (a client
        event for the network waits for the network's step in this tick)."""
        for command, future in self.take_commands():
            if (
                isinstance(command, SendEvent)
                and self.engine is not None
                and self.state is LoopState.RUNNING
            ):  # decided by the network's step in this tick
                event = ClientEvent(command.label, command.value)
                self._esm_inputs.append(event)
                self._client_waiting.append((event, future))
                continue
            try:
                outcome = self._apply(command, t)
            except MotionError as exc:
                outcome = CommandOutcome(False, str(exc), self.tick_count)
            if not outcome.accepted:
                self._event(
                    t, "rejected", {"command": type(command).__name__, "reason": outcome.reason}
                )
            if not future.done():
                future.set_result(outcome)

    def _apply(self, c: Command, t: float) -> CommandOutcome:
        """Apply one command: accepted, or rejected with the reason and nothing changed."""
        k = self.tick_count
        if isinstance(c, Reset):
            return self._reset(t)
        if isinstance(c, Shutdown):  # the exit path of SIGTERM, asked for by a client
            self.request_shutdown("shutdown command")
            then = self.rig.shutdown.then.replace("_", " ")
            return CommandOutcome(True, f"parking, then {then}; the daemon stops", k)
        if isinstance(c, EStop):
            self._estop(t, "estop command")
            return CommandOutcome(True, "e-stopped", k)
        if self.state is LoopState.ESTOP:
            return CommandOutcome(False, "e-stopped: send reset first", k)
        if self.state is not LoopState.RUNNING:
            return CommandOutcome(False, f"the daemon is {self.state.value}", k)
        if isinstance(c, Stop):
            self._stop_motions(t)
            return CommandOutcome(True, "holding", k)
        if isinstance(c, Torque):
            return self._torque(c, t)
        if isinstance(c, Goto):
            return self._goto(c.positions, c.duration, c.profile, t, "goto", "client")
        if isinstance(c, ClipPlay):
            clip = self.behaviour.clips.get(c.clip)
            if clip is None:
                return CommandOutcome(False, f"no clip {c.clip!r} in this rig", k)
            motion: Motion = clip.time_scaled(1.0 / c.speed) if c.speed != 1.0 else clip
            if c.loop:
                motion = Looped(motion)
            return self._play(motion, c.clip, t, "client")
        if isinstance(c, Pose):
            return self._pose(c, t)
        assert isinstance(c, SendEvent)
        return CommandOutcome(False, "this rig has no behaviour network", k)

    def _torque(self, c: Torque, t: float) -> CommandOutcome:
        """Torque on (goal := present, off joints only; faulted ones refuse) or off."""
        names = c.joints or self.names
        idx = [self._index[n] for n in names]
        if c.enable:
            skipped = [
                self.names[i]
                for i in idx
                if self.status[i] not in (JointStatus.OK, JointStatus.OFF)
            ]
            if skipped:
                return CommandOutcome(
                    False,
                    f"cannot enable: {', '.join(skipped)} faulted; reset first",
                    self.tick_count,
                )
            for i in idx:
                if self.status[i] == JointStatus.OFF:
                    self._arm(i)
            return CommandOutcome(True, "torque on", self.tick_count)
        self._cancel_on(np.array(idx, dtype=np.intp), t, "torque off")
        for i in idx:
            if self.status[i] == JointStatus.OK:
                self.status[i] = JointStatus.OFF
                self._servo_op(i, t, "torque off", partial(self.buses.torque, i, False))
        return CommandOutcome(True, "torque off", self.tick_count)

    def _reset(self, t: float) -> CommandOutcome:
        """Leave an e-stop and clear the reboot budgets; re-arm at the present pose the
        disabled, off and stale joints (every joint after an e-stop) whose data is fresh; a
        joint still reporting an error is rebooted (an input-voltage error alone: once its
        supply is back); a joint rebooting or waiting for its supply re-arms by itself when its
        servo answers; lost joints wait for their bus.  Refused, and nothing changed, while
        the supply reads out of range: the servos would latch their input-voltage error again
        and the next tick would e-stop the rig once more."""
        k = self.tick_count
        if self.state in (LoopState.PARKING, LoopState.STOPPED):
            return CommandOutcome(False, f"the daemon is {self.state.value}", k)
        # The supply as read since it was last out of range: a reading from before the dip
        # says nothing about now.
        since = self._supply_fault_at
        supply = self.measured_supply(since)
        safety = self.rig.safety
        band = f"{safety.voltage_low_shutdown:g}–{safety.voltage_high_shutdown:g} V"
        if math.isfinite(supply) and not self.supply_in_range(supply):
            return CommandOutcome(
                False,
                f"the supply reads {supply:.2f} V, outside {band} (safety.voltage): restore "
                "the servos' power supply, then reset",
                k,
            )
        if math.isnan(supply) and math.isfinite(since) and self.state is LoopState.ESTOP:
            return CommandOutcome(
                False,
                f"no servo has reported its supply since it left {band} at t = {since:.3f} s "
                "(health is read at loop.status_rate): check the servos' power, then reset "
                "again",
                k,
            )
        was = self.state
        self.state = LoopState.RUNNING
        rebooting: list[str] = []
        waiting: list[str] = []
        silent: list[str] = []
        lost: list[str] = []
        for i in range(len(self.joints)):
            self._health[i].reboots.clear()
            s = self.status[i]
            name = self.names[i]
            if s == JointStatus.LOST:
                lost.append(name)
            elif s == JointStatus.REBOOTING:  # already on its way back
                (waiting if self._health[i].waiting_for_supply else rebooting).append(name)
            elif self.hardware_error[i] != 0:
                self.status[i] = JointStatus.OK
                self._hardware_error(i, t)
                (waiting if self._health[i].waiting_for_supply else rebooting).append(name)
            elif s in (JointStatus.DISABLED, JointStatus.OFF, JointStatus.STALE) or (
                was is LoopState.ESTOP
            ):
                if self.age[i] <= self.rig.safety.stale_after:
                    self._arm(i)
                elif s != JointStatus.STALE:  # a stale joint rejoins by itself
                    silent.append(name)
        self._event(t, "state", {"state": self.state.value, "reason": "reset"})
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
