"""The API's wire models (pydantic): requests are strict, closed and finite.

The replies that clients read back (status, joints, faults, motions, log, rig info) are in
:mod:`motiond.daemon.telemetry`, shared with the loop and the client; the ones only the API
itself uses (errors, a command's answer) are here.

Every request model forbids unknown fields, refuses NaN and ±inf, and does not coerce types
(``"0.4"`` is not a number, ``1`` is not ``true``), so a typo or a confused client gets an error
instead of a surprise. Positions and durations are SI: [rad] for revolute joints, [m] for
prismatic ones, [s] for time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
)

from motiond.daemon.kinds import DEFAULT_GOTO_PROFILE, GotoProfile
from motiond.daemon.service import (
    CLIP_FILE_NAME,
    CLIP_NAME,
    DEFAULT_TEACH_TOLERANCE,
    MAX_CLIP_TEXT,
    MAX_SPEED,
    MAX_TEACH_SECONDS,
    MIN_SPEED,
    ClipPlay,
    ClipText,
    Command,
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
    TeachMode,
    TeachStop,
    Torque,
)
from motiond.daemon.telemetry import (
    JointModel,
    JointsReply,
    LogEntryModel,
    LogResponse,
    MotionRecord,
    MotionStamp,
    MotionStart,
    OutcomeResponse,
    RigInfoResponse,
    json_ready,
)

__all__ = [
    "COMMAND_ROUTES",
    "CommandRoute",
    "EmptyRequest",
    "ErrorResponse",
    "EventRequest",
    "GotoRequest",
    "JointModel",
    "JointStateResponse",
    "LogEntryModel",
    "LogResponse",
    "MotionResponse",
    "MotionStamp",
    "MotionStart",
    "OutcomeResponse",
    "PlayRequest",
    "PoseRequest",
    "RigInfoResponse",
    "TeachRequest",
    "TeachStopRequest",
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
    profile: GotoProfile = DEFAULT_GOTO_PROFILE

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


Length = Annotated[StrictFloat, Field(ge=-100.0, le=100.0)]
"""A coordinate or offset in the world frame [m]."""
Extent = Annotated[StrictFloat, Field(gt=0.0, le=100.0)]
"""A size or radius [m], > 0."""
Clearance = Annotated[StrictFloat, Field(ge=0.0, le=10.0)]
"""How far the rig keeps from an obstacle's surface [m], ≥ 0."""
Weight = Annotated[StrictFloat, Field(gt=0.0, le=1e6)]
"""An obstacle's potential (> 0; default 1)."""


class _ObstacleBase(BaseModel):
    model_config = _REQUEST

    name: Name | None = Field(default=None, description="how messages name it; unique")
    clearance: Clearance = Field(description="[m] every link keeps from its surface")
    potential: Weight | None = Field(default=None, description="its cells' potential (1)")


class BoxObstacle(_ObstacleBase):
    """A box: ``centre``, full edge lengths ``size``, an optional ``yaw`` about z [rad]."""

    type: Literal["box"]
    centre: list[Length] = Field(min_length=3, max_length=3, description="[x, y, z] [m]")
    size: list[Extent] = Field(min_length=3, max_length=3, description="edge lengths [m]")
    yaw: Annotated[StrictFloat, Field(ge=-7.0, le=7.0)] | None = Field(
        default=None, description="rotation about z [rad]"
    )


class SphereObstacle(_ObstacleBase):
    """A sphere: ``centre`` and ``radius``."""

    type: Literal["sphere"]
    centre: list[Length] = Field(min_length=3, max_length=3, description="[x, y, z] [m]")
    radius: Extent = Field(description="[m]")


class PlaneObstacle(_ObstacleBase):
    """A plane (the desk): the rig keeps ``normal · p ≥ height + clearance``."""

    type: Literal["plane"]
    normal: list[Annotated[StrictFloat, Field(ge=-1.0, le=1.0)]] | None = Field(
        default=None,
        min_length=3,
        max_length=3,
        description="the side the rig is on (default [0, 0, 1]); normalised, not zero",
    )
    height: Length | None = Field(default=None, description="offset along the normal [m]")


