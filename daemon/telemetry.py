"""What the daemon answers, as one set of typed models (pydantic): the loop's status snapshot,
joints, faults, motions, the behaviour network, the event log and the rig's description.

The same classes are produced by the control loop (:meth:`ControlLoop.snapshot` builds a
:class:`Status`), published by :class:`~motiond.daemon.loop_service.LoopService`, served by
the API (``response_model``: they are in the OpenAPI schema) and sent on the telemetry
stream, and parsed back by :class:`~motiond.daemon.client.Client` — so ``motionctl`` and any
script read attributes (``status.joints["elbow"].position``), never string keys, and a field
renamed on one side fails mypy on the other.

Units are SI: positions [rad] for revolute joints and [m] for prismatic ones, velocities
[rad/s or m/s], efforts [N·m or N], temperatures [°C], voltages [V], times and ages [s];
only :class:`LoopTiming` is in milliseconds (its keys say so). ``None`` (JSON ``null``) is a
value not known (a servo without a thermometer, a motion without an end of its own). Fields
marked *omitted when unset* are left out of the JSON instead of ``null``, as before these
models existed (the wire format is unchanged).

Replies also answer ``reply["field"]`` and ``reply.get("field", default)`` for scripts written
against the dictionaries the client returned before; new code reads attributes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from motiond.daemon.kinds import (
    ActiveFaultKind,
    JointKind,
    JointStatusName,
    LoopPhase,
    MotionStartStatus,
    MotionStatus,
    PeerStateName,
    TrackingStatusName,
)
from motiond.daemon.service import CommandOutcome, EventLogEntry, JointInfo, RigInfo

__all__ = [
    "ActiveFault",
    "ActiveMotion",
    "BusCounters",
    "EsmReply",
    "EsmState",
    "FaultsReply",
    "JointEntry",
    "JointModel",
    "JointState",
    "JointsReply",
    "LogEntryModel",
    "LogResponse",
    "LoopTiming",
    "MotionRecord",
    "MotionStamp",
    "MotionStart",
    "NetworkStatus",
    "OutcomeResponse",
    "PeerStatus",
    "Percentiles",
    "Reply",
    "RigInfoResponse",
    "Status",
    "Tracking",
    "json_ready",
]


def _unset(value: object) -> bool:
    return value is None


def _omitted(description: str) -> Any:
    """A field that is left out of the JSON when None."""
    return Field(default=None, exclude_if=_unset, description=f"{description} (omitted when unset)")


EsmValue = bool | int | float | str | None
"""A behaviour network variable's value (a value of another type is published as its text)."""


class Reply(BaseModel):
    """Base of every reply: immutable; unknown fields from a newer daemon are ignored."""

    model_config = ConfigDict(frozen=True, extra="ignore")

    def __getitem__(self, key: str) -> Any:
        """``reply["tick"]``, as the dictionaries of earlier clients answered (read only)."""
        if key not in type(self).model_fields:
            raise KeyError(key)
        return getattr(self, key)

    def get(self, key: str, default: Any = None) -> Any:
        """``reply.get("esm", {})``, as the dictionaries of earlier clients answered (a field
        that is None, or no field of that name, gives ``default``)."""
        value = getattr(self, key, None) if key in type(self).model_fields else None
        return default if value is None else value

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and key in type(self).model_fields


# --- the status snapshot ----------------------------------------------------------------------


class JointState(Reply):
    """One joint's latest state, as the loop last published it."""

    position: float = Field(description="measured position [rad or m]")
    velocity: float = Field(description="measured velocity [rad/s or m/s]")
    effort: float = Field(description="measured effort [N·m or N]")
    goal: float = Field(description="the position sent to the servo this tick [rad or m]")
    reference: float = Field(description="the motions' reference position [rad or m]")
    feedforward: float = Field(description="the effort feedforward sent [N·m or N]")
    temperature: float | None = Field(description="[°C]; null: not read (yet)")
    voltage: float | None = Field(description="supply at the servo [V]; null: not read (yet)")
    age: float | None = Field(description="age of the measurement [s]; null: never read")
    status: JointStatusName
    derate: float = Field(description="velocity/effort scale from temperature and voltage, 0–1")


class Tracking(Reply):
    """A Cartesian tracker's progress (a ``pose:<frame>`` motion)."""

    frame: str
    status: TrackingStatusName
    error: float | None = Field(description="distance from the frame to its target [m]")
    target: list[float] = Field(description="the target origin [x, y, z] in the world frame [m]")
    reason: str | None = _omitted("why it cannot reach the target")


