"""The exit sequence: park, then torque off (or hold), within a bounded time.

:meth:`LoopShutdown.request_shutdown` (SIGINT/SIGTERM, the ``Shutdown`` command, an unhandled
exception in the runner) cancels every motion and starts the configured park motion on the
joints the loop still drives (ok, or stale for a few ticks: a stale tick during the park does
not cancel it either); each tick :meth:`LoopShutdown._shutdown_progress` ends the sequence once
the park is done or ``shutdown.timeout`` has passed.  :meth:`LoopShutdown.emergency_stop_now`
is the runner's last resort: torque off at once.
"""

from __future__ import annotations

import numpy as np

from motiond.controllers.motion.goto import minimum_jerk_goto
from motiond.daemon.loop_cartesian import LoopCartesian
from motiond.daemon.loop_core import JointStatus, LoopState

__all__ = ["LoopShutdown"]


class LoopShutdown(LoopCartesian):
    """The loop's exit paths: park-and-stop and emergency stop."""

    def request_shutdown(self, reason: str) -> None:
        """Start the exit sequence: park, then torque off or hold, within ``shutdown.timeout``."""
        if self.state in (LoopState.PARKING, LoopState.STOPPED):
            return
        t = self.time
        self.stop_reason = reason
        sd = self.rig.shutdown
        was_estop = self.state is LoopState.ESTOP
        self._cancel_on(np.arange(len(self.joints), dtype=np.intp), t, "shutdown")
        self.state = LoopState.PARKING
        self._shutdown_deadline = t + sd.timeout
        self._event(t, "state", {"state": "parking", "reason": reason})
        # Park what the loop still drives: ok joints, and stale ones (a host stall makes every
        # joint stale for a tick; it holds its last command and rejoins by itself — the park
        # tolerates what the loop tolerates).  Joints truly gone (rebooting, disabled, lost,
        # off) are skipped.
        driven = (JointStatus.OK, JointStatus.STALE)
        park = (
            [n for n in sd.park if self.status[self._index[n]] in driven] if not was_estop else []
        )
        if park:
            idx = np.array([self._index[n] for n in park], dtype=np.intp)
            goal = np.array([sd.park[n] for n in park])
            limits = self._motion_limits.subset(park)
            motion = minimum_jerk_goto(self.ref[idx], goal, limits, sd.park_duration)
            self._start(motion, idx, t, "park", "shutdown")

    def _shutdown_progress(self, t: float) -> None:
        """End the exit sequence once the park is done or ``shutdown.timeout`` has passed:
        hold (if the config says so and in time), else torque off every servo."""
        if self.state is not LoopState.PARKING:
            return
        timed_out = t >= self._shutdown_deadline
        if self._active and not timed_out:
            return
        sd = self.rig.shutdown
        if sd.then == "hold" and not timed_out:
            self.buses.keep_holding()
            outcome = "holding"
        else:
            self.buses.torque(None, False, ignore_errors=True)
            outcome = "torque off" + (" (shutdown timed out)" if timed_out else "")
        for i in range(len(self.joints)):
            if outcome != "holding" and self.status[i] == JointStatus.OK:
                self.status[i] = JointStatus.OFF
        self.state = LoopState.STOPPED
        self._event(
            t, "state", {"state": "stopped", "reason": self.stop_reason, "outcome": outcome}
        )

    def emergency_stop_now(self, reason: str) -> None:
        """Torque off every servo at once, ignoring bus errors (last resort of the runner)."""
        self.stop_reason = reason
        self.buses.torque(None, False, ignore_errors=True)
        self.status[self.status == JointStatus.OK] = JointStatus.OFF
        self.state = LoopState.STOPPED
        self._event(
            self.time, "state", {"state": "stopped", "reason": reason, "outcome": "torque off"}
        )
