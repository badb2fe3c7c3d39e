"""A rig's delegated sections, loaded by their own layers: the behaviour network, clips, poses.

* ``behaviour:`` (inline, or ``{file: PATH, params: {...}}``: a behaviour file instantiated
  with this rig's parameters) → :func:`motiond.controllers.esm.load_network`, then
  :func:`~motiond.controllers.esm.check` in mode ``both``; a network that fails (or could not be
  verified exhaustively) is a config error showing the checker's report.
* ``clips:`` → keyframe clips by name: ``builtin`` (shipped with the motion layer), ``{file:
  path}`` (relative to the rig file), or the clip document inline; each checked against the
  joints' soft limits.  A Cartesian clip (``frames:`` keys) is planned here by IK on the
  kinematics, its unmoved DOFs at the joints' home; a ``PATH.csv`` (or ``{file: PATH.csv}``)
  is a joint trajectory (``t,<joint>,...``, :mod:`motiond.controllers.motion.trajectory_io`).
* ``poses:`` → named joint poses (``motion.play(name)`` of a pose is a goto there).
* ``targets:`` → named world points [m] for ``ik.track(frame, target)``.
* ``obstacles:`` → boxes, spheres and the desk plane the path planner keeps clear of
  (:func:`motiond.controllers.planning.obstacles.parse_obstacles`, docs/planning.md).
* ``kinematics:`` → :func:`motiond.controllers.local.load_kinematics` (IK for Cartesian
  targets, inverse dynamics for the feedforward), with the ``payload:`` bodies added to the
  links carrying their frames (:func:`motiond.daemon.payload.with_payloads`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from motiond.controllers.config_source import (
    ConfigDocument,
    ConfigError,
    load_yaml_text,
    parse_quantity,
)
from motiond.controllers.esm import Network, check, load_network
from motiond.controllers.local import KinematicModel, load_kinematics
from motiond.controllers.motion.base import JointLimits, MotionError
from motiond.controllers.motion.clip import KeyframeClip
from motiond.controllers.motion.clip_format import (
    builtin_clip_text,
    load_clip_text,
    parse_clip,
)
from motiond.controllers.motion.trajectory_io import parse_joint_csv, trajectory_clip
from motiond.controllers.planning.obstacles import Obstacle, parse_obstacles
from motiond.daemon.effort_clips import with_min_effort
from motiond.daemon.payload import with_payloads
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_loader import read_config_file

__all__ = [
    "RigBehaviour",
    "home_pose",
    "joint_limits",
    "load_behaviour",
    "validate_sections",
]


@dataclass(frozen=True)
class RigBehaviour:
    """The loaded delegated sections.

    Attributes:
        network: the behaviour network, checked (None without ``behaviour:``).
        clips: keyframe clips by name.
        poses: named poses, joint → position [rad or m].
        model: the kinematic model with the config's payloads (None without
            ``kinematics:``); every joint of ``joints:`` is one of its degrees of freedom.
        targets: named points in the world frame [m] for ``ik.track(frame, target)``.
        obstacles: what the path planner keeps its clearance from (``obstacles:``).
    """

    network: Network | None = None
    clips: Mapping[str, KeyframeClip] = field(default_factory=dict)
    poses: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    model: KinematicModel | None = None
    targets: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    obstacles: tuple[Obstacle, ...] = ()


def joint_limits(rig: RigConfig) -> JointLimits:
    """The servo joints' soft limits and rates, which every clip is checked against."""
    return _limits(rig)


def _limits(rig: RigConfig) -> JointLimits:
    joints = rig.actuated()
    return JointLimits.build(
        [j.name for j in joints],
        [j.soft_lower for j in joints],
        [j.soft_upper for j in joints],
        [j.limits.velocity for j in joints],
        [j.limits.acceleration for j in joints],
    )


def home_pose(rig: RigConfig, model: KinematicModel) -> npt.NDArray[np.float64]:
    """The full DOF vector of ``model`` with every joint at its ``home:`` (virtual DOFs at 0)
    [rad | m]: where a Cartesian clip's unmoved DOFs stay."""
    q = np.zeros(model.n)
    for name, joint in rig.joints.items():
        if name in model.dof_names:
            q[model.dof_index(name)] = joint.home
    return q


