"""A :class:`KinematicModel` as URDF text (``motiond urdf``): links, joints, limits, inertias.

The URDF's link frames are the model's link frames, named by their joints (the root link is
``base``), so a tool's FK of link ``shoulder`` is :func:`forward_kinematics`'s frame
``shoulder``.  A joint's origin is ``before · Motion(offset) · after`` of its
:class:`~motiond.controllers.local.placement.Placement` and its axis is the motion's axis in the
link frame; a revolute joint whose ``after`` translates (standard DH with ``a ≠ 0``) cannot
keep the link frame on its axis, so it becomes the joint (child link ``NAME__motion``) and a
fixed joint ``NAME__after`` to the link ``NAME``.  Extra frames are fixed joints to massless
links of the same name.

What URDF has no element for is said in XML comments: virtual joints (exported as joints),
springs and limit torques, acceleration limits, the viscous part of friction (folded into
``<dynamics damping>``), a non-default gravity.  A missing limit is written
``±UNLIMITED`` (urdfdom needs every number; :mod:`.urdf_in` reads it back as none).
Standard elements only (no custom tags): yourdfpy, pinocchio, RViz and MuJoCo load it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from motiond.controllers.local.frames import Array, rpy_from_rotation
from motiond.controllers.local.inertia import Inertia
from motiond.controllers.local.joint import BASE, Joint, JointKind
from motiond.controllers.local.model import KinematicModel
from motiond.controllers.local.placement import rotation_taking_z_to

__all__ = ["UNLIMITED", "urdf_text"]

UNLIMITED = 1e9
"""Written for a limit the model does not have [rad, m, /s, N·m, N]; read back as none."""

_MIN_SHAPE = 0.002  # [m] smallest edge / radius of a visual shape


def _num(x: float) -> str:
    return repr(float(x)) if x != 0.0 else "0"


def _nums(values: Array) -> str:
    return " ".join(_num(float(v)) for v in values)


def _motion(kind: JointKind, amount: float) -> Array:
    """The joint's motion about / along z by ``amount`` [rad | m] (4×4)."""
    M = np.eye(4)
    if kind is JointKind.REVOLUTE:
        c, s = math.cos(amount), math.sin(amount)
        M[:2, :2] = [[c, -s], [s, c]]
    else:
        M[2, 3] = amount
    return M


def _origin(parent: ET.Element, T: Array) -> None:
    rpy = rpy_from_rotation(T[:3, :3])
    ET.SubElement(parent, "origin", xyz=_nums(T[:3, 3]), rpy=_nums(np.array(rpy)))


def _limit_value(x: float) -> float:
    return x if math.isfinite(x) else math.copysign(UNLIMITED, x)


def _shape(link: ET.Element, inertia: Inertia, ends: list[Array]) -> None:
    """A ``<visual>`` and a ``<collision>``: the box of the link's inertia, else a cylinder to
    the farthest child origin, else nothing (a massless leaf)."""
    geometry: tuple[Array, ET.Element] | None = None
    if inertia.mass > 0.0 and np.any(inertia.tensor):
        lam, V = np.linalg.eigh(inertia.tensor)
        if np.linalg.det(V) < 0:
            V[:, 0] = -V[:, 0]
        total = float(np.sum(lam))
        edges = [math.sqrt(max(0.0, 6.0 * (total - 2.0 * li) / inertia.mass)) for li in lam]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = V, inertia.com
        box = ET.Element("box", size=" ".join(_num(max(e, _MIN_SHAPE)) for e in edges))
        geometry = (T, box)
    elif ends:
        far = max(ends, key=lambda p: float(np.linalg.norm(p)))
        length = float(np.linalg.norm(far))
        if length > 0.0:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = rotation_taking_z_to(far), far / 2.0
            radius = max(_MIN_SHAPE, length / 20.0)
            cyl = ET.Element("cylinder", radius=_num(radius), length=_num(length))
            geometry = (T, cyl)
    if geometry is None:
        return
    T, shape = geometry
    for tag in ("visual", "collision"):
        element = ET.SubElement(link, tag)
        _origin(element, T)
        ET.SubElement(element, "geometry").append(shape)


def _inertial(link: ET.Element, inertia: Inertia) -> None:
    if inertia.mass <= 0.0:
        return
    element = ET.SubElement(link, "inertial")
    ET.SubElement(element, "origin", xyz=_nums(inertia.com), rpy="0 0 0")
    ET.SubElement(element, "mass", value=_num(inertia.mass))
    t = inertia.tensor
    ET.SubElement(
        element,
        "inertia",
        ixx=_num(t[0, 0]),
        ixy=_num(t[0, 1]),
        ixz=_num(t[0, 2]),
        iyy=_num(t[1, 1]),
        iyz=_num(t[1, 2]),
        izz=_num(t[2, 2]),
    )


