"""Build a :class:`KinematicModel` from a rig config's ``kinematics:`` section.

The schema is documented in ``docs/local-control.md``.  Every error is a
:class:`~motiond.controllers.config_source.ConfigError` naming file:line and the key path, and
nothing is half-built: the model is constructed only after the whole section validated.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from motiond.controllers.config_source import ConfigDocument, KeyPath, parse_quantity
from motiond.controllers.local.frames import (
    Array,
    rotation_from_euler_xyz,
    rotation_from_rpy,
    transform,
)
from motiond.controllers.local.inertia import Inertia
from motiond.controllers.local.joint import (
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

__all__ = ["load_kinematics"]

_JOINT_KEYS = {
    "type",
    "parent",
    "virtual",
    "dh",
    "modified_dh",
    "origin",
    "offset",
    "limits",
    "inertia",
    "spring",
    "damping",
    "limit_torque",
    "friction",
}
_ORIGIN_KEYS = {"xyz", "rpy", "euler_xyz", "rotation", "axis"}
_DH_KEYS = {"a", "alpha", "d", "theta"}


class _Reader:
    """Typed access to one ``kinematics:`` document with error positions."""

    def __init__(self, doc: ConfigDocument) -> None:
        self.doc = doc
        self.angle_unit = "rad"

    def fail(self, path: KeyPath, problem: str) -> Exception:
        return self.doc.error(path, problem)

    def mapping(self, path: KeyPath, value: Any, allowed: set[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(path, f"must be a mapping (got {type(value).__name__})")
        unknown = sorted(str(k) for k in value if k not in allowed)
        if unknown:
            raise self.fail(
                (*path, unknown[0]),
                f"unknown key {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}",
            )
        return value

    def quantity(self, path: KeyPath, value: Any, kind: str | None) -> float:
        """A number in SI units; ``kind`` None means a plain number (SI, no unit accepted)."""
        try:
            if kind is None:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"must be a number in SI units (got {value!r})")
                out = float(value)
                if not math.isfinite(out):
                    raise ValueError(f"must be finite (got {value!r})")
                return out
            default = self.angle_unit if kind == "angle" else None
            return parse_quantity(value, kind, where="value", default_unit=default)
        except ValueError as exc:
            raise self.fail(path, str(exc)) from None

    def vector(self, path: KeyPath, value: Any, kind: str | None, size: int = 3) -> Array:
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(path, f"must be a list of {size} numbers (got {value!r})")
        return np.array([self.quantity((*path, i), v, kind) for i, v in enumerate(value)])

    def matrix(self, path: KeyPath, value: Any) -> Array:
        if not isinstance(value, list) or len(value) != 3:
            raise self.fail(path, "must be a 3×3 matrix: a list of 3 rows of 3 numbers")
        return np.array([self.vector((*path, i), row, None) for i, row in enumerate(value)])

    def rotation(self, path: KeyPath, value: Any) -> Array:
        R = self.matrix(path, value)
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
            raise self.fail(path, "must be a rotation (orthonormal rows, determinant +1)")
        return R


def _origin(r: _Reader, path: KeyPath, value: Any) -> tuple[Array, Array, Array]:
    """(xyz, rotation, axis) of an ``origin:`` / frame mapping."""
    spec = r.mapping(path, value, _ORIGIN_KEYS)
    xyz = r.vector((*path, "xyz"), spec["xyz"], "length") if "xyz" in spec else np.zeros(3)
    given = [k for k in ("rpy", "euler_xyz", "rotation") if k in spec]
    if len(given) > 1:
        raise r.fail((*path, given[1]), f"give only one of rpy, euler_xyz, rotation (got {given})")
    R = np.eye(3)
    if "rpy" in spec:
        R = rotation_from_rpy(*r.vector((*path, "rpy"), spec["rpy"], "angle"))
    elif "euler_xyz" in spec:
        R = rotation_from_euler_xyz(*r.vector((*path, "euler_xyz"), spec["euler_xyz"], "angle"))
    elif "rotation" in spec:
        R = r.rotation((*path, "rotation"), spec["rotation"])
    axis = np.array([0.0, 0.0, 1.0])
    if "axis" in spec:
        named = {
            "x": (1.0, 0, 0),
            "y": (0, 1.0, 0),
            "z": (0, 0, 1.0),
            "-x": (-1.0, 0, 0),
            "-y": (0, -1.0, 0),
            "-z": (0, 0, -1.0),
        }
        raw = spec["axis"]
        if isinstance(raw, str):
            if raw not in named:
                raise r.fail((*path, "axis"), f"must be one of {', '.join(named)} or [x, y, z]")
            axis = np.array(named[raw])
        else:
            axis = r.vector((*path, "axis"), raw, None)
            if not np.linalg.norm(axis) > 0:
                raise r.fail((*path, "axis"), "must be a non-zero vector")
    return xyz, R, axis


def _placement(r: _Reader, path: KeyPath, spec: dict[str, Any]) -> Placement:
    forms = [k for k in ("dh", "modified_dh", "origin") if k in spec]
    if len(forms) > 1:
        raise r.fail(
            (*path, forms[1]),
            f"give one placement: dh, modified_dh or origin (got {', '.join(forms)})",
        )
    if not forms:
        return Placement()
    form = forms[0]
    if form == "origin":
        xyz, R, axis = _origin(r, (*path, "origin"), spec["origin"])
        return Placement.general(xyz, R, axis=axis)
    dh = r.mapping((*path, form), spec[form], _DH_KEYS)
    a = r.quantity((*path, form, "a"), dh.get("a", 0.0), "length")
    alpha = r.quantity((*path, form, "alpha"), dh.get("alpha", 0.0), "angle")
    d = r.quantity((*path, form, "d"), dh.get("d", 0.0), "length")
    theta = r.quantity((*path, form, "theta"), dh.get("theta", 0.0), "angle")
    if form == "dh":
        return Placement.dh(a, alpha, d, theta)
    return Placement.modified_dh(a, alpha, d, theta)


def _inertia(r: _Reader, path: KeyPath, value: Any) -> Inertia:
    spec = r.mapping(path, value, {"mass", "com", "tensor", "diagonal", "box", "about"})
    if "mass" not in spec:
        raise r.fail(path, "needs a mass (e.g. mass: 120 g)")
    mass = r.quantity((*path, "mass"), spec["mass"], "mass")
    if mass < 0:
        raise r.fail((*path, "mass"), f"must be ≥ 0 (got {mass} kg)")
    com = r.vector((*path, "com"), spec["com"], "length") if "com" in spec else np.zeros(3)
    shapes = [k for k in ("tensor", "diagonal", "box") if k in spec]
    if len(shapes) > 1:
        raise r.fail((*path, shapes[1]), "give one of tensor, diagonal or box")
    tensor = np.zeros((3, 3))
    if "tensor" in spec:
        tensor = r.matrix((*path, "tensor"), spec["tensor"])
        if not np.allclose(tensor, tensor.T, atol=1e-12):
            raise r.fail((*path, "tensor"), "must be symmetric")
    elif "diagonal" in spec:
        tensor = np.diag(r.vector((*path, "diagonal"), spec["diagonal"], None))
    elif "box" in spec:
        size = r.vector((*path, "box"), spec["box"], "length")
        if np.any(size < 0):
            raise r.fail((*path, "box"), "edge lengths must be ≥ 0")
        return _built(r, path, lambda: Inertia.box(mass, size, com))
    about = spec.get("about", "com")
    if about == "com":
        return _built(r, path, lambda: Inertia(mass, com, tensor))
    if about == "origin":
        point = np.zeros(3)
    else:
        point = r.vector((*path, "about"), about, "length")
    return _built(r, path, lambda: Inertia.about_point(mass, com, tensor, point))


def _built(r: _Reader, path: KeyPath, make: Callable[[], Inertia]) -> Inertia:
    try:
        return make()
    except ValueError as exc:
        raise r.fail(path, str(exc)) from None


def _joint(r: _Reader, name: str, value: Any) -> Joint:
    path: KeyPath = ("joints", name)
    spec = r.mapping(path, value, _JOINT_KEYS)
    kinds = {k.value: k for k in JointKind}
    kind_name = spec.get("type", "revolute")
    if kind_name not in kinds:
        raise r.fail((*path, "type"), f"must be one of {', '.join(kinds)} (got {kind_name!r})")
    kind = kinds[kind_name]
    pos_kind = "length" if kind is JointKind.PRISMATIC else "angle"
    parent = spec.get("parent")
    if parent is not None and not isinstance(parent, str):
        raise r.fail((*path, "parent"), f"must be a joint name (got {parent!r})")
    virtual = spec.get("virtual", False)
    if not isinstance(virtual, bool):
        raise r.fail((*path, "virtual"), f"must be true or false (got {virtual!r})")
    placement = _placement(r, path, spec)
    offset = r.quantity((*path, "offset"), spec.get("offset", 0.0), pos_kind)

    limits = JointLimits()
    if "limits" in spec:
        lp = (*path, "limits")
        ls = r.mapping(lp, spec["limits"], {"lower", "upper", "velocity", "acceleration", "effort"})
        vel_kind = "velocity" if kind is JointKind.PRISMATIC else "angular_velocity"
        acc_kind = None if kind is JointKind.PRISMATIC else "angular_acceleration"
        eff_kind = None if kind is JointKind.PRISMATIC else "torque"
        vals = {
            "lower": r.quantity((*lp, "lower"), ls["lower"], pos_kind)
            if "lower" in ls
            else -math.inf,
            "upper": r.quantity((*lp, "upper"), ls["upper"], pos_kind)
            if "upper" in ls
            else math.inf,
        }
        for key, qk in (("velocity", vel_kind), ("acceleration", acc_kind), ("effort", eff_kind)):
            if key in ls:
                vals[key] = r.quantity((*lp, key), ls[key], qk)
                if not vals[key] > 0:
                    raise r.fail((*lp, key), f"must be > 0 (got {ls[key]!r})")
        if vals["lower"] > vals["upper"]:
            raise r.fail(
                lp, f"lower {ls.get('lower')!r} is above upper {ls.get('upper')!r}; swap them"
            )
        limits = JointLimits(**vals)

    inertia = _inertia(r, (*path, "inertia"), spec["inertia"]) if "inertia" in spec else Inertia()

    def nonneg(p: KeyPath, raw: Any, qk: str | None) -> float:
        v = r.quantity(p, raw, qk)
        if v < 0:
            raise r.fail(p, f"must be ≥ 0 (got {raw!r})")
        return v

    stiffness = rest = damping = limit_k = limit_c = 0.0
    if "spring" in spec:
        sp = (*path, "spring")
        ss = r.mapping(sp, spec["spring"], {"stiffness", "rest"})
        stiffness = nonneg((*sp, "stiffness"), ss.get("stiffness", 0.0), None)
        rest = r.quantity((*sp, "rest"), ss.get("rest", 0.0), pos_kind)
    if "damping" in spec:
        damping = nonneg((*path, "damping"), spec["damping"], None)
    if "limit_torque" in spec:
        lp = (*path, "limit_torque")
        lt = r.mapping(lp, spec["limit_torque"], {"stiffness", "damping"})
        limit_k = nonneg((*lp, "stiffness"), lt.get("stiffness", 0.0), None)
        limit_c = nonneg((*lp, "damping"), lt.get("damping", 0.0), None)
    friction = Friction()
    if "friction" in spec:
        fp = (*path, "friction")
        fs = r.mapping(fp, spec["friction"], {"coulomb", "viscous", "velocity_scale"})
        vel_kind = "velocity" if kind is JointKind.PRISMATIC else "angular_velocity"
        scale = fs.get("velocity_scale", 0.01)
        friction = Friction(
            coulomb=nonneg((*fp, "coulomb"), fs.get("coulomb", 0.0), None),
            viscous=nonneg((*fp, "viscous"), fs.get("viscous", 0.0), None),
            velocity_scale=r.quantity((*fp, "velocity_scale"), scale, vel_kind),
        )
        if not friction.velocity_scale > 0:
            raise r.fail((*fp, "velocity_scale"), "must be > 0")
    return Joint(
        name,
        kind,
        placement,
        parent,
        offset,
        limits,
        inertia,
        JointCharacteristics(stiffness, rest, damping, limit_k, limit_c),
        friction,
        virtual,
    )


def _frame(r: _Reader, name: str, value: Any) -> Frame:
    path: KeyPath = ("frames", name)
    spec = r.mapping(path, value, {"parent", *(_ORIGIN_KEYS - {"axis"})})
    parent = spec.get("parent")
    if parent is not None and not isinstance(parent, str):
        raise r.fail((*path, "parent"), f"must be a joint name (got {parent!r})")
    origin = {k: v for k, v in spec.items() if k != "parent"}
    xyz, R, _ = _origin(r, path, origin)
    return Frame(name, parent, transform(R, xyz))


def _urdf_extras(r: _Reader, model: KinematicModel, spec: Any) -> KinematicModel:
    """``joints: {NAME: {spring:, limit_torque:}}`` of the URDF form: what URDF cannot say."""
    spec = r.mapping(("joints",), spec, set(model.dof_names))
    joints = []
    for joint in model.joints:
        if joint.name not in spec:
            joints.append(joint)
            continue
        path: KeyPath = ("joints", joint.name)
        extra = r.mapping(path, spec[joint.name], {"spring", "limit_torque"})
        pos_kind = "length" if joint.kind is JointKind.PRISMATIC else "angle"
        c = joint.characteristics

        def nonneg(p: KeyPath, raw: Any) -> float:
            v = r.quantity(p, raw, None)
            if v < 0:
                raise r.fail(p, f"must be ≥ 0 (got {raw!r})")
            return v

        stiffness, rest, limit_k, limit_c = c.stiffness, c.rest, c.limit_stiffness, c.limit_damping
        if "spring" in extra:
            sp = (*path, "spring")
            ss = r.mapping(sp, extra["spring"], {"stiffness", "rest"})
            stiffness = nonneg((*sp, "stiffness"), ss.get("stiffness", 0.0))
            rest = r.quantity((*sp, "rest"), ss.get("rest", 0.0), pos_kind)
        if "limit_torque" in extra:
            lp = (*path, "limit_torque")
            lt = r.mapping(lp, extra["limit_torque"], {"stiffness", "damping"})
            limit_k = nonneg((*lp, "stiffness"), lt.get("stiffness", 0.0))
            limit_c = nonneg((*lp, "damping"), lt.get("damping", 0.0))
        chars = JointCharacteristics(stiffness, rest, c.damping, limit_k, limit_c)
        joints.append(replace(joint, characteristics=chars))
    return KinematicModel(joints, model.extra_frames, gravity=model.gravity, name=model.name)


def _from_urdf(r: _Reader, top: dict[str, Any], name: str, urdf_text: str | None) -> KinematicModel:
    """The ``kinematics: {urdf: FILE, virtual:, gravity:, angle_unit:, joints:}`` form."""
    from motiond.controllers.local.urdf_in import model_from_urdf

    top = r.mapping((), top, {"urdf", "virtual", "gravity", "angle_unit", "joints"})
    if not isinstance(top["urdf"], str) or not top["urdf"]:
        raise r.fail(("urdf",), f"must be the path of a URDF file (got {top['urdf']!r})")
    if urdf_text is None:
        raise r.fail(
            ("urdf",),
            "the URDF file was not read (the daemon reads it, relative to the rig file, "
            "and hands its text in: load_kinematics(..., urdf_text=...))",
        )
    unit = top.get("angle_unit", "rad")
    if unit not in ("rad", "deg"):
        raise r.fail(("angle_unit",), f"must be rad or deg (got {unit!r})")
    r.angle_unit = unit
    virtual = top.get("virtual", [])
    if not isinstance(virtual, list) or not all(isinstance(v, str) for v in virtual):
        raise r.fail(("virtual",), f"must be a list of joint names (got {virtual!r})")
    gravity = (
        r.vector(("gravity",), top["gravity"], None)
        if "gravity" in top
        else np.array([0.0, 0.0, -9.81])
    )
    try:
        model = model_from_urdf(
            urdf_text, file=top["urdf"], name=name, virtual=virtual, gravity=gravity
        )
    except ModelError as exc:
        raise r.fail(("urdf",), str(exc)) from None
    except ImportError:
        raise r.fail(
            ("urdf",), "reading a URDF needs yourdfpy: pip install 'motiond[urdf]'"
        ) from None
    if "joints" not in top:
        return model
    try:
        return _urdf_extras(r, model, top["joints"])
    except ModelError as exc:
        raise r.fail(("joints",), str(exc)) from None


def load_kinematics(
    doc: ConfigDocument, *, name: str = "model", urdf_text: str | None = None
) -> KinematicModel:
    """Build the model of a ``kinematics:`` section.

    Args:
        doc: the whole rig document (its ``kinematics`` key is used) or the section itself
            (a sub-document, e.g. ``doc.sub(("kinematics",))``).
        name: the model's name.
        urdf_text: the text of the file a ``urdf:`` section names (read by the caller, e.g.
            :func:`motiond.daemon.urdf_file.urdf_text_of`); unused without ``urdf:``.

    Raises:
        ConfigError: naming file:line and key path for any invalid or inconsistent entry.
    """
    if isinstance(doc.data, dict) and "kinematics" in doc.data:
        doc = doc.sub(("kinematics",))  # the whole rig document (the section has no such key)
    r = _Reader(doc)
    if isinstance(doc.data, dict) and "urdf" in doc.data:
        return _from_urdf(r, doc.data, name, urdf_text)
    top = r.mapping((), doc.data, {"angle_unit", "gravity", "joints", "frames"})
    unit = top.get("angle_unit", "rad")
    if unit not in ("rad", "deg"):
        raise r.fail(("angle_unit",), f"must be rad or deg (got {unit!r})")
    r.angle_unit = unit
    gravity = (
        r.vector(("gravity",), top["gravity"], None)
        if "gravity" in top
        else np.array([0.0, 0.0, -9.81])
    )
    joints_spec = top.get("joints")
    if not isinstance(joints_spec, dict) or not joints_spec:
        raise r.fail(("joints",), "must be a mapping of joint names to joints (at least one)")
    joints = []
    for jname, value in joints_spec.items():
        if not isinstance(jname, str):
            raise r.fail(("joints",), f"joint names must be text (got {jname!r})")
        joints.append(_joint(r, jname, value))
    frames = []
    frames_spec = top.get("frames", {})
    if not isinstance(frames_spec, dict):
        raise r.fail(("frames",), "must be a mapping of frame names to frames")
    for fname, value in frames_spec.items():
        frames.append(_frame(r, str(fname), value))
    names = set(joints_spec)
    for j in joints:
        if j.parent is not None and j.parent not in names:
            raise r.fail(
                ("joints", j.name, "parent"),
                f"{j.parent!r} is not a joint here; use one of {', '.join(names)} "
                "or omit it (the base)",
            )
    for f in frames:
        if f.parent is not None and f.parent not in names:
            raise r.fail(
                ("frames", f.name, "parent"),
                f"{f.parent!r} is not a joint; use one of {', '.join(names)}",
            )
    try:
        return KinematicModel(joints, frames, gravity=gravity, name=name)
    except ModelError as exc:
        raise r.fail(("joints",), str(exc)) from None
