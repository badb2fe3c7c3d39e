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
    """Rigid-body joint torques ``M q̈ + C q̇ + g`` for one state [N·m | N]."""
    n = sm.n
    Rl: list[list[Vec]] = [[]] * n  # parent ← body rotation
    pl: list[Vec] = [[]] * n  # body origin in the parent frame
    w: list[Vec] = [[]] * n
    wd: list[Vec] = [[]] * n
    vd: list[Vec] = [[]] * n
    F: list[Vec] = [[]] * n
    N: list[Vec] = [[]] * n
    base_vd = [-gravity[0], -gravity[1], -gravity[2]]
    zero = [0.0, 0.0, 0.0]
    for i in range(n):
        Rb, pb = sm.R[i], sm.p[i]
        qi = q[i] + sm.offset[i]
        if sm.revolute[i]:
            c, s = math.cos(qi), math.sin(qi)
            R = [[r[0] * c + r[1] * s, r[1] * c - r[0] * s, r[2]] for r in Rb]  # R_before · Rz(q)
            p = pb
        else:
            R = Rb
            p = [pb[0] + Rb[0][2] * qi, pb[1] + Rb[1][2] * qi, pb[2] + Rb[2][2] * qi]
        Rl[i], pl[i] = R, p
        par = sm.parent[i]
        if par >= 0:
            wp, wdp, vdp = w[par], wd[par], vd[par]
        else:
            wp, wdp, vdp = zero, zero, base_vd
        # v̇ of the origin in the parent frame, then everything in body axes: x_b = Rᵀ x_p
        t = _cross(wp, p)
        a = _cross(wdp, p)
        b = _cross(wp, t)
        ap = [a[0] + b[0] + vdp[0], a[1] + b[1] + vdp[1], a[2] + b[2] + vdp[2]]
        wb = [R[0][k] * wp[0] + R[1][k] * wp[1] + R[2][k] * wp[2] for k in range(3)]
        wdb = [R[0][k] * wdp[0] + R[1][k] * wdp[1] + R[2][k] * wdp[2] for k in range(3)]
        vdb = [R[0][k] * ap[0] + R[1][k] * ap[1] + R[2][k] * ap[2] for k in range(3)]
        if sm.revolute[i]:
            qdi, qddi = qd[i], qdd[i]
            # ω̇ = Rᵀω̇_p + (Rᵀω_p) × q̇ẑ + q̈ẑ  (5.4)
            wdb = [wdb[0] + wb[1] * qdi, wdb[1] - wb[0] * qdi, wdb[2] + qddi]
            wb = [wb[0], wb[1], wb[2] + qdi]
        else:
            di, ddi = qd[i], qdd[i]
            # v̇ += 2 ω × ḋẑ + d̈ẑ  (5.6.b)
            vdb = [vdb[0] + 2.0 * wb[1] * di, vdb[1] - 2.0 * wb[0] * di, vdb[2] + ddi]
        w[i], wd[i], vd[i] = wb, wdb, vdb
        com, m, Ic = sm.com[i], sm.mass[i], sm.I[i]
        e = _cross(wdb, com)
        f = _cross(wb, _cross(wb, com))
        F[i] = [m * (e[0] + f[0] + vdb[0]), m * (e[1] + f[1] + vdb[1]), m * (e[2] + f[2] + vdb[2])]
        Iw = [Ic[k][0] * wb[0] + Ic[k][1] * wb[1] + Ic[k][2] * wb[2] for k in range(3)]
        Iwd = [Ic[k][0] * wdb[0] + Ic[k][1] * wdb[1] + Ic[k][2] * wdb[2] for k in range(3)]
        g = _cross(wb, Iw)
        N[i] = [Iwd[0] + g[0], Iwd[1] + g[1], Iwd[2] + g[2]]
    # inward: f_i = F_i + Σ R_c f_c ; n_i = N_i + c × F_i + Σ (R_c n_c + p_c × R_c f_c)
    fo: list[Vec] = [list(v) for v in F]
    no: list[Vec] = [[0.0, 0.0, 0.0]] * n
    tau = [0.0] * n
    for i in range(n - 1, -1, -1):
        fi = fo[i]
        cF = _cross(sm.com[i], F[i])
        ni = [N[i][0] + cF[0], N[i][1] + cF[1], N[i][2] + cF[2]]
        for ch in sm.children[i]:
            R, p = Rl[ch], pl[ch]
            fc, nc = fo[ch], no[ch]
            Rf = [R[k][0] * fc[0] + R[k][1] * fc[1] + R[k][2] * fc[2] for k in range(3)]
            Rn = [R[k][0] * nc[0] + R[k][1] * nc[1] + R[k][2] * nc[2] for k in range(3)]
            pf = _cross(p, Rf)
            fi = [fi[0] + Rf[0], fi[1] + Rf[1], fi[2] + Rf[2]]
            ni = [ni[0] + Rn[0] + pf[0], ni[1] + Rn[1] + pf[1], ni[2] + Rn[2] + pf[2]]
        fo[i], no[i] = fi, ni
        tau[i] = ni[2] if sm.revolute[i] else fi[2]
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
