"""What ``motiond render`` draws: a rig's motion sampled in time, from a clip, a plan or a
recording, with the positions of every named frame from the project's forward kinematics.

A :class:`RenderMotion` holds the samples (times [s], every DOF of the kinematic model — the
virtual ones included, so Luxo's jump lifts its base), the joint series to plot (position; and
goal, effort, feedforward for a recording) and the frames' world positions [m] at each sample
(:func:`frame_origins`: FK of every sample, the links drawn as segments from a frame to its
parent).  Its sources:

* :func:`clip_motion` — a clip of the config, or a ``.yaml`` clip / ``.csv`` trajectory file
  planned as the daemon plans it; a keyframe clip is sampled every ``step`` [s], a planned clip
  (Cartesian, a trajectory) at its own samples unless ``step`` is given;
* :func:`plan_motion` — a path of a frame to a point around the rig's obstacles, planned off
  line with the daemon's own planner job (:func:`motiond.daemon.plan_jobs.potential_path`)
  from the rig's home pose;
* :func:`recording_motion` — a telemetry recording (:mod:`motiond.daemon.recording`): the
  measured positions (a value a servo did not report holds the last one), with the goal, effort
  and feedforward, and the behaviour's transitions and faults as marks.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import KinematicModel, forward_kinematics, frame_poses
from motiond.controllers.local.joint import BASE
from motiond.controllers.motion.clip import KeyframeClip
from motiond.controllers.motion.trajectory_io import TrajectoryClip
from motiond.controllers.planning.obstacles import Obstacle
from motiond.daemon.recording import Recording
from motiond.daemon.rig_config import RigConfig

__all__ = [
    "DEFAULT_STEP",
    "MAX_SAMPLES",
    "Mark",
    "RenderMotion",
    "RigScene",
    "Skeleton",
    "clip_motion",
    "frame_origins",
    "frame_parents",
    "load_scene",
    "plan_motion",
    "recording_motion",
    "skeleton",
]

Array = npt.NDArray[np.float64]

DEFAULT_STEP = 0.02
"""Sampling of a keyframe clip [s] (50 Hz: smooth in the replay, small in the page)."""

MAX_SAMPLES = 200_000
"""The most samples a motion may have (a 1 h recording at 50 Hz is 180 000)."""


@dataclass(frozen=True)
class Mark:
    """Something that happened at a time of the motion (a transition, a fault).

    Attributes:
        t: when [s], from the motion's start.
        kind: the event log's kind (``transition``, ``fault``, …).
        text: what to show.
    """

    t: float
    kind: str
    text: str


@dataclass(frozen=True, eq=False)
class RenderMotion:
    """A motion to draw.

    Attributes:
        rig: the rig's name.
        title: what it is (``"luxo — clip hop"``).
        model: the rig's kinematic model.
        times: (M,) sample times [s], from 0, increasing.
        q: (M, n) every DOF of ``model`` at each sample [rad | m].
        joints: the joints plotted (the rig's servo joints the motion covers).
        kinds: per plotted joint, ``revolute`` or ``prismatic``.
        series: quantity (``position``, ``goal``, ``effort``, ``feedforward``) → joint →
            (M,) values [rad | m, or N·m | N for efforts]; NaN where not known.
        marks: transitions and faults along the motion.
        source: ``clip``, ``plan`` or ``recording``.
    """

    rig: str
    title: str
    model: KinematicModel
    times: Array
    q: Array
    joints: tuple[str, ...]
    kinds: tuple[str, ...]
    series: Mapping[str, Mapping[str, Array]]
    marks: tuple[Mark, ...] = ()
    source: str = "clip"
    origins: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.times.ndim != 1 or self.times.size < 1:
            raise ValueError("a motion needs at least one sample")
        if self.times.size > MAX_SAMPLES:
            raise ValueError(
                f"{self.times.size} samples is more than the {MAX_SAMPLES} a render takes; "
                "give a larger --step"
            )
        object.__setattr__(self, "origins", frame_origins(self.model, self.q))

    @property
    def duration(self) -> float:
        """The last sample's time [s]."""
        return float(self.times[-1])

    def index_at(self, t: float) -> int:
        """The sample at or just before ``t`` [s] (clamped to the motion)."""
        return int(
            np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.times.size - 1)
        )

    def q_at(self, t: float) -> Array:
        """Every DOF at ``t`` [s]: linear between the samples (exact at a sample's time)."""
        return np.array(
            [np.interp(t, self.times, self.q[:, j]) for j in range(self.q.shape[1])],
            dtype=np.float64,
        )

    def origins_at(self, t: float) -> Array:
        """Every named frame's world position at ``t`` [s] (FK of :meth:`q_at`), (F, 3) [m]."""
        if t in (float(self.times[0]), float(self.times[-1])) or self.times.size == 1:
            return np.asarray(self.origins[self.index_at(t)], dtype=np.float64)
        return np.asarray(frame_origins(self.model, self.q_at(t)[None, :])[0], dtype=np.float64)


