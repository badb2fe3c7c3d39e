"""The Cartesian part of the clip format: a key's ``frames:`` (see :mod:`.clip_format`).

::

    frames:
      head:  {position: [0.19, 0, -0.10]}           # the frame's origin, world [m]
      shade: {shift: [0, 0, 30 mm]}                 # ... or relative to the previous key
      tool:  {orientation: [1, 0, 0, 0]}            # unit quaternion w, x, y, z (world ← frame)
      tip:   {orientation: {rpy: [0, 90, 0]}}       # roll, pitch, yaw about the fixed axes
      wrist: {orientation: {axis: [0, 0, 1], angle: 30}}

Lengths take units (``"30 mm"``; bare numbers are metres), angles the clip's ``angle_unit``.
A frame is one of the kinematics' frames (its joints' link frames and its named ``frames:``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from motiond.controllers.config_source import ConfigDocument, KeyPath, parse_quantity
from motiond.controllers.local import KinematicModel
from motiond.controllers.local.frames import (
    quaternion_from_axis_angle,
    quaternion_from_rotation,
    rotation_from_rpy,
)

from .cartesian import FrameKey

__all__ = ["parse_frames"]

_FRAME_KEYS = ("position", "shift", "orientation")
_ORIENTATION_FORMS = "[w, x, y, z], {rpy: [roll, pitch, yaw]} or {axis: [x, y, z], angle: a}"


def _number(doc: ConfigDocument, path: KeyPath, kind: str, unit: str | None) -> float:
    try:
        return parse_quantity(doc.get(path), kind, where="value", default_unit=unit)
    except ValueError as exc:
        raise doc.error(path, str(exc)) from None


def _plain(doc: ConfigDocument, path: KeyPath) -> float:
    value = doc.get(path)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise doc.error(path, f"must be a finite number (got {value!r})")
    return float(value)


def _vector(doc: ConfigDocument, path: KeyPath, n: int, kind: str | None, unit: str | None) -> Any:
    """``n`` values: quantities of ``kind`` (bare numbers in ``unit``), or plain numbers."""
    value = doc.get(path)
    if not isinstance(value, list) or len(value) != n:
        raise doc.error(path, f"must be a list of {n} values (got {value!r})")
    if kind is None:
        return np.array([_plain(doc, (*path, i)) for i in range(n)])
    return np.array([_number(doc, (*path, i), kind, unit) for i in range(n)])


def _orientation(doc: ConfigDocument, path: KeyPath, angle_unit: str) -> Any:
    value = doc.get(path)
    if isinstance(value, list):
        q = _vector(doc, path, 4, None, None)
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-3:
            raise doc.error(
                path, f"a quaternion [w, x, y, z] must have norm 1 (got {norm:.6g}); normalise it"
            )
        return q / norm
    if isinstance(value, dict) and set(value) == {"rpy"}:
        r, p, y = _vector(doc, (*path, "rpy"), 3, "angle", angle_unit)
        return quaternion_from_rotation(rotation_from_rpy(r, p, y))
    if isinstance(value, dict) and set(value) == {"axis", "angle"}:
        axis = _vector(doc, (*path, "axis"), 3, None, None)
        if not float(np.linalg.norm(axis)) > 0.0:
            raise doc.error((*path, "axis"), "must be a non-zero vector")
        angle = _number(doc, (*path, "angle"), "angle", angle_unit)
        return quaternion_from_axis_angle(axis, angle)
    raise doc.error(path, f"must be {_ORIENTATION_FORMS}")


def parse_frames(
    doc: ConfigDocument, path: KeyPath, model: KinematicModel, angle_unit: str
) -> dict[str, FrameKey]:
    """The ``frames:`` mapping at ``path`` of a key.

    Raises:
        ConfigError: an unknown frame (listing the model's), an unknown field, both
            ``position`` and ``shift``, a malformed vector or orientation.
    """
    value = doc.get(path)
    if not isinstance(value, dict) or not value:
        raise doc.error(path, "must map frame names to {position | shift, orientation}")
    out: dict[str, FrameKey] = {}
    names = [f for f in model.frame_names if f != "base"]
    for frame, spec in value.items():
        fpath: KeyPath = (*path, frame)
        if frame not in names:
            raise doc.error(
                fpath, f"unknown frame {frame!r}; this rig's frames: {', '.join(names)}"
            )
        if not isinstance(spec, dict) or not spec:
            raise doc.error(fpath, "must give position, shift and/or orientation")
        for field in spec:
            if field not in _FRAME_KEYS:
                raise doc.error(
                    (*fpath, str(field)), f"unknown key; expected one of: {', '.join(_FRAME_KEYS)}"
                )
        if "position" in spec and "shift" in spec:
            raise doc.error(fpath, "give either position (world) or shift (since the last key)")
        position = (
            _vector(doc, (*fpath, "position"), 3, "length", None) if "position" in spec else None
        )
        shift = _vector(doc, (*fpath, "shift"), 3, "length", None) if "shift" in spec else None
        orientation = (
            _orientation(doc, (*fpath, "orientation"), angle_unit)
            if "orientation" in spec
            else None
        )
        out[str(frame)] = FrameKey(position, shift, orientation)
    return out
