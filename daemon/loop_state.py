"""The control loop's state: plain data, allocated once at start-up, read and written by stages.

:class:`LoopState` holds what the stages of :class:`~motiond.daemon.control_loop.ControlLoop`
share — the measured state in joint space, the reference, the command, each joint's
:class:`JointStatus` and reboot history, the active motions, the loop's :class:`LoopPhase`,
this tick's events and the behaviour network's inputs.  It has no behaviour of its own; each
stage declares which of its fields it reads and writes (``reads``/``writes``, checked against
the stage's code by ``tests/daemon/test_loop_stages.py``).  Every array is allocated here, once:
a warm tick writes into them in place.

Per-joint states (``JointStatus``) and their reactions (:mod:`motiond.daemon.loop_faults`):

* ``ok`` — follows its reference.
* ``stale`` — its data is older than ``safety.stale_after``, or not finite (a NaN/±inf
  reading, replaced by its last finite one: a ``non_finite`` fault): its motion is cancelled
  and it holds its last command; it returns to ``ok`` by itself when fresh data arrives.
* ``rebooting`` — its servo reported a hardware error: rebooted, then re-armed at its present
  pose after ``safety.reboot_settle``; more than ``safety.reboot_attempts`` reboots within
  ``safety.reboot_window`` → ``disabled``.  A servo whose only error is the latched
  input-voltage bit is rebooted only once it answers with its supply back in range (until
  then it waits, ``waiting_for: supply`` in the active faults, no reboot spent).
* ``disabled`` — torque off, excluded from commands, a ``fault`` event; only ``Reset`` re-arms.
* ``lost`` — its bus's port is gone: the loop retries every ``watchdog.port_retry`` and re-arms
  the joints at their present pose when the bus is back (meanwhile the servos' Bus Watchdog
  stops them).
* ``off`` — torque off on request (``Torque(False)``, e-stop with ``then: torque_off``).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from motiond.controllers.esm import ClientEvent, Input, TickResult
from motiond.controllers.motion.base import JointLimits as MotionLimits
from motiond.controllers.motion.base import Motion
from motiond.controllers.motion.tracking import CartesianTracker, TrackingLimits, TrackingStatus
from motiond.daemon.path_error import PathMonitor
from motiond.daemon.rig_config import JointConfig, RigConfig
from motiond.daemon.safety import JointArrays
from motiond.daemon.service import CommandOutcome

if TYPE_CHECKING:
    from motiond.daemon.loop_teach import TeachSession

__all__ = [
    "MIN_PLAUSIBLE_VOLTAGE",
    "ActiveMotion",
    "FloatArray",
    "JointHealth",
    "JointStatus",
    "LoopEvent",
    "LoopPhase",
    "LoopState",
    "PendingPlan",
    "finite_or_none",
]

FloatArray = npt.NDArray[np.float64]
MIN_PLAUSIBLE_VOLTAGE = 1.0
"""Voltage readings below this [V] are discarded (no servo answers on such a supply)."""


class JointStatus(enum.IntEnum):
    """A joint's health as the loop tracks it (see the module docstring)."""

    OK = 0
    STALE = 1
    REBOOTING = 2
    DISABLED = 3
    LOST = 4
    OFF = 5


class LoopPhase(str, enum.Enum):
    """The loop's phase."""

    RUNNING = "running"
    ESTOP = "estop"
    PARKING = "parking"
    STOPPED = "stopped"


@dataclass(frozen=True)
class LoopEvent:
    """An event the loop raises for the behaviour network and the event log.

    Attributes:
        kind: ``motion`` (finished/failed/cancelled), ``fault``, ``fault_cleared``, ``state``.
        data: details (joint, servo id, fault kind, message, …).
    """

    kind: str
    data: Mapping[str, Any]


@dataclass
class ActiveMotion:
    """A motion (or Cartesian tracker) driving some joints, as the loop runs it.

    Attributes:
        motion: what it samples (for a tracker: the tracker itself).
        idx: the indices of the joints it drives.
        id: its motion id, unique while the daemon runs (every ``motion`` event names it;
            ``GET /v1/motions/{id}``).
        start: when it started [s] (loop time).
        label: its name in events and the snapshot (a clip, ``goto``, ``pose:<frame>``, …).
        origin: who started it: ``client``, ``behaviour`` or ``ik`` (those two report
            finished/failed into the network), ``stopped`` once the network stopped it.
        tracker: a Cartesian tracker (stepped, never done), or None.
        fact: the name of its finished/failed facts (``""`` → ``label``).
        reported: the tracker status last reported as an event.
        goal_q: the tracker's goal IK solution (warm start of the next) [rad or m per DOF].
        monitor: a Cartesian clip's path error (:mod:`motiond.daemon.path_error`), or None.
    """

    motion: Motion
    idx: npt.NDArray[np.intp]
    start: float
    label: str
    origin: str = "client"
    id: int = 0
    tracker: CartesianTracker | None = None
    fact: str = ""
    reported: TrackingStatus = TrackingStatus.TRACKING
    goal_q: FloatArray | None = None
    monitor: PathMonitor | None = None