Obstacle = Annotated[BoxObstacle | SphereObstacle | PlaneObstacle, Field(discriminator="type")]


class PlanRequest(BaseModel):
    """Plan a path of a frame to a Cartesian target around the rig's obstacles, then run it."""

    model_config = _REQUEST

    frame: Name = Field(description="a frame from `GET /v1/info` → `frames`")
    position: list[Coordinate] = Field(
        min_length=3, max_length=3, description="goal of the frame's origin [x, y, z] [m]"
    )
    duration: Duration | None = Field(
        default=None, description="time the motion takes [s], ≤ 600; omitted: within limits"
    )
    start: bool = Field(
        default=True,
        description="start it once planned; false: plan and show it (its motion record is "
        "`planned`, with the plan's figures) until `POST /v1/start`",
    )
    obstacles: list[Obstacle] = Field(
        default_factory=list,
        max_length=32,
        description="more obstacles for this plan, besides the rig's `obstacles:` (the same "
        "keys, SI units: docs/configuration.md)",
    )

    def command(self) -> PlanPath:
        """The loop command."""
        return PlanPath(
            frame=self.frame,
            position=(self.position[0], self.position[1], self.position[2]),
            duration=self.duration,
            start=self.start,
            obstacles=tuple(o.model_dump(exclude_none=True) for o in self.obstacles),
        )


def _integral(value: object) -> object:
    """A float with no fraction as the integer it is (JSON Schema's integer); else as given."""
    if type(value) is float and value.is_integer():
        return int(value)
    return value


class ClipRequest(BaseModel):
    """Play a clip sent as text: planned off the loop, checked, then played."""

    model_config = _REQUEST

    text: Annotated[StrictStr, Field(min_length=1, max_length=MAX_CLIP_TEXT)] = Field(
        description="the clip file's text: a clip YAML (joint or Cartesian keys, docs/motion.md) "
        "or a joint-trajectory CSV (t,<joint>,... in SI units)"
    )
    name: Annotated[StrictStr, Field(pattern=CLIP_FILE_NAME)] = Field(
        default="clip.yaml",
        description="its file name: .yaml/.yml or .csv says the format; errors name it",
    )
    speed: Annotated[StrictFloat, Field(ge=MIN_SPEED, le=MAX_SPEED)] = 1.0

    def command(self) -> ClipText:
        """The loop command."""
        return ClipText(self.text, self.name, self.speed)


class StartRequest(BaseModel):
    """Start a plan that was shown first."""

    model_config = _REQUEST

    # JSON Schema counts 1.0 as an integer, so a client may send it: taken as 1 (1.5, "1" and
    # true are still refused, as everywhere)
    motion_id: Annotated[StrictInt, Field(ge=1, le=2**53), BeforeValidator(_integral)] = Field(
        description="the `motion_id` of a `POST /v1/plan` answer with `start: false`"
    )  # fmt: skip

    def command(self) -> StartPlan:
        """The loop command."""
        return StartPlan(self.motion_id)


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


Rate = Annotated[StrictFloat, Field(gt=0.0, le=10_000.0)]
"""A recording rate [Hz] (at most the loop's, checked against the rig)."""
Tolerance = Annotated[StrictFloat, Field(gt=0.0, le=10.0)]
"""A deviation allowed [rad, or m for a prismatic joint], > 0."""


