"""The damped least-squares (LM) iteration of :mod:`~motiond.controllers.local.ik` in plain floats.

An IK iteration on a 5–20-DOF tree is a few hundred flops; done with numpy it is ~100 calls
whose per-call overhead is the whole cost.  :class:`ScalarTasks` compiles a problem's tasks
once into nested Python floats and evaluates, per iteration, in one fused pass:

- forward kinematics of only the bodies that support a task frame (world rotation and
  origin per body, composed parent-first);
- each task's weighted error ``[p* − p; log(R* Rᵀ)]`` and its true errors [m], [rad];
- the weighted task Jacobian's columns by cross products ``z_j × (p − o_j)`` (revolute) or
  ``z_j`` (prismatic), only over each task's supporting joints.

:meth:`ScalarTasks.lm_step` solves the damped normal equations with a written-out Cholesky
(:mod:`~motiond.controllers.local.damped_solve`) on the smaller of ``JᵀJ + μI`` (n×n) and
``JJᵀ + μI`` (m×m, then ``δ = Jᵀy``) — equal for μ > 0 —
separately for each group of tasks that share no joint (the hand's five fingers are five 3×3
systems), within the joint limits by the box-constrained solve of
:mod:`~motiond.controllers.local.ik_box`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from operator import mul

import numpy as np

from motiond.controllers.local.damped_solve import damped_solver
from motiond.controllers.local.frames import Array
from motiond.controllers.local.ik_box import box_damped_step, normal_equations
from motiond.controllers.local.model import KinematicModel
from motiond.controllers.local.rnea_scalar import scalar_model

__all__ = ["Evaluation", "Pose", "ScalarTasks", "rotation_vector", "scalar_tasks"]

Pose = tuple[dict[int, tuple[float, ...]], dict[int, tuple[float, float, float]], list[float]]
"""World rotations (row-major) and origins of the needed bodies, and the task frames' origins."""
# (weighted error rows, position errors [m], orientation errors [rad], the pose they came from)
Evaluation = tuple[list[float], list[float], list[float], Pose]


def rotation_vector(m: Sequence[float]) -> tuple[float, float, float]:
    """log of a rotation given row-major (9 floats) → rotation vector [rad]."""
    vx = 0.5 * (m[7] - m[5])
    vy = 0.5 * (m[2] - m[6])
    vz = 0.5 * (m[3] - m[1])
    c = max(-1.0, min(1.0, 0.5 * (m[0] + m[4] + m[8] - 1.0)))
    theta = math.acos(c)
    if theta < 1e-6:
        return vx, vy, vz
    if theta < math.pi - 1e-4:
        f = theta / math.sin(theta)
        return vx * f, vy * f, vz * f
    # near a half turn: the axis from the symmetric part
    B = 0.5 * (np.asarray(m, dtype=np.float64).reshape(3, 3) + np.eye(3))
    j = int(np.argmax(np.diag(B)))
    axis = B[:, j] / math.sqrt(max(float(B[j, j]), 1e-300))
    if axis[0] * vx + axis[1] * vy + axis[2] * vz < 0.0:
        axis = -axis
    return float(axis[0] * theta), float(axis[1] * theta), float(axis[2] * theta)