@dataclass
class PendingPlan:
    """A motion being planned off the tick (:mod:`motiond.daemon.planner`).

    Attributes:
        idx: the joints it will drive.
        start: their reference when it was asked for [rad or m] (the plan starts there).
        label: its name in events (``goto``, a pose, a clip, ``path:<frame>``).
        origin: who asked: ``client`` or ``behaviour`` (which hears finished/failed).
        fact: the name of its finished/failed facts (``""`` → ``label``).
        asked: when it was asked for [s] (loop time).
        show: plan it and show it: it waits, ``planned``, for a start command.
        any_joints: the plan chooses its joints (a clip): ``idx`` are all the joints, and it is
            blended in from wherever they are when it arrives (no start check).
        motion: the plan, once it arrived (a shown plan waiting for its start).
        planned_at: when it arrived [s] (loop time; NaN before).
        figures: the plan's figures and planning time, for its motion events.
    """

    idx: npt.NDArray[np.intp]
    start: FloatArray
    label: str
    origin: str
    fact: str
    asked: float
    show: bool = False
    any_joints: bool = False
    motion: Motion | None = None
    planned_at: float = math.nan
    figures: dict[str, Any] = field(default_factory=dict)


@dataclass
class JointHealth:
    """A joint's reboot history: the times of its recent reboots [s] (the budget), when to
    re-arm [s], and since when its servo waits for its supply before it is rebooted [s]
    (NaN: not waiting; see :mod:`motiond.daemon.loop_faults`)."""

    reboots: list[float] = field(default_factory=list)
    rearm_at: float = math.inf
    supply_wait: float = math.nan
    rebooted_at: float = -math.inf
    """When its servo was last rebooted [s] (kept when ``Reset`` clears :attr:`reboots`)."""
    stale_open: bool = False
    """A ``stale`` fault was raised and not yet cleared (a stale joint may be rebooted —
    its silence tripped the Bus Watchdog — before its data is fresh again)."""
    stale_kind: str = "stale"
    """The kind of that fault: ``stale`` (no fresh data) or ``non_finite`` (a non-finite
    measurement, treated as stale data)."""
    cleared_kind: str = "hardware_error"
    """The fault its re-arm clears: ``hardware_error`` (a reboot), or ``host_stall`` (its Bus
    Watchdog cleared after a host stall, :mod:`motiond.daemon.loop_faults`)."""
    trip_stamp: float = -math.inf
    """When its Bus Watchdog was last cleared after a host stall [s] (a health reading taken
    later that still shows a trip is a stall again)."""
    op_failed: bool = False
    """A ``servo_error`` fault (a failed torque or reboot operation) was raised and not yet
    cleared: cleared when the joint is next armed (torque on at its present pose)."""
    limp: bool = False
    """A torque-off was asked while the joint was ``rebooting`` or ``lost``: once its servo
    is healthy again (or its bus back) it stays ``off``, not re-armed; ``Reset`` clears it."""

    @property
    def waiting_for_supply(self) -> bool:
        """True while the servo's input-voltage error waits for the supply to come back."""
        return not math.isnan(self.supply_wait)


