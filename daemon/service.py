"""The seam between the control loop and its clients (the API server, ``motionctl``, tests).

The control loop owns the rig. Clients never touch it directly: they read immutable snapshots the
loop publishes after each tick, and they *submit* commands, which the loop takes at the "events"
stage of its next tick and answers through a future. So the loop never waits on a client, and a
client learns whether its command was accepted and why not.

Requests are validated twice: first, synchronously, against the rig's static description
(:class:`RigInfo`: joint names, limits, clips, frames, events) by :func:`validate` — a malformed or
unsafe request is rejected at once and changes nothing; then by the loop against the live state
(e.g. an ESM event not accepted in the current states, a goto while e-stopped).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, Protocol

from motiond.daemon.kinds import DEFAULT_GOTO_PROFILE, GotoProfile, JointKind

if TYPE_CHECKING:
    from motiond.daemon.telemetry import Status

__all__ = [
    "CLIP_FILE_NAME",
    "CLIP_NAME",
    "DEFAULT_TEACH_TOLERANCE",
    "MAX_CLIP_TEXT",
    "MAX_SPEED",
    "MAX_TEACH_SECONDS",
    "MIN_SPEED",
    "TEACH_MODES",
    "ClipPlay",
    "ClipText",
    "Command",
    "CommandOutcome",
    "EStop",
    "EventLogEntry",
    "Goto",
    "JointInfo",
    "PlanPath",
    "Pose",
    "RequestRejected",
    "Reset",
    "RigInfo",
    "RigService",
    "SendEvent",
    "Shutdown",
    "StartPlan",
    "Stop",
    "Teach",
    "TeachMode",
    "TeachStop",
    "Torque",
    "validate",
]


# --- the rig's static description -------------------------------------------------------------


@dataclass(frozen=True)
class JointInfo:
    """A commandable joint as clients see it.

    Attributes:
        name: joint name from the config.
        lower: lowest commandable position [rad or m] (soft limit, margins applied).
        upper: highest commandable position [rad or m].
        max_velocity: velocity limit [rad/s or m/s].
        kind: ``"revolute"`` or ``"prismatic"``.
    """

    name: str
    lower: float
    upper: float
    max_velocity: float
    kind: JointKind = "revolute"


@dataclass(frozen=True)
class RigInfo:
    """What a client may ask of this rig (fixed while the daemon runs).

    Attributes:
        name: rig name.
        rate_hz: control loop rate [Hz].
        joints: the commandable joints, in order.
        frames: named frames that accept Cartesian targets (IK).
        clips: names of the keyframe clips that can be played.
        events: client event labels the behaviour network accepts in some state.
    """

    name: str
    rate_hz: float
    joints: tuple[JointInfo, ...]
    frames: tuple[str, ...] = ()
    clips: tuple[str, ...] = ()
    events: tuple[str, ...] = ()

    def joint(self, name: str) -> JointInfo:
        """The joint called ``name``.

        Raises:
            RequestRejected: naming the valid joints.
        """
        for j in self.joints:
            if j.name == name:
                return j
        raise RequestRejected(
            f"unknown joint {name!r}; joints are: {', '.join(j.name for j in self.joints)}",
            field="joints",
        )


# --- commands ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class SendEvent:
    """Send a client event into the behaviour network (accepted or rejected with the reason)."""

    label: str
    value: float | int | bool | str | None = None


@dataclass(frozen=True)
class Goto:
    """Move joints to positions [rad or m] with a smooth profile.

    ``duration`` [s] None lets the loop choose the shortest duration the limits allow.
    """

    positions: Mapping[str, float]
    duration: float | None = None
    profile: GotoProfile = DEFAULT_GOTO_PROFILE


@dataclass(frozen=True)
class Pose:
    """Move a named frame to a Cartesian target through IK, tracked smoothly.

    Attributes:
        frame: a frame name from :attr:`RigInfo.frames`.
        position: target origin in the world frame [m].
        orientation: optional target orientation as a unit quaternion (w, x, y, z).
        duration: time to reach it [s]; None: as fast as the tracking limits allow.
    """

    frame: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] | None = None
    duration: float | None = None


MIN_SPEED = 0.05
"""Slowest time scale a clip may be played at (1 = as authored)."""

MAX_SPEED = 4.0
"""Fastest time scale a clip may be played at."""


@dataclass(frozen=True)
class ClipPlay:
    """Play a keyframe clip by name (``speed`` scales time; 1.0 = as authored)."""

    clip: str
    speed: float = 1.0
    loop: bool = False


@dataclass(frozen=True)
class PlanPath:
    """Plan a path of a frame to a Cartesian target around the rig's obstacles (thesis ch. 8:
    a harmonic potential, a shortest path on it, smoothed and timed), then run it.

    Attributes:
        frame: a frame name from :attr:`RigInfo.frames`.
        position: the goal of its origin in the world frame [m].
        duration: how long the motion takes [s]; None: as fast as the limits allow.
        start: True: start it as soon as it is planned; False: plan it and show it (its
            motion record is ``planned``, with the plan's figures) until :class:`StartPlan`.
        obstacles: more obstacles for this plan, as plain data (the keys of the rig's
            ``obstacles:``, SI units), besides the rig's own.
    """

    frame: str
    position: tuple[float, float, float]
    duration: float | None = None
    start: bool = True
    obstacles: tuple[Mapping[str, Any], ...] = ()


MAX_CLIP_TEXT = 60 * 1024
"""Largest clip a client may send [characters]: within the API's 64 KiB body (a keyframe clip
is a few kB; a joint CSV of 6 joints at 50 Hz holds ~10 s — resample longer ones)."""


CLIP_FILE_NAME = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}\.(yaml|yml|csv)$"
"""What a clip sent as text may be called: a plain file name whose suffix says its format."""


@dataclass(frozen=True)
class ClipText:
    """Plan a clip sent as text (a clip YAML, Cartesian keys and all, or a joint-trajectory
    CSV), off the tick, check it like the config's clips, then play it.

    Attributes:
        text: the file's text.
        name: its file name (``jump.yaml``, ``taught.csv``): the format, and what errors name.
        speed: time scale (1 = as authored).
    """

    text: str
    name: str = "clip.yaml"
    speed: float = 1.0


@dataclass(frozen=True)
class StartPlan:
    """Start a motion that was planned to be shown first (its record says ``planned``)."""

    motion_id: int


TeachMode = Literal["limp", "compliant"]
"""How the taught joints give way to the hand: ``limp`` — torque off; ``compliant`` — torque
on, the goal following the measured position with the gravity feedforward, so the rig floats
under the hand and stays where it is let go."""

TEACH_MODES: tuple[TeachMode, ...] = ("limp", "compliant")

MAX_TEACH_SECONDS = 600.0
"""Longest recording a teach session may ask for [s] (its buffer is allocated when it starts)."""

DEFAULT_TEACH_TOLERANCE = math.radians(1.0)
"""The tolerance of a taught clip unless one is given: 1° [rad]."""

CLIP_NAME = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}$"
"""What a taught clip may be called (its file is NAME.yaml)."""


@dataclass(frozen=True)
class Teach:
    """Teach by demonstration: the taught joints give way to the hand (``mode``) and their
    measured positions are recorded at ``rate`` [Hz] for at most ``limit`` [s]; the rest of the
    rig holds.  :class:`TeachStop` ends it.

    Attributes:
        joints: the joints to teach (empty: every joint).
        mode: ``limp`` or ``compliant`` (:data:`TeachMode`).
        rate: recording rate [Hz], at most the loop's (every k-th tick: the rate recorded is
            the loop rate / k, the nearest to it).
        limit: the longest recording [s], at most :data:`MAX_TEACH_SECONDS`; recording stops
            there (the joints stay in teach mode until :class:`TeachStop`).
    """

    joints: tuple[str, ...] = ()
    mode: TeachMode = "limp"
    rate: float = 50.0
    limit: float = 120.0


@dataclass(frozen=True)
class TeachStop:
    """End teaching: the taught joints re-arm at their present pose (no jolt), and the recording
    is simplified into the keys of a clip off the tick (the planner) within ``tolerance`` —
    shown, not played: its motion record goes ``planned`` with the clip's text and figures,
    and :class:`StartPlan` replays it.

    Attributes:
        tolerance: the largest deviation of the clip from the recorded samples [rad, or m for
            prismatic joints]: one for every taught joint, or per joint (joints not named get
            the smallest given).
        name: the clip's name (its file: NAME.yaml).
    """

    tolerance: float | Mapping[str, float] = DEFAULT_TEACH_TOLERANCE
    name: str = "taught"


@dataclass(frozen=True)
class Torque:
    """Enable or disable torque on some joints (all when ``joints`` is empty)."""

    enable: bool
    joints: tuple[str, ...] = ()


@dataclass(frozen=True)
class Stop:
    """Stop every motion and hold the present pose (decelerating within limits)."""


@dataclass(frozen=True)
class Shutdown:
    """Stop the rig and the daemon: the configured park motion, then torque off (or hold, per
    ``shutdown.then``), within ``shutdown.timeout`` — the same exit as SIGINT/SIGTERM."""


@dataclass(frozen=True)
class EStop:
    """Emergency stop: torque off (or hold, per config) at once; only :class:`Reset` clears it."""


@dataclass(frozen=True)
class Reset:
    """Clear an e-stop and latched faults; the rig re-arms at its present pose."""


Command = (
    SendEvent
    | Goto
    | Pose
    | ClipPlay
    | ClipText
    | PlanPath
    | StartPlan
    | Torque
    | Stop
    | Shutdown
    | EStop
    | Reset
    | Teach
    | TeachStop
)


@dataclass(frozen=True)
class CommandOutcome:
    """How the loop answered a command.

    Attributes:
        accepted: whether the command took effect.
        reason: why not (or a short note when accepted).
        tick: the tick at which the loop decided.
        data: command-specific details: the planned duration [s] of a goto, the ``motion_id``
            of what a goto, play or pose started; for a client event the ``motions`` its tick's
            transitions started (``id``, ``motion``, ``status``) and the network's ``states``.
    """

    accepted: bool
    reason: str = ""
    tick: int = 0
    data: Mapping[str, Any] = field(default_factory=dict)


class RequestRejected(ValueError):
    """A request is malformed or unsafe; nothing was changed.

    Attributes:
        reason: what is wrong and what to do.
        field: the request field at fault (``"positions.elbow"``), or ``""``.
    """

    def __init__(self, reason: str, field: str = "") -> None:
        self.reason = reason
        self.field = field
        super().__init__(f"{field}: {reason}" if field else reason)


@dataclass(frozen=True)
class EventLogEntry:
    """One entry of the loop's event log (ESM transitions, faults, motion events).

    Attributes:
        seq: increasing sequence number (clients resume from the last one they saw).
        tick: control tick.
        time: loop clock time of the tick [s].
        kind: ``"transition"``, ``"fault"``, ``"fault_cleared"``, ``"motion"``, ``"rejected"``, …
        data: details (machine, source, destination, joint, servo id, fault kind, message, …).
    """

    seq: int
    tick: int
    time: float
    kind: str
    data: Mapping[str, Any]


class RigService(Protocol):
    """What the control loop offers its clients. All methods are safe to call from any thread
    and never block the loop.

    The loop's own service (:class:`~motiond.daemon.loop_service.LoopService`) also offers
    ``motion(motion_id)`` — the latest record of a motion a command started (status, final,
    reason), as ``GET /v1/motions/{id}`` serves it — and ``add_publish_listener``; the API
    uses them when present."""

    def info(self) -> RigInfo:
        """The rig's static description."""
        ...

    def snapshot(self) -> Status:
        """The latest state the loop published (tick, time, joints with position, velocity,
        effort, goal, temperature, voltage, age of the data and status; active faults and
        motions; ESM states and variables; loop timing statistics; torque/e-stop status)."""
        ...

    def submit(self, command: Command) -> Future[CommandOutcome]:
        """Queue ``command`` for the next tick; the future resolves when the loop decided."""
        ...

    def events_since(self, seq: int) -> tuple[int, Sequence[EventLogEntry]]:
        """Log entries with sequence number > ``seq`` still retained, and the newest seq."""
        ...

    def diagram(self, fmt: Literal["mermaid", "dot"]) -> str:
        """The behaviour network drawn as text."""
        ...


