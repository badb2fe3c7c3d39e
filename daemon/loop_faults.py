"""Faults and the safety reactions: per joint, the supply, the ports, e-stop.

Each tick the loop checks (vectorised, cheap when all is well) every joint's status, hardware
error bits, temperature and data age, and reacts (see
:class:`~motiond.daemon.loop_state.JointStatus`):

* stale data → the joint holds its last command until fresh data arrives;
* a hardware error → reboot, then re-arm at the present pose once the servo answers with a
  health reading taken after the reboot; more than ``safety.reboot_attempts`` reboots within
  ``safety.reboot_window`` (or a servo still silent :data:`REBOOT_TIMEOUT` after the settle
  time) → the joint is disabled (torque off, a ``fault`` event, re-armed only by ``Reset``);
* an input-voltage error alone (the bit stays latched in the servo until a reboot, PROTOCOL.md
  3.3) → the reboot waits until the servo answers with a health reading taken since, its own
  supply reading back inside the voltage shutdown band: rebooting it into a low supply only
  latches the bit again, and a servo still booting after a brown-out cannot answer a reboot.
  No reboot is spent while it waits; a servo that comes back without the bit (power-cycled by
  the dip) rejoins without one;
* overheating → disabled;
* the supply out of range (median of the plausible voltage readings of the servos that
  answer), or half the servos in input-voltage shutdown at once (a brown-out; servos already
  rebooting, waiting, disabled or lost do not count again) → e-stop (during shutdown: torque
  off at once);
* a lost port → its joints are ``lost``; the loop reopens the bus every
  ``watchdog.port_retry`` and re-arms them at their present pose.

A failed servo operation is that joint's fault, never the loop's.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import ClassVar

import numpy as np
import numpy.typing as npt

from motiond.daemon.bus_io import TORQUE_LOST, WATCHDOG_TRIPPED, BusGroup, BusLost
from motiond.daemon.loop_events import LoopEvents
from motiond.daemon.loop_motions import MotionStage
from motiond.daemon.loop_read import ReadStage
from motiond.daemon.loop_servos import ServoActions
from motiond.daemon.loop_shutdown import ShutdownStage
from motiond.daemon.loop_state import JointStatus, LoopPhase, LoopState
from motiond.drivers import DriverError

__all__ = ["INPUT_VOLTAGE_ERROR", "REBOOT_TIMEOUT", "SILENT_AFTER_REBOOT", "FaultStage"]

log = logging.getLogger("motiond.loop")
_HANDLED = np.array([JointStatus.REBOOTING, JointStatus.DISABLED, JointStatus.LOST])
"""Joint states whose servo's error is being handled (not counted again as a new fault)."""
INPUT_VOLTAGE_ERROR = 0x01
"""The input-voltage bit of the hardware-error status (Dynamixel and Feetech alike)."""
REBOOT_TIMEOUT = 1.0
"""How long past ``safety.reboot_settle`` a rebooted servo may stay silent [s]."""

SILENT_AFTER_REBOOT = 0x400
"""Set in the loop's hardware-error bits (above the servos' own 8 and the drivers' findings)
when a rebooted servo is still silent :data:`REBOOT_TIMEOUT` past the settle time: a failed
try whatever its last reading showed (with none, a clean one or an input-voltage error)."""
STALE_READS = 2
"""A joint is ``stale`` when its data is older than ``safety.stale_after`` *and* its servo was
missing from this many state reads in a row: a host stall spoils one read (the drivers'
whole-tick timeout) and delays the loop past ``stale_after`` — that is the host, reported as
deadline misses, not a servo that stopped answering.  A silent servo misses every read, so it
is stale after ``stale_after`` as before (≥ this many reads at the loop's rate)."""
BROWNOUT_WINDOW = 1.0
"""[s] Servos that came back with torque off, unasked, within this time of each other reset
together: their supply dipped below their logic's reset level (a brown-out too short for a
health read to see, and they come back without a latched input-voltage bit)."""