class LoopState:
    """Everything the loop's stages share, allocated once for ``rig``.

    Per joint (loop order, :attr:`names`), positions in [rad] (revolute) or [m] (prismatic),
    velocities per second, efforts in [N·m] or [N].

    Args:
        rig: the validated config.
        feedforward_limit: per joint, the effort bound that keeps the goal offset τ/K within
            ``feedforward.max_offset`` [N·m or N] (inf for current control or unknown K; from
            the buses: :meth:`~motiond.daemon.bus_io.BusGroup.offset_effort_bounds`).
    """

    def __init__(self, rig: RigConfig, feedforward_limit: FloatArray) -> None:
        self.rig = rig
        self.joints: tuple[JointConfig, ...] = rig.actuated()
        self.names = tuple(j.name for j in self.joints)
        self.index = {name: i for i, name in enumerate(self.names)}
        """Joint name → its index in the arrays."""
        n = len(self.joints)
        self.limits = JointArrays(self.joints)
        """The soft limits and the derating thresholds, as arrays."""
        self.motion_limits = MotionLimits.build(
            self.names,
            self.limits.lower,
            self.limits.upper,
            self.limits.velocity,
            self.limits.acceleration,
        )
        """The limits motions are planned within."""
        tr = rig.tracking
        self.tracking_limits = TrackingLimits(
            tr.max_speed,
            tr.max_acceleration,
            tr.max_angular_speed,
            tr.max_angular_acceleration,
            tr.tolerance,
            tr.angular_tolerance,
        )
        """Bounds of Cartesian tracking (the config's ``tracking:``)."""
        self.dt = rig.loop.period
        """The loop period [s]."""
        # --- measured (the read stage) ---
        self.q = np.zeros(n)
        self.qd = np.zeros(n)
        self.effort = np.zeros(n)
        self.age = np.zeros(n)
        """Per joint: the age of its data [s] (inf: not finite, treated as stale)."""
        self.temperature = np.full(n, np.nan)
        """[°C]; NaN until read."""
        self.voltage = np.full(n, np.nan)
        """[V]; NaN until read, or implausible."""
        self.hardware_error = np.zeros(n, dtype=np.int64)
        self.status_stamp = np.full(n, -np.inf)
        """Per joint: when its health (temperature, voltage, error bits) was read [s]."""
        self.torque_lost_at = np.full(n, -np.inf)
        """Per joint: when its servo last came back with torque off, unasked [s]."""
        self.measurement_bad = np.zeros(n, dtype=np.bool_)
        """Per joint: its last reading had a non-finite position, velocity or effort (replaced
        by its last finite reading, its data age set to inf: treated as stale)."""
        self.measurement_note: dict[int, str] = {}
        """What was not finite in each bad joint's reading (``position nan``), for the fault."""
        # --- reference (motions, feedforward) ---
        self.hold = np.zeros(n)
        """Where each joint rests when no motion drives it."""
        self.ref = np.zeros(n)
        self.ref_v = np.zeros(n)
        self.ref_a = np.zeros(n)
        self.feedforward = np.zeros(n)
        """τ_ff at the reference [N·m or N] (computed whether or not it is sent)."""
        # --- command (safety, write) ---
        self.command = np.zeros(n)
        self.command_prev = np.zeros(n)
        self.command_effort = np.zeros(n)
        self.feedforward_enabled = rig.feedforward.enabled
        """Send τ_ff (``feedforward.enabled``)."""
        self.feedforward_limit = feedforward_limit
        self.feedforward_ramp = np.zeros(n)
        """Per joint: the fade-in factor of its feedforward (0 → 1 over ``feedforward.ramp``
        once the joint is ok; back to 0 whenever it is not)."""
        self.derate = np.ones(n)
        """Per joint: the derating factor of its limits (1: none; temperature and voltage)."""
        # --- joint health ---
        self.status = np.zeros(n, dtype=np.int64)
        """Per joint: its :class:`JointStatus`."""
        self.health = [JointHealth() for _ in range(n)]
        self.nonfinite_open = np.zeros(n, dtype=np.bool_)
        """Per joint: a ``non_finite`` fault on its command (reference or feedforward) is open."""
        self.nonfinite_open_any = False
        # --- motions ---
        self.active: list[ActiveMotion] = []
        self.last_motion_id = 0
        self.plans: dict[int, PendingPlan] = {}
        """The motions being planned, by motion id (they start when their plan arrives)."""
        # --- the loop ---
        self.phase = LoopPhase.RUNNING
        self.stop_reason = ""
        self.shutdown_deadline = math.inf
        """When the exit sequence gives up parking [s]."""
        self.tick_count = 0
        self.time = 0.0
        """This tick's time [s] (the scheduler's actual release)."""
        self.slow = True
        """This tick's read includes the health (temperature, voltage)."""
        self.force_slow = True
        """The next tick's read includes the health (asked for after a reboot)."""
        self.retry_at = math.inf
        """When to reopen lost buses [s]."""
        self.supply_fault_at = -math.inf
        """When the supply was last found out of range [s] (readings before it are stale)."""
        self.events: list[LoopEvent] = []
        """This tick's events (cleared after the publish stage)."""
        # --- the behaviour network ---
        self.network = False
        """The rig runs a behaviour network (its inputs are collected)."""
        self.esm_inputs: list[Input] = []
        """The network's inputs of this tick: client events, motion facts, driver faults."""
        self.client_waiting: list[tuple[ClientEvent, Future[CommandOutcome]]] = []
        """Client events taken this tick, answered after the network's step."""
        self.esm_result: TickResult | None = None
        """The network's latest step."""
        # --- teaching by demonstration ---
        self.teach: TeachSession | None = None
        """The teach session in progress (:mod:`motiond.daemon.loop_teach`), or None."""


def finite_or_none(x: float) -> float | None:
    """``x`` as a JSON number, or None when it is not finite (unknown, no end of its own)."""
    return float(x) if math.isfinite(x) else None