def rig_clips(
    rig: RigConfig, limits: JointLimits, model: KinematicModel | None = None
) -> dict[str, KeyframeClip]:
    """Every clip the rig's ``clips:`` key names (builtin, a clip or CSV file beside the rig, or
    inline), loaded and checked against ``limits`` [rad, rad/s] — Cartesian clips solved on
    ``model`` from the rig's home pose; a :class:`ConfigError` at the clip's line otherwise."""
    doc = rig.clips
    if doc is None:
        return {}
    if not isinstance(doc.data, dict):
        raise doc.error((), "must be a mapping of clip names")
    base = home_pose(rig, model) if model is not None else None
    out: dict[str, KeyframeClip] = {}
    for name, spec in doc.data.items():
        file_spec = spec.get("file") if isinstance(spec, dict) and set(spec) == {"file"} else None
        if isinstance(spec, str) and spec.endswith(".csv"):
            file_spec = spec
        if spec == "builtin":
            try:
                text, file = builtin_clip_text(str(name))
            except KeyError as exc:
                raise doc.error((name,), str(exc.args[0])) from None
            clip = load_clip_text(text, file, limits, model=model, base=base)
        elif file_spec is not None:
            path = Path(rig.file).parent / str(file_spec)
            text = read_config_file(path)  # bounded, UTF-8; a ConfigError naming the file
            if path.suffix == ".csv":  # a joint trajectory (JOINT.OUT, a recorded run)
                trajectory = parse_joint_csv(text, str(path))
                clip = trajectory_clip(
                    trajectory, file=str(path), name=str(name), limits=limits, model=model
                )
            else:
                clip = load_clip_text(text, str(path), limits, model=model, base=base)
        elif isinstance(spec, dict):
            clip = parse_clip(doc.sub((name,)), limits, model=model, base=base)
        else:
            raise doc.error((name,), "must be 'builtin', {file: PATH}, PATH.csv or a clip mapping")
        if clip.effort == "min":
            if model is None or base is None:
                raise doc.error(
                    (name,), "effort: min plans on the rig's dynamics: it needs kinematics:"
                )
            try:
                clip = with_min_effort(clip, model, limits, base, _torques(rig, clip))
            except MotionError as exc:
                raise doc.error((name,), exc.problem) from None
        out[str(name)] = clip
    return out


def _torques(rig: RigConfig, clip: KeyframeClip) -> npt.NDArray[np.float64]:
    """The configured torque limits of ``clip``'s joints [N·m | N]."""
    return np.array([rig.joints[n].limits.torque for n in clip.joint_names])


def _poses(rig: RigConfig) -> dict[str, dict[str, float]]:
    data = rig.document.data.get("poses")
    if data is None:
        return {}
    doc = rig.document
    if not isinstance(data, dict):
        raise doc.error(("poses",), "must be a mapping: pose name → {joint: position}")
    out: dict[str, dict[str, float]] = {}
    for name, pose in data.items():
        if not isinstance(pose, dict) or not pose:
            raise doc.error(("poses", name), "must map joint names to positions")
        q: dict[str, float] = {}
        for joint, value in pose.items():
            j = rig.joints.get(joint)
            if j is None or j.servo is None:
                raise doc.error(
                    ("poses", name, joint),
                    f"no actuated joint {joint!r}; joints are: "
                    + ", ".join(x.name for x in rig.actuated()),
                )
            kind = "angle" if j.kind == "revolute" else "length"
            try:
                x = parse_quantity(value, kind, where="value")
            except ValueError as exc:
                raise doc.error(("poses", name, joint), str(exc)) from None
            if not j.soft_lower <= x <= j.soft_upper:
                raise doc.error(("poses", name, joint), "is outside the joint's soft limits")
            q[str(joint)] = x
        out[str(name)] = q
    return out


def _targets(rig: RigConfig) -> dict[str, tuple[float, float, float]]:
    data = rig.document.data.get("targets")
    if data is None:
        return {}
    doc = rig.document
    if not isinstance(data, dict):
        raise doc.error(("targets",), "must be a mapping: target name → [x, y, z]")
    out: dict[str, tuple[float, float, float]] = {}
    for name, point in data.items():
        if not isinstance(point, list) or len(point) != 3:
            raise doc.error(("targets", name), "must be [x, y, z] in the world frame")
        xyz = []
        for k, v in enumerate(point):
            try:
                xyz.append(parse_quantity(v, "length", where="value"))
            except ValueError as exc:
                raise doc.error(("targets", name, k), str(exc)) from None
        out[str(name)] = (xyz[0], xyz[1], xyz[2])
    return out