class ActiveMotion(Reply):
    """A motion that drives joints now."""

    id: int = Field(description="the motion id (`GET /v1/motions/{id}`)")
    motion: str = Field(description="clip, pose, `goto`, `pose:<frame>`, `park`, …")
    joints: list[str]
    elapsed: float = Field(description="time since it started [s]")
    duration: float | None = Field(description="[s]; null: no end of its own (tracking, loops)")
    tracking: Tracking | None = _omitted("a Cartesian tracker's progress")
    path_error_mm: dict[str, float] | None = _omitted(
        "a Cartesian clip's frames: their latest distance from the planned path [mm]"
    )


class TeachState(Reply):
    """A teach session in progress (``POST /v1/teach``): the taught joints follow the hand."""

    joints: list[str] = Field(description="the taught joints")
    mode: str = Field(description="limp (torque off) or compliant (floating on the feedforward)")
    rate: float = Field(description="recording rate [Hz]")
    samples: int = Field(description="samples recorded so far")
    seconds: float = Field(description="how long has been recorded [s]")
    limit: float = Field(description="the longest recording [s]")
    recording: bool = Field(description="false once the limit was reached (still teaching)")


class ActiveFault(Reply):
    """A fault in force now: a joint that is not ok (``status``; ``fault: non_finite`` when it
    holds after a non-finite command), or the e-stop (``fault: estop`` alone)."""

    joint: str | None = _omitted("the joint")
    status: JointStatusName | None = _omitted("the joint's status")
    fault: ActiveFaultKind | None = _omitted("a fault that is not the joint's status")
    servo_id: int | None = _omitted("the joint's servo ID on its bus")
    bus: str | None = _omitted("the servo's bus")
    hardware_error: int | None = _omitted("the servo's Hardware Error Status bits")
    waiting_for: str | None = _omitted("what its reboot waits for (`supply`)")


class Percentiles(Reply):
    """A duration's distribution over the timing window [ms]."""

    p50: float = 0.0
    p99: float = 0.0
    max: float = 0.0


class LoopTiming(Reply):
    """The loop's timing statistics over its last ``window`` ticks (durations in ms)."""

    ticks: int = Field(default=0, description="ticks run since start")
    deadline_misses: int = Field(default=0, description="releases that came a period late")
    period_ms: float = Field(default=0.0, description="nominal tick period [ms]")
    achieved_rate_hz: float = Field(default=0.0, description="[Hz]")
    jitter_ms: Percentiles = Field(default_factory=Percentiles, description="release lateness")
    stages_ms: dict[str, Percentiles] = Field(
        default_factory=dict, description="per stage (read, compute, write, tick)"
    )
    window: int = Field(default=0, description="ticks the statistics cover")


class EsmState(Reply):
    """The behaviour network after its last step."""

    tick: int
    states: dict[str, str] = Field(description="machine → its present state")
    variables: dict[str, EsmValue] = Field(description="variable → its value")


class BusCounters(Reply):
    """One bus's health."""

    lost: bool = Field(description="the port is gone (unplugged); the loop retries it")
    bus_errors: dict[str, int] = Field(description="servo ID → failed reads since start")


class PeerStatus(Reply):
    """A peer rig of the network, as this part sees it now (docs/networks.md)."""

    state: PeerStateName = Field(
        description="unknown (not heard yet), up (heartbeats arrive), lost (silent too long, "
        "or its daemon went)"
    )
    run: str | None = Field(description="the peer daemon's run id (null: never heard)")
    heartbeat_age: float | None = Field(
        description="since its last valid heartbeat arrived, on this machine's clock [s]"
    )
    heartbeats: int = Field(description="valid heartbeats heard so far")
    reason: str = Field(description="why it is in that state")


class NetworkStatus(Reply):
    """The network this daemon runs its part of (``motiond --network FILE``)."""

    name: str = Field(description="the network's name")
    hash: str = Field(description="the network's hash, first 12 hex digits")
    rig: str = Field(description="this part's rig")
    peer_lost: float = Field(description="a peer silent this long is lost [s]")
    bound: float = Field(
        description="lost(peer) reaches the behaviour at most this long after the peer's "
        "last heartbeat arrived [s]"
    )
    peers: dict[str, PeerStatus] = Field(description="each peer rig")