class FaultStage:
    """Fault detection and reactions of the loop (the fault stage, the write guard's reaction,
    the lost buses' retry).

    Args:
        state: the loop's state.
        buses: the rig's buses.
        events: where faults go.
        motions: the motions stage (what a fault cancels).
        servos: the servo operations (reboot, re-arm, disable, e-stop).
        shutdown: the exit sequence (a supply fault while parking: torque off now).
        read: the read stage (a reopened bus is read before its joints are re-armed).
        clock: the buses' monotonic clock [s] (when a Bus Watchdog was cleared, against the
            health readings' stamps).
    """

    reads: ClassVar[frozenset[str]] = frozenset(
        {"rig", "joints", "names", "age", "temperature", "voltage", "status_stamp",
         "measurement_bad", "measurement_note", "slow", "feedforward",
         "command_effort", "active"}
    )  # fmt: skip
    writes: ClassVar[frozenset[str]] = frozenset(
        {"status", "health", "hardware_error", "hold", "ref", "command", "command_prev",
         "feedforward_ramp", "nonfinite_open", "nonfinite_open_any", "torque_lost_at",
         "supply_fault_at", "force_slow", "retry_at", "phase", "ref_v", "ref_a"}
    )  # fmt: skip

    def __init__(
        self,
        state: LoopState,
        buses: BusGroup,
        events: LoopEvents,
        motions: MotionStage,
        servos: ServoActions,
        shutdown: ShutdownStage,
        read: ReadStage,
        clock: Callable[[], float],
    ) -> None:
        self.state = state
        self.clock = clock
        self.buses = buses
        self.events = events
        self.motions = motions
        self.servos = servos
        self.shutdown = shutdown
        self.read = read
        self._flag = np.zeros(len(state.names), dtype=np.bool_)

    def _needs_attention(self) -> bool:
        """Vectorised check: any joint not ok, with an error bit, overheating or stale data."""
        s = self.state
        safety = s.rig.safety
        f = self._flag
        if s.status.any() or s.hardware_error.any():
            return True
        np.greater_equal(s.temperature, safety.temperature_shutdown, out=f)
        if f.any():
            return True
        np.greater(s.age, safety.stale_after, out=f)
        return bool(f.any())

    def step(self, t: float) -> None:
        """The fault stage: joint faults when any needs attention; the supply on slow ticks."""
        s = self.state
        if self._needs_attention():
            self._joint_faults(t)
        if s.slow:  # voltages change with the slow read only
            self._supply(t)

    def _joint_faults(self, t: float) -> None:
        """Per joint: re-arm after a reboot, hardware error, overheating, stale or fresh data;
        and the brown-out check (many input-voltage errors at once → e-stop)."""
        s = self.state
        safety = s.rig.safety
        # Half the servos (at least two) in input-voltage shutdown at once: the supply failed
        # (a brown-out), not the servos — e-stop rather than reboot them into it.
        # A fault is an edge: servos whose error is being handled already (rebooting, waiting
        # for the supply, disabled, lost) are not counted again — after a Reset their latched
        # bits must not e-stop the rig once more.
        handled = np.isin(s.status, _HANDLED)
        n_volt = int(np.count_nonzero((s.hardware_error & INPUT_VOLTAGE_ERROR) & ~handled))
        if n_volt >= max(2, len(s.joints) // 2) and s.phase is LoopPhase.RUNNING:
            s.supply_fault_at = t
            self.events.fault(t, "", "voltage", f"{n_volt} servos report an input-voltage error")
            self.servos.estop(t, "supply voltage")
        if s.hardware_error.any():
            self._brownout(t, handled)
            self._host_stall(t)
        for i in range(len(s.joints)):
            js = s.status[i]
            if js == JointStatus.LOST or js == JointStatus.DISABLED:
                continue
            if js == JointStatus.REBOOTING:
                if s.health[i].waiting_for_supply:
                    self._await_supply(i, t)
                elif t >= s.health[i].rearm_at:
                    self._after_reboot(i, t)
                continue
            if s.hardware_error[i] != 0:
                self.on_hardware_error(i, t)
                continue
            if s.temperature[i] >= safety.temperature_shutdown:
                self.servos.disable(i, t, "overheating", f"{s.temperature[i]:.0f} °C")
                continue
            stale = s.age[i] > safety.stale_after and (
                self.buses.misses[i] >= STALE_READS or bool(s.measurement_bad[i])
            )
            if js == JointStatus.OK and stale:
                s.status[i] = JointStatus.STALE
                invalid = bool(s.measurement_bad[i])
                why = "non-finite measurement" if invalid else "stale data"
                if s.phase is not LoopPhase.PARKING:  # the park holds through a stale tick
                    self.motions.cancel_on(np.array([i]), t, f"{why} on {s.names[i]}")
                s.hold[i] = s.command_prev[i]
                if invalid:
                    self._measurement_fault(i, t)
                else:
                    self.events.fault(t, s.names[i], "stale", f"no fresh data for {s.age[i]:.3f} s")
                s.health[i].stale_kind = "non_finite" if invalid else "stale"
                s.health[i].stale_open = True
            elif js == JointStatus.STALE and not stale:
                s.status[i] = JointStatus.OK
                s.hold[i] = s.command_prev[i]
                self._clear_stale(i, t)
            elif not stale and s.health[i].stale_open:
                # fresh again while off (an e-stop turned it limp while it was stale): the
                # stale fault is over, whatever re-arms the joint later
                self._clear_stale(i, t)

    def _brownout(self, t: float, handled: npt.NDArray[np.bool_]) -> None:
        """Half the servos (at least two) reset within :data:`BROWNOUT_WINDOW` — each came
        back from a silence with torque off, unasked — is a brown-out: e-stop, as for a supply
        out of range (each one is also rebooted to a known state, as a hardware error)."""
        s = self.state
        new = ((s.hardware_error & TORQUE_LOST) != 0) & ~handled
        if not new.any():
            return
        s.torque_lost_at[new] = t
        recent = np.flatnonzero(t - s.torque_lost_at <= BROWNOUT_WINDOW)
        if len(recent) < max(2, len(s.joints) // 2) or s.phase is not LoopPhase.RUNNING:
            return
        s.supply_fault_at = t
        servos = ", ".join(self._servo_label(int(i)) for i in recent)
        self.events.fault(
            t,
            "",
            "voltage",
            f"{len(recent)} servos reset within {BROWNOUT_WINDOW:g} s ({servos}: each came back "
            "with torque off, unasked) — a brown-out: their supply dipped below their reset "
            "level. Check the power supply's current rating and the cables, then reset",
        )
        self.servos.estop(t, "supply voltage (brown-out)")

    def _host_stall(self, t: float) -> None:
        """Every servo of a bus (at least two) tripped its Bus Watchdog, and none reports
        another error: nothing reached them for longer than ``watchdog.bus_watchdog`` — the
        host stalled (the loop's deadline misses say by how long), not the servos.  Each trip
        is cleared and the watchdog armed again (no reboot, none spent from the budget); the
        joints hold, ``rebooting``, and re-arm at their present pose once a health reading
        taken after ``safety.reboot_settle`` shows the trip gone — a trip that stays is then a
        hardware error of that servo (rebooted, within the budget).  One ``host_stall`` fault
        names the bus and its joints; each joint's ``fault_cleared`` follows its re-arm.  The
        host stalling again before that re-arm is handled the same way (the trips are cleared
        again), never as the servos' hardware error."""
        s = self.state
        for bus in self.buses.names:
            idx = self.buses.joint_indices(bus)
            if len(idx) < 2 or not np.all(s.hardware_error[idx] == WATCHDOG_TRIPPED):
                continue
            if not all(
                s.status[i] in (JointStatus.OK, JointStatus.STALE)
                or (
                    s.status[i] == JointStatus.REBOOTING
                    and s.health[i].cleared_kind == "host_stall"
                    and s.status_stamp[i] > s.health[i].trip_stamp
                )
                for i in idx
            ):  # being handled already (a joint rebooting, disabled, lost, off); tripped again,
                continue  # by a health reading newer than the last clear's: the host again
            try:
                self.buses.rearm_watchdog(bus, s.rig.watchdog.bus_watchdog)
            except BusLost:
                self.servos.bus_lost(bus, t)
                continue
            except DriverError as exc:  # each servo's trip is then handled on its own
                log.warning("bus %s: clearing the Bus Watchdog failed: %s", bus, exc)
                continue
            cleared = self.clock()
            names = [s.names[i] for i in idx]
            self.motions.cancel_on(idx, t, f"host stall: bus {bus}'s Bus Watchdog tripped")
            settle = s.rig.safety.reboot_settle
            for i in (int(k) for k in idx):
                h = s.health[i]
                h.rebooted_at, h.rearm_at, h.cleared_kind = t, t + settle, "host_stall"
                h.trip_stamp = cleared  # a reading taken after it that still shows a trip
                s.status[i] = JointStatus.REBOOTING
            s.force_slow = True
            self.events.fault(
                t,
                "",
                "host_stall",
                f"every servo on bus {bus} tripped its Bus Watchdog "
                f"({s.rig.watchdog.bus_watchdog * 1000:.0f} ms without a packet): the host "
                "stalled, not the servos — watchdog cleared and re-armed, no reboot; "
                f"{', '.join(names)} re-arm at their present pose. Frequent stalls: see the "
                "loop's deadline misses (motiond status), give the daemon a real-time priority "
                "(docs/operations.md), or lengthen watchdog.bus_watchdog",
                bus=bus,
                details={"joints": names},
            )

    def measured_supply(self, since: float = -math.inf) -> float:
        """The supply [V]: the median of the plausible voltage readings (implausible ones are
        NaN already) of the servos that answer now (not lost, data not stale — a silent servo's
        last reading may be from before a dip), taken after ``since`` [s] if given, so one
        servo's odd reading does not stop the rig; NaN when there is no such reading."""
        s = self.state
        fresh = (s.status != JointStatus.LOST) & (s.age <= s.rig.safety.stale_after)
        fresh &= s.status_stamp > since
        v = s.voltage[fresh & np.isfinite(s.voltage)]
        return float(np.median(v)) if v.size else math.nan

    def supply_in_range(self, volts: float) -> bool:
        """True when ``volts`` [V] lies strictly inside the voltage shutdown band (NaN: no)."""
        s = self.state
        safety = s.rig.safety
        return safety.voltage_low_shutdown < volts < safety.voltage_high_shutdown

    def _supply(self, t: float) -> None:
        """E-stop (during shutdown: torque off now) when the supply is out of range."""
        s = self.state
        safety = s.rig.safety
        # A brown-out — which also shuts the servos down with an input-voltage error — stops
        # the rig; so does a supply that reads out of range on most servos.
        supply = self.measured_supply()
        low = supply <= safety.voltage_low_shutdown
        high = supply >= safety.voltage_high_shutdown
        if (low or high) and s.phase in (LoopPhase.RUNNING, LoopPhase.PARKING):
            s.supply_fault_at = t
            self.events.fault(t, "", "voltage", f"supply voltage {supply:.2f} V out of range")
            if s.phase is LoopPhase.PARKING:
                self.shutdown.emergency_stop_now("supply voltage out of range during shutdown")
            else:
                self.servos.estop(t, "voltage")

    def _servo_label(self, i: int) -> str:
        """``servo 4`` for joint ``i`` (its bus ID)."""
        s = self.state
        servo = s.joints[i].servo
        return f"servo {s.rig.servos[servo].id if servo is not None else '?'}"

    def on_hardware_error(self, i: int, t: float) -> None:
        """Joint ``i``'s servo reports an error: reboot it within the budget, else disable;
        an input-voltage error alone waits for the supply first (:meth:`_await_supply`)."""
        s = self.state
        safety = s.rig.safety
        h = s.health[i]
        h.reboots = [r for r in h.reboots if t - r < safety.reboot_window]
        bits = int(s.hardware_error[i])
        what = _what_failed(bits)
        self.motions.cancel_on(
            np.array([i]), t, f"hardware error on {s.names[i]} ({self._servo_label(i)}: {what})"
        )
        if bits == INPUT_VOLTAGE_ERROR and not self._supply_back(i):
            self._wait_for_supply(i, t)
            return
        h.supply_wait = math.nan
        h.cleared_kind = "hardware_error"  # whatever it waited for before, it is this now
        if len(h.reboots) >= safety.reboot_attempts:
            self.servos.disable(i, t, "hardware_error", f"{what} after {len(h.reboots)} reboot(s)")
            return
        h.reboots.append(t)
        h.rebooted_at = t
        if bits == INPUT_VOLTAGE_ERROR:
            what += f" (its supply back at {float(s.voltage[i]):.2f} V)"
        self.events.fault(t, s.names[i], "hardware_error", f"{what}; rebooting")
        s.status[i] = JointStatus.REBOOTING
        h.rearm_at = t + safety.reboot_settle
        s.force_slow = True
        if not self.servos.servo_op(i, t, "reboot", lambda: self.buses.reboot(i)):
            h.rearm_at = t  # counts as a failed attempt at the next check

    def _supply_back(self, i: int) -> bool:
        """True when joint ``i``'s servo, waiting for its supply, answers (fresh data) with a
        health reading taken since it began waiting whose voltage lies inside the shutdown
        band: a reboot now clears its input-voltage error for good.  (The error bits may come
        with a fast read, the voltage only with the health read: the reading that counts is
        one taken after the error was seen.)"""
        s = self.state
        h = s.health[i]
        if not h.waiting_for_supply or s.age[i] > s.rig.safety.stale_after:
            return False  # not waiting yet; or silent: unplugged, browned out, still booting
        if not s.status_stamp[i] > h.supply_wait:
            return False  # no health reading since it began waiting
        return self.supply_in_range(float(s.voltage[i]))

    def _wait_for_supply(self, i: int, t: float) -> None:
        """Joint ``i``'s servo has latched an input-voltage error: it waits, ``rebooting``,
        with no reboot spent, until a health reading taken since shows its supply back in
        range (the next slow read is asked for now)."""
        s = self.state
        h = s.health[i]
        if h.waiting_for_supply:
            return
        safety = s.rig.safety
        h.supply_wait = t
        h.rearm_at = math.inf
        s.status[i] = JointStatus.REBOOTING
        s.force_slow = True
        self.events.fault(
            t,
            s.names[i],
            "hardware_error",
            "error bits 0x01 (input voltage, latched in the servo until a reboot); rebooted "
            f"once it answers with its supply inside {safety.voltage_low_shutdown:g}–"
            f"{safety.voltage_high_shutdown:g} V",
        )

    def _await_supply(self, i: int, t: float) -> None:
        """A servo waiting for its supply: once it answers with a health reading taken since
        it began waiting — rejoin if the error is gone (power-cycled by the dip), reboot if
        the supply is back in range (or other error bits came up), else wait on."""
        s = self.state
        h = s.health[i]
        fresh = s.age[i] <= s.rig.safety.stale_after
        if not (fresh and s.status_stamp[i] > h.supply_wait):
            return  # silent (booting after a brown-out) or no health reading since
        bits = int(s.hardware_error[i])
        if bits == 0:
            h.supply_wait = math.nan
            self._rejoin(i, t)
        elif bits != INPUT_VOLTAGE_ERROR or self._supply_back(i):
            self.on_hardware_error(i, t)  # the reboot it waited for (within the budget)

    def _after_reboot(self, i: int, t: float) -> None:
        """Re-arm once the servo answers again with a health reading taken after its reboot;
        a servo still silent ``REBOOT_TIMEOUT`` after the settle time counts as a failed try."""
        s = self.state
        settled = s.health[i].rebooted_at + s.rig.safety.reboot_settle
        data_after = t - s.age[i] > settled  # readings during boot are not trusted
        health_after = s.status_stamp[i] > settled
        if not (data_after and health_after):
            if t < s.health[i].rearm_at + REBOOT_TIMEOUT:
                return
            # still silent: a failed try, whatever its last reading showed (a clean one is no
            # reason to re-arm; an input-voltage error is no reason to wait on for the supply)
            s.hardware_error[i] = int(s.hardware_error[i]) | SILENT_AFTER_REBOOT
        elif s.hardware_error[i] == 0:
            self._rejoin(i, t)
            return
        self.on_hardware_error(i, t)  # another reboot within the budget, or disabled

    def _clear_stale(self, i: int, t: float) -> None:
        """Joint ``i``'s data is fresh (and finite) again: its open ``stale`` or
        ``non_finite`` measurement fault is cleared."""
        s = self.state
        h = s.health[i]
        if h.stale_open:
            h.stale_open = False
            self.events.event(t, "fault_cleared", {"joint": s.names[i], "fault": h.stale_kind})

    def _measurement_fault(self, i: int, t: float) -> None:
        """Joint ``i``'s servo reported a non-finite position/velocity/effort: a
        ``non_finite`` fault (``what: measurement``) naming the servo, its bus and the
        values; the joint is ``stale`` meanwhile (it holds its last command)."""
        s = self.state
        servo = s.joints[i].servo
        bus = s.rig.servos[servo].bus if servo is not None else "?"
        note = s.measurement_note.get(i, "a non-finite value")
        self.events.fault(
            t,
            s.names[i],
            "non_finite",
            f"non-finite measurement from {self._servo_label(i)} on bus {bus} ({note}): "
            "its data is treated as stale — motion cancelled, holding its last command; it "
            "rejoins when the servo reports finite values again. Check the servo's firmware "
            "and its bus (a driver decoding bug would show on every servo of the model)",
            details={"what": "measurement", "source": f"bus {bus}, {self._servo_label(i)}"},
        )

    def write_guard(self, t: float) -> None:
        """React to the write guard (:meth:`BusGroup._finite_goals`): each joint whose goal
        or goal current was not finite at this tick's write — its servo was sent its last
        finite goal instead — holds there from now on (no effort, faded in again later), the
        motion driving it is cancelled with the reason, and a ``non_finite`` fault names the
        joint, what was not finite (``reference``, ``feedforward`` or ``command``) and the
        motion that produced it.  The fault is an edge: raised once, ``fault_cleared`` at the
        first write with finite values; while it lasts, any motion on the joint is cancelled.
        Nothing to do (one attribute test) when no joint is or was flagged."""
        s = self.state
        flagged = self.buses.nonfinite_any
        if not flagged and not s.nonfinite_open_any:
            return
        bad = np.flatnonzero(self.buses.nonfinite) if flagged else np.zeros(0, np.intp)
        ref_bad = [
            s.names[i]
            for i in bad
            if not (
                math.isfinite(s.ref[i]) and math.isfinite(s.ref_v[i]) and math.isfinite(s.ref_a[i])
            )
        ]
        faults: list[tuple[int, str, str, dict[str, object]]] = []
        for i in (int(k) for k in bad):
            name = s.names[i]
            motion = next((a for a in s.active if i in a.idx), None)
            source: dict[str, object] = (
                {"motion_id": motion.id, "motion": motion.label} if motion is not None else {}
            )
            came = f" from motion {motion.id} ({motion.label})" if motion is not None else ""
            if name in ref_bad:
                what = "reference"
                detail = (
                    f"reference {s.ref[i]} rad, velocity {s.ref_v[i]}, acceleration "
                    f"{s.ref_a[i]}{came}"
                )
            elif not math.isfinite(s.feedforward[i]):
                what = "feedforward"
                cause = (
                    f": the reference of {', '.join(ref_bad)} is not finite"
                    if ref_bad
                    else ": check the rig's kinematics/payload (masses, inertias, gravity)"
                )
                detail = f"feedforward {s.feedforward[i]} (inverse dynamics{cause})"
            else:
                what = "command"
                detail = (
                    f"goal {s.command[i]}, effort {s.command_effort[i]} (the safety "
                    "shaping or the servo conversion: check the joint's limits, gear and offset)"
                )
            reason = f"non-finite {what} on {name}"
            if motion is not None:
                self.motions.cancel_on(np.array([i]), t, f"{reason}: {detail}")
            if not s.nonfinite_open[i]:
                faults.append((i, what, detail, source))
        for i in (int(k) for k in bad):  # after the cancels: they hold ref, which is not finite
            held = self.buses.held_position(i)
            s.hold[i] = s.ref[i] = s.command[i] = s.command_prev[i] = held
            s.ref_v[i] = s.ref_a[i] = 0.0
            s.feedforward_ramp[i] = 0.0
        for i, what, detail, source in faults:
            s.nonfinite_open[i] = True
            self.events.fault(
                t,
                s.names[i],
                "non_finite",
                f"non-finite {what} ({detail}) never sent: {self._servo_label(i)} holds its last "
                f"finite goal ({s.hold[i]:.4f}); send a new motion once the cause is fixed "
                "(cleared at the first finite command)",
                details={"what": what, **source},
            )
        for k in np.flatnonzero(s.nonfinite_open & ~self.buses.nonfinite):
            s.nonfinite_open[k] = False
            self.events.event(t, "fault_cleared", {"joint": s.names[k], "fault": "non_finite"})
        s.nonfinite_open_any = bool(s.nonfinite_open.any())

    def _rejoin(self, i: int, t: float) -> None:
        """Joint ``i``'s servo is healthy again: re-armed at its present pose (``fault_cleared``)
        — or limp, while e-stopped with ``then: torque_off``; a stale fault raised before its
        reboot is cleared too (its data is fresh: it answered after the reboot)."""
        s = self.state
        self._clear_stale(i, t)
        h = s.health[i]
        kind, h.cleared_kind = h.cleared_kind, "hardware_error"
        if s.phase is LoopPhase.ESTOP and s.rig.shutdown.then == "torque_off":
            s.status[i] = JointStatus.OFF  # healthy again, but e-stopped: stays limp
            self.events.event(t, "fault_cleared", {"joint": s.names[i], "fault": kind})
        elif h.limp:  # a torque-off was asked meanwhile: healthy again, it stays limp
            h.limp = False
            s.status[i] = JointStatus.OFF
            self.servos.torque_off(i, t)  # whatever the servo kept (a host stall: torque on)
            self.events.event(t, "fault_cleared", {"joint": s.names[i], "fault": kind})
        elif self.servos.arm(i, t):
            self.events.event(t, "fault_cleared", {"joint": s.names[i], "fault": kind})

    def retry_lost(self, t: float) -> None:
        """When a retry is due, reopen each lost bus and re-arm its joints at the present pose
        (limp instead, while e-stopped with ``then: torque_off``); a joint waiting for its
        supply waits on, ``rebooting`` (its servo keeps its latched input-voltage error: a
        torque-on would not take)."""
        s = self.state
        if t < s.retry_at:
            return
        s.retry_at = math.inf
        for bus in self.buses.names:
            idx = self.buses.joint_indices(bus)
            if not np.all(s.status[idx] == JointStatus.LOST):
                continue
            try:
                self.buses.reopen(bus, t, s.rig.watchdog.bus_watchdog)
            except (BusLost, DriverError) as exc:
                log.debug("bus %s still lost: %s", bus, exc)
                s.retry_at = min(s.retry_at, t + s.rig.watchdog.port_retry)
                continue
            self.read.gather(t)
            for i in idx:
                if s.health[i].waiting_for_supply:
                    s.status[i] = JointStatus.REBOOTING
                elif s.phase is LoopPhase.ESTOP and s.rig.shutdown.then == "torque_off":
                    s.status[i] = JointStatus.OFF
                elif s.health[i].limp:  # a torque-off was asked while it was lost
                    s.health[i].limp = False
                    s.status[i] = JointStatus.OFF
                    self.servos.torque_off(int(i), t)
                else:
                    self.servos.arm(int(i))
            self.events.event(t, "fault_cleared", {"bus": bus, "fault": "port_lost"})


def _what_failed(bits: int) -> str:
    """The words for a servo's hardware-error ``bits`` (its own 8, plus the drivers' findings
    :data:`WATCHDOG_TRIPPED` and :data:`TORQUE_LOST`, and :data:`SILENT_AFTER_REBOOT`)."""
    parts = []
    if bits & 0xFF:
        parts.append(f"error bits 0x{bits & 0xFF:02x}")
    if bits & WATCHDOG_TRIPPED:
        parts.append("Bus Watchdog tripped")
    if bits & TORQUE_LOST:
        parts.append(
            "torque off, unasked: the servo reset (its supply dipped or its cable is loose)"
        )
    if bits & SILENT_AFTER_REBOOT:
        parts.append(f"still silent {REBOOT_TIMEOUT:g} s after its reboot's settle time")
    return ", ".join(parts) or f"error bits 0x{bits:02x}"