class ScalarTasks:
    """A problem's tasks compiled into plain floats (built once per solve).

    Args:
        model: the tree.
        frames: task frame indices.
        position_weights, orientation_weights: per task [1/m], [1/rad].
        active: 1.0 for joints IK may move, 0.0 for locked ones, ``(n,)``.
    """

    def __init__(
        self,
        model: KinematicModel,
        frames: Sequence[int],
        position_weights: Sequence[float],
        orientation_weights: Sequence[float],
        active: Array,
    ) -> None:
        sm = scalar_model(model)
        n = model.n
        self.n = n
        self.parent = sm.parent
        self.R = [tuple(v for row in Rb for v in row) for Rb in sm.R]
        self.p = [tuple(p) for p in sm.p]
        self.revolute = sm.revolute
        self.offset = sm.offset
        self.lower = [float(v) for v in model.lower]
        self.upper = [float(v) for v in model.upper]
        act = [bool(a > 0.0) for a in active]
        needed: set[int] = set()
        self.tasks: list[tuple[int, tuple[float, ...], float, float]] = []
        self.task_joints: list[list[int]] = []
        row = 0
        self.task_rows: list[tuple[int, int]] = []  # (first row, row count)
        for k, wp, wo in zip(frames, position_weights, orientation_weights, strict=True):
            body = int(model.frame_body[k])
            off = model.frame_offset[k]
            off_f = tuple(float(v) for v in (*off[:3, :3].reshape(-1), *off[:3, 3]))
            self.tasks.append((body, off_f, float(wp), float(wo)))
            joints: list[int] = []
            b = body
            while b >= 0:
                needed.add(b)
                if act[b]:
                    joints.append(b)
                b = self.parent[b]
            self.task_joints.append(sorted(joints))
            count = (3 if wp > 0 else 0) + (3 if wo > 0 else 0)
            self.task_rows.append((row, count))
            row += count
        self.m = row
        self.bodies = sorted(needed)  # parents have lower indices: parent-first order
        # groups of tasks that share no joint: independent blocks of the normal equations
        groups: list[tuple[set[int], list[int]]] = []
        for t, joints in enumerate(self.task_joints):
            js = set(joints)
            merged = [g for g in groups if g[0] & js]
            rest = [g for g in groups if not g[0] & js]
            for g in merged:
                js |= g[0]
            tasks = sorted([t, *(x for g in merged for x in g[1])])
            groups = [*rest, (js, tasks)]
        self.groups: list[tuple[list[int], list[int]]] = []  # (joints, rows)
        # per task: (its group, its first row within the group, its joints' group columns)
        self.task_place: list[tuple[int, int, list[int]]] = [(0, 0, [])] * len(self.tasks)
        for gi, (js, ts) in enumerate(groups):
            joints = sorted(js)
            rows: list[int] = []
            for t in ts:
                first, count = self.task_rows[t]
                column = [joints.index(j) for j in self.task_joints[t]]
                self.task_place[t] = (gi, len(rows), column)
                rows += range(first, first + count)
            self.groups.append((joints, rows))
        self.group_solvers = [
            damped_solver(len(js), len(rows)) if js and rows else None for js, rows in self.groups
        ]
        # a group's errors: a slice of e when its rows are contiguous, else picked out
        self.group_rows: list[slice | list[int]] = [
            slice(rows[0], rows[-1] + 1) if rows == list(range(rows[0], rows[-1] + 1)) else rows
            for _, rows in self.groups
        ]

    @staticmethod
    def targets(targets: Array) -> list[tuple[float, ...]]:
        """World ← target transforms ``(k, 4, 4)`` as the 12 floats :meth:`evaluate` takes."""
        rows = np.asarray(targets, dtype=np.float64)[:, :3, :].tolist()  # [[R0|p0], …]
        return [(*a[:3], *b[:3], *c[:3], a[3], b[3], c[3]) for a, b, c in rows]

    def evaluate(self, q: Sequence[float], targets: Sequence[tuple[float, ...]]) -> Evaluation:
        """Weighted errors (rows: per task [position (3)][orientation (3)] where weighted),
        true position [m] and orientation [rad] errors per task, and the pose at ``q``."""
        WR: dict[int, tuple[float, ...]] = {}
        WO: dict[int, tuple[float, float, float]] = {}
        parent, Rb, pb, revolute, offset = self.parent, self.R, self.p, self.revolute, self.offset
        for i in self.bodies:
            b00, b01, b02, b10, b11, b12, b20, b21, b22 = Rb[i]
            px, py, pz = pb[i]
            qi = q[i] + offset[i]
            if revolute[i]:
                c, s = math.cos(qi), math.sin(qi)
                r00, r01, r02 = b00 * c + b01 * s, b01 * c - b00 * s, b02
                r10, r11, r12 = b10 * c + b11 * s, b11 * c - b10 * s, b12
                r20, r21, r22 = b20 * c + b21 * s, b21 * c - b20 * s, b22
            else:
                r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
                    b00,
                    b01,
                    b02,
                    b10,
                    b11,
                    b12,
                    b20,
                    b21,
                    b22,
                )
                px, py, pz = px + b02 * qi, py + b12 * qi, pz + b22 * qi
            par = parent[i]
            if par < 0:
                WR[i] = (r00, r01, r02, r10, r11, r12, r20, r21, r22)
                WO[i] = (px, py, pz)
                continue
            a00, a01, a02, a10, a11, a12, a20, a21, a22 = WR[par]
            ox, oy, oz = WO[par]
            WR[i] = (
                a00 * r00 + a01 * r10 + a02 * r20,
                a00 * r01 + a01 * r11 + a02 * r21,
                a00 * r02 + a01 * r12 + a02 * r22,
                a10 * r00 + a11 * r10 + a12 * r20,
                a10 * r01 + a11 * r11 + a12 * r21,
                a10 * r02 + a11 * r12 + a12 * r22,
                a20 * r00 + a21 * r10 + a22 * r20,
                a20 * r01 + a21 * r11 + a22 * r21,
                a20 * r02 + a21 * r12 + a22 * r22,
            )
            WO[i] = (
                a00 * px + a01 * py + a02 * pz + ox,
                a10 * px + a11 * py + a12 * pz + oy,
                a20 * px + a21 * py + a22 * pz + oz,
            )
        e: list[float] = []
        pe: list[float] = []
        oe: list[float] = []
        tips: list[float] = []
        for (body, off, wp, wo), tgt in zip(self.tasks, targets, strict=True):
            f00, f01, f02, f10, f11, f12, f20, f21, f22, fx, fy, fz = off
            if body < 0:
                a00, a01, a02, a10, a11, a12, a20, a21, a22 = (
                    1.0,
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                )
                ox = oy = oz = 0.0
            else:
                a00, a01, a02, a10, a11, a12, a20, a21, a22 = WR[body]
                ox, oy, oz = WO[body]
            tx = a00 * fx + a01 * fy + a02 * fz + ox
            ty = a10 * fx + a11 * fy + a12 * fz + oy
            tz = a20 * fx + a21 * fy + a22 * fz + oz
            tips += (tx, ty, tz)
            if wp > 0.0:
                dx, dy, dz = tgt[9] - tx, tgt[10] - ty, tgt[11] - tz
                e += (dx * wp, dy * wp, dz * wp)
                pe.append(math.sqrt(dx * dx + dy * dy + dz * dz))
            else:
                pe.append(0.0)
            if wo > 0.0:
                # R = A·F (rows 0..2), then D = R* Rᵀ
                s00 = a00 * f00 + a01 * f10 + a02 * f20
                s01 = a00 * f01 + a01 * f11 + a02 * f21
                s02 = a00 * f02 + a01 * f12 + a02 * f22
                s10 = a10 * f00 + a11 * f10 + a12 * f20
                s11 = a10 * f01 + a11 * f11 + a12 * f21
                s12 = a10 * f02 + a11 * f12 + a12 * f22
                s20 = a20 * f00 + a21 * f10 + a22 * f20
                s21 = a20 * f01 + a21 * f11 + a22 * f21
                s22 = a20 * f02 + a21 * f12 + a22 * f22
                g00, g01, g02, g10, g11, g12, g20, g21, g22 = tgt[:9]
                wx, wy, wz = rotation_vector(
                    (
                        g00 * s00 + g01 * s01 + g02 * s02,
                        g00 * s10 + g01 * s11 + g02 * s12,
                        g00 * s20 + g01 * s21 + g02 * s22,
                        g10 * s00 + g11 * s01 + g12 * s02,
                        g10 * s10 + g11 * s11 + g12 * s12,
                        g10 * s20 + g11 * s21 + g12 * s22,
                        g20 * s00 + g21 * s01 + g22 * s02,
                        g20 * s10 + g21 * s11 + g22 * s12,
                        g20 * s20 + g21 * s21 + g22 * s22,
                    )
                )
                e += (wx * wo, wy * wo, wz * wo)
                oe.append(math.sqrt(wx * wx + wy * wy + wz * wz))
            else:
                oe.append(0.0)
        return e, pe, oe, (WR, WO, tips)

    def jacobian(self, pose: Pose) -> list[list[list[float]]]:
        """The weighted task Jacobian at ``pose`` by groups: ``blocks[g][c]`` is the column of
        group g's c-th joint (``groups[g][0][c]``) over that group's rows (``groups[g][1]``);
        every other entry of J is zero (joints a task ignores, locked joints)."""
        WR, WO, tips = pose
        revolute = self.revolute
        blocks = [[[0.0] * len(rows) for _ in js] for js, rows in self.groups]
        for t, (_, _, wp, wo) in enumerate(self.tasks):
            g, row, column = self.task_place[t]
            block = blocks[g]
            tx, ty, tz = tips[3 * t], tips[3 * t + 1], tips[3 * t + 2]
            for j, c in zip(self.task_joints[t], column, strict=True):
                Wj = WR[j]
                zx, zy, zz = Wj[2], Wj[5], Wj[8]
                col = block[c]
                r = row
                if revolute[j]:
                    ojx, ojy, ojz = WO[j]
                    if wp > 0.0:
                        ux, uy, uz = tx - ojx, ty - ojy, tz - ojz
                        col[r] = (zy * uz - zz * uy) * wp
                        col[r + 1] = (zz * ux - zx * uz) * wp
                        col[r + 2] = (zx * uy - zy * ux) * wp
                        r += 3
                    if wo > 0.0:
                        col[r], col[r + 1], col[r + 2] = zx * wo, zy * wo, zz * wo
                elif wp > 0.0:
                    col[r], col[r + 1], col[r + 2] = zx * wp, zy * wp, zz * wp
        return blocks

    def working_set(self) -> list[list[int]]:
        """An empty working set for :meth:`lm_step` (every joint free)."""
        return [[0] * len(js) for js, _ in self.groups]

    def no_normal_equations(self) -> list[tuple[list[list[float]], list[float]] | None]:
        """An empty cache of normal equations for :meth:`lm_step` (one slot per group)."""
        return [None] * len(self.groups)

    def full_jacobian(self, blocks: list[list[list[float]]]) -> Array:
        """The whole weighted task Jacobian ``(m, n)`` from :meth:`jacobian`'s blocks."""
        J = np.zeros((self.m, self.n))
        for (js, rows), block in zip(self.groups, blocks, strict=True):
            for j, col in zip(js, block, strict=True):
                J[rows, j] = col
        return J

    def lm_step(
        self,
        blocks: list[list[list[float]]],
        e: list[float],
        q: Sequence[float],
        mu: float,
        respect_limits: bool,
        max_step: float,
        working: list[list[int]] | None = None,
        normal: list[tuple[list[list[float]], list[float]] | None] | None = None,
    ) -> list[float] | None:
        """The damped step ``argmin ‖Jδ − e‖² + μ'‖δ‖²`` with ``μ' = μ (tr(JᵀJ)/n + 1e-12)``,
        no joint moving more than ``max_step``, within the joint limits when they are
        respected (``q`` within them: the solver keeps it there).  Per group of tasks: the
        unconstrained step scaled down to ``max_step`` (by one factor for all groups: the
        LM direction); a group whose scaled step would
        cross a limit takes instead the exact minimiser within the box
        ``[max(lower − q, −max_step), min(upper − q, max_step)]`` — limits and trust region
        (:mod:`~motiond.controllers.local.ik_box`).  None when a block is not numerically
        positive definite (the caller falls back to numpy).  ``working`` (per group, per
        joint: −1/+1 at a bound, 0 free) carries the active bounds from step to step;
        ``normal`` (per group, None until needed) keeps each group's ``(CᵀC, Cᵀe)`` for
        the retries of a rejected step at the same point (reset it when ``blocks`` change).
        """
        n = self.n
        lower, upper = self.lower, self.upper
        total = 0.0
        work: list[tuple[list[int], list[list[float]], list[float]]] = []
        for (js, _), block, pick in zip(self.groups, blocks, self.group_rows, strict=True):
            ev = e[pick] if isinstance(pick, slice) else [e[r] for r in pick]
            for c in block:
                total += sum(map(mul, c, c))
            work.append((js, block, ev))
        damping = mu * (total / n + 1e-12)
        raw: list[list[float] | None] = []
        biggest = 0.0
        for (_, block, ev), solve in zip(work, self.group_solvers, strict=True):
            if solve is None:
                raw.append(None)
                continue
            x = solve(block, ev, damping)
            if x is None:
                return None
            raw.append(x)
            biggest = max(biggest, max(map(abs, x)))
        scale = max_step / biggest if biggest > max_step else 1.0
        step = [0.0] * n
        for g, ((js, block, ev), unconstrained) in enumerate(zip(work, raw, strict=True)):
            if unconstrained is None:
                continue
            x = [v * scale for v in unconstrained] if scale != 1.0 else unconstrained
            if respect_limits and not all(
                lower[j] <= q[j] + v <= upper[j] for j, v in zip(js, x, strict=True)
            ):
                lo = [max(lower[j] - q[j], -max_step) for j in js]
                hi = [min(upper[j] - q[j], max_step) for j in js]
                if normal is not None and normal[g] is None:
                    normal[g] = normal_equations(block, ev)
                boxed = box_damped_step(
                    block,
                    ev,
                    damping,
                    lo,
                    hi,
                    unconstrained,
                    working[g] if working is not None else None,
                    normal[g] if normal is not None else None,
                )
                if boxed is None:
                    return None
                x = boxed
            for j, v in zip(js, x, strict=True):
                step[j] = v
        return step


def scalar_tasks(
    model: KinematicModel,
    frames: Sequence[int],
    position_weights: Sequence[float],
    orientation_weights: Sequence[float],
    active: Array,
) -> ScalarTasks:
    """The :class:`ScalarTasks` of these frames, weights and locked joints, built on first use
    and kept in ``model.cache`` (a daemon solves the same task shape every tick)."""
    key = (
        tuple(frames),
        tuple(map(float, position_weights)),
        tuple(map(float, orientation_weights)),
        tuple((np.asarray(active) > 0.0).tolist()),
    )
    table = model.cache.get("scalar_tasks")
    if not isinstance(table, dict):
        table = {}
        model.cache["scalar_tasks"] = table
    st = table.get(key)
    if not isinstance(st, ScalarTasks):
        if len(table) >= 64:  # bounded: arbitrary task shapes must not grow it forever
            table.clear()
        st = ScalarTasks(model, frames, position_weights, orientation_weights, active)
        table[key] = st
    return st
