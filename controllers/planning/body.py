"""A rig's body as capsules: one per link, checked against the obstacles.

Each link is the segment between two frame origins that are rigid in the same moving body —
a joint's origin and its child joint's origin (the upper arm: shoulder → elbow), or a joint's
origin and an extra frame on the same body (wrist → tool) — swollen by a radius [m].  Links
on the base, or on bodies no planned joint moves, are the rig's mount and are not checked
(they cannot be steered away from anything).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import KinematicModel, forward_kinematics, frame_poses

from .obstacles import Obstacle, segment_margins

__all__ = ["BodyCapsules", "Clash", "body_capsules", "worst_clash"]

Array = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class BodyCapsules:
    """The checked links of a model.

    Attributes:
        names: ``"shoulder→elbow"`` per capsule.
        start: index of the frame at each capsule's start (``model.frame_names``).
        end: index of the frame at its end.
        radius: each capsule's radius [m].
    """

    names: tuple[str, ...]
    start: npt.NDArray[np.intp]
    end: npt.NDArray[np.intp]
    radius: Array

    def segments(self, model: KinematicModel, q: Array) -> tuple[Array, Array]:
        """Capsule endpoints (..., C, 3) [m] at configurations ``q`` (..., n)."""
        origins = frame_poses(model, forward_kinematics(model, q))[..., :3, 3]
        return origins[..., self.start, :], origins[..., self.end, :]


def body_capsules(
    model: KinematicModel,
    moving: Sequence[str],
    radius: float,
    radii: Mapping[str, float] | None = None,
) -> BodyCapsules:
    """The capsules of the links that ``moving`` (joint names) can move.

    Args:
        model: the rig's kinematics.
        moving: the joints the plan moves.
        radius: the default capsule radius [m].
        radii: per-capsule radius [m] by capsule name (``"elbow→wrist_pitch"``) or by its end
            frame's name (``"tool"``).

    Raises:
        ValueError: a name in ``radii`` that is no capsule.
    """
    radii = dict(radii or {})
    moved = np.zeros(model.n, dtype=bool)
    for name in moving:
        moved[model.dof_index(name)] = True
    frame_of_joint = {j: model.frame_index(j) for j in model.dof_names}
    names: list[str] = []
    start: list[int] = []
    end: list[int] = []
    size: list[float] = []
    used: set[str] = set()
    links: list[tuple[int, int]] = []  # (body carrying the segment, end frame)
    for i in range(model.n):  # a joint's origin is rigid in its parent body
        if model.parent[i] >= 0:
            links.append((int(model.parent[i]), frame_of_joint[model.dof_names[i]]))
    for k, fname in enumerate(model.frame_names):  # fixed joints' and extra frames
        body = int(model.frame_body[k])
        if body >= 0 and fname not in frame_of_joint:
            links.append((body, k))
    for body, k in links:
        if not np.any(model.support[body][moved]):
            continue  # the mount, or a link no planned joint moves
        carrier = model.dof_names[body]
        fname = model.frame_names[k]
        name = f"{carrier}→{fname}"
        names.append(name)
        start.append(frame_of_joint[carrier])
        end.append(k)
        r = radii.get(name, radii.get(fname, radius))
        used |= {name, fname} & set(radii)
        size.append(float(r))
    unknown = sorted(set(radii) - used)
    if unknown:
        raise ValueError(f"no capsule {', '.join(unknown)}; the capsules are: {', '.join(names)}")
    return BodyCapsules(
        tuple(names), np.array(start, dtype=np.intp), np.array(end, dtype=np.intp), np.array(size)
    )


@dataclass(frozen=True)
class Clash:
    """The worst capsule/obstacle pair over a set of configurations.

    Attributes:
        margin: signed distance − radius − clearance [m] (< 0: the clearance is broken).
        sample: the configuration's index.
        capsule: the capsule's name.
        obstacle: the obstacle's name.
        distance: the capsule's surface distance from the obstacle [m].
        clearance: the obstacle's clearance [m].
    """

    margin: float
    sample: int
    capsule: str
    obstacle: str
    distance: float
    clearance: float


def worst_clash(
    model: KinematicModel, capsules: BodyCapsules, obstacles: Sequence[Obstacle], q: Array
) -> Clash | None:
    """The least margin of every capsule against every obstacle over configurations ``q``
    (M, n); None without obstacles or capsules."""
    if not obstacles or not len(capsules.names):
        return None
    a, b = capsules.segments(model, q)
    m = segment_margins(obstacles, a, b, capsules.radius)  # (O, M, C)
    o, i, c = np.unravel_index(int(np.argmin(m)), m.shape)
    ob = obstacles[int(o)]
    margin = float(m[o, i, c])
    return Clash(
        margin,
        int(i),
        capsules.names[int(c)],
        ob.name,
        margin + ob.clearance,
        ob.clearance,
    )
