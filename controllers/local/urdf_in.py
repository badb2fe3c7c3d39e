"""A :class:`KinematicModel` from URDF text, parsed by yourdfpy (no file I/O here: the caller
reads the file and hands its text in).

Joints keep their URDF names (a servo mapping names them); a joint's link frame is its child
link's frame; ``continuous`` is revolute without position limits; a limit of ``≥ UNLIMITED``
(what :mod:`.urdf_out` writes for none) or an effort/velocity ≤ 0 is none; ``<dynamics>``
damping is viscous damping and friction the Coulomb term.  A fixed joint to a massless leaf link
is an extra frame named by that link.  Errors are :class:`ModelError` naming file:line.
"""

from __future__ import annotations

import io
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Collection
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.inertia import Inertia
from motiond.controllers.local.joint import (
    BASE,
    Frame,
    Friction,
    Joint,
    JointCharacteristics,
    JointKind,
    JointLimits,
    ModelError,
)
from motiond.controllers.local.model import KinematicModel
from motiond.controllers.local.placement import Placement
from motiond.controllers.local.urdf_out import UNLIMITED

__all__ = ["model_from_urdf"]

_KINDS = {"revolute": JointKind.REVOLUTE, "continuous": JointKind.REVOLUTE,
          "prismatic": JointKind.PRISMATIC, "fixed": JointKind.FIXED}  # fmt: skip


def _bound(x: Any, default: float) -> float:
    if x is None:
        return default
    v = float(x)
    return math.copysign(math.inf, v) if abs(v) >= UNLIMITED else v


def _rate(x: Any) -> float:
    v = 0.0 if x is None else float(x)
    return math.inf if v <= 0.0 or v >= UNLIMITED else v


