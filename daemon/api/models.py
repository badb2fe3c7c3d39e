"""The API's wire models (pydantic): requests are strict, closed and finite.

Every request model forbids unknown fields, refuses NaN and ±inf, and does not coerce types
(``"0.4"`` is not a number, ``1`` is not ``true``), so a typo or a confused client gets an error
instead of a surprise. Positions and durations are SI: [rad] for revolute joints, [m] for
prismatic ones, [s] for time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictFloat, StrictInt, StrictStr

from motiond.daemon.service import (
    MAX_SPEED,
    MIN_SPEED,
    ClipPlay,
    CommandOutcome,
    EventLogEntry,
    Goto,
    JointInfo,
    Pose,
    RigInfo,
    SendEvent,
    Torque,
)

__all__ = [
    "EmptyRequest",
    "ErrorResponse",
    "EventRequest",
    "GotoRequest",
    "JointStateResponse",
    "LogEntryModel",
    "LogResponse",
    "MotionResponse",
    "MotionStart",
    "OutcomeResponse",
    "PlayRequest",
    "PoseRequest",
    "RigInfoResponse",
    "TorqueRequest",
    "json_ready",
]

_REQUEST = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)

MAX_DURATION = 600.0
"""Longest duration a request may ask for [s]: ten minutes; no motion of a servo rig is longer."""

MAX_POSITION = 1000.0
"""Largest magnitude of a joint position [rad or m] a request may carry (joint limits, checked
next, are far tighter; this bounds what reaches them)."""

MAX_REACH = 100.0
"""Largest magnitude of a Cartesian target coordinate [m]."""

MAX_NAME = 200
"""Longest joint, frame, clip or event name [characters]."""

MAX_ITEMS = 256
"""Most joints a request may name."""

MAX_EVENT_NUMBER = 2.0**53
"""Largest magnitude of an event's numeric value (exact as a float and a JSON number)."""

MAX_EVENT_TEXT = 1024
"""Longest string value of an event [characters]."""

Name = Annotated[StrictStr, Field(min_length=1, max_length=MAX_NAME)]
Position = Annotated[StrictFloat, Field(ge=-MAX_POSITION, le=MAX_POSITION)]
Coordinate = Annotated[StrictFloat, Field(ge=-MAX_REACH, le=MAX_REACH)]
Duration = Annotated[StrictFloat, Field(gt=0.0, le=MAX_DURATION)]
EventNumber = Annotated[StrictFloat, Field(ge=-MAX_EVENT_NUMBER, le=MAX_EVENT_NUMBER)]
EventInt = Annotated[StrictInt, Field(ge=-(2**53), le=2**53)]
EventText = Annotated[StrictStr, Field(max_length=MAX_EVENT_TEXT)]


class EmptyRequest(BaseModel):
    """No parameters (``hold``, ``stop``, ``estop``, ``reset``); the body may be omitted or
    ``{}``."""

    model_config = _REQUEST


class EventRequest(BaseModel):
    """Send a client event into the behaviour network."""

    model_config = _REQUEST

    label: Name = Field(description="an event label from `GET /v1/info` → `events`")
    value: StrictBool | EventInt | EventNumber | EventText | None = Field(
        default=None, description="optional value carried by the event"
    )

    def command(self) -> SendEvent:
        """The loop command."""
        return SendEvent(label=self.label, value=self.value)


class GotoRequest(BaseModel):
    """Move joints to positions with a smooth profile."""

    model_config = _REQUEST

    positions: dict[Name, Position] = Field(
        max_length=MAX_ITEMS,
        description="target per joint [rad, or m for prismatic joints]",
        examples=[{"shoulder": 0.4, "elbow": -0.2}],
    )
    duration: Duration | None = Field(
        default=None,
        description="time to reach the target [s], at most 600; omitted: fastest within limits",
    )
    profile: Literal["minimum_jerk", "quintic"] = "minimum_jerk"

    def command(self) -> Goto:
        """The loop command."""
        return Goto(positions=dict(self.positions), duration=self.duration, profile=self.profile)


class PoseRequest(BaseModel):
    """Move a named frame to a Cartesian target through IK."""

    model_config = _REQUEST

    frame: Name = Field(description="a frame from `GET /v1/info` → `frames`")
    position: list[Coordinate] = Field(
        min_length=3, max_length=3, description="target origin [x, y, z] in the world frame [m]"
    )
    orientation: list[Annotated[StrictFloat, Field(ge=-1.0, le=1.0)]] | None = Field(
        default=None,
        min_length=4,
        max_length=4,
        description="optional unit quaternion [w, x, y, z]",
    )
    duration: Duration | None = Field(default=None, description="time to reach it [s], ≤ 600")

    def command(self) -> Pose:
        """The loop command."""
        return Pose(
            frame=self.frame,
            position=(self.position[0], self.position[1], self.position[2]),
            orientation=None if self.orientation is None else _quaternion(self.orientation),
            duration=self.duration,
        )


