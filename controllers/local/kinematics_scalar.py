"""World poses of every body for one configuration, in plain floats.

:func:`~motiond.controllers.local.kinematics.forward_kinematics` for a single state spends
most of its time in numpy's per-call overhead (a 4×4 product per tree level, the stacked
link transforms); the same composition written out in Python floats and turned into one
array at the end is cheaper up to a few dozen bodies.  Both are tested equal.
"""

from __future__ import annotations

import math

from motiond.controllers.local.rnea_scalar import ScalarModel

__all__ = ["body_poses_single"]


def body_poses_single(sm: ScalarModel, q: list[float]) -> list[float]:
    """World ← body transforms of every body then the base (identity), each 16 floats
    row-major: ``(n + 1) · 16`` floats, the layout of ``Kinematics.body`` flattened.

    A non-finite ``q`` propagates: ``math.cos(±inf)`` raises, so an infinite entry gives
    all-NaN poses, as NaN does (no check on this per-tick path: see ``checks``)."""
    try:
        return _body_poses(sm, q)
    except ValueError:  # math domain error: cos/sin of ±inf
        if all(math.isfinite(x) for x in q):
            raise
        return [math.nan] * (16 * (sm.n + 1))


def _body_poses(sm: ScalarModel, q: list[float]) -> list[float]:
    n = sm.n
    out = [0.0] * (16 * (n + 1))
    for i in range(n):
        (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = sm.R[i]
        px, py, pz = sm.p[i]
        qi = q[i] + sm.offset[i]
        if sm.revolute[i]:  # R_before · Rz(q)
            c, s = math.cos(qi), math.sin(qi)
            r00, r01, r02 = b00 * c + b01 * s, b01 * c - b00 * s, b02
            r10, r11, r12 = b10 * c + b11 * s, b11 * c - b10 * s, b12
            r20, r21, r22 = b20 * c + b21 * s, b21 * c - b20 * s, b22
        else:  # R_before, translated along its z by q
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
        par = sm.parent[i]
        k = 16 * i
        if par < 0:
            out[k : k + 12] = (r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz)
        else:
            a00, a01, a02, ox, a10, a11, a12, oy, a20, a21, a22, oz = out[16 * par : 16 * par + 12]
            out[k : k + 12] = (
                a00 * r00 + a01 * r10 + a02 * r20,
                a00 * r01 + a01 * r11 + a02 * r21,
                a00 * r02 + a01 * r12 + a02 * r22,
                a00 * px + a01 * py + a02 * pz + ox,
                a10 * r00 + a11 * r10 + a12 * r20,
                a10 * r01 + a11 * r11 + a12 * r21,
                a10 * r02 + a11 * r12 + a12 * r22,
                a10 * px + a11 * py + a12 * pz + oy,
                a20 * r00 + a21 * r10 + a22 * r20,
                a20 * r01 + a21 * r11 + a22 * r21,
                a20 * r02 + a21 * r12 + a22 * r22,
                a20 * px + a21 * py + a22 * pz + oz,
            )
        out[k + 15] = 1.0
    k = 16 * n
    out[k] = out[k + 5] = out[k + 10] = out[k + 15] = 1.0
    return out
