"""The kinematic tree: joints, links' inertia, joint characteristics and named frames.

A :class:`KinematicModel` is built from :class:`~motiond.controllers.local.joint.Joint` and
:class:`~motiond.controllers.local.joint.Frame` values (from Python or the ``kinematics:`` YAML
section, see :mod:`motiond.controllers.local.loader`) and *compiled* once into per-model
constant arrays used by every computation:

- movable joints (revolute, prismatic — virtual ones included) become *bodies* ``0..n−1`` in
  topological order (a parent before its children); their order is the order of ``q``;
- fixed joints are welded into their nearest movable ancestor (their inertia merged, their
  link frame kept as a named frame); joints hanging from the base have parent index −1;
- every joint's link frame and every extra frame is a named frame ``(body, body_T_frame)``.

The base frame is the world frame (``"base"``); gravity is given in it [m/s²].
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from motiond.controllers.local.frames import Array
from motiond.controllers.local.inertia import Inertia
from motiond.controllers.local.joint import BASE, Frame, Joint, JointKind, ModelError

__all__ = ["KinematicModel", "as_joint_vector"]

IntArray = NDArray[np.intp]


class KinematicModel:
    """A compiled kinematic tree (immutable by convention; build a new one to change it).

    Attributes:
        name: the model's name.
        joints: the joints as given (fixed ones included).
        dof_names: the movable joints in ``q`` order; ``n = len(dof_names)``.
        n: number of degrees of freedom.
        parent: parent body of each body (−1 = base), shape (n,).
        T_before: parent body frame ← joint frame at zero motion, (n, 4, 4).
        revolute: 1.0 for revolute bodies, 0.0 for prismatic, (n,).
        offset: joint offsets, (n,).
        mass, com, inertia_com: per-body inertia in body (joint) frames, (n,), (n,3), (n,3,3).
        support: ``support[i, j] = 1`` when joint j moves body i (j is i or an ancestor), (n, n).
        frame_names: every named frame ("base", the joints' link frames, extra frames).
        frame_body: carrying body of each frame (−1 = base), (m,).
        frame_offset: body frame ← named frame, (m, 4, 4).
        levels: bodies grouped by depth, ``(bodies, parents)`` per level, for FK.
        lower, upper, velocity_limit, effort_limit: per-dof limits, (n,).
        actuated: True for dofs that drive a servo (not virtual), (n,).
        gravity: gravity in the base frame [m/s²], (3,).
    """

    def __init__(
        self,
        joints: Iterable[Joint],
        frames: Iterable[Frame] = (),
        *,
        gravity: ArrayLike = (0.0, 0.0, -9.81),
        name: str = "model",
    ) -> None:
        self.name = name
        self.joints: tuple[Joint, ...] = tuple(joints)
        self.extra_frames: tuple[Frame, ...] = tuple(frames)
        g = np.asarray(gravity, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(g)):
            raise ModelError(f"model {name!r}: gravity must be finite (got {g.tolist()})")
        self.gravity: Array = g
        self.cache: dict[str, object] = {}
        """Derived per-model data computed on first use (e.g. the scalar RNEA's constants)."""
        self._compile()

    # ------------------------------------------------------------------ compile
    def _compile(self) -> None:
        by_name: dict[str, Joint] = {}
        for joint in self.joints:
            if joint.name in by_name or joint.name == BASE:
                raise ModelError(f"joint name {joint.name!r} is used twice (or is 'base')")
            by_name[joint.name] = joint
        for joint in self.joints:
            if joint.parent is not None and joint.parent not in by_name:
                raise ModelError(
                    f"joint {joint.name!r}: parent {joint.parent!r} is not a joint; "
                    f"use one of {sorted(by_name)} or omit it for the base"
                )
        order = _topological(self.joints, by_name)

        # For each joint: (body it belongs to, body_T_jointframe-before-motion) and for fixed
        # joints the body_T_link transform; movable joints get body indices in order.
        body_of: dict[str, int] = {}
        body_T_link: dict[str, Array] = {}
        dof: list[Joint] = []
        parents: list[int] = []
        T_before: list[Array] = []
        for joint in order:
            if joint.parent is None:
                pbody, pT = -1, np.eye(4)
            else:
                pbody, pT = body_of[joint.parent], body_T_link[joint.parent]
            before = pT @ joint.placement.before
            if joint.kind is JointKind.FIXED:
                body_of[joint.name] = pbody
                body_T_link[joint.name] = before @ joint.placement.after
            else:
                body_of[joint.name] = len(dof)
                body_T_link[joint.name] = joint.placement.after
                dof.append(joint)
                parents.append(pbody)
                T_before.append(before)
        n = len(dof)
        self.n = n
        self.dof_names: tuple[str, ...] = tuple(j.name for j in dof)
        self.parent: IntArray = np.array(parents, dtype=np.intp)
        self.T_before: Array = np.array(T_before).reshape(n, 4, 4)
        self.revolute: Array = np.array([1.0 if j.kind is JointKind.REVOLUTE else 0.0 for j in dof])
        self.prismatic: Array = 1.0 - self.revolute
        self.has_prismatic = bool(np.any(self.prismatic))
        self.offset: Array = np.array([j.offset for j in dof], dtype=np.float64)
        self.actuated = np.array([not j.virtual for j in dof], dtype=bool)

        # Inertia per body, in the body (joint) frame; welded fixed joints merged in.
        parts: list[list[Inertia]] = [[] for _ in range(n)]
        for joint in order:
            b = body_of[joint.name]
            if b >= 0 and joint.inertia.mass > 0.0:
                parts[b].append(joint.inertia.transformed(body_T_link[joint.name]))
        merged = [Inertia.combined(p) for p in parts]
        self.mass: Array = np.array([m.mass for m in merged], dtype=np.float64)
        self.com: Array = np.array([m.com for m in merged]).reshape(n, 3)
        self.inertia_com: Array = np.array([m.tensor for m in merged]).reshape(n, 3, 3)

        # Support (ancestor) matrix and FK levels.
        support = np.zeros((n, n))
        depth = np.zeros(n, dtype=np.intp)
        for i in range(n):
            support[i, i] = 1.0
            p = parents[i]
            if p >= 0:
                support[i] += support[p]
                depth[i] = depth[p] + 1
        self.support: Array = support
        # Sparse structure of M = Σ_k (m_k J_ckᵀJ_ck + J_ωkᵀ I_k J_ωk): the (body k, joint j)
        # pairs with j supporting k, and the pairs of pairs sharing a body; M's entries are
        # sums of one product per such couple (a tree's M is mostly zeros across branches).
        pk, pj = np.nonzero(support)
        self.pair_body: IntArray = pk.astype(np.intp)
        self.pair_joint: IntArray = pj.astype(np.intp)
        first: list[int] = []
        second: list[int] = []
        for a in range(len(pk)):
            for b in range(len(pk)):
                if pk[a] == pk[b]:
                    first.append(a)
                    second.append(b)
        self.couple_first: IntArray = np.array(first, dtype=np.intp)
        self.couple_second: IntArray = np.array(second, dtype=np.intp)
        scatter = np.zeros((len(first), n * n))
        for t, (a, b) in enumerate(zip(first, second, strict=True)):
            scatter[t, pj[a] * n + pj[b]] = 1.0
        self.couple_scatter: Array = scatter
        # the sparse form pays gathers per couple; it wins when couples are few vs n³
        self.sparse_mass_matrix = 8 * len(first) < n**3
        # One level per depth; a level of one body uses plain ints (numpy basic indexing is
        # much cheaper than fancy indexing for the single-state calls of a control tick).
        self.levels: list[tuple[int | IntArray, int | IntArray]] = []
        for d in range(int(depth.max()) + 1 if n else 0):
            idx = np.flatnonzero(depth == d).astype(np.intp)
            if len(idx) == 1:
                self.levels.append((int(idx[0]), int(self.parent[idx[0]])))
            else:
                self.levels.append((idx, self.parent[idx]))

        # Named frames: base, every joint's link frame, the extra frames.
        names: list[str] = [BASE]
        bodies: list[int] = [-1]
        offsets: list[Array] = [np.eye(4)]
        for joint in self.joints:
            names.append(joint.name)
            bodies.append(body_of[joint.name])
            offsets.append(body_T_link[joint.name])
        for frame in self.extra_frames:
            if frame.name in by_name or frame.name in names:
                raise ModelError(f"frame name {frame.name!r} is already a joint or frame name")
            if frame.parent is None:
                pb, pT = -1, np.eye(4)
            elif frame.parent in by_name:
                pb, pT = body_of[frame.parent], body_T_link[frame.parent]
            else:
                raise ModelError(
                    f"frame {frame.name!r}: parent {frame.parent!r} is not a joint; "
                    f"use one of {sorted(by_name)} or omit it for the base"
                )
            names.append(frame.name)
            bodies.append(pb)
            offsets.append(pT @ frame.transform)
        self.frame_names: tuple[str, ...] = tuple(names)
        self._frame_index = {name: i for i, name in enumerate(names)}
        self._dof_index = {name: i for i, name in enumerate(self.dof_names)}
        self.frame_body: IntArray = np.array(bodies, dtype=np.intp)
        self.frame_offset: Array = np.array(offsets)
        # frame_support[k, j] = 1 when joint j moves frame k.
        fs = np.zeros((len(names), n))
        for k, b in enumerate(bodies):
            if b >= 0:
                fs[k] = support[b]
        self.frame_support: Array = fs

        self.lower: Array = np.array([j.limits.lower for j in dof], dtype=np.float64)
        self.upper: Array = np.array([j.limits.upper for j in dof], dtype=np.float64)
        self.velocity_limit: Array = np.array([j.limits.velocity for j in dof], dtype=np.float64)
        self.acceleration_limit: Array = np.array(
            [j.limits.acceleration for j in dof], dtype=np.float64
        )
        self.effort_limit: Array = np.array([j.limits.effort for j in dof], dtype=np.float64)
        ch = [j.characteristics for j in dof]
        fr = [j.friction for j in dof]
        self.stiffness: Array = np.array([c.stiffness for c in ch], dtype=np.float64)
        self.rest: Array = np.array([c.rest for c in ch], dtype=np.float64)
        self.damping: Array = np.array([c.damping for c in ch], dtype=np.float64)
        self.limit_stiffness: Array = np.array([c.limit_stiffness for c in ch], dtype=np.float64)
        self.limit_damping: Array = np.array([c.limit_damping for c in ch], dtype=np.float64)
        self.coulomb: Array = np.array([f.coulomb for f in fr], dtype=np.float64)
        self.viscous: Array = np.array([f.viscous for f in fr], dtype=np.float64)
        self.velocity_scale: Array = np.array([f.velocity_scale for f in fr], dtype=np.float64)
        self.has_passive = bool(
            np.any(self.stiffness)
            or np.any(self.damping)
            or np.any(self.limit_stiffness)
            or np.any(self.limit_damping)
            or np.any(self.coulomb)
            or np.any(self.viscous)
        )

    # ------------------------------------------------------------------ lookup
    def frame_index(self, name: str) -> int:
        """Index of a named frame; raises :class:`ModelError` listing the frames."""
        try:
            return self._frame_index[name]
        except KeyError:
            raise ModelError(
                f"model {self.name!r} has no frame {name!r}; frames: {', '.join(self.frame_names)}"
            ) from None

    def dof_index(self, name: str) -> int:
        """Index in q of a movable joint; raises :class:`ModelError` listing them."""
        try:
            return self._dof_index[name]
        except KeyError:
            raise ModelError(
                f"model {self.name!r} has no movable joint {name!r}; "
                f"joints: {', '.join(self.dof_names)}"
            ) from None

    def q_from(self, values: Mapping[str, float]) -> Array:
        """A q vector from joint names (missing joints at 0) [rad or m]."""
        q = np.zeros(self.n)
        for key, value in values.items():
            q[self.dof_index(key)] = value
        return q

    def within_limits(self, q: ArrayLike, tolerance: float = 1e-9) -> bool:
        """True when every q is within its [lower, upper] (± tolerance)."""
        qa = np.asarray(q, dtype=np.float64)
        return bool(np.all(qa >= self.lower - tolerance) and np.all(qa <= self.upper + tolerance))

    def with_payload(self, frame: str, payload: Inertia) -> KinematicModel:
        """A new model with ``payload`` (in ``frame``'s axes) rigidly added to that frame's link."""
        k = self.frame_index(frame)
        body = int(self.frame_body[k])
        if body < 0:
            raise ModelError(f"frame {frame!r} is on the base; a payload there has no effect")
        carrier = self.dof_names[body]
        joint_frame_T_link = self.frame_offset[self._frame_index[carrier]]
        link_T_frame = np.linalg.solve(joint_frame_T_link, self.frame_offset[k])
        joints = []
        for j in self.joints:
            if j.name == carrier:
                merged = Inertia.combined([j.inertia, payload.transformed(link_T_frame)])
                j = replace(j, inertia=merged)
            joints.append(j)
        return KinematicModel(joints, self.extra_frames, gravity=self.gravity, name=self.name)

    def __repr__(self) -> str:
        return f"KinematicModel({self.name!r}, dof={list(self.dof_names)})"


def _topological(joints: Sequence[Joint], by_name: Mapping[str, Joint]) -> list[Joint]:
    """Joints ordered parent-first (keeping the given order among siblings); rejects cycles."""
    order: list[Joint] = []
    state: dict[str, int] = {}

    def visit(joint: Joint, path: tuple[str, ...]) -> None:
        mark = state.get(joint.name, 0)
        if mark == 2:
            return
        if mark == 1:
            cycle = " → ".join((*path, joint.name))
            raise ModelError(f"joints form a cycle: {cycle}; every chain must end at the base")
        state[joint.name] = 1
        if joint.parent is not None:
            visit(by_name[joint.parent], (*path, joint.name))
        state[joint.name] = 2
        order.append(joint)

    for joint in joints:
        visit(joint, ())
    return order


def as_joint_vector(model: KinematicModel, x: ArrayLike, what: str) -> Array:
    """``x`` as a float array of shape ``(..., n)``; raises ``ValueError`` naming ``what``."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape[-1:] != (model.n,):
        raise ValueError(
            f"{what} must have {model.n} values ({', '.join(model.dof_names)}); got shape {a.shape}"
        )
    return a