@dataclass(frozen=True)
class RigScene:
    """What a render needs of a rig: its kinematics, clips and obstacles.

    Attributes:
        rig: the config.
        model: the kinematic model with the config's payloads.
        home: every DOF at its ``home:`` [rad | m] (virtual DOFs at 0).
        clips: the config's clips, planned and checked as the daemon loads them.
        obstacles: what a path plan keeps clear of.
    """

    rig: RigConfig
    model: KinematicModel
    home: Array
    clips: Mapping[str, KeyframeClip]
    obstacles: tuple[Obstacle, ...]


def load_scene(rig: RigConfig) -> RigScene:
    """The model, clips and obstacles of ``rig``, loaded as :func:`~motiond.daemon.behaviour.
    load_behaviour` loads them — without checking its behaviour network (seconds of the
    checker's time a drawing does not need: ``motiond check-config`` does that).

    Raises:
        ConfigError: naming file, line and key.
        ValueError: the rig has no ``kinematics:`` section.
    """
    from motiond.controllers.local import load_kinematics
    from motiond.controllers.planning.obstacles import parse_obstacles
    from motiond.daemon import behaviour
    from motiond.daemon.payload import with_payloads
    from motiond.daemon.urdf_file import urdf_text_of

    if rig.kinematics is None:
        raise ValueError(
            f"{rig.file}: the rig has no kinematics: section (docs/local-control.md); "
            "a picture is drawn from it"
        )
    urdf = urdf_text_of(rig.kinematics, rig.file)
    model = load_kinematics(rig.kinematics, name=rig.name, urdf_text=urdf)
    model = with_payloads(model, rig.payloads, rig.document)
    clips = behaviour.rig_clips(rig, behaviour.joint_limits(rig), model)
    obstacles = parse_obstacles(rig.document) if "obstacles" in rig.document.data else ()
    return RigScene(rig, model, behaviour.home_pose(rig, model), clips, tuple(obstacles))


def frame_parents(model: KinematicModel) -> tuple[int, ...]:
    """For each named frame of ``model``, the index of the frame it hangs from (the base: −1) —
    a joint's link frame hangs from its parent joint's, an extra frame from its parent's."""
    index = {name: i for i, name in enumerate(model.frame_names)}
    parent_of: dict[str, str | None] = {BASE: None}
    for joint in model.joints:
        parent_of[joint.name] = joint.parent if joint.parent is not None else BASE
    for frame in model.extra_frames:
        parent_of[frame.name] = frame.parent if frame.parent is not None else BASE
    out = []
    for name in model.frame_names:
        parent = parent_of.get(name)
        out.append(-1 if parent is None else index[parent])
    return tuple(out)


@dataclass(frozen=True)
class Skeleton:
    """How a model is drawn: which frames a segment joins, which are dots.

    Attributes:
        segments: (parent frame, frame) index pairs — the links.
        joints: frames drawn as joint dots.
        leaves: frames nothing hangs from (the tool, finger tips, Luxo's shade).
    """

    segments: tuple[tuple[int, int], ...]
    joints: tuple[int, ...]
    leaves: tuple[int, ...]


def skeleton(model: KinematicModel) -> Skeleton:
    """The segments and dots of ``model``'s drawing.  The base frame and a virtual joint's
    frame (Luxo's base translations) are not drawn: a virtual joint is no link, the rig's base
    floats where the virtual joints put it."""
    parents = frame_parents(model)
    virtual = {j.name for j in model.joints if j.virtual}
    hidden = {0} | {i for i, n in enumerate(model.frame_names) if n in virtual}
    segments = tuple((p, i) for i, p in enumerate(parents) if p >= 0 and i not in hidden)
    children = {p for p in parents if p >= 0}
    leaves = tuple(i for i in range(len(parents)) if i not in children and i not in hidden)
    joints = tuple(i for i in range(len(parents)) if i not in leaves and i not in hidden)
    return Skeleton(segments, joints, leaves)


