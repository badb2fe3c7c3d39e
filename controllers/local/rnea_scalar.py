"""The recursive Newton–Euler algorithm (§5.5) for one state, in plain-float arithmetic.

The vectorised RNEA of :mod:`~motiond.controllers.local.dynamics` makes about a hundred numpy
calls whatever the size, which for a single state (the per-tick feedforward) costs more than
the arithmetic.  This is the textbook recursion in body frames (Craig; the thesis' 5.3–5.16):
outward ω, ω̇, v̇ and the COM acceleration, Newton (5.12) and Euler (5.13, with ω̇) per link,
inward f, n with children summed at the parent (ch. 6), ``τ = n·ẑ`` or ``f·ẑ`` (5.16).
It is used automatically for single states without external wrenches; both are tested equal.
:func:`mass_matrix_single` is the composite-rigid-body algorithm in the same style.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from motiond.controllers.local.frames import Array
from motiond.controllers.local.model import KinematicModel

__all__ = [
    "ScalarModel",
    "mass_matrix_single",
    "passive_single",
    "rnea_columns",
    "rnea_single",
    "scalar_model",
]

Vec = list[float]


class ScalarModel:
    """The per-body constants of a model as nested Python floats (built once per model)."""

    def __init__(self, model: KinematicModel) -> None:
        self.n = model.n
        self.parent = [int(p) for p in model.parent]
        self.R = [[list(map(float, row)) for row in T[:3, :3]] for T in model.T_before]
        self.p = [list(map(float, T[:3, 3])) for T in model.T_before]
        self.revolute = [bool(r) for r in model.revolute]
        self.offset = [float(o) for o in model.offset]
        self.mass = [float(m) for m in model.mass]
        self.com = [list(map(float, c)) for c in model.com]
        self.I = [[list(map(float, row)) for row in Ic] for Ic in model.inertia_com]
        self.has_passive = model.has_passive
        self.passive = [  # per joint: k, rest, c + b, lower, upper, k_limit, c_limit, F_c, v_s
            tuple(float(v) for v in row)
            for row in zip(
                model.stiffness,
                model.rest,
                model.damping + model.viscous,
                model.lower,
                model.upper,
                model.limit_stiffness,
                model.limit_damping,
                model.coulomb,
                model.velocity_scale,
                strict=True,
            )
        ]
        self.children: list[list[int]] = [[] for _ in range(model.n)]
        for i, par in enumerate(self.parent):
            if par >= 0:
                self.children[par].append(i)


def scalar_model(model: KinematicModel) -> ScalarModel:
    """The model's :class:`ScalarModel`, built on first use and kept in ``model.cache``."""
    sm = model.cache.get("scalar_model")
    if not isinstance(sm, ScalarModel):
        sm = ScalarModel(model)
        model.cache["scalar_model"] = sm
    return sm


def passive_single(sm: ScalarModel, q: Vec, qd: Vec) -> Vec:
    """:func:`~motiond.controllers.local.dynamics.passive_torques` for one state [N·m | N]:
    ``−k(q − q_rest) − (c + b) q̇ − k_lim·(excess) − c_lim·q̇·[outside] − F_c tanh(q̇/v_s)``."""
    out = [0.0] * sm.n
    for i, (k, rest, cb, lo, hi, kl, cl, fc, vs) in enumerate(sm.passive):
        qi, vi = q[i], qd[i]
        t = -k * (qi - rest) - cb * vi
        below, above = min(qi - lo, 0.0), max(qi - hi, 0.0)
        t -= kl * (below + above)
        if below < 0.0 or above > 0.0:
            t -= cl * vi
        out[i] = t - fc * math.tanh(vi / vs)
    return out


def _cross(a: Vec, b: Vec) -> Vec:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def rnea_single(
    sm: ScalarModel, q: list[float], qd: list[float], qdd: list[float], gravity: Vec
) -> list[float]:
    """Rigid-body joint torques ``M q̈ + C q̇ + g`` for one state [N·m | N].

    Written out in scalars (no list comprehensions, no helper calls in the loop): at this size
    Python's per-operation cost is the whole cost.
    """
    try:
        out: list[float] = _rnea(sm, q, qd, qdd, gravity, math.cos, math.sin)
    except ValueError:  # math domain error: cos/sin of ±inf — propagate it as NaN
        if all(math.isfinite(x) for x in q):
            raise
        return [math.nan] * sm.n
    return out