def _network(rig: RigConfig, section: ConfigDocument) -> Network:
    """The rig's behaviour network: the ``behaviour:`` section itself, or ``behaviour: {file:
    PATH, params: {...}}`` — a behaviour file (relative to the rig file) instantiated with this
    rig's parameters (its ``assume:`` checked with them)."""
    data = section.data
    if not (isinstance(data, dict) and "file" in data and "machines" not in data):
        return load_network(section, rate_hz=rig.loop.rate)
    for key in data:
        if key not in ("file", "params"):
            raise section.error(
                (key,),
                f"unknown key {key!r}: a behaviour given by file: takes only params: beside it "
                "(the rest is in the file)",
            )
    if not isinstance(data["file"], str) or not data["file"]:
        raise section.error(("file",), "file: the behaviour file's path, relative to the rig")
    path = Path(rig.file).parent / data["file"]
    doc = load_yaml_text(read_config_file(path), str(path))
    overrides = section.sub(("params",)) if "params" in data else None
    return load_network(doc, rate_hz=rig.loop.rate, params=overrides)


def load_behaviour(rig: RigConfig) -> RigBehaviour:
    """Load and check the behaviour network, clips and poses of ``rig``.

    Raises:
        ConfigError: naming file, line and key; for a network that fails its check, the
            checker's report.
    """
    limits = _limits(rig)
    model = None
    if rig.kinematics is not None:
        from motiond.daemon.urdf_file import urdf_text_of

        urdf = urdf_text_of(rig.kinematics, rig.file)
        model = load_kinematics(rig.kinematics, name=rig.name, urdf_text=urdf)
        model = with_payloads(model, rig.payloads, rig.document)
        for name in rig.joints:
            if name not in model.dof_names:
                raise rig.document.error(
                    ("joints", name),
                    f"is not a movable joint of kinematics: ({', '.join(model.dof_names)})",
                )
    clips = rig_clips(rig, limits, model)
    poses = _poses(rig)
    network = None
    if rig.behaviour is not None:
        network = _network(rig, rig.behaviour)
        # within the behaviour's check: budget (states, seconds, memory) or the safe defaults
        report = check(network, "both", clock=time.monotonic)
        if not report.ok:
            span = rig.behaviour.where(())
            verdict = (
                "the network fails its check"
                if report.exhaustive
                else f"the network is {report.not_verified()}"
            )
            raise ConfigError(rig.file, span.line, "behaviour", verdict + ":\n" + report.render())
        missing = sorted(m for m in network.motions if m not in clips and m not in poses)
        if missing:
            raise rig.behaviour.error(
                (),
                f"motion.play of {', '.join(missing)}: no clip or pose of that name "
                f"(clips: {', '.join(clips) or '-'}; poses: {', '.join(poses) or '-'})",
            )
        _check_plans(network, clips, _targets(rig))
        frames = [f for f in model.frame_names if f != "base"] if model is not None else []
        unknown = sorted(f for f in network.frames_tracked if f not in frames)
        if unknown:
            raise rig.behaviour.error(
                (),
                f"ik.track of {', '.join(unknown)}: no frame of that name in kinematics: "
                f"(frames: {', '.join(frames) or '-, the rig has no kinematics: section'})",
            )
    obstacles = parse_obstacles(rig.document) if "obstacles" in rig.document.data else ()
    return RigBehaviour(network, clips, poses, model, _targets(rig), obstacles)


def _check_plans(
    network: Network,
    clips: Mapping[str, object],
    targets: Mapping[str, object],
) -> None:
    """``plan.goto(p)`` names a pose (not a clip: a clip is played, not planned) and
    ``plan.path(frame, target)`` a target of ``targets:``; else a ConfigError at the line."""
    for t in network.transitions:
        for c in t.commands:
            if c.name not in ("plan.goto", "plan.path") or not c.args:
                continue
            args = [str(a(network.initial_memory)) for a in c.args]
            if c.name == "plan.goto" and args[0] in clips:
                raise ConfigError(
                    t.span.file,
                    t.span.line,
                    "behaviour",
                    f"plan.goto({args[0]}): {args[0]} is a clip; plan.goto plans a move to a "
                    f"pose of poses: — play a clip with motion.play({args[0]})",
                )
            if c.name == "plan.path" and len(args) == 2 and args[1] not in targets:
                raise ConfigError(
                    t.span.file,
                    t.span.line,
                    "behaviour",
                    f"plan.path({args[0]}, {args[1]}): no target {args[1]!r} in targets: "
                    f"({', '.join(targets) or 'none'})",
                )


def validate_sections(rig: RigConfig) -> None:
    """``check_sections`` hook of the rig loader: the delegated sections load and check."""
    load_behaviour(rig)