def frame_origins(model: KinematicModel, q: Array) -> Array:
    """Every named frame's world origin along ``q`` (M, n) [rad | m] → (M, F, 3) [m]."""
    qq = np.atleast_2d(np.asarray(q, dtype=np.float64))
    poses = frame_poses(model, forward_kinematics(model, qq))
    return np.array(poses[..., :3, 3], dtype=np.float64)


def _full(model: KinematicModel, base: Array, names: Sequence[str], values: Array) -> Array:
    """(M, n): ``base`` with the DOFs ``names`` set to the columns of ``values``."""
    q = np.tile(np.asarray(base, dtype=np.float64), (values.shape[0], 1))
    for i, name in enumerate(names):
        q[:, model.dof_index(name)] = values[:, i]
    return q


def _kinds(rig: RigConfig, names: Sequence[str]) -> tuple[str, ...]:
    return tuple(rig.joints[n].kind if n in rig.joints else "revolute" for n in names)


def _times(duration: float, step: float) -> Array:
    count = max(2, math.ceil(duration / step - 1e-9) + 1)
    return np.linspace(0.0, duration, count)


def clip_motion(
    rig: RigConfig,
    model: KinematicModel,
    clip: KeyframeClip,
    base: Array,
    step: float | None = None,
    *,
    title: str | None = None,
) -> RenderMotion:
    """``clip`` sampled for drawing, the DOFs it does not move at ``base`` (the home pose).

    A planned clip (Cartesian, a trajectory file) is drawn at its own samples — every DOF of
    its trajectory, the virtual ones included — unless ``step`` [s] is given; a keyframe clip
    every ``step`` (default :data:`DEFAULT_STEP`)."""
    if isinstance(clip, TrajectoryClip) and step is None:
        traj = clip.trajectory
        t, names, values = traj.times, traj.names, traj.positions
    else:
        t = _times(clip.duration, DEFAULT_STEP if step is None else step)
        if isinstance(clip, TrajectoryClip):
            traj = clip.trajectory
            names, values = traj.names, traj.spline().sample_grid(t)[0]
        else:
            names, values = clip.joint_names, clip.sample_grid(t)[0]
    names = tuple(n for n in names if n in model.dof_names) if names else ()
    q = _full(model, base, names, np.asarray(values, dtype=np.float64)[:, : len(names)])
    joints = tuple(n for n in clip.joint_names if n in rig.joints)
    position = {n: q[:, model.dof_index(n)].copy() for n in joints}
    return RenderMotion(
        rig=rig.name,
        title=title or f"{rig.name} — clip {clip.name}",
        model=model,
        times=np.asarray(t, dtype=np.float64),
        q=q,
        joints=joints,
        kinds=_kinds(rig, joints),
        series={"position": position},
        source="clip",
    )


def plan_motion(
    rig: RigConfig,
    model: KinematicModel,
    base: Array,
    frame: str,
    goal: Sequence[float],
    obstacles: Sequence[Obstacle] = (),
    duration: float | None = None,
    step: float | None = None,
) -> RenderMotion:
    """A path of ``frame`` to ``goal`` [m] around ``obstacles``, planned from ``base`` (the home
    pose) by the daemon's planner job, with the servo checks the daemon applies.

    Raises:
        MotionError: no path (the planner's reason), or a check it fails.
        ValueError: an unknown frame.
    """
    from motiond.controllers.motion.tracking import joints_moving_frame, with_joint_bounds
    from motiond.controllers.planning.path_plan import PlannedPath
    from motiond.daemon.behaviour import joint_limits
    from motiond.daemon.feasibility import joint_drives
    from motiond.daemon.plan_jobs import PLAN_RATE_MARGIN, potential_path

    limits = joint_limits(rig)
    names = joints_moving_frame(with_joint_bounds(model, limits), frame, limits.names)
    inside = dataclasses.replace(  # as the daemon plans: just inside the rates
        limits.subset(names),
        velocity=limits.subset(names).velocity * PLAN_RATE_MARGIN,
        acceleration=limits.subset(names).acceleration * PLAN_RATE_MARGIN,
    )
    servo_joints = {j.name for j in rig.actuated()}
    virtual = tuple(n for n in model.dof_names if n not in servo_joints)
    planned = potential_path(
        model,
        frame,
        np.array(base, dtype=np.float64),
        np.array(goal, dtype=np.float64),
        tuple(obstacles),
        inside,
        virtual,
        duration,
        tuple(joint_drives(rig)),
        rig.safety.temperature_derate,
    )
    path = planned.motion
    if not isinstance(path, PlannedPath):  # pragma: no cover - potential_path returns one
        raise TypeError(f"the path planner returned a {type(path).__name__}, not a path")
    clip = path.clip
    where = ", ".join(f"{x:.3f}" for x in goal)
    return clip_motion(
        rig, model, clip, base, step, title=f"{rig.name} — plan of {frame} to [{where}] m"
    )


