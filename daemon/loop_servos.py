"""Servo operations of the loop: arm without a jolt, torque on/off, disable, lost bus, e-stop.

Every operation on a servo goes through :meth:`ServoActions.servo_op`: a failure is that joint's
fault (``servo_error``), never the loop's; a lost port makes the bus's joints ``lost`` and
schedules a retry (:mod:`motiond.daemon.loop_faults` reopens it).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import ClassVar

import numpy as np

from motiond.daemon.bus_io import BusGroup, BusLost
from motiond.daemon.loop_events import LoopEvents
from motiond.daemon.loop_motions import MotionStage
from motiond.daemon.loop_state import JointStatus, LoopPhase, LoopState
from motiond.daemon.service import CommandOutcome, Torque
from motiond.drivers import DriverError

__all__ = ["ServoActions"]


class ServoActions:
    """Arming, torque and the e-stop of the loop's servos.

    Args:
        state: the loop's state.
        buses: the rig's buses.
        events: where faults go.
        motions: the motions stage (what a servo operation stops).
    """

    reads: ClassVar[frozenset[str]] = frozenset(
        {"joints", "rig", "names", "index", "q", "time", "tick_count"}
    )
    writes: ClassVar[frozenset[str]] = frozenset(
        {"status", "health", "hold", "ref", "command_prev", "command", "retry_at", "phase"}
    )

    def __init__(
        self, state: LoopState, buses: BusGroup, events: LoopEvents, motions: MotionStage
    ) -> None:
        self.state = state
        self.buses = buses
        self.events = events
        self.motions = motions

    def servo_op(self, i: int, t: float, what: str, op: Callable[[], None]) -> bool:
        """Run one operation on joint ``i``'s servo at ``t`` [s]; a failure is that joint's
        fault, never the loop's (False)."""
        s = self.state
        try:
            op()
        except BusLost:
            servo = s.joints[i].servo
            assert servo is not None
            self.bus_lost(s.rig.servos[servo].bus, t)
            return False
        except (DriverError, RuntimeError) as exc:
            self.events.fault(t, s.names[i], "servo_error", f"{what} failed: {exc}")
            s.health[i].op_failed = True
            return False
        return True

    def arm(self, i: int, t: float | None = None) -> bool:
        """Goal := present pose, then torque on: no jolt. False (joint disabled) on failure."""
        s = self.state
        s.hold[i] = s.ref[i] = s.command_prev[i] = s.command[i] = s.q[i]
        t = s.time if t is None else t

        def arm() -> None:
            self.buses.hold_at_present(i)
            self.buses.torque(i, True)

        if self.servo_op(i, t, "torque on", arm):
            s.status[i] = JointStatus.OK
            if s.health[i].op_failed:  # what failed before is over: the servo is armed
                s.health[i].op_failed = False
                self.events.event(t, "fault_cleared", {"joint": s.names[i], "fault": "servo_error"})
            return True
        if s.status[i] != JointStatus.LOST:
            s.status[i] = JointStatus.DISABLED
        return False

    def torque_off(self, i: int, t: float) -> None:
        """Torque off joint ``i``'s servo (a failure is its fault)."""
        self.servo_op(i, t, "torque off", partial(self.buses.torque, i, False))

    def torque(self, c: Torque, t: float) -> CommandOutcome:
        """Torque on (goal := present, off joints only; faulted ones refuse) or off."""
        s = self.state
        names = c.joints or s.names
        idx = [s.index[n] for n in names]
        if c.enable:
            skipped = [
                s.names[i] for i in idx if s.status[i] not in (JointStatus.OK, JointStatus.OFF)
            ]
            if skipped:
                return CommandOutcome(
                    False,
                    f"cannot enable: {', '.join(skipped)} faulted; reset first",
                    s.tick_count,
                )
            for i in idx:
                if s.status[i] == JointStatus.OFF:
                    self.arm(i)
            return CommandOutcome(True, "torque on", s.tick_count)
        self.motions.cancel_on(np.array(idx, dtype=np.intp), t, "torque off")
        later: list[str] = []
        for i in idx:
            # a stale joint too (its servo's replies lost for a moment, it may still listen),
            # as the e-stop does: else it would rejoin driven when its data returns
            if s.status[i] in (JointStatus.OK, JointStatus.STALE):
                s.status[i] = JointStatus.OFF
                self.torque_off(i, t)
            elif s.status[i] in (JointStatus.REBOOTING, JointStatus.LOST):
                s.health[i].limp = True  # back healthy, it stays off: not re-armed driven
                later.append(f"{s.names[i]} ({JointStatus(s.status[i]).name.lower()})")
        said = "torque off"
        if later:
            said += f"; {', '.join(later)}: off once back, not re-armed"
        return CommandOutcome(True, said, s.tick_count)

    def disable(self, i: int, t: float, kind: str, message: str) -> None:
        """Disable joint ``i``: its motion cancelled, torque off, a fault (``Reset`` re-arms)."""
        s = self.state
        s.status[i] = JointStatus.DISABLED
        self.motions.cancel_on(np.array([i]), t, f"{kind} on {s.names[i]}")
        self.torque_off(i, t)
        self.events.fault(t, s.names[i], kind, f"{message}; joint disabled (reset to re-arm)")

    def bus_lost(self, bus: str, t: float) -> None:
        """``bus``'s port is gone: its joints are lost (once), and a retry is scheduled."""
        s = self.state
        idx = self.buses.joint_indices(bus)
        if np.all(s.status[idx] == JointStatus.LOST):
            return
        self.motions.cancel_on(idx, t, f"bus {bus} lost")
        s.status[idx] = JointStatus.LOST
        self.events.fault(t, "", "port_lost", f"bus {bus}: port lost; retrying", bus=bus)
        s.retry_at = min(s.retry_at, t + s.rig.watchdog.port_retry)

    def estop(self, t: float, reason: str) -> None:
        """E-stop: cancel every motion, then hold the present pose or torque off (the config's
        ``shutdown.then``) until ``Reset``."""
        s = self.state
        self.motions.cancel_on(np.arange(len(s.joints), dtype=np.intp), t, reason)
        s.phase = LoopPhase.ESTOP
        if s.rig.shutdown.then == "hold":
            np.copyto(s.hold, s.q)
            np.copyto(s.command_prev, s.q)
        else:
            for i in range(len(s.joints)):
                if s.status[i] in (JointStatus.OK, JointStatus.STALE):
                    s.status[i] = JointStatus.OFF
                    self.torque_off(i, t)
        self.events.event(t, "state", {"state": "estop", "reason": reason})