class TeachRequest(BaseModel):
    """Teach by demonstration: the joints give way to the hand, their positions are recorded."""

    model_config = _REQUEST

    joints: list[Name] = Field(
        default_factory=list, max_length=MAX_ITEMS, description="the joints to teach; empty: all"
    )
    mode: TeachMode = Field(
        default="limp",
        description="limp: torque off; compliant: torque on, floating on the gravity "
        "feedforward (needs kinematics: and feedforward.enabled)",
    )
    rate: Rate = Field(default=50.0, description="recording rate [Hz], at most the loop's")
    limit: Annotated[StrictFloat, Field(gt=0.0, le=MAX_TEACH_SECONDS)] = Field(
        default=120.0, description=f"the longest recording [s], at most {MAX_TEACH_SECONDS:g}"
    )

    def command(self) -> Teach:
        """The loop command."""
        return Teach(tuple(self.joints), self.mode, self.rate, self.limit)


class TeachStopRequest(BaseModel):
    """End teaching: the joints re-arm where they are, the recording becomes a clip's keys."""

    model_config = _REQUEST

    tolerance: Tolerance | Annotated[dict[Name, Tolerance], Field(min_length=1)] = Field(
        default=DEFAULT_TEACH_TOLERANCE,
        description="the largest deviation of the clip from the taught samples [rad, or m; "
        "default 1°]: "
        "one number for every joint, or per joint (those not named get the smallest)",
    )
    name: Annotated[StrictStr, Field(pattern=CLIP_NAME)] = Field(
        default="taught", description="the clip's name (its file: NAME.yaml)"
    )

    def command(self) -> TeachStop:
        """The loop command."""
        tolerance = self.tolerance
        return TeachStop(dict(tolerance) if isinstance(tolerance, dict) else tolerance, self.name)


def _quaternion(q: list[float]) -> tuple[float, float, float, float]:
    return (q[0], q[1], q[2], q[3])


# --- the command endpoints --------------------------------------------------------------------


@dataclass(frozen=True)
class CommandRoute:
    """One command endpoint: ``POST /v1/<name>`` with a ``request`` body, handed to the loop as
    ``to_command(body)`` and answered with an :class:`OutcomeResponse`.

    The app adds one route per entry of :data:`COMMAND_ROUTES` (``daemon/api/app.py``), the
    client sends any of them by name (``Client.send``) and so does ``motionctl send``: a new
    command is its loop command (``service.py``), its request model and entry here, and its
    handling in the loop (``loop_commands.py``).

    Attributes:
        name: the path's last part (``goto``); the operation is ``post_<name>``.
        request: the body's model.
        to_command: the loop command of a body (None for an optional body not sent).
        doc: the operation's description in the OpenAPI schema.
        body_optional: the body may be omitted (commands without parameters).
        deprecated: an alias kept for older clients.
    """

    name: str
    request: type[BaseModel]
    to_command: Callable[[Any], Command]
    doc: str
    body_optional: bool = False
    deprecated: bool = False

    @property
    def path(self) -> str:
        """``/v1/<name>``."""
        return f"/v1/{self.name}"


