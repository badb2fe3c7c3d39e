"""The clip file format (YAML): load, validate against the rig's joints and limits.

::

    clip: hop                      # name (required)
    description: Luxo's JUMP       # optional
    joints: [base_yaw, shoulder, elbow, head]
    angle_unit: deg                # unit of bare numbers in poses: rad (default) or deg
    interpolation: pchip           # default for every segment (default pchip)
    loop: false                    # true: the last pose must equal the first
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
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from typing import Any

import numpy as np

from ..config_source import ConfigDocument, ConfigError, KeyPath, load_yaml_text, parse_quantity
from .base import JointLimits, MotionError
from .clip import Interpolation, KeyframeClip

__all__ = ["builtin_clip_names", "builtin_clip_text", "load_clip_text", "parse_clip"]

_TOP_KEYS = ("clip", "description", "joints", "angle_unit", "interpolation", "loop", "keys")
_KEY_KEYS = ("at", "after", "pose", "interpolation")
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


def parse_clip(doc: ConfigDocument, limits: JointLimits | None = None) -> KeyframeClip:
    """Build a clip from a parsed document (see the module docs for the format).

    Args:
        doc: the clip's document (or a sub-document of a larger config).
        limits: the rig's joints and limits; every clip joint must be one of them, and the
            clip must stay within their limits.  None: no joint or limit check.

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
    joints = top["joints"]
    if not (isinstance(joints, list) and joints and all(isinstance(j, str) for j in joints)):
        raise doc.error(("joints",), "must be a non-empty list of joint names")
    for i, j in enumerate(joints):
        if j in joints[:i]:
            raise doc.error(("joints", i), f"joint {j!r} is listed twice")
        if limits is not None and j not in limits.names:
            raise doc.error(
                ("joints", i), f"unknown joint {j!r}; this rig's joints: {', '.join(limits.names)}"
            )
    unit = top.get("angle_unit", "rad")
    if unit not in ("rad", "deg"):
        raise doc.error(("angle_unit",), f"must be rad or deg (got {unit!r})")
    default_kind = _kind(doc, ("interpolation",), top.get("interpolation", "pchip"))
    loop = top.get("loop", False)
    if not isinstance(loop, bool):
        raise doc.error(("loop",), f"must be true or false (got {loop!r})")
    keys = top["keys"]
    if not isinstance(keys, list) or len(keys) < 2:
        raise doc.error(("keys",), "must be a list of at least two keys")

    times: list[float] = []
    poses: list[list[float]] = []
    kinds: list[Interpolation] = []
    for k in range(len(keys)):
        path: KeyPath = ("keys", k)
        key = _mapping(doc, path, _KEY_KEYS)
        if "at" in key and "after" in key:
            raise doc.error(path, "give either 'at' (absolute time) or 'after', not both")
        if k == 0:
            for bad in ("after", "interpolation"):
                if bad in key:
                    raise doc.error((*path, bad), "the first key is the start (at 0 s); remove it")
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
        if "pose" not in key:
            raise doc.error(path, "needs a 'pose' (joint: angle)")
        pose = _mapping(doc, (*path, "pose"), joints)
        if k == 0:
            missing = [j for j in joints if j not in pose]
            if missing:
                raise doc.error(
                    (*path, "pose"),
                    f"the first pose must give every joint; missing: {', '.join(missing)}",
                )
        row = []
        for i, j in enumerate(joints):
            if j in pose:
                row.append(_quantity(doc, (*path, "pose", j), "angle", unit))
            else:
                row.append(poses[-1][i])
        times.append(t)
        poses.append(row)
        if k > 0:
            kinds.append(
                _kind(doc, (*path, "interpolation"), key["interpolation"])
                if "interpolation" in key
                else default_kind
            )
    try:
        return KeyframeClip(
            joints, np.array(times), np.array(poses), kinds, limits=limits, name=name, loop=loop
        )
    except MotionError as exc:
        k = exc.key if exc.key is not None else 0
        path = ("keys", k)
        if exc.joint is not None and exc.joint in doc.get(("keys", k, "pose")):
            path = ("keys", k, "pose", exc.joint)
        raise doc.error(path, exc.problem) from None


def load_clip_text(
    text: str, file: str = "<clip>", limits: JointLimits | None = None
) -> KeyframeClip:
    """Parse clip YAML ``text`` (the caller reads the file) into a checked clip.

    Args:
        text: the YAML source.
        file: the name errors are reported under.
        limits: the rig's joints and limits (see :func:`parse_clip`).

    Raises:
        ConfigError: ``file:line: key: problem``.
    """
    doc = load_yaml_text(text, file)
    if doc.data is None:
        raise ConfigError(file, 0, "(top level)", "the clip file is empty")
    return parse_clip(doc, limits)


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