def model_from_urdf(
    text: str,
    *,
    file: str = "<urdf>",
    name: str = "model",
    virtual: Collection[str] = (),
    gravity: ArrayLike = (0.0, 0.0, -9.81),
) -> KinematicModel:
    """The model of a URDF; ``virtual`` names the movable joints no servo drives; ``gravity``
    in the root link's frame [m/s²] (URDF has none).

    Raises:
        ModelError: naming ``file:line`` for a malformed URDF or an unsupported joint.
    """
    import yourdfpy

    try:
        top = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"{file}:{exc.position[0]}: not XML: {exc}") from None
    if top.tag != "robot":
        raise ModelError(f"{file}:1: the root element is <{top.tag}>, not <robot>")

    def line(tag: str, value: str) -> int:
        """The line of ``<tag name="value"`` (1 when not found)."""
        found = re.search(rf"<{tag}\b[^>]*\bname\s*=\s*[\"']{re.escape(value)}[\"']", text)
        return 1 if found is None else text.count("\n", 0, found.start()) + 1

    try:
        robot = yourdfpy.URDF.load(
            io.StringIO(text), build_scene_graph=False, load_meshes=False,
            build_collision_scene_graph=False, load_collision_meshes=False,
        ).robot  # fmt: skip
    except Exception as exc:  # yourdfpy raises what lxml and its own checks raise
        raise ModelError(f"{file}:1: yourdfpy refuses it: {exc}") from None
    links = {link.name: link for link in robot.links}
    by_child: dict[str, Any] = {}
    for j in robot.joints:
        if j.child in by_child:
            raise ModelError(
                f"{file}:{line('joint', j.name)}: link {j.child!r} is the child of joints "
                f"{by_child[j.child].name!r} and {j.name!r}; a URDF is a tree"
            )
        by_child[j.child] = j
    roots = [name for name in links if name not in by_child]
    if len(roots) != 1:
        raise ModelError(
            f"{file}:1: a URDF has one root link (the base); this one has {roots or 'none'}"
        )
    parents_of = {j.parent for j in robot.joints}
    # motiond urdf's split of a standard-DH joint (NAME → NAME__motion, NAME__after → NAME) is
    # one joint again: its placement's ``after`` is the fixed joint's origin.
    joint_names = {j.name: j for j in robot.joints}
    split: dict[str, Any] = {}
    for j in robot.joints:
        m = joint_names.get(j.name.removesuffix("__after"))
        if (j.name.endswith("__after") and j.type == "fixed" and m is not None
                and m.type != "fixed" and j.parent == m.child and j.child == m.name):  # fmt: skip
            split[m.name] = j
    merged = {f.name for f in split.values()}

    def owner(link_name: str) -> str | None:
        """The joint whose link frame ``link_name`` is (None for the root)."""
        up = by_child.get(link_name)
        if up is None:
            return None
        return str(up.child) if up.name in merged else str(up.name)

    joints: list[Joint] = []
    frames: list[Frame] = []
    for j in robot.joints:
        if j.name in merged:
            continue
        where = f"{file}:{line('joint', j.name)}: joint {j.name!r}"
        if j.type not in _KINDS:
            raise ModelError(f"{where}: type {j.type!r} is not supported (revolute, continuous, "
                             "prismatic or fixed)")  # fmt: skip
        if j.mimic is not None:
            raise ModelError(f"{where}: <mimic> is not supported; drive it as its own joint")
        if j.parent not in links or j.child not in links:
            raise ModelError(f"{where}: links {j.parent!r} → {j.child!r} are not both links")
        parent = owner(j.parent)
        T = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=np.float64)
        after = split.get(j.name)
        link = links[j.child if after is None else after.child]
        kind = _KINDS[j.type]
        inertia = Inertia()
        if link.inertial is not None and link.inertial.mass:
            At = link.inertial.origin
            A = np.eye(4) if At is None else np.asarray(At, dtype=np.float64)
            R = A[:3, :3]
            tensor = R @ np.asarray(link.inertial.inertia, dtype=np.float64) @ R.T
            inertia = Inertia(float(link.inertial.mass), A[:3, 3], tensor)
        if kind is JointKind.FIXED and inertia.mass == 0.0 and j.child not in parents_of:
            frames.append(Frame(j.child, parent, T))
            continue
        axis = (0.0, 0.0, 1.0) if j.axis is None else j.axis
        try:
            placement = Placement.general(T[:3, 3], T[:3, :3], axis=axis)
            if after is not None:
                T_after = np.asarray(after.origin, dtype=np.float64)
                placement = Placement(placement.before, placement.after @ T_after)
            limits = JointLimits()
            if kind is not JointKind.FIXED and j.limit is not None:
                lim = j.limit
                bounded = j.type != "continuous"
                limits = JointLimits(
                    lower=_bound(lim.lower, 0.0) if bounded else -math.inf,
                    upper=_bound(lim.upper, 0.0) if bounded else math.inf,
                    velocity=_rate(lim.velocity),
                    effort=_rate(lim.effort),
                )
            dyn = j.dynamics
            damping = float(dyn.damping or 0.0) if dyn is not None else 0.0
            coulomb = float(dyn.friction or 0.0) if dyn is not None else 0.0
            joints.append(Joint(j.name, kind, placement, parent, 0.0, limits, inertia,
                                JointCharacteristics(damping=damping), Friction(coulomb=coulomb),
                                j.name in virtual))  # fmt: skip
        except ValueError as exc:
            raise ModelError(f"{where}: {exc}") from None
    by_child_name = {j.name: j.child for j in robot.joints}
    by_child_name.update({name: f.child for name, f in split.items()})
    movable = {j.name for j in joints if j.kind is not JointKind.FIXED}
    unknown = sorted(set(virtual) - movable)
    if unknown:
        raise ModelError(f"{file}: virtual {unknown} are not movable joints of the URDF "
                         f"({', '.join(sorted(movable))})")  # fmt: skip
    # The URDF's link names are frames too (ik.track: tool0), where they are not joint names.
    taken = {j.name for j in joints} | {f.name for f in frames} | {BASE}
    if roots[0] not in taken:
        frames.append(Frame(roots[0], None))
        taken.add(roots[0])
    for j in joints:
        child = by_child_name[j.name]
        if child not in taken:
            frames.append(Frame(child, j.name))
            taken.add(child)
    try:
        return KinematicModel(joints, frames, gravity=gravity, name=name)
    except ModelError as exc:
        raise ModelError(f"{file}: {exc}") from None
