"""The words of the client seam, each defined once: goto profiles, joint kinds and statuses,
the loop's phases, motion statuses, fault kinds.

Everything that names one of these — the API's request and response models, the loop's
commands and snapshot, the Python client, ``motionctl``, the OpenAPI schema — imports it from
here, so adding a word is one edit. A ``Literal`` type gives mypy the closed set; the tuple
beside it gives the same set at run time (``motionctl``'s choices, start-up checks).

Adding a goto profile: add its name to :data:`GotoProfile`; the loop takes the builder
``<name>_goto`` from :mod:`motiond.controllers.motion.goto` (checked when the loop's module is
imported, and by ``tests/daemon/test_kinds.py``).

This module imports nothing but the standard library: the client and ``motionctl`` load it.
"""

from __future__ import annotations

from typing import Literal, get_args

__all__ = [
    "ACTIVE_FAULT_KINDS",
    "FAULT_LOG_KINDS",
    "GOTO_PROFILES",
    "JOINT_KINDS",
    "JOINT_STATUSES",
    "LOOP_PHASES",
    "MOTION_ENDS",
    "MOTION_STATUSES",
    "PLANNED_GOTO_PROFILES",
    "TRACKING_STATUSES",
    "ActiveFaultKind",
    "GotoProfile",
    "JointKind",
    "JointStatusName",
    "LoopPhase",
    "MotionStartStatus",
    "MotionStatus",
    "TrackingStatusName",
]

GotoProfile = Literal["minimum_jerk", "quintic", "min_effort"]
"""The time profile of a joint goto (from rest; a moving joint always blends in by a quintic
that keeps its velocity).  ``min_effort`` is planned off the tick (thesis ch. 7: the path that
minimises ∫τᵀWτ dt through the rig's inverse dynamics); the others are built in the tick."""
GOTO_PROFILES: tuple[GotoProfile, ...] = get_args(GotoProfile)
DEFAULT_GOTO_PROFILE: GotoProfile = "minimum_jerk"
PLANNED_GOTO_PROFILES: frozenset[GotoProfile] = frozenset({"min_effort"})
"""The profiles the planner computes (:mod:`motiond.daemon.planner`): the goto answers
``planning`` and starts when its plan arrives."""

JointKind = Literal["revolute", "prismatic"]
"""A revolute joint's positions are in [rad], a prismatic one's in [m]."""
JOINT_KINDS: tuple[JointKind, ...] = get_args(JointKind)

JointStatusName = Literal["ok", "stale", "rebooting", "disabled", "lost", "off"]
"""A joint's health as the loop publishes it: the lower-case names of
:class:`motiond.daemon.loop_state.JointStatus` (a test keeps the two equal)."""
JOINT_STATUSES: tuple[JointStatusName, ...] = get_args(JointStatusName)

PeerStateName = Literal["unknown", "up", "lost"]
"""A peer rig of a network as this part sees it (docs/networks.md): not heard yet, its
heartbeats arrive, silent too long (or its daemon went) — the values of
:class:`motiond.daemon.peer_monitor.PeerState`."""
PEER_STATES: tuple[PeerStateName, ...] = get_args(PeerStateName)

PeerChange = Literal["joined", "lost"]
"""What happened to a peer, as the behaviour hears it (the facts ``joined(p)``, ``lost(p)``)."""
PeerEvent = Literal["joined", "lost", "mismatch"]
"""A ``peer`` entry of the event log: a change, or a heartbeat of another network."""
PEER_EVENTS: tuple[PeerEvent, ...] = get_args(PeerEvent)

LoopPhase = Literal["starting", "running", "estop", "parking", "stopped"]
"""The loop's phase: ``starting`` until its first snapshot, then the values of
:class:`motiond.daemon.loop_state.LoopPhase`."""
LOOP_PHASES: tuple[LoopPhase, ...] = get_args(LoopPhase)

MotionStatus = Literal[
    "planning", "planned", "started", "retargeted", "reached", "finished", "cancelled", "failed"
]
"""Where a motion stands: ``planning`` (computed off the tick; it starts when its plan
arrives), ``planned`` (a plan shown before it runs, waiting for its start); ``started``
(``retargeted``: a tracking motion given a new target); ``reached`` (a tracker at its target;
it keeps tracking); ``finished``, ``cancelled`` (replaced, held, stopped, a fault) or
``failed`` (could not start, or a tracker's target is out of reach)."""
MOTION_STATUSES: tuple[MotionStatus, ...] = get_args(MotionStatus)

MotionStartStatus = Literal["planning", "started", "retargeted", "failed"]
"""What a command did to the motion it asked for (its answer's ``motions``)."""

MOTION_ENDS: frozenset[MotionStatus] = frozenset({"finished", "reached"})
"""The statuses a waiting client counts as success (``motionctl event --wait``)."""

TrackingStatusName = Literal["tracking", "reached", "unreachable"]
"""A Cartesian tracker's status (values of
:class:`motiond.controllers.motion.tracking.TrackingStatus`)."""
TRACKING_STATUSES: tuple[TrackingStatusName, ...] = get_args(TrackingStatusName)

ActiveFaultKind = Literal["non_finite", "estop"]
"""An active fault that is not a joint's status: a joint holding after a non-finite command,
or the e-stop."""
ACTIVE_FAULT_KINDS: tuple[ActiveFaultKind, ...] = get_args(ActiveFaultKind)

FAULT_LOG_KINDS: frozenset[str] = frozenset({"fault", "fault_cleared"})
"""Event-log kinds that are faults (``GET /v1/faults``, ``/v1/stream/faults``)."""