class Status(Reply):
    """The loop's latest snapshot (``GET /v1/status``, each telemetry message's ``data``)."""

    rig: str
    tick: int = Field(description="the tick that published it; -1 before the first")
    time: float = Field(default=0.0, description="the loop clock at that tick [s]")
    state: LoopPhase = "starting"
    estop: bool = False
    torque: bool = Field(default=False, description="some joint is ok and holds torque")
    joints: dict[str, JointState] = Field(default_factory=dict)
    motions: list[ActiveMotion] = Field(default_factory=list)
    timing: LoopTiming = Field(default_factory=LoopTiming)
    faults: list[ActiveFault] = Field(default_factory=list)
    esm: EsmState | None = Field(default=None, description="null: the rig has no network")
    buses: dict[str, BusCounters] = Field(default_factory=dict)
    teach: TeachState | None = _omitted("teaching by demonstration, while it runs")
    network: NetworkStatus | None = _omitted("the network of rigs this daemon runs its part of")

    @classmethod
    def starting(cls, rig: str) -> Status:
        """What a service answers before the loop's first publish."""
        return cls(rig=rig, tick=-1)


# --- the other reads --------------------------------------------------------------------------


class JointModel(Reply):
    """A commandable joint and its limits."""

    name: str
    kind: JointKind
    lower: float = Field(description="lowest commandable position [rad or m]")
    upper: float = Field(description="highest commandable position [rad or m]")
    max_velocity: float = Field(description="[rad/s or m/s]")

    @classmethod
    def of(cls, joint: JointInfo) -> JointModel:
        """The model of ``joint``."""
        return cls(
            name=joint.name,
            kind=joint.kind,
            lower=joint.lower,
            upper=joint.upper,
            max_velocity=joint.max_velocity,
        )


class RigInfoResponse(Reply):
    """What this rig accepts."""

    name: str
    rate_hz: float
    joints: list[JointModel]
    frames: list[str]
    clips: list[str]
    events: list[str]

    @classmethod
    def of(cls, info: RigInfo) -> RigInfoResponse:
        """The model of ``info``."""
        return cls(
            name=info.name,
            rate_hz=info.rate_hz,
            joints=[JointModel.of(j) for j in info.joints],
            frames=list(info.frames),
            clips=list(info.clips),
            events=list(info.events),
        )


class JointEntry(Reply):
    """A joint's limits with its latest state (the state's fields are null until the loop has
    published one)."""

    kind: JointKind
    lower: float = Field(description="lowest commandable position [rad or m]")
    upper: float = Field(description="highest commandable position [rad or m]")
    max_velocity: float = Field(description="[rad/s or m/s]")
    position: float | None = None
    velocity: float | None = None
    effort: float | None = None
    goal: float | None = None
    reference: float | None = None
    feedforward: float | None = None
    temperature: float | None = None
    voltage: float | None = None
    age: float | None = None
    status: JointStatusName | None = None
    derate: float | None = None

    @classmethod
    def of(cls, joint: JointInfo, state: JointState | None) -> JointEntry:
        """``joint``'s limits with ``state``."""
        limits = JointModel.of(joint).model_dump(exclude={"name"})
        if state is None:
            return cls(**limits)
        return cls(**limits, **state.model_dump())


class JointsReply(Reply):
    """Each joint's limits with its latest state (`GET /v1/joints`)."""

    tick: int | None = Field(description="the tick of the state; null: none published yet")
    time: float | None = Field(description="the loop clock at that tick [s]")
    joints: dict[str, JointEntry]


class LogEntryModel(Reply):
    """One entry of the loop's event log (its ``data`` depends on its ``kind``: docs/api.md)."""

    seq: int
    tick: int
    time: float
    kind: str
    data: dict[str, Any]

    @classmethod
    def of(cls, entry: EventLogEntry) -> LogEntryModel:
        """The model of ``entry``."""
        return cls(
            seq=entry.seq,
            tick=entry.tick,
            time=entry.time,
            kind=entry.kind,
            data=json_ready(entry.data),
        )


class LogResponse(Reply):
    """Log entries after ``since``; ``missed`` counts entries no longer retained."""

    seq: int = Field(description="the newest sequence number; pass it as `since` next time")
    missed: int = 0
    entries: list[LogEntryModel]


class FaultsReply(Reply):
    """The faults in force and the most recent fault log entries (`GET /v1/faults`)."""

    active: list[ActiveFault]
    recent: list[LogEntryModel]
    seq: int = Field(description="the newest log sequence number; `GET /v1/log?since=` it")