# --- validation against the static description ---------------------------------------------------


def _names(names: Sequence[str]) -> str:
    return ", ".join(names) or "(none)"


def _finite(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RequestRejected(f"must be a number (got {value!r})", field=name)
    x = float(value)
    if not math.isfinite(x):
        raise RequestRejected(f"must be finite (got {value!r})", field=name)
    return x


def validate(command: Command, info: RigInfo) -> None:
    """Check ``command`` against the rig's static description.

    Raises:
        RequestRejected: naming the field and what to do; the rig is untouched.
    """
    if isinstance(command, Goto):
        if not command.positions:
            raise RequestRejected("give at least one joint position", field="positions")
        for name, value in command.positions.items():
            joint = info.joint(name)
            x = _finite(value, f"positions.{name}")
            if not joint.lower <= x <= joint.upper:
                raise RequestRejected(
                    f"{x:.4g} is outside the joint's limits [{joint.lower:.4g}, {joint.upper:.4g}]",
                    field=f"positions.{name}",
                )
        if command.duration is not None and _finite(command.duration, "duration") <= 0:
            raise RequestRejected("must be > 0 s (or omitted)", field="duration")
    elif isinstance(command, Pose):
        if command.frame not in info.frames:
            raise RequestRejected(
                f"unknown frame {command.frame!r}; frames are: {_names(info.frames)}",
                field="frame",
            )
        if len(command.position) != 3:
            raise RequestRejected("must be [x, y, z] in metres", field="position")
        for i, v in enumerate(command.position):
            _finite(v, f"position[{i}]")
        if command.orientation is not None:
            if len(command.orientation) != 4:
                raise RequestRejected("must be a quaternion [w, x, y, z]", field="orientation")
            norm = math.sqrt(
                sum(_finite(v, f"orientation[{i}]") ** 2 for i, v in enumerate(command.orientation))
            )
            if abs(norm - 1.0) > 1e-3:
                raise RequestRejected(f"must be a unit quaternion (norm {norm:.4g})", "orientation")
        if command.duration is not None and _finite(command.duration, "duration") <= 0:
            raise RequestRejected("must be > 0 s (or omitted)", field="duration")
    elif isinstance(command, PlanPath):
        if command.frame not in info.frames:
            raise RequestRejected(
                f"unknown frame {command.frame!r}; frames are: {_names(info.frames)}",
                field="frame",
            )
        if len(command.position) != 3:
            raise RequestRejected("must be [x, y, z] in metres", field="position")
        for i, v in enumerate(command.position):
            _finite(v, f"position[{i}]")
        if command.duration is not None and _finite(command.duration, "duration") <= 0:
            raise RequestRejected("must be > 0 s (or omitted)", field="duration")
        if command.obstacles:
            from motiond.controllers.planning.obstacles import obstacles_from_data

            try:
                obstacles_from_data(list(command.obstacles), where="POST /v1/plan")
            except ValueError as exc:
                raise RequestRejected(str(exc), field="obstacles") from None
    elif isinstance(command, ClipText):
        if not isinstance(command.text, str) or not command.text:
            raise RequestRejected("must be the clip file's text", field="text")
        if len(command.text) > MAX_CLIP_TEXT:
            raise RequestRejected(
                f"{len(command.text)} characters; a clip may have at most {MAX_CLIP_TEXT}",
                field="text",
            )
        name = command.name
        if not isinstance(name, str) or not re.fullmatch(CLIP_FILE_NAME, name):
            raise RequestRejected(
                "must be a file name ending in .yaml, .yml or .csv (letters, digits, _ . -)",
                field="name",
            )
        speed = _finite(command.speed, "speed")
        if not MIN_SPEED <= speed <= MAX_SPEED:
            raise RequestRejected(
                f"must be within [{MIN_SPEED:g}, {MAX_SPEED:g}] (got {speed:g})", field="speed"
            )
    elif isinstance(command, StartPlan):
        if isinstance(command.motion_id, bool) or not isinstance(command.motion_id, int):
            raise RequestRejected("must be a motion id (an integer)", field="motion_id")
    elif isinstance(command, ClipPlay):
        if command.clip not in info.clips:
            raise RequestRejected(
                f"unknown clip {command.clip!r}; clips are: {_names(info.clips)}",
                field="clip",
            )
        speed = _finite(command.speed, "speed")
        if not MIN_SPEED <= speed <= MAX_SPEED:
            raise RequestRejected(
                f"must be within [{MIN_SPEED:g}, {MAX_SPEED:g}] (got {speed:g})", field="speed"
            )
    elif isinstance(command, Torque):
        for name in command.joints:
            info.joint(name)
    elif isinstance(command, Teach):
        _validate_teach(command, info)
    elif isinstance(command, TeachStop):
        _validate_teach_stop(command, info)
    elif isinstance(command, SendEvent):
        if command.label not in info.events:
            raise RequestRejected(
                f"unknown event {command.label!r}; events are: {_names(info.events)}",
                field="label",
            )
        if isinstance(command.value, float) and not math.isfinite(command.value):
            raise RequestRejected("must be finite", field="value")


def _validate_teach(command: Teach, info: RigInfo) -> None:
    for i, name in enumerate(command.joints):
        info.joint(name)
        if name in command.joints[:i]:
            raise RequestRejected(f"joint {name!r} is listed twice", field="joints")
    if command.mode not in TEACH_MODES:
        raise RequestRejected(
            f"must be one of {', '.join(TEACH_MODES)} (got {command.mode!r})", field="mode"
        )
    rate = _finite(command.rate, "rate")
    if not 0.0 < rate <= info.rate_hz:
        raise RequestRejected(
            f"{rate:g} Hz: the recording rate must be > 0 and at most the loop's rate "
            f"({info.rate_hz:g} Hz, loop.rate)",
            field="rate",
        )
    limit = _finite(command.limit, "limit")
    if not 0.0 < limit <= MAX_TEACH_SECONDS:
        raise RequestRejected(
            f"{limit:g} s: a recording may last at most {MAX_TEACH_SECONDS:g} s (and more "
            "than 0 s); teach a longer motion in parts",
            field="limit",
        )


def _validate_teach_stop(command: TeachStop, info: RigInfo) -> None:
    tolerance = command.tolerance
    if isinstance(tolerance, Mapping):
        if not tolerance:
            raise RequestRejected("give a tolerance, or one per joint", field="tolerance")
        items = list(tolerance.items())
    else:
        items = [("", tolerance)]
    for name, value in items:
        where = f"tolerance.{name}" if name else "tolerance"
        if name:
            info.joint(name)
        if _finite(value, where) <= 0.0:
            raise RequestRejected(
                f"must be > 0 [rad, or m for a prismatic joint] (got {value!r}): the largest "
                "deviation of the clip from the taught samples",
                field=where,
            )
    if not isinstance(command.name, str) or not re.fullmatch(CLIP_NAME, command.name):
        raise RequestRejected(
            "must be a clip name: letters, digits, _ . - (at most 64), not starting with . or -",
            field="name",
        )