COMMAND_ROUTES: tuple[CommandRoute, ...] = (
    CommandRoute(
        "event",
        EventRequest,
        EventRequest.command,
        "Send a client event into the behaviour network. Answered after the tick's "
        "transitions ran: `motions` lists what they started (follow each with "
        "`GET /v1/motions/{id}` or `/v1/stream/motions`); 409 with the reason if the network "
        "does not accept it in its present states, or took it but a motion it started cannot "
        "run (a joint rebooting, stale or disabled; no IK solution).",
    ),
    CommandRoute(
        "goto",
        GotoRequest,
        GotoRequest.command,
        "Move joints to positions [rad or m] within their limits.",
    ),
    CommandRoute(
        "pose",
        PoseRequest,
        PoseRequest.command,
        "Move a frame to a Cartesian target [m] (optional orientation quaternion) through IK.",
    ),
    CommandRoute("play", PlayRequest, PlayRequest.command, "Play a keyframe clip."),
    CommandRoute(
        "plan",
        PlanRequest,
        PlanRequest.command,
        "Plan a path of a frame to a Cartesian target [m] around the rig's `obstacles:` "
        "(thesis ch. 8), off the control loop; answered `planning` with a `motion_id` at once. "
        "Follow it with `GET /v1/motions/{id}`: `planned` (with `start: false`, and the plan's "
        "figures under `plan`), `started`, `finished` or `failed` with the reason.",
    ),
    CommandRoute(
        "clip",
        ClipRequest,
        ClipRequest.command,
        "Play a clip sent as text (a clip YAML with joint or Cartesian keys, or a joint CSV): "
        "planned off the control loop (IK along its paths), checked against the joints' limits "
        "and the servos' speed and torque like the config's clips, then blended in from the "
        "present pose. Answered `planning` with a `motion_id`; its record goes `started`, "
        "`finished` — or `failed` with the file:line and why (the frame, the time, by how "
        "much).",
    ),
    CommandRoute(
        "start",
        StartRequest,
        StartRequest.command,
        "Start a plan shown first (`POST /v1/plan` with `start: false`, now `planned`); 409 "
        "if the rig moved since it was planned, or the plan expired (120 s).",
    ),
    CommandRoute(
        "teach",
        TeachRequest,
        TeachRequest.command,
        "Teach by demonstration: the taught joints go limp (torque off) or compliant (torque "
        "on, the goal following the hand with the gravity feedforward, so the rig floats); the "
        "rest holds; their measured positions are recorded at `rate` for at most `limit` s. "
        "409 while a motion runs on them, a joint is faulted, or compliant without a model or "
        "feedforward. Commands that move the rig are refused until `POST /v1/teach/stop`; an "
        "e-stop, a shutdown or a fault ends it (the recording dropped).",
    ),
    CommandRoute(
        "teach/stop",
        TeachStopRequest,
        TeachStopRequest.command,
        "End teaching: the taught joints re-arm at their present pose, and the recording is "
        "simplified into the keys of a clip within `tolerance` off the control loop (the "
        "clip as it replays, checked like `POST /v1/clip`). Answered `planning` with a "
        "`motion_id`; its record goes `planned` with the clip under `plan` (`text`: the clip "
        "file, `samples`, `keys`, `max_deviation` and `tolerance` per joint) — "
        "`POST /v1/start` replays it — or `failed` with why (a motion too fast to replay).",
    ),
    CommandRoute(
        "torque",
        TorqueRequest,
        TorqueRequest.command,
        "Enable or disable torque on some joints (all if ``joints`` is empty).",
    ),
    CommandRoute(
        "hold",
        EmptyRequest,
        lambda _: Stop(),
        "Hold: stop every motion and hold the present pose; the daemon keeps running.",
        body_optional=True,
    ),
    CommandRoute(
        "stop",
        EmptyRequest,
        lambda _: Shutdown(),
        "Stop the rig and the daemon, like Ctrl+C or SIGTERM: the configured park motion, "
        "then torque off (or hold, per ``shutdown.then``); the daemon exits.",
        body_optional=True,
    ),
    CommandRoute(
        "shutdown",
        EmptyRequest,
        lambda _: Shutdown(),
        "An alias of ``POST /v1/stop`` (park, torque off or hold, the daemon exits).",
        body_optional=True,
        deprecated=True,
    ),
    CommandRoute(
        "estop",
        EmptyRequest,
        lambda _: EStop(),
        "Emergency stop: torque off (or hold, per config) at once, until reset.",
        body_optional=True,
    ),
    CommandRoute(
        "reset",
        EmptyRequest,
        lambda _: Reset(),
        "Clear an e-stop and latched faults; the rig re-arms at its present pose.",
        body_optional=True,
    ),
)
"""Every command endpoint, in the order the schema lists them."""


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


MotionResponse = MotionRecord
"""``GET /v1/motions/{id}``'s answer (:class:`~motiond.daemon.telemetry.MotionRecord`)."""

JointStateResponse = JointsReply
"""``GET /v1/joints``'s answer (:class:`~motiond.daemon.telemetry.JointsReply`)."""
