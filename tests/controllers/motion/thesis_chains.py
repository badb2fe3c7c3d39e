"""The thesis' chains written out as products of transforms — an oracle apart from the rigs'
kinematic models (``motiond.controllers.local``), which the planner's IK and forward
kinematics use.  The parameters are the bundled configs' (``configs/luxo.yaml``,
``configs/hand.yaml``, ``configs/arm.yaml``); :func:`check_against` in each test module checks
the two agree before either is trusted.

* Luxo (§10.4): the virtual base translations p1x, p1y, p1z, then Craig's modified DH
  ``Rx(α)·Tx(a)·Rz(θ)·Tz(d)`` — base_yaw (d = 30 mm), shoulder (α = −90°, θ offset −90°: the
  lower arm upright at 0, + leaning forward), elbow (a = 150 mm), head (a = 150 mm, α = 180°:
  + tilts the shade up); the ``head`` frame is the head joint's, the ``shade`` 60 mm along its x.
* The hand (§10.6): per finger ``Tr(x0, y0, 0)·Rz(θ1)·R12·Rz(θ2)·Tx(l1)·Rz(θ3)·Tx(l2)·Rz(θ4)·
  Tx(l3)`` after the palm's 20 mm, with ``R12 = [[0,0,1],[1,0,0],[0,1,0]]``; the thumb's first
  placement rotated by ``[[0,0,−1],[0,1,0],[1,0,0]]``.
* The L-3 (§10.3): modified DH, d1 = 50 mm, α1 = −90°, a2 = 120 mm, a3 = 100 mm, α4 = +90°, the
  tool 60 mm along the roll axis.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]

FINGERS = ("thumb", "index", "middle", "ring", "little")
PARTS = ("abduction", "proximal", "middle", "distal")
ARM_JOINTS = ("waist", "shoulder", "elbow", "wrist_pitch", "wrist_roll")

_R12 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
_THUMB = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
_FINGER_GEOMETRY: dict[str, tuple[tuple[float, float], tuple[float, float, float]]] = {
    "little": ((-0.03, 0.04), (0.036, 0.024, 0.0176)),
    "ring": ((-0.01, 0.045), (0.045, 0.03, 0.022)),
    "middle": ((0.01, 0.047), (0.045, 0.03, 0.022)),
    "index": ((0.03, 0.045), (0.045, 0.03, 0.022)),
    "thumb": ((0.045, -0.01), (0.036, 0.024, 0.0176)),
}
"""Per finger: the abduction joint's (x0, y0) on the palm [m], the phalanges' lengths [m]."""


def _mdh(alpha: float, a: float, theta: float, d: float) -> Array:
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [[ct, -st, 0.0, a], [st * ca, ct * ca, -sa, -sa * d],
         [st * sa, ct * sa, ca, ca * d], [0.0, 0.0, 0.0, 1.0]]
    )  # fmt: skip


def _rz(theta: float) -> Array:
    T = np.eye(4)
    c, s = math.cos(theta), math.sin(theta)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _at(x: float, y: float, z: float, R: Array | None = None) -> Array:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    if R is not None:
        T[:3, :3] = R
    return T


def luxo_frames(q: Mapping[str, float]) -> dict[str, Array]:
    """Luxo's ``head`` and ``shade`` origins [m] for joints ``q`` [rad | m] (the virtual base
    translations base_x/base_y/base_z at 0 when absent)."""
    T = _at(q.get("base_x", 0.0), q.get("base_y", 0.0), q.get("base_z", 0.0))
    T = T @ _mdh(0.0, 0.0, q["base_yaw"], 0.03)
    T = T @ _mdh(-math.pi / 2, 0.0, q["shoulder"] - math.pi / 2, 0.0)
    T = T @ _mdh(0.0, 0.15, q["elbow"], 0.0)
    T = T @ _mdh(math.pi, 0.15, q["head"], 0.0)
    return {"head": T[:3, 3].copy(), "shade": (T @ [0.06, 0.0, 0.0, 1.0])[:3]}


def hand_tips(q: Mapping[str, float]) -> dict[str, Array]:
    """The five fingertips ``<finger>_tip`` [m] for joints ``q`` [rad] (absent joints at 0)."""
    out = {}
    for finger, ((x0, y0), (l1, l2, l3)) in _FINGER_GEOMETRY.items():
        th = [q.get(f"{finger}_{p}", 0.0) for p in PARTS]
        T = _at(x0, y0, 0.02, _THUMB if finger == "thumb" else None) @ _rz(th[0])
        T = T @ _at(0.0, 0.0, 0.0, _R12) @ _rz(th[1])
        T = T @ _at(l1, 0.0, 0.0) @ _rz(th[2]) @ _at(l2, 0.0, 0.0) @ _rz(th[3])
        out[f"{finger}_tip"] = (T @ [l3, 0.0, 0.0, 1.0])[:3]
    return out


def l3_tool(q: Mapping[str, float] | Sequence[float] | Array) -> Array:
    """The L-3's tool point [m]: ``q`` by name, or the five values waist, shoulder, elbow, wrist
    pitch, wrist roll [rad]."""
    if isinstance(q, Mapping):
        values = [float(q.get(j, 0.0)) for j in ARM_JOINTS]
    else:
        values = [float(x) for x in q]
    T = _mdh(0.0, 0.0, values[0], 0.05) @ _mdh(-math.pi / 2, 0.0, values[1], 0.0)
    T = T @ _mdh(0.0, 0.12, values[2], 0.0) @ _mdh(0.0, 0.10, values[3], 0.0)
    T = T @ _mdh(math.pi / 2, 0.0, values[4], 0.0)
    out: Array = (T @ [0.0, 0.0, 0.06, 1.0])[:3]
    return out


def frames_of(rig: str, q: Mapping[str, float]) -> dict[str, Array]:
    """The chain's named frames for a bundled rig (``luxo``/``luxo-feetech``, ``hand``, ``arm``)."""
    if rig.startswith("luxo"):
        return luxo_frames(q)
    if rig == "hand":
        return hand_tips(q)
    if rig == "arm":
        return {"tool": l3_tool(q)}
    raise KeyError(rig)
