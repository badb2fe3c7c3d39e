"""Faults and the safety reactions: per joint, the supply, the ports, e-stop.

Each tick the loop checks (vectorised, cheap when all is well) every joint's status, hardware
error bits, temperature and data age, and reacts (see
:class:`~motiond.daemon.loop_core.JointStatus`):

* stale data → the joint holds its last command until fresh data arrives;
* a hardware error → reboot, then re-arm at the present pose once the servo answers with a
  health reading taken after the reboot; more than ``safety.reboot_attempts`` reboots within
  ``safety.reboot_window`` (or a servo still silent :data:`REBOOT_TIMEOUT` after the settle
  time) → the joint is disabled (torque off, a ``fault`` event, re-armed only by ``Reset``);
* overheating → disabled;
* the supply out of range (median of the plausible voltage readings), or half the servos in
  input-voltage shutdown at once (a brown-out) → e-stop (during shutdown: torque off at once);
* a lost port → its joints are ``lost``; the loop reopens the bus every
  ``watchdog.port_retry`` and re-arms them at their present pose.

A failed servo operation is that joint's fault, never the loop's.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from functools import partial

import numpy as np

from motiond.daemon.hardware import WATCHDOG_TRIPPED, BusLost
from motiond.daemon.loop_core import JointStatus, LoopState
from motiond.daemon.loop_shutdown import LoopShutdown

__all__ = ["INPUT_VOLTAGE_ERROR", "REBOOT_TIMEOUT", "LoopFaults"]

log = logging.getLogger("motiond.loop")
INPUT_VOLTAGE_ERROR = 0x01
"""The input-voltage bit of the hardware-error status (Dynamixel and Feetech alike)."""
REBOOT_TIMEOUT = 1.0
"""How long past ``safety.reboot_settle`` a rebooted servo may stay silent [s]."""


class LoopFaults(LoopShutdown):
    """Fault detection and reactions of the loop."""

    def _needs_attention(self) -> bool:
        """Vectorised check: any joint not ok, with an error bit, overheating or stale data."""
        safety = self.rig.safety
        f = self._flag
        if self.status.any() or self.hardware_error.any():
            return True
        np.greater_equal(self.temperature, safety.temperature_shutdown, out=f)
        if f.any():
            return True
        np.greater(self.age, safety.stale_after, out=f)
        return bool(f.any())

    def _faults(self, t: float) -> None:
        """The fault stage: joint faults when any needs attention; the supply on slow ticks."""
        if self._needs_attention():
            self._joint_faults(t)
        if self._slow_now:  # voltages change with the slow read only
            self._supply(t)

    def _joint_faults(self, t: float) -> None:
        """Per joint: re-arm after a reboot, hardware error, overheating, stale or fresh data;
        and the brown-out check (many input-voltage errors at once → e-stop)."""
        safety = self.rig.safety
        # Half the servos (at least two) in input-voltage shutdown at once: the supply failed
        # (a brown-out), not the servos — e-stop rather than reboot them into it.
        n_volt = int(np.count_nonzero(self.hardware_error & INPUT_VOLTAGE_ERROR))
        if n_volt >= max(2, len(self.joints) // 2) and self.state is LoopState.RUNNING:
            self._fault(t, "", "voltage", f"{n_volt} servos report an input-voltage error")
            self._estop(t, "supply voltage")
        for i in range(len(self.joints)):
            s = self.status[i]
            if s == JointStatus.LOST or s == JointStatus.DISABLED:
                continue
            if s == JointStatus.REBOOTING:
                if t >= self._health[i].rearm_at:
                    self._after_reboot(i, t)
                continue
            if self.hardware_error[i] != 0:
                self._hardware_error(i, t)
                continue
            if self.temperature[i] >= safety.temperature_shutdown:
                self._disable(i, t, "overheating", f"{self.temperature[i]:.0f} °C")
                continue
            stale = self.age[i] > safety.stale_after
            if s == JointStatus.OK and stale:
                self.status[i] = JointStatus.STALE
                self._cancel_on(np.array([i]), t, f"stale data on {self.names[i]}")
                self.hold[i] = self.command_prev[i]
                self._fault(t, self.names[i], "stale", f"no fresh data for {self.age[i]:.3f} s")
            elif s == JointStatus.STALE and not stale:
                self.status[i] = JointStatus.OK
                self.hold[i] = self.command_prev[i]
                self._event(t, "fault_cleared", {"joint": self.names[i], "fault": "stale"})

    def _supply(self, t: float) -> None:
        """E-stop (during shutdown: torque off now) when the supply is out of range."""
        safety = self.rig.safety
        # The supply: the median of every reachable servo's plausible reading (implausible ones
        # are NaN already), so one servo's odd reading does not stop the rig; a brown-out —
        # which also shuts the servos down with an input-voltage error — does.
        v = self.voltage[(self.status != JointStatus.LOST) & np.isfinite(self.voltage)]
        supply = float(np.median(v)) if v.size else math.nan
        low = supply <= safety.voltage_low_shutdown
        high = supply >= safety.voltage_high_shutdown
        if (low or high) and self.state in (LoopState.RUNNING, LoopState.PARKING):
            self._fault(t, "", "voltage", f"supply voltage {supply:.2f} V out of range")
            if self.state is LoopState.PARKING:
                self.emergency_stop_now("supply voltage out of range during shutdown")
            else:
                self._estop(t, "voltage")

    def _hardware_error(self, i: int, t: float) -> None:
        """Joint ``i``'s servo reports an error: reboot it within the budget, else disable."""
        safety = self.rig.safety
        h = self._health[i]
        h.reboots = [r for r in h.reboots if t - r < safety.reboot_window]
        bits = int(self.hardware_error[i])
        what = "Bus Watchdog tripped" if bits & WATCHDOG_TRIPPED else f"error bits 0x{bits:02x}"
        servo = self.joints[i].servo
        sid = self.rig.servos[servo].id if servo is not None else "?"
        self._cancel_on(
            np.array([i]), t, f"hardware error on {self.names[i]} (servo {sid}: {what})"
        )
        if len(h.reboots) >= safety.reboot_attempts:
            self._disable(i, t, "hardware_error", f"{what} after {len(h.reboots)} reboot(s)")
            return
        h.reboots.append(t)
        self._fault(t, self.names[i], "hardware_error", f"{what}; rebooting")
        self.status[i] = JointStatus.REBOOTING
        h.rearm_at = t + safety.reboot_settle
        self._force_slow = True
        if not self._servo_op(i, t, "reboot", lambda: self.buses.reboot(i)):
            h.rearm_at = t  # counts as a failed attempt at the next check

    def _after_reboot(self, i: int, t: float) -> None:
        """Re-arm once the servo answers again with a health reading taken after its reboot;
        a servo still silent ``REBOOT_TIMEOUT`` after the settle time counts as a failed try."""
        rebooted = self._health[i].reboots[-1] if self._health[i].reboots else -math.inf
        settled = rebooted + self.rig.safety.reboot_settle  # readings during boot are not trusted
        data_after = t - self.age[i] > settled
        health_after = self.status_stamp[i] > settled
        if not (data_after and health_after):
            if t < self._health[i].rearm_at + REBOOT_TIMEOUT:
                return
        elif self.hardware_error[i] == 0:
            if self.state is LoopState.ESTOP and self.rig.shutdown.then == "torque_off":
                self.status[i] = JointStatus.OFF  # healthy again, but e-stopped: stays limp
                self._event(t, "fault_cleared", {"joint": self.names[i], "fault": "hardware_error"})
            elif self._arm(i, t):
                self._event(t, "fault_cleared", {"joint": self.names[i], "fault": "hardware_error"})
            return
        self.hardware_error[i] = max(int(self.hardware_error[i]), 1)
        self._hardware_error(i, t)  # another reboot within the budget, or disabled

    def _servo_op(self, i: int, t: float, what: str, op: Callable[[], None]) -> bool:
        """Run one servo operation; a failure is that joint's fault, never the loop's."""
        try:
            op()
        except BusLost:
            servo = self.joints[i].servo
            assert servo is not None
            self._bus_lost(self.rig.servos[servo].bus, t)
            return False
        except RuntimeError as exc:
            self._fault(t, self.names[i], "servo_error", f"{what} failed: {exc}")
            return False
        return True

    def _arm(self, i: int, t: float | None = None) -> bool:
        """Goal := present pose, then torque on: no jolt. False (joint disabled) on failure."""
        self.hold[i] = self.ref[i] = self.command_prev[i] = self.command[i] = self.q[i]
        t = self.time if t is None else t

        def arm() -> None:
            self.buses.hold_at_present(i)
            self.buses.torque(i, True)

        if self._servo_op(i, t, "torque on", arm):
            self.status[i] = JointStatus.OK
            return True
        if self.status[i] != JointStatus.LOST:
            self.status[i] = JointStatus.DISABLED
        return False

    def _disable(self, i: int, t: float, kind: str, message: str) -> None:
        """Disable joint ``i``: its motion cancelled, torque off, a fault (``Reset`` re-arms)."""
        self.status[i] = JointStatus.DISABLED
        self._cancel_on(np.array([i]), t, f"{kind} on {self.names[i]}")
        self._servo_op(i, t, "torque off", lambda: self.buses.torque(i, False))
        self._fault(t, self.names[i], kind, f"{message}; joint disabled (reset to re-arm)")

    def _bus_lost(self, bus: str, t: float) -> None:
        """``bus``'s port is gone: its joints are lost (once), and a retry is scheduled."""
        idx = self.buses.joint_indices(bus)
        if np.all(self.status[idx] == JointStatus.LOST):
            return
        self._cancel_on(idx, t, f"bus {bus} lost")
        self.status[idx] = JointStatus.LOST
        self._fault(t, "", "port_lost", f"bus {bus}: port lost; retrying")
        self._retry_at = min(self._retry_at, t + self.rig.watchdog.port_retry)

    def _retry_lost(self, t: float) -> None:
        """When a retry is due, reopen each lost bus and re-arm its joints at the present pose
        (limp instead, while e-stopped with ``then: torque_off``)."""
        if t < self._retry_at:
            return
        self._retry_at = math.inf
        for bus in self.buses.names:
            idx = self.buses.joint_indices(bus)
            if not np.all(self.status[idx] == JointStatus.LOST):
                continue
            try:
                self.buses.reopen(bus, t, self.rig.watchdog.bus_watchdog)
            except (BusLost, RuntimeError) as exc:
                log.debug("bus %s still lost: %s", bus, exc)
                self._retry_at = min(self._retry_at, t + self.rig.watchdog.port_retry)
                continue
            self._update_state(t)
            for i in idx:
                if self.state is LoopState.ESTOP and self.rig.shutdown.then == "torque_off":
                    self.status[i] = JointStatus.OFF
                else:
                    self._arm(int(i))
            self._event(t, "fault_cleared", {"bus": bus, "fault": "port_lost"})

    def _estop(self, t: float, reason: str) -> None:
        """E-stop: cancel every motion, then hold the present pose or torque off (the config's
        ``shutdown.then``) until ``Reset``."""
        self._cancel_on(np.arange(len(self.joints), dtype=np.intp), t, reason)
        self.state = LoopState.ESTOP
        if self.rig.shutdown.then == "hold":
            np.copyto(self.hold, self.q)
            np.copyto(self.command_prev, self.q)
        else:
            for i in range(len(self.joints)):
                if self.status[i] in (JointStatus.OK, JointStatus.STALE):
                    self.status[i] = JointStatus.OFF
                    self._servo_op(i, t, "torque off", partial(self.buses.torque, i, False))
        self._event(t, "state", {"state": "estop", "reason": reason})