def rnea_columns(
    sm: ScalarModel, q: Sequence[Array], qd: Sequence[Array], qdd: Sequence[Array], gravity: Vec
) -> list[Array]:
    """The same recursion over a batch: ``q[i]`` is joint i's positions in every state, an
    array ``(N,)`` (and the result likewise, per joint) [N·m | N].

    Each scalar operation becomes one numpy operation on N states, contiguous per joint:
    about a thousand such calls for a 5-DOF arm, whatever N — for large N several times
    cheaper than the stacked ``(N, n, 3)`` form with its strided 3-vectors.
    """
    out: list[Array] = _rnea(sm, q, qd, qdd, gravity, np.cos, np.sin)
    return out


def _rnea(
    sm: ScalarModel,
    q: Sequence[Any],
    qd: Sequence[Any],
    qdd: Sequence[Any],
    gravity: Vec,
    cos: Callable[[Any], Any],
    sin: Callable[[Any], Any],
) -> Any:
    """The recursion on floats or on arrays of states (``cos``/``sin`` of the matching kind)."""
    n = sm.n
    rot: list[Any] = [()] * n  # parent ← body rotation, row-major 9 values
    org: list[Any] = [(0.0, 0.0, 0.0)] * n  # body origin in parent
    W: list[Any] = [(0.0, 0.0, 0.0)] * n
    WD: list[Any] = [(0.0, 0.0, 0.0)] * n
    VD: list[Any] = [(0.0, 0.0, 0.0)] * n
    F: list[Any] = [(0.0, 0.0, 0.0)] * n
    N: list[Any] = [(0.0, 0.0, 0.0)] * n
    g0 = (-gravity[0], -gravity[1], -gravity[2])
    z0 = (0.0, 0.0, 0.0)
    for i in range(n):
        (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = sm.R[i]
        px, py, pz = sm.p[i]
        qi = q[i] + sm.offset[i]
        if sm.revolute[i]:  # R_before · Rz(q)
            c, s = cos(qi), sin(qi)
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
        rot[i] = (r00, r01, r02, r10, r11, r12, r20, r21, r22)
        org[i] = (px, py, pz)
        par = sm.parent[i]
        if par >= 0:
            (wx, wy, wz), (ax, ay, az), (vx, vy, vz) = W[par], WD[par], VD[par]
        else:
            (wx, wy, wz), (ax, ay, az), (vx, vy, vz) = z0, z0, g0
        # acceleration of the origin in parent axes: ω̇×p + ω×(ω×p) + v̇_p
        tx, ty, tz = wy * pz - wz * py, wz * px - wx * pz, wx * py - wy * px
        ux = ay * pz - az * py + wy * tz - wz * ty + vx
        uy = az * px - ax * pz + wz * tx - wx * tz + vy
        uz = ax * py - ay * px + wx * ty - wy * tx + vz
        # into body axes: x_b = Rᵀ x_p
        bwx = r00 * wx + r10 * wy + r20 * wz
        bwy = r01 * wx + r11 * wy + r21 * wz
        bwz = r02 * wx + r12 * wy + r22 * wz
        bax = r00 * ax + r10 * ay + r20 * az
        bay = r01 * ax + r11 * ay + r21 * az
        baz = r02 * ax + r12 * ay + r22 * az
        bvx = r00 * ux + r10 * uy + r20 * uz
        bvy = r01 * ux + r11 * uy + r21 * uz
        bvz = r02 * ux + r12 * uy + r22 * uz
        if sm.revolute[i]:
            qdi = qd[i]
            # ω̇ = Rᵀω̇_p + (Rᵀω_p) × q̇ẑ + q̈ẑ  (5.4)
            bax, bay, baz = bax + bwy * qdi, bay - bwx * qdi, baz + qdd[i]
            bwz += qdi
        else:
            di = qd[i]
            # v̇ += 2 ω × ḋẑ + d̈ẑ  (5.6.b)
            bvx, bvy, bvz = bvx + 2.0 * bwy * di, bvy - 2.0 * bwx * di, bvz + qdd[i]
        W[i], WD[i], VD[i] = (bwx, bwy, bwz), (bax, bay, baz), (bvx, bvy, bvz)
        cx, cy, cz = sm.com[i]
        m = sm.mass[i]
        # COM acceleration ω̇×c + ω×(ω×c) + v̇ (5.7), Newton (5.12)
        kx, ky, kz = bwy * cz - bwz * cy, bwz * cx - bwx * cz, bwx * cy - bwy * cx
        F[i] = (
            m * (bay * cz - baz * cy + bwy * kz - bwz * ky + bvx),
            m * (baz * cx - bax * cz + bwz * kx - bwx * kz + bvy),
            m * (bax * cy - bay * cx + bwx * ky - bwy * kx + bvz),
        )
        # Euler (5.13): I ω̇ + ω × I ω
        (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = sm.I[i]
        jx = i00 * bwx + i01 * bwy + i02 * bwz
        jy = i10 * bwx + i11 * bwy + i12 * bwz
        jz = i20 * bwx + i21 * bwy + i22 * bwz
        N[i] = (
            i00 * bax + i01 * bay + i02 * baz + bwy * jz - bwz * jy,
            i10 * bax + i11 * bay + i12 * baz + bwz * jx - bwx * jz,
            i20 * bax + i21 * bay + i22 * baz + bwx * jy - bwy * jx,
        )
    # inward (5.15): f_i = F_i + Σ R_c f_c ; n_i = N_i + c × F_i + Σ (R_c n_c + p_c × R_c f_c)
    fo = list(F)
    no = list(N)
    for i in range(n):  # add c × F to each body's own moment
        cx, cy, cz = sm.com[i]
        fx, fy, fz = F[i]
        nx, ny, nz = N[i]
        no[i] = (nx + cy * fz - cz * fy, ny + cz * fx - cx * fz, nz + cx * fy - cy * fx)
    tau: list[Any] = [0.0] * n
    for i in range(n - 1, -1, -1):
        fx, fy, fz = fo[i]
        nx, ny, nz = no[i]
        tau[i] = nz if sm.revolute[i] else fz
        par = sm.parent[i]
        if par < 0:
            continue
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot[i]
        px, py, pz = org[i]
        gx = r00 * fx + r01 * fy + r02 * fz
        gy = r10 * fx + r11 * fy + r12 * fz
        gz = r20 * fx + r21 * fy + r22 * fz
        hx = r00 * nx + r01 * ny + r02 * nz + py * gz - pz * gy
        hy = r10 * nx + r11 * ny + r12 * nz + pz * gx - px * gz
        hz = r20 * nx + r21 * ny + r22 * nz + px * gy - py * gx
        fpx, fpy, fpz = fo[par]
        npx, npy, npz = no[par]
        fo[par] = (fpx + gx, fpy + gy, fpz + gz)
        no[par] = (npx + hx, npy + hy, npz + hz)
    return tau


def mass_matrix_single(sm: ScalarModel, q: list[float]) -> list[list[float]]:
    """``M(q)`` for one state by the composite-rigid-body algorithm (body frames).

    Each subtree's composite (mass, COM, tensor about its COM) is summed into its parent by
    the parallel-axis theorem; a unit motion of joint i gives the composite's momentum
    ``f = m ẑ×c, n = I_o ẑ`` (revolute) or ``f = m ẑ, n = m c×ẑ`` (prismatic) at body i's
    origin, carried to each ancestor j: ``M_ij = ẑ·n`` (revolute j) or ``ẑ·f`` (prismatic j).
    An infinite ``q`` gives an all-NaN ``M`` (``math.cos(±inf)`` raises; NaN propagates).
    """
    try:
        return _mass_matrix_single(sm, q)
    except ValueError:  # math domain error: cos/sin of ±inf
        if all(math.isfinite(x) for x in q):
            raise
        return [[math.nan] * sm.n for _ in range(sm.n)]


def _mass_matrix_single(sm: ScalarModel, q: list[float]) -> list[list[float]]:
    n = sm.n
    rot: list[tuple[float, ...]] = [()] * n
    org: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * n
    for i in range(n):
        (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = sm.R[i]
        px, py, pz = sm.p[i]
        qi = q[i] + sm.offset[i]
        if sm.revolute[i]:
            c, s = math.cos(qi), math.sin(qi)
            rot[i] = (
                b00 * c + b01 * s, b01 * c - b00 * s, b02,
                b10 * c + b11 * s, b11 * c - b10 * s, b12,
                b20 * c + b21 * s, b21 * c - b20 * s, b22,
            )  # fmt: skip
            org[i] = (px, py, pz)
        else:
            rot[i] = (b00, b01, b02, b10, b11, b12, b20, b21, b22)
            org[i] = (px + b02 * qi, py + b12 * qi, pz + b22 * qi)
    mass = list(sm.mass)
    com = [tuple(c) for c in sm.com]
    ten = [tuple(v for row in tensor for v in row) for tensor in sm.I]  # row-major 9 floats
    for i in range(n - 1, -1, -1):  # children come after parents: fold each into its parent
        par = sm.parent[i]
        mi = mass[i]
        if par < 0 or mi == 0.0:
            continue
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot[i]
        px, py, pz = org[i]
        cx, cy, cz = com[i]
        wx = r00 * cx + r01 * cy + r02 * cz + px  # the child's COM in parent axes
        wy = r10 * cx + r11 * cy + r12 * cz + py
        wz = r20 * cx + r21 * cy + r22 * cz + pz
        i00, i01, i02, i10, i11, i12, i20, i21, i22 = ten[i]
        # A = R I (rows), then R I Rᵀ (symmetric: six entries)
        a00 = r00 * i00 + r01 * i10 + r02 * i20
        a01 = r00 * i01 + r01 * i11 + r02 * i21
        a02 = r00 * i02 + r01 * i12 + r02 * i22
        a10 = r10 * i00 + r11 * i10 + r12 * i20
        a11 = r10 * i01 + r11 * i11 + r12 * i21
        a12 = r10 * i02 + r11 * i12 + r12 * i22
        a20 = r20 * i00 + r21 * i10 + r22 * i20
        a21 = r20 * i01 + r21 * i11 + r22 * i21
        a22 = r20 * i02 + r21 * i12 + r22 * i22
        k00 = a00 * r00 + a01 * r01 + a02 * r02
        k01 = a00 * r10 + a01 * r11 + a02 * r12
        k02 = a00 * r20 + a01 * r21 + a02 * r22
        k11 = a10 * r10 + a11 * r11 + a12 * r12
        k12 = a10 * r20 + a11 * r21 + a12 * r22
        k22 = a20 * r20 + a21 * r21 + a22 * r22
        mp = mass[par]
        qx, qy, qz = com[par]
        mt = mp + mi
        nx, ny, nz = (mp * qx + mi * wx) / mt, (mp * qy + mi * wy) / mt, (mp * qz + mi * wz) / mt
        dx, dy, dz = qx - nx, qy - ny, qz - nz  # parent's old COM from the new one
        ex, ey, ez = wx - nx, wy - ny, wz - nz  # child's COM from the new one
        dd, ee = dx * dx + dy * dy + dz * dz, ex * ex + ey * ey + ez * ez
        p00, p01, p02, _, p11, p12, _, _, p22 = ten[par]
        s00 = p00 + k00 + mp * (dd - dx * dx) + mi * (ee - ex * ex)
        s11 = p11 + k11 + mp * (dd - dy * dy) + mi * (ee - ey * ey)
        s22 = p22 + k22 + mp * (dd - dz * dz) + mi * (ee - ez * ez)
        s01 = p01 + k01 - mp * dx * dy - mi * ex * ey
        s02 = p02 + k02 - mp * dx * dz - mi * ex * ez
        s12 = p12 + k12 - mp * dy * dz - mi * ey * ez
        ten[par] = (s00, s01, s02, s01, s11, s12, s02, s12, s22)
        mass[par], com[par] = mt, (nx, ny, nz)
    M = [[0.0] * n for _ in range(n)]
    for i in range(n):
        mi = mass[i]
        cx, cy, cz = com[i]
        _, _, t02, _, _, t12, _, _, t22 = ten[i]
        if sm.revolute[i]:
            # f = m ẑ×c ; n = I_o ẑ with I_o = I_c + m(|c|²E − c cᵀ)
            fx, fy, fz = -mi * cy, mi * cx, 0.0
            nx = t02 - mi * cx * cz
            ny = t12 - mi * cy * cz
            nz = t22 + mi * (cx * cx + cy * cy)
            M[i][i] = nz
        else:
            fx, fy, fz = 0.0, 0.0, mi
            nx, ny, nz = mi * cy, -mi * cx, 0.0
            M[i][i] = fz
        j = i
        par = sm.parent[j]
        while par >= 0:
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot[j]
            px, py, pz = org[j]
            gx = r00 * fx + r01 * fy + r02 * fz
            gy = r10 * fx + r11 * fy + r12 * fz
            gz = r20 * fx + r21 * fy + r22 * fz
            hx = r00 * nx + r01 * ny + r02 * nz + py * gz - pz * gy
            hy = r10 * nx + r11 * ny + r12 * nz + pz * gx - px * gz
            hz = r20 * nx + r21 * ny + r22 * nz + px * gy - py * gx
            fx, fy, fz, nx, ny, nz = gx, gy, gz, hx, hy, hz
            M[i][par] = M[par][i] = nz if sm.revolute[par] else fz
            j = par
            par = sm.parent[j]
    return M