class PlayRequest(BaseModel):
    """Play a keyframe clip."""

    model_config = _REQUEST

    clip: Name = Field(description="a clip from `GET /v1/info` → `clips`")
    speed: StrictFloat = Field(
        default=1.0,
        description="time scale, 0.05–4 (1 = as authored)",
        # Checked by service.validate (its message names the range); stated here for clients.
        json_schema_extra={"minimum": MIN_SPEED, "maximum": MAX_SPEED},
    )
    loop: StrictBool = False

    def command(self) -> ClipPlay:
        """The loop command."""
        return ClipPlay(clip=self.clip, speed=self.speed, loop=self.loop)


class TorqueRequest(BaseModel):
    """Enable or disable torque."""

    model_config = _REQUEST

    enable: StrictBool
    joints: list[Name] = Field(
        default_factory=list, max_length=MAX_ITEMS, description="empty: every joint"
    )

    def command(self) -> Torque:
        """The loop command."""
        return Torque(enable=self.enable, joints=tuple(self.joints))


def _quaternion(q: list[float]) -> tuple[float, float, float, float]:
    return (q[0], q[1], q[2], q[3])


# --- responses --------------------------------------------------------------------------------


class ErrorResponse(BaseModel):
    """Every error: nothing was changed unless ``error`` is ``"timeout"`` (see its reason)."""

    error: str = Field(
        description="invalid_request, bad_json, rejected, timeout, unauthorized, forbidden_origin, "
        "wrong_host, unsupported_media_type, too_large, body_timeout, … (docs/api.md, Errors)"
    )
    field: str = Field(default="", description="the request field at fault, e.g. positions.elbow")
    reason: str = Field(description="what is wrong and what to do")
    tick: int | None = Field(default=None, description="the loop tick that decided (rejected)")


class MotionStart(BaseModel):
    """A motion a command started (or tried to): follow it with `GET /v1/motions/{id}` or
    `/v1/stream/motions`."""

    id: int = Field(description="the motion id, unique while the daemon runs")
    motion: str = Field(description="clip, pose, `goto`, `pose:<frame>`, …")
    status: Literal["started", "retargeted", "failed"]
    reason: str = Field(default="", description="why it could not start (status failed)")


class OutcomeResponse(BaseModel):
    """A command the loop accepted."""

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
            start = MotionStart(id=data["motion_id"], motion=label, status="started")
            if data.get("retarget"):
                start.status = "retargeted"
            motions = [start]
        return cls(
            accepted=outcome.accepted,
            reason=outcome.reason,
            tick=outcome.tick,
            data=json_ready(data),
            motion_id=motions[0].id if len(motions) == 1 else None,
            motions=motions,
        )


class MotionStamp(BaseModel):
    """When something happened: the loop tick, its time [s] and the log entry's seq."""

    tick: int
    time: float
    seq: int


class MotionResponse(BaseModel):
    """One motion as the loop last reported it (`GET /v1/motions/{id}`)."""

    id: int
    motion: str = Field(description="clip, pose, `goto`, `pose:<frame>`, `park`, …")
    status: Literal["started", "reached", "finished", "cancelled", "failed"]
    final: bool = Field(description="true once it ended (finished, cancelled, failed to start)")
    reason: str = Field(default="", description="why it was cancelled or failed")
    origin: str = Field(default="", description="client, behaviour, ik or shutdown")
    joints: list[str] = Field(default_factory=list)
    duration: float | None = Field(default=None, description="[s]; null: no end of its own")
    created: MotionStamp
    updated: MotionStamp

    @classmethod
    def of(cls, record: Mapping[str, Any]) -> MotionResponse:
        """The model of a record from ``LoopService.motion``."""
        return cls.model_validate(json_ready(record))


class JointModel(BaseModel):
    """A commandable joint and its limits."""

    name: str
    kind: Literal["revolute", "prismatic"]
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


class RigInfoResponse(BaseModel):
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


class JointStateResponse(BaseModel):
    """Each joint's limits with its latest state from the loop (position, velocity, effort,
    goal, temperature, voltage, data age, torque, faults — as the loop publishes them)."""

    tick: int | None
    time: float | None
    joints: dict[str, dict[str, Any]]


class LogEntryModel(BaseModel):
    """One entry of the loop's event log."""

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


class LogResponse(BaseModel):
    """Log entries after ``since``; ``missed`` counts entries no longer retained."""

    seq: int = Field(description="the newest sequence number; pass it as `since` next time")
    missed: int = 0
    entries: list[LogEntryModel]


def json_ready(value: Any) -> Any:
    """``value`` as plain JSON data: mappings → dicts, sequences → lists, NaN/±inf → None.

    The loop's snapshots may carry non-finite numbers (a temperature not read yet); JSON has no
    NaN, so they become ``null``. Objects with ``tolist`` (numpy) are converted; anything else
    unknown becomes its ``str``. (Exact-type checks first: this runs on every telemetry
    snapshot, and the abstract-class checks are slow.)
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