def _hold(values: list[float]) -> Array:
    """``values`` with each non-finite one replaced by the last finite one before it (the
    first finite one before any)."""
    a = np.array(values, dtype=np.float64)
    finite = np.isfinite(a)
    if not finite.any():
        return a
    idx = np.where(finite, np.arange(a.size), 0)
    np.maximum.accumulate(idx, out=idx)
    out = a[idx]
    first = int(np.argmax(finite))
    out[:first] = a[first]
    return out


def _mark_texts(kind: str, data: Mapping[str, object]) -> list[str]:
    if kind == "transition":
        records = data.get("transitions")
        if isinstance(records, list):
            return [
                f"{r.get('machine')}: {r.get('source')} → {r.get('target')}"
                + (f" ({r.get('label')})" if r.get("label") else "")
                for r in records
                if isinstance(r, dict)
            ]
    if kind == "fault":
        joint = data.get("joint")
        what = data.get("fault") or data.get("status") or data.get("kind") or "fault"
        return [f"fault {what}" + (f" on {joint}" if joint else "")]
    if kind in ("rejected", "rejection"):
        return [f"rejected {data.get('event') or data.get('input') or ''}".strip()]
    return []


def recording_motion(
    rig: RigConfig, model: KinematicModel, recording: Recording, base: Array
) -> RenderMotion:
    """A recording's measured motion, its joints' series and its transitions and faults.

    Raises:
        ValueError: a recording of another rig, one without snapshots, or one whose joints
            the config does not have.
    """
    head = recording.header
    if head.rig != rig.name:
        raise ValueError(
            f"{recording.file}: a recording of the rig {head.rig!r}, not of {rig.name!r}; "
            f"render it with that rig's config (motiond render {head.rig} --recording …)"
        )
    frames = [f for f in recording.frames if f.tick >= 0]
    if not frames:
        raise ValueError(f"{recording.file}: the recording holds no snapshot to draw")
    names = tuple(frames[0].joints)
    unknown = [n for n in names if n not in model.dof_names]
    if unknown:
        raise ValueError(
            f"{recording.file}: joints {', '.join(unknown)} are not in {rig.file}'s "
            "kinematics: a recording of another version of the rig?"
        )
    t0 = frames[0].time
    times = np.array([f.time - t0 for f in frames], dtype=np.float64)
    if np.any(np.diff(times) <= 0.0):
        keep = np.concatenate([[True], np.diff(times) > 0.0])
        frames = [f for f, k in zip(frames, keep, strict=True) if k]
        times = times[keep]
    nan = math.nan

    def column(name: str, field_name: str) -> list[float]:
        out = []
        for f in frames:
            state = f.joints.get(name)
            value = getattr(state, field_name) if state is not None else nan
            out.append(nan if value is None else float(value))
        return out

    series: dict[str, dict[str, Array]] = {
        quantity: {n: np.array(column(n, quantity)) for n in names}
        for quantity in ("position", "goal", "effort", "feedforward")
    }
    q = _full(model, base, names, np.column_stack([_hold(column(n, "position")) for n in names]))
    marks = []
    for entry in recording.events:
        for text in _mark_texts(entry.kind, entry.data):
            marks.append(Mark(float(entry.time - t0), entry.kind, text))
    return RenderMotion(
        rig=rig.name,
        title=f"{rig.name} — recording {Path(recording.file).name} ({head.started})",
        model=model,
        times=times,
        q=q,
        joints=names,
        kinds=_kinds(rig, names),
        series=series,
        marks=tuple(m for m in marks if 0.0 <= m.t <= float(times[-1]) + 1e-9),
        source="recording",
    )