class EsmReply(Reply):
    """The behaviour network's present states and variables, and the events it accepts."""

    tick: int = Field(description="the loop tick of the snapshot")
    esm: EsmState | None = Field(description="null: the rig has no network")
    events: list[str]


class MotionStart(Reply):
    """A motion a command started (or tried to): follow it with `GET /v1/motions/{id}` or
    `/v1/stream/motions`."""

    id: int = Field(description="the motion id, unique while the daemon runs")
    motion: str = Field(description="clip, pose, `goto`, `pose:<frame>`, …")
    status: MotionStartStatus
    reason: str = Field(default="", description="why it could not start (status failed)")


class OutcomeResponse(Reply):
    """A command the loop accepted (``data``: command-specific details, see
    :class:`~motiond.daemon.service.CommandOutcome`)."""

    accepted: bool
    reason: str = ""
    tick: int
    data: dict[str, Any] = Field(default_factory=dict)
    motion_id: int | None = Field(
        default=None,
        description="the id of the motion the command started, when it started exactly one "
        "(goto, play, pose; an event whose transition plays one)",
    )
    motions: list[MotionStart] = Field(
        default_factory=list, description="every motion the command started"
    )

    @classmethod
    def of(cls, outcome: CommandOutcome) -> OutcomeResponse:
        """The response for ``outcome``."""
        data = outcome.data
        motions: list[MotionStart] = []
        if isinstance(data.get("motions"), Sequence):  # a client event: what its tick started
            motions = [MotionStart.model_validate(m) for m in data["motions"]]
        elif isinstance(data.get("motion_id"), int):  # goto, play, pose
            label = str(data.get("motion") or f"pose:{data.get('frame', '')}")
            status: MotionStartStatus = "retargeted" if data.get("retarget") else "started"
            motions = [MotionStart(id=data["motion_id"], motion=label, status=status)]
        return cls(
            accepted=outcome.accepted,
            reason=outcome.reason,
            tick=outcome.tick,
            data=json_ready(data),
            motion_id=motions[0].id if len(motions) == 1 else None,
            motions=motions,
        )


class MotionStamp(Reply):
    """When something happened: the loop tick, its time [s] and the log entry's seq."""

    tick: int
    time: float
    seq: int


class MotionRecord(Reply):
    """One motion as the loop last reported it (`GET /v1/motions/{id}`)."""

    id: int
    motion: str = Field(description="clip, pose, `goto`, `pose:<frame>`, `park`, …")
    status: MotionStatus
    final: bool = Field(description="true once it ended (finished, cancelled, failed to start)")
    reason: str = Field(default="", description="why it was cancelled or failed")
    origin: str = Field(default="", description="client, behaviour, ik or shutdown")
    joints: list[str] = Field(default_factory=list)
    duration: float | None = Field(default=None, description="[s]; null: no end of its own")
    plan: dict[str, Any] | None = Field(
        default=None,
        description="a planned motion's figures (cost, RMS torque, path, clearance, …), from "
        "`planned` on; null: not planned",
    )
    planning_s: float | None = Field(default=None, description="how long it was planned [s]")
    path_error: dict[str, dict[str, float]] | None = Field(
        default=None,
        description="a Cartesian clip that finished: per keyed frame, the RMS and largest "
        "distance of the measured frame from its planned path (`rms_mm`, `max_mm`, `samples`)",
    )
    created: MotionStamp
    updated: MotionStamp


# --- plain JSON -------------------------------------------------------------------------------


def json_ready(value: Any) -> Any:
    """``value`` as plain JSON data: mappings → dicts, sequences → lists, NaN/±inf → None.

    For the open-ended parts of a reply (a log entry's ``data``, a command's answer's
    ``data``). Objects with ``tolist`` (numpy) are converted; anything else unknown becomes
    its ``str``. (Exact-type checks first: the abstract-class checks are slow.)
    """
    kind = type(value)
    if kind is float:
        return value if math.isfinite(value) else None
    if kind is str or kind is int or kind is bool or value is None:
        return value
    if kind is dict or isinstance(value, Mapping):
        return {k if type(k) is str else str(k): json_ready(v) for k, v in value.items()}
    if kind is list or kind is tuple:
        return [json_ready(v) for v in value]
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, (Sequence, set, frozenset)) and not isinstance(value, (bytes, bytearray)):
        return [json_ready(v) for v in value]
    tolist = getattr(value, "tolist", None)
    if callable(tolist):
        return json_ready(tolist())
    return str(value)
