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

from motiond.controllers.local.model import KinematicModel

__all__ = ["ScalarModel", "mass_matrix_single", "rnea_single"]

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
        self.children: list[list[int]] = [[] for _ in range(model.n)]
        for i, par in enumerate(self.parent):
            if par >= 0:
                self.children[par].append(i)


def _cross(a: Vec, b: Vec) -> Vec:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def rnea_single(
    sm: ScalarModel, q: list[float], qd: list[float], qdd: list[float], gravity: Vec
) -> list[float]:
    """Rigid-body joint torques ``M q̈ + C q̇ + g`` for one state [N·m | N].

    Written out in scalars (no list comprehensions, no helper calls in the loop): at this size
    Python's per-operation cost is the whole cost.
    """
    n = sm.n
    rot: list[tuple[float, ...]] = [()] * n  # parent ← body rotation, row-major 9 floats
    org: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * n  # body origin in parent
    W: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * n
    WD: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * n
    VD: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * n
    F: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * n
    N: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * n
    g0 = (-gravity[0], -gravity[1], -gravity[2])
    z0 = (0.0, 0.0, 0.0)
    for i in range(n):
        (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = sm.R[i]
        px, py, pz = sm.p[i]
        qi = q[i] + sm.offset[i]
        if sm.revolute[i]:  # R_before · Rz(q)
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
    tau = [0.0] * n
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


def _local(sm: ScalarModel, i: int, qi: float) -> tuple[list[Vec], Vec]:
    """Parent ← body rotation and origin of body ``i`` at joint value ``qi`` (offset added)."""
    Rb, pb = sm.R[i], sm.p[i]
    qk = qi + sm.offset[i]
    if sm.revolute[i]:
        c, s = math.cos(qk), math.sin(qk)
        return [[r[0] * c + r[1] * s, r[1] * c - r[0] * s, r[2]] for r in Rb], pb
    return Rb, [pb[0] + Rb[0][2] * qk, pb[1] + Rb[1][2] * qk, pb[2] + Rb[2][2] * qk]


def mass_matrix_single(sm: ScalarModel, q: list[float]) -> list[list[float]]:
    """``M(q)`` for one state by the composite-rigid-body algorithm (body frames).

    Each subtree's composite (mass, COM, tensor about its COM) is summed into its parent by
    the parallel-axis theorem; a unit motion of joint i gives the composite's momentum
    ``f = m ẑ×c, n = I_o ẑ`` (revolute) or ``f = m ẑ, n = m c×ẑ`` (prismatic) at body i's
    origin, carried to each ancestor j: ``M_ij = ẑ·n`` (revolute j) or ``ẑ·f`` (prismatic j).
    """
    n = sm.n
    loc = [_local(sm, i, q[i]) for i in range(n)]
    m = list(sm.mass)
    c = [list(v) for v in sm.com]
    Ic = [[list(r) for r in M] for M in sm.I]
    for i in range(n - 1, -1, -1):  # children after parents: fold each into its parent
        par = sm.parent[i]
        if par < 0 or m[i] == 0.0:
            continue
        R, p = loc[i]
        ci = c[i]
        cw = [R[k][0] * ci[0] + R[k][1] * ci[1] + R[k][2] * ci[2] + p[k] for k in range(3)]
        Ii = Ic[i]
        RI = [
            [R[a][0] * Ii[0][b] + R[a][1] * Ii[1][b] + R[a][2] * Ii[2][b] for b in range(3)]
            for a in range(3)
        ]
        IR = [
            [RI[a][0] * R[b][0] + RI[a][1] * R[b][1] + RI[a][2] * R[b][2] for b in range(3)]
            for a in range(3)
        ]  # R I Rᵀ
        mp, cp, mi = m[par], c[par], m[i]
        mt = mp + mi
        cn = [(mp * cp[k] + mi * cw[k]) / mt for k in range(3)]
        dp = [cp[k] - cn[k] for k in range(3)]
        di = [cw[k] - cn[k] for k in range(3)]
        Ip = Ic[par]
        dp2 = dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2]
        di2 = di[0] * di[0] + di[1] * di[1] + di[2] * di[2]
        Ic[par] = [
            [
                Ip[a][b]
                + IR[a][b]
                + mp * ((dp2 if a == b else 0.0) - dp[a] * dp[b])
                + mi * ((di2 if a == b else 0.0) - di[a] * di[b])
                for b in range(3)
            ]
            for a in range(3)
        ]
        m[par], c[par] = mt, cn
    M = [[0.0] * n for _ in range(n)]
    for i in range(n):
        mi, ci, Ii = m[i], c[i], Ic[i]
        if sm.revolute[i]:
            # f = m ẑ×c ; n = I_o ẑ with I_o = I_c + m(|c|²E − c cᵀ)
            f = [-mi * ci[1], mi * ci[0], 0.0]
            c2 = ci[0] * ci[0] + ci[1] * ci[1] + ci[2] * ci[2]
            nv = [
                Ii[0][2] - mi * ci[0] * ci[2],
                Ii[1][2] - mi * ci[1] * ci[2],
                Ii[2][2] + mi * (c2 - ci[2] * ci[2]),
            ]
            M[i][i] = nv[2]
        else:
            f = [0.0, 0.0, mi]
            nv = [mi * ci[1], -mi * ci[0], 0.0]
            M[i][i] = f[2]
        j = i
        while sm.parent[j] >= 0:
            R, p = loc[j]
            fr = [R[k][0] * f[0] + R[k][1] * f[1] + R[k][2] * f[2] for k in range(3)]
            nr = [R[k][0] * nv[0] + R[k][1] * nv[1] + R[k][2] * nv[2] for k in range(3)]
            pf = _cross(p, fr)
            f, nv = fr, [nr[0] + pf[0], nr[1] + pf[1], nr[2] + pf[2]]
            j = sm.parent[j]
            M[i][j] = M[j][i] = nv[2] if sm.revolute[j] else f[2]
    return M