def _notes(joint: Joint) -> list[str]:
    """What URDF cannot say about ``joint``."""
    notes = []
    if joint.virtual:
        notes.append(
            f"{joint.name} is a virtual joint in motiond (a degree of freedom no servo drives); "
            "URDF has no virtual joints, so it is an ordinary joint here"
        )
    c, f = joint.characteristics, joint.friction
    if c.stiffness > 0.0:
        notes.append(
            f"{joint.name} has a spring (stiffness {c.stiffness:g}, rest {c.rest:g}); URDF has "
            "no spring element, so it is not in this file"
        )
    if c.limit_stiffness > 0.0 or c.limit_damping > 0.0:
        notes.append(
            f"{joint.name} has limit torques (stiffness {c.limit_stiffness:g}, damping "
            f"{c.limit_damping:g}) outside its range; URDF has no element for them"
        )
    if math.isfinite(joint.limits.acceleration):
        notes.append(
            f"{joint.name} has an acceleration limit {joint.limits.acceleration:g}; "
            "URDF has no element for it"
        )
    if f.viscous > 0.0:
        notes.append(
            f"{joint.name}: <dynamics damping> is damping {c.damping:g} + viscous friction "
            f"{f.viscous:g} (URDF has one viscous coefficient)"
        )
    if f.coulomb > 0.0 and f.velocity_scale != 0.01:
        notes.append(
            f"{joint.name}: Coulomb friction is smoothed over {f.velocity_scale:g} /s in motiond"
        )
    return notes


def urdf_text(model: KinematicModel) -> str:
    """The URDF (XML text) of ``model``; see the module docstring for the mapping."""
    robot = ET.Element("robot", name=model.name)
    robot.append(
        ET.Comment(
            f" Written by motiond urdf from the kinematics of rig {model.name!r}: link frames "
            f"are the model's; limits of {UNLIMITED:g} stand for none. "
        )
    )
    if not np.allclose(model.gravity, (0.0, 0.0, -9.81), rtol=0, atol=1e-12):
        robot.append(ET.Comment(f" gravity in motiond: {_nums(model.gravity)} m/s² "))
    children: dict[str, list[Array]] = {BASE: []}
    for joint in model.joints:
        children[joint.name] = []
    placed: list[tuple[Joint, Array, Array | None]] = []  # joint, origin, after (split)
    for joint in model.joints:
        p = joint.placement
        parent = joint.parent or BASE
        after: Array | None = None
        if joint.kind is JointKind.FIXED:
            origin = p.before @ p.after
        else:
            before = p.before @ _motion(joint.kind, joint.offset)
            if joint.kind is JointKind.REVOLUTE and np.any(p.after[:3, 3]):
                origin, after = before, p.after
            else:
                origin = before @ p.after
        children[parent].append(origin[:3, 3])
        placed.append((joint, origin, after))
    for frame in model.extra_frames:
        children[frame.parent or BASE].append(frame.transform[:3, 3])

    ET.SubElement(robot, "link", name=BASE)
    for joint, origin, after in placed:
        for note in _notes(joint):
            robot.append(ET.Comment(f" {note} "))
        parent = joint.parent or BASE
        child = joint.name if after is None else f"{joint.name}__motion"
        element = ET.SubElement(robot, "joint", name=joint.name, type=joint.kind.value)
        _origin(element, origin)
        ET.SubElement(element, "parent", link=parent)
        ET.SubElement(element, "child", link=child)
        if joint.kind is not JointKind.FIXED:
            if after is None:
                axis = joint.placement.after[:3, :3].T @ np.array([0.0, 0.0, 1.0])
            else:
                axis = np.array([0.0, 0.0, 1.0])
            ET.SubElement(element, "axis", xyz=_nums(axis))
            lim = joint.limits
            bounded = math.isfinite(lim.lower) or math.isfinite(lim.upper)
            if joint.kind is JointKind.REVOLUTE and not bounded:
                element.set("type", "continuous")
                limit = ET.SubElement(element, "limit")
            else:
                limit = ET.SubElement(
                    element,
                    "limit",
                    lower=_num(_limit_value(lim.lower)),
                    upper=_num(_limit_value(lim.upper)),
                )
            limit.set("effort", _num(_limit_value(lim.effort)))
            limit.set("velocity", _num(_limit_value(lim.velocity)))
            damping = joint.characteristics.damping + joint.friction.viscous
            if damping > 0.0 or joint.friction.coulomb > 0.0:
                ET.SubElement(
                    element,
                    "dynamics",
                    damping=_num(damping),
                    friction=_num(joint.friction.coulomb),
                )
        link = ET.SubElement(robot, "link", name=child)
        if after is not None:
            fixed = ET.SubElement(robot, "joint", name=f"{joint.name}__after", type="fixed")
            _origin(fixed, after)
            ET.SubElement(fixed, "parent", link=child)
            ET.SubElement(fixed, "child", link=joint.name)
            _shape(link, Inertia(), [after[:3, 3]])
            link = ET.SubElement(robot, "link", name=joint.name)
        _inertial(link, joint.inertia)
        _shape(link, joint.inertia, children[joint.name])
    for frame in model.extra_frames:
        fixed = ET.SubElement(robot, "joint", name=frame.name, type="fixed")
        _origin(fixed, frame.transform)
        ET.SubElement(fixed, "parent", link=frame.parent or BASE)
        ET.SubElement(fixed, "child", link=frame.name)
        ET.SubElement(robot, "link", name=frame.name)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
