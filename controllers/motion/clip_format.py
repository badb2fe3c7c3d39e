"""The clip file format (YAML): load, validate against the rig's joints and limits.

::

    clip: hop                      # name (required)
    description: Luxo's JUMP       # optional
    joints: [base_yaw, shoulder, elbow, head]
    angle_unit: deg                # unit of bare numbers in poses: rad (default) or deg
    interpolation: pchip           # default for every segment (default pchip)
    loop: false                    # true: the last pose must equal the first
    effort: min                    # optional: minimum-effort in-betweens through the keys
                                   #   (planned by the daemon on the rig's dynamics, ch. 7)
    keys:
      - pose: {base_yaw: 0, shoulder: 20, elbow: 50, head: -30}   # first key, at 0 s
      - after: 0.5 s               # time since the previous key ...
        pose: {head: -50 deg}      # unlisted joints keep the previous key's value
        interpolation: min_jerk    # how to get *to* this key
      - at: 1.2 s                  # ... or the absolute time of the key
        pose: {shoulder: 45, elbow: 95}

Numbers with units are accepted everywhere (``"30 deg"``, ``"0.5 rad"``, ``"400 ms"``).
Every error is a :class:`~motiond.controllers.config_source.ConfigError`
``file:line: key.path: what — what to do``; a clip that would exceed a joint's position,
speed or acceleration limit fails to load, naming the key (and its line) and the joint.

**Cartesian clips** (AUTO_GEN, thesis ch. 4): keys after the first may give ``frames:`` — the
pose of named frames of the rig's kinematics — instead of, or as well as, joint angles::

    clip: stretch
    joints: [base_yaw, shoulder, elbow, head]   # what the clip moves (virtual DOFs allowed:
    angle_unit: deg                             #   base_x, base_y, base_z on Luxo)
    interpolation: min_jerk        # the default of a Cartesian clip: straight, rest to rest
    step: 10 ms                    # sampling step of the path (default 10 ms; 1–100 ms)
    keys:
      - pose: {base_yaw: 0, shoulder: 20, elbow: 50, head: -30}  # the start, in joints
      - after: 0.8 s
        frames:
          head: {shift: [-20 mm, 0, 40 mm]}      # from where it was at the previous key
        pose: {head: -10}                        # a joint keyed here follows its own keys
      - after: 0.9 s
        frames:
          head: {position: [0.192, 0, 0.222]}   # world [m]; orientation: [w, x, y, z],
                                                 #   {rpy: [r, p, y]} or {axis:, angle:}

* The first key is the start pose in joints (every joint of ``joints:``); each keyed frame
  starts at its forward kinematics there.  A frame keyed at any key is followed for the whole
  clip — its position if any key gives ``position``/``shift``, its orientation if any gives
  ``orientation`` — and a key that does not name it keeps its previous pose.
* Between keys a frame moves by the segment's interpolation in space (``linear``,
  ``min_jerk``, ``cubic``, ``pchip`` as for joints, on each coordinate; slerp for orientation
  — :mod:`.cartesian_path`).  A joint given in ``pose:`` of a later key follows its
  joint-space interpolation and is held there by the IK; the other joints of ``joints:`` are
  solved by IK at every ``step`` (seeded from the previous sample); the kinematics' DOFs not
  in ``joints:`` stay at the rig's home (Luxo's virtual base at 0).
* A joint of a prismatic DOF (``base_z``) takes lengths: bare numbers are metres.
* The plan (:mod:`.cartesian`) is a dense joint trajectory, checked against the joints'
  position, velocity and acceleration limits; a frame out of reach, a change of IK branch
  or a limit exceeded is refused at the line of the key, with the frame, the time and the
  figures.  Luxo's virtual base joints, when listed, are planned but not played (no servo
  moves them); they stay in the trajectory for the exported poses
  (:mod:`.trajectory_io`).

A joint trajectory CSV (``t,<joint>,...``) plays as a clip too: :func:`plan_clip_text`.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from typing import Any

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import KinematicModel

from ..config_source import ConfigDocument, ConfigError, KeyPath, load_yaml_text, parse_quantity
from .base import JointLimits, MotionError
from .cartesian import DEFAULT_STEP, CartesianError, CartesianSpec, FrameKey, plan_cartesian
from .cartesian_format import parse_frames
from .clip import Interpolation, KeyframeClip
from .trajectory_io import parse_joint_csv, trajectory_clip

__all__ = [
    "builtin_clip_names",
    "builtin_clip_text",
    "load_clip_text",
    "parse_clip",
    "plan_clip_text",
]

_TOP_KEYS = (
    "clip", "description", "joints", "angle_unit", "interpolation", "loop", "step", "effort",
    "keys",
)  # fmt: skip
_KEY_KEYS = ("at", "after", "pose", "frames", "interpolation")
_KINDS = ", ".join(k.value for k in Interpolation)


def _mapping(doc: ConfigDocument, path: KeyPath, allowed: Sequence[str]) -> dict[str, Any]:
    value = doc.get(path)
    if not isinstance(value, dict):
        raise doc.error(path, f"must be a mapping (got {type(value).__name__})")
    for key in value:
        if key not in allowed:
            raise doc.error(
                (*path, str(key)), f"unknown key; expected one of: {', '.join(allowed)}"
            )
    return value


def _kind(doc: ConfigDocument, path: KeyPath, value: object) -> Interpolation:
    aliases = {"smoothstep": "min_jerk", "minimum_jerk": "min_jerk", "spline": "cubic"}
    if isinstance(value, str):
        value = aliases.get(value, value)
    try:
        return Interpolation(value)
    except ValueError:
        raise doc.error(path, f"unknown interpolation {value!r}; use one of {_KINDS}") from None


def _quantity(doc: ConfigDocument, path: KeyPath, kind: str, unit: str | None) -> float:
    try:
        return parse_quantity(doc.get(path), kind, where="value", default_unit=unit)
    except ValueError as exc:
        raise doc.error(path, str(exc)) from None


def _joint_kinds(model: KinematicModel | None, joints: Sequence[str]) -> list[tuple[str, bool]]:
    """Per joint: the quantity kind of its values and whether it is a virtual DOF."""
    out = []
    for j in joints:
        if model is not None and j in model.dof_names:
            k = model.dof_index(j)
            out.append(("angle" if model.revolute[k] else "length", not bool(model.actuated[k])))
        else:
            out.append(("angle", False))
    return out


def parse_clip(
    doc: ConfigDocument,
    limits: JointLimits | None = None,
    *,
    model: KinematicModel | None = None,
    base: npt.ArrayLike | None = None,
) -> KeyframeClip:
    """Build a clip from a parsed document (see the module docs for the format).

    A clip with ``frames:`` in its keys is Cartesian: it is planned into a joint trajectory
    here (:func:`~.cartesian.plan_cartesian`), which needs the rig's kinematics.

    Args:
        doc: the clip's document (or a sub-document of a larger config).
        limits: the rig's joints and limits; every clip joint must be one of them (or, in a
            Cartesian clip, a virtual DOF of ``model``), and the clip must stay within their
            limits.  None: no joint or limit check.
        model: the rig's kinematics (needed by a Cartesian clip; gives prismatic joints their
            unit, metres).
        base: the full DOF vector of ``model`` the DOFs a Cartesian clip does not move stay
            at [rad | m] (default zeros; the daemon passes the joints' home).

    Raises:
        ConfigError: naming file:line and key.
    """
    top = _mapping(doc, (), _TOP_KEYS)
    for required in ("clip", "joints", "keys"):
        if required not in top:
            raise doc.error((), f"missing {required!r}; a clip needs clip, joints and keys")
    name = top["clip"]
    if not isinstance(name, str) or not name:
        raise doc.error(("clip",), "must be the clip's name (a non-empty string)")
    keys = top["keys"]
    if not isinstance(keys, list) or len(keys) < 2:
        raise doc.error(("keys",), "must be a list of at least two keys")
    cartesian = any(isinstance(key, dict) and "frames" in key for key in keys)
    if cartesian and model is None:
        raise doc.error(
            ("keys",),
            "a clip with frames: keys is Cartesian and needs the rig's kinematics: section "
            "(the IK plans it)",
        )
    joints = top["joints"]
    if not (isinstance(joints, list) and joints and all(isinstance(j, str) for j in joints)):
        raise doc.error(("joints",), "must be a non-empty list of joint names")
    kinds_of = _joint_kinds(model, joints)
    for i, j in enumerate(joints):
        if j in joints[:i]:
            raise doc.error(("joints", i), f"joint {j!r} is listed twice")
        virtual_ok = cartesian and kinds_of[i][1]
        if limits is not None and j not in limits.names and not virtual_ok:
            extra = ""
            if model is not None:
                virtual = [d for d, a in zip(model.dof_names, model.actuated, strict=True) if not a]
                if virtual:
                    extra = f"; a Cartesian clip (frames: keys) may also move {', '.join(virtual)}"
            raise doc.error(
                ("joints", i),
                f"unknown joint {j!r}; this rig's joints: {', '.join(limits.names)}{extra}",
            )
        if cartesian and model is not None and j not in model.dof_names:
            raise doc.error(
                ("joints", i),
                f"{j!r} is not a degree of freedom of kinematics: ({', '.join(model.dof_names)})",
            )
    unit = top.get("angle_unit", "rad")
    if unit not in ("rad", "deg"):
        raise doc.error(("angle_unit",), f"must be rad or deg (got {unit!r})")
    default_kind = _kind(
        doc, ("interpolation",), top.get("interpolation", "min_jerk" if cartesian else "pchip")
    )
    loop = top.get("loop", False)
    if not isinstance(loop, bool):
        raise doc.error(("loop",), f"must be true or false (got {loop!r})")
    if "effort" in top and cartesian:
        raise doc.error(
            ("effort",),
            "effort: min plans the in-betweens of joint keys; a Cartesian clip's path is "
            "its frames' — remove one or the other",
        )
    step = DEFAULT_STEP
    if "step" in top:
        if not cartesian:
            raise doc.error(("step",), "only a Cartesian clip (frames: keys) is sampled; remove it")
        step = _quantity(doc, ("step",), "time", "s")
        if not 1e-3 <= step <= 0.1:  # below 1 ms the IK's tolerance shows in the accelerations
            raise doc.error(("step",), f"must be within 1 ms and 100 ms (got {step:.6g} s)")

    times: list[float] = []
    poses: list[list[float]] = []
    kinds: list[Interpolation] = []
    keyed: set[str] = set()
    frame_keys: list[dict[str, FrameKey]] = []
    for k in range(len(keys)):
        path: KeyPath = ("keys", k)
        key = _mapping(doc, path, _KEY_KEYS)
        if "at" in key and "after" in key:
            raise doc.error(path, "give either 'at' (absolute time) or 'after', not both")
        if k == 0:
            for bad in ("after", "interpolation", "frames"):
                if bad in key:
                    what = (
                        "the first key is the start pose, in joints; the frames start there"
                        if bad == "frames"
                        else "the first key is the start (at 0 s)"
                    )
                    raise doc.error((*path, bad), f"{what}; remove it")
            if "at" in key and _quantity(doc, (*path, "at"), "time", "s") != 0.0:
                raise doc.error((*path, "at"), "the first key must be at 0 s")
            t = 0.0
        elif "at" in key:
            t = _quantity(doc, (*path, "at"), "time", "s")
        elif "after" in key:
            t = times[-1] + _quantity(doc, (*path, "after"), "time", "s")
        else:
            raise doc.error(path, "needs 'at' (absolute time) or 'after' (since the last key)")
        if k > 0 and not t > times[-1]:
            field = "at" if "at" in key else "after"
            raise doc.error(
                (*path, field),
                f"key time {t:.6g} s is not after the previous key ({times[-1]:.6g} s)",
            )
        if "pose" not in key and not (k > 0 and "frames" in key):
            need = "a 'pose' (joint: angle) or 'frames'" if cartesian else "a 'pose' (joint: angle)"
            raise doc.error(path, f"needs {need}")
        pose = _mapping(doc, (*path, "pose"), joints) if "pose" in key else {}
        if k == 0:
            missing = [j for j in joints if j not in pose]
            if missing:
                raise doc.error(
                    (*path, "pose"),
                    f"the first pose must give every joint; missing: {', '.join(missing)}",
                )
        else:
            keyed.update(pose)
        row = []
        for i, j in enumerate(joints):
            if j in pose:
                kind, _ = kinds_of[i]
                bare = unit if kind == "angle" else "m"
                row.append(_quantity(doc, (*path, "pose", j), kind, bare))
            else:
                row.append(poses[-1][i])
        times.append(t)
        poses.append(row)
        if model is not None and "frames" in key:
            frame_keys.append(parse_frames(doc, (*path, "frames"), model, unit))
        else:
            frame_keys.append({})
        if k > 0:
            kinds.append(
                _kind(doc, (*path, "interpolation"), key["interpolation"])
                if "interpolation" in key
                else default_kind
            )
    if cartesian:
        assert model is not None
        spec = CartesianSpec(
            name=name,
            joints=tuple(joints),
            times=np.array(times),
            joint_keys=np.array(poses),
            keyed_joints=frozenset(keyed),
            frame_keys=tuple(frame_keys),
            interpolations=tuple(kinds),
            step=step,
            loop=loop,
            key_sources=tuple(_source(doc, ("keys", k)) for k in range(len(keys))),
        )
        try:
            return plan_cartesian(spec, model, limits=limits, base=base)
        except CartesianError as exc:
            k = exc.key if exc.key is not None else 0
            where: KeyPath = ("keys", k)
            if exc.frame is not None and exc.frame in frame_keys[k]:
                where = ("keys", k, "frames", exc.frame)
            elif exc.joint is not None and exc.joint in (doc.get(where).get("pose") or {}):
                where = ("keys", k, "pose", exc.joint)
            raise doc.error(where, exc.problem) from None
    effort = top.get("effort", "")
    if effort not in ("", "min"):
        raise doc.error(("effort",), f"must be min (minimum-effort in-betweens); got {effort!r}")
    try:
        clip = KeyframeClip(
            joints, np.array(times), np.array(poses), kinds, limits=limits, name=name, loop=loop
        )
        clip.effort = effort
        return clip
    except MotionError as exc:
        k = exc.key if exc.key is not None else 0
        path = ("keys", k)
        if exc.joint is not None and exc.joint in doc.get(("keys", k, "pose")):
            path = ("keys", k, "pose", exc.joint)
        raise doc.error(path, exc.problem) from None


def _source(doc: ConfigDocument, path: KeyPath) -> str:
    span = doc.where(path)
    return f"{doc.file}:{span.line}" if span.line else doc.file


def load_clip_text(
    text: str,
    file: str = "<clip>",
    limits: JointLimits | None = None,
    *,
    model: KinematicModel | None = None,
    base: npt.ArrayLike | None = None,
) -> KeyframeClip:
    """Parse clip YAML ``text`` (the caller reads the file) into a checked clip.

    Args:
        text: the YAML source.
        file: the name errors are reported under.
        limits: the rig's joints and limits (see :func:`parse_clip`).
        model: the rig's kinematics (a Cartesian clip needs it).
        base: the full DOF vector the DOFs a Cartesian clip does not move stay at.

    Raises:
        ConfigError: ``file:line: key: problem``.
    """
    doc = load_yaml_text(text, file)
    if doc.data is None:
        raise ConfigError(file, 0, "(top level)", "the clip file is empty")
    return parse_clip(doc, limits, model=model, base=base)


def plan_clip_text(
    text: str,
    source_name: str,
    model: KinematicModel | None,
    limits: JointLimits | None,
    base_pose: npt.ArrayLike | None = None,
) -> KeyframeClip:
    """A clip sent as text (a clip YAML, or a joint trajectory CSV when ``source_name`` ends
    in ``.csv``), parsed, planned (a Cartesian clip: IK at every sample) and checked against
    ``limits`` — the entry point for clips that arrive through the API.  Pure computation, but
    a Cartesian clip takes ~10–50 ms per second of motion: call it off the control tick.

    Args:
        text: the file's text.
        source_name: what errors name as the file (``"<api>/jump.yaml"``).
        model: the rig's kinematics with its payloads (None: joint clips only).
        limits: the servo joints' soft limits and rates.
        base_pose: the full DOF vector of ``model`` the DOFs the clip does not move stay at
            (the joints' home; zeros when None).

    Raises:
        ConfigError: ``source_name:line: key: problem`` (the key's line for a path that
            cannot be followed, with the frame, the time and by how much).
    """
    if source_name.endswith(".csv"):
        name = source_name.rsplit("/", 1)[-1][: -len(".csv")] or "clip"
        trajectory = parse_joint_csv(text, source_name)
        return trajectory_clip(trajectory, file=source_name, name=name, limits=limits, model=model)
    return load_clip_text(text, source_name, limits, model=model, base=base_pose)


def builtin_clip_names() -> tuple[str, ...]:
    """The clips shipped in ``motiond.controllers.motion.clips`` (file stems)."""
    root = resources.files("motiond.controllers.motion.clips")
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml")))


def builtin_clip_text(name: str) -> tuple[str, str]:
    """The text of a shipped clip and the name to report errors under.

    Raises:
        KeyError: an unknown clip, listing the shipped ones.
    """
    names = builtin_clip_names()
    if name not in names:
        raise KeyError(f"no built-in clip {name!r}; built-in clips: {', '.join(names)}")
    path = resources.files("motiond.controllers.motion.clips") / f"{name}.yaml"
    return path.read_text(encoding="utf-8"), f"clips/{name}.yaml"
