"""JOINT.OUT and MOTION.OUT for other tools: joint trajectories and link poses as CSV / JSON.

Thesis ch. 4: AUTO_GEN writes a chain's joint trajectory (JOINT.OUT), FRAME the 3-D pose of
every link at every sample (MOTION.OUT).  Here:

* a **joint trajectory CSV** has a header ``t,<joint>,<joint>,...`` and one row per sample:
  the time [s] and each joint's position in SI units — [rad] for a revolute joint, [m] for a
  prismatic one (Luxo's virtual base translations ``base_x``/``base_y``/``base_z``).  Times
  strictly increase; they are taken relative to the first row (a recorded run may start at
  any time).  Such a file plays as a clip (:func:`trajectory_clip`: a C² cubic spline through
  the rows, at rest at both ends, checked against the joints' limits like any clip);
* the **poses CSV** has a header ``t,link,x,y,z,qw,qx,qy,qz`` and one row per sample and named
  frame: the frame's origin in the world [m] and its orientation world ← frame as a unit
  quaternion (scalar first, ``qw ≥ 0``);
* the **poses JSON** holds the same as columns: ``{"rig", "clip", "frames": [names], "t":
  [M], "position": {frame: [[x, y, z] × M]}, "orientation": {frame: [[w, x, y, z] × M]}}``.

Parsing is pure (text in, values out); the daemon reads and writes the files.  A bad file is a
:class:`~motiond.controllers.config_source.ConfigError` ``file:line: column: what — what to do``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from motiond.controllers.config_source import ConfigError
from motiond.controllers.local import KinematicModel, forward_kinematics, frame_poses
from motiond.controllers.local.frames import quaternion_from_rotation

from .base import JointLimits, MotionError
from .clip import Interpolation, KeyframeClip

__all__ = [
    "MAX_ROWS",
    "JointTrajectory",
    "TrajectoryClip",
    "format_joint_csv",
    "format_poses_csv",
    "format_poses_json",
    "link_poses",
    "parse_joint_csv",
    "trajectory_clip",
]

Array = npt.NDArray[np.float64]

MAX_ROWS = 1_000_000
"""The most samples a joint CSV may hold (about 80 min at 200 Hz)."""


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """Joint positions sampled in time.

    Attributes:
        names: the joints (columns), in order.
        times: (M,) strictly increasing [s], the first 0.
        positions: (M, len(names)) [rad | m].
    """

    names: tuple[str, ...]
    times: Array
    positions: Array

    def spline(self, name: str = "trajectory") -> KeyframeClip:
        """The C² cubic spline through the samples (at rest at both ends), unchecked."""
        kinds = [Interpolation.CUBIC] * (self.times.size - 1)
        return KeyframeClip(self.names, self.times, self.positions, kinds, name=name)

    def resampled(self, step: float) -> JointTrajectory:
        """The spline sampled every ``step`` [s] (the last sample at the end)."""
        if not (math.isfinite(step) and step > 0.0):
            raise MotionError(f"the sampling step must be > 0 s (got {step!r})")
        duration = float(self.times[-1])
        t = np.linspace(0.0, duration, max(2, math.ceil(duration / step - 1e-9) + 1))
        return JointTrajectory(self.names, t, self.spline().sample_grid(t)[0])


class TrajectoryClip(KeyframeClip):
    """A clip through a dense joint trajectory (a C² cubic spline through every sample).

    The clip drives ``joint_names`` (the actuated ones); ``trajectory`` keeps every column the
    trajectory was made of, the virtual base translations included, for the exported poses.

    Args:
        joint_names: the joints the clip drives.
        times: (M,) sample times [s], the first 0.
        positions: (M, len(joint_names)) [rad | m].
        trajectory: the full trajectory (default: the clip's own columns).
        limits: the joints' limits, checked exactly on every spline segment.
        name: the clip's name.
        loop: the clip is meant to be looped (its last sample equals its first).

    Raises:
        MotionError: a limit the spline exceeds; ``key`` is the index of the sample the
            offending segment arrives at.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        times: npt.ArrayLike,
        positions: npt.ArrayLike,
        *,
        trajectory: JointTrajectory | None = None,
        limits: JointLimits | None = None,
        name: str = "clip",
        loop: bool = False,
    ) -> None:
        t = np.asarray(times, dtype=np.float64)
        kinds = [Interpolation.CUBIC] * max(t.size - 1, 0)
        super().__init__(joint_names, t, positions, kinds, limits=limits, name=name, loop=loop)
        self.trajectory = (
            trajectory
            if trajectory is not None
            else JointTrajectory(self.joint_names, self.times, self.positions)
        )

    def describe_time(self, t: float) -> str:
        """Where time ``t`` [s] is in the clip's source, for messages ("" when nothing to add)."""
        return ""

    def time_scaled(self, scale: float) -> TrajectoryClip:
        """The same trajectory played ``scale`` times as long (> 1 slower), re-checked.

        Raises:
            MotionError: a non-positive scale, or the faster clip exceeds a limit.
        """
        if not (math.isfinite(scale) and scale > 0.0):
            raise MotionError(f"clip {self.name}: time scale must be > 0 (got {scale!r})")
        full = JointTrajectory(
            self.trajectory.names, self.trajectory.times * scale, self.trajectory.positions
        )
        return TrajectoryClip(
            self.joint_names,
            self.times * scale,
            self.positions,
            trajectory=full,
            limits=self.limits,
            name=self.name,
            loop=self.loop,
        )

    def _check_limits(self, lim: JointLimits) -> None:
        """Every cubic segment against the limits, exactly and at once (closed-form extrema:
        the roots of the quadratic velocity for position, the vertex of the velocity, the
        ends of the linear acceleration).  Same messages as :class:`KeyframeClip`'s check, for
        the first kind of limit exceeded (position, speed, acceleration) where it is exceeded
        most."""
        c = self._coef  # (S, 6, J) ascending in s = τ/h; cubic: c4 = c5 = 0
        c0, c1, c2, c3 = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
        h = self._h[:, None]

        def poly(s: Array) -> Array:
            return c0 + s * (c1 + s * (c2 + s * c3))

        def vel(s: Array) -> Array:
            return c1 + s * (2.0 * c2 + s * 3.0 * c3)

        with np.errstate(divide="ignore", invalid="ignore"):
            disc = np.sqrt(np.maximum(4.0 * c2 * c2 - 12.0 * c1 * c3, 0.0))
            r1 = np.where(c3 != 0.0, (-2.0 * c2 + disc) / (6.0 * c3), -c1 / (2.0 * c2))
            r2 = np.where(c3 != 0.0, (-2.0 * c2 - disc) / (6.0 * c3), -c1 / (2.0 * c2))
            vertex = np.where(c3 != 0.0, -c2 / (3.0 * c3), 0.0)
        inside = [np.where(np.isfinite(r) & (r > 0.0) & (r < 1.0), r, 0.0) for r in (r1, r2)]
        q_candidates = np.stack([poly(np.zeros_like(c0)), poly(np.ones_like(c0)),
                                 *(poly(r) for r in inside)])  # fmt: skip
        q_lo, q_hi = q_candidates.min(axis=0), q_candidates.max(axis=0)
        v_vertex = np.where((vertex > 0.0) & (vertex < 1.0), vertex, 0.0)
        v_peak = np.max(np.abs(np.stack([c1, vel(np.ones_like(c0)), vel(v_vertex)])), axis=0) / h
        a_peak = np.maximum(np.abs(2.0 * c2), np.abs(2.0 * c2 + 6.0 * c3)) / (h * h)
        tol = 1e-9
        over_q = np.maximum(lim.lower - q_lo, q_hi - lim.upper)  # [rad] beyond a limit
        over_v = v_peak / lim.velocity
        over_a = a_peak / lim.acceleration
        # The first kind violated (position, then speed, then acceleration), at its worst.
        kind = ""
        for name, over, bound in (
            ("position", over_q, tol),
            ("velocity", over_v, 1 + tol),
            ("acceleration", over_a, 1 + tol),
        ):
            if np.any(over > bound):
                flat = int(np.argmax(over))
                k, j = flat // over.shape[1], flat % over.shape[1]
                kind = name
                break
        else:
            return
        joint = self.joint_names[j]
        where = (
            f"clip {self.name}: segment key {k} → key {k + 1} "
            f"(cubic, {self.times[k]:.6g}–{self.times[k + 1]:.6g} s)"
        )
        if kind == "position":
            lo, hi = float(q_lo[k, j]), float(q_hi[k, j])
            x = hi if hi > lim.upper[j] + tol else lo
            raise MotionError(
                f"{where}: joint {joint} reaches {x:.6g} rad ({math.degrees(x):.1f}°), outside "
                f"its limits [{math.degrees(lim.lower[j]):.1f}°, "
                f"{math.degrees(lim.upper[j]):.1f}°]",
                joint=joint,
                key=k + 1,
            )
        if kind == "velocity":
            raise MotionError(
                f"{where}: joint {joint} reaches {float(v_peak[k, j]):.4g} rad/s, above its "
                f"velocity limit {lim.velocity[j]:.4g} rad/s; give the segment more time",
                joint=joint,
                key=k + 1,
            )
        raise MotionError(
            f"{where}: joint {joint} reaches {float(a_peak[k, j]):.4g} rad/s², above its "
            f"acceleration limit {lim.acceleration[j]:.4g} rad/s²; give the segment more time",
            joint=joint,
            key=k + 1,
        )


def _csv_error(file: str, line: int, key: str, problem: str) -> ConfigError:
    return ConfigError(file, line, key, problem)


def parse_joint_csv(text: str, file: str = "<csv>") -> JointTrajectory:
    """A joint trajectory CSV (see the module docs) as a :class:`JointTrajectory`.

    Raises:
        ConfigError: ``file:line``: an empty file, a header without ``t`` first, a repeated or
            empty column name, a row of the wrong length, a value that is not a finite number,
            a time not after the previous row's, fewer than two rows, more than
            :data:`MAX_ROWS`.
    """
    rows = csv.reader(io.StringIO(text))
    try:
        header = next(rows)
    except StopIteration:
        raise _csv_error(
            file, 0, "(header)", "the file is empty; write t,<joint>,... first"
        ) from None
    except csv.Error as exc:
        raise _csv_error(file, 1, "(header)", f"not CSV: {exc}") from None
    names = [h.strip() for h in header]
    if not names or names[0] != "t":
        raise _csv_error(
            file, 1, "(header)", f"the first column must be t (time [s]); got {header[:1]!r}"
        )
    if len(names) < 2:
        raise _csv_error(file, 1, "(header)", "no joint columns; write t,<joint>,<joint>,...")
    for i, n in enumerate(names[1:], start=1):
        if not n:
            raise _csv_error(file, 1, f"column {i + 1}", "has no name; name it after its joint")
        if n in names[:i]:
            raise _csv_error(file, 1, n, f"column {n!r} is given twice")
    times: list[float] = []
    data: list[list[float]] = []
    line = 1
    try:
        for row in rows:
            line = rows.line_num
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(names):
                raise _csv_error(
                    file,
                    line,
                    "(row)",
                    f"has {len(row)} values, the header {len(names)} ({','.join(names)})",
                )
            values = []
            for name, cell in zip(names, row, strict=True):
                try:
                    x = float(cell)
                except ValueError:
                    raise _csv_error(
                        file, line, name, f"{cell.strip()!r} is not a number"
                    ) from None
                if not math.isfinite(x):
                    raise _csv_error(
                        file, line, name, f"{cell.strip()!r} is not finite; every value must be"
                    )
                values.append(x)
            if times and not values[0] > times[-1]:
                raise _csv_error(
                    file,
                    line,
                    "t",
                    f"time {values[0]:.9g} s is not after the previous row's {times[-1]:.9g} s; "
                    "times must strictly increase",
                )
            times.append(values[0])
            data.append(values[1:])
            if len(times) > MAX_ROWS:
                raise _csv_error(file, line, "(row)", f"more than {MAX_ROWS} rows")
    except csv.Error as exc:
        raise _csv_error(file, rows.line_num, "(row)", f"not CSV: {exc}") from None
    if len(times) < 2:
        raise _csv_error(file, line, "(rows)", f"needs at least two rows (got {len(times)})")
    t = np.array(times) - times[0]
    return JointTrajectory(tuple(names[1:]), t, np.array(data))


def trajectory_clip(
    trajectory: JointTrajectory,
    *,
    file: str = "<csv>",
    name: str = "clip",
    limits: JointLimits | None = None,
    model: KinematicModel | None = None,
    loop: bool = False,
) -> TrajectoryClip:
    """A joint trajectory as a clip of the rig's servos.

    Columns that are actuated joints (of ``limits``) are the clip; columns that are virtual
    degrees of freedom of ``model`` (Luxo's base translations) are kept in ``trajectory`` for
    the exported poses and not played.

    Raises:
        ConfigError: ``file:1`` for an unknown column, no actuated column, or a limit the
            trajectory exceeds (``file:line`` of the sample then).
    """
    driven: list[str] = []
    for c in trajectory.names:
        if limits is None or c in limits.names:
            driven.append(c)
        elif model is not None and c in model.dof_names and not model.actuated[model.dof_index(c)]:
            continue
        else:
            known = ", ".join(limits.names)
            virtual = (
                [n for n, a in zip(model.dof_names, model.actuated, strict=True) if not a]
                if model is not None
                else []
            )
            extra = f"; virtual: {', '.join(virtual)}" if virtual else ""
            raise _csv_error(file, 1, c, f"unknown joint {c!r}; this rig's joints: {known}{extra}")
    if not driven:
        raise _csv_error(file, 1, "(header)", "no column is a joint of this rig's servos")
    idx = [trajectory.names.index(c) for c in driven]
    try:
        return TrajectoryClip(
            driven,
            trajectory.times,
            trajectory.positions[:, idx],
            trajectory=trajectory,
            limits=limits,
            name=name,
            loop=loop,
        )
    except MotionError as exc:
        row = (exc.key if exc.key is not None else 0) + 2  # the header is line 1
        raise _csv_error(file, row, exc.joint or "(row)", exc.problem) from None


def format_joint_csv(trajectory: JointTrajectory) -> str:
    """The CSV text of ``trajectory`` (full float precision: it loads back exactly)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["t", *trajectory.names])
    for t, row in zip(trajectory.times.tolist(), trajectory.positions.tolist(), strict=True):
        w.writerow([repr(t), *(repr(x) for x in row)])
    return out.getvalue()


def link_poses(
    model: KinematicModel, trajectory: JointTrajectory, base: Array
) -> tuple[Array, Array]:
    """FRAME: every named frame's world position (M, F, 3) [m] and orientation (M, F, 4)
    (unit quaternions ``[w, x, y, z]``, ``w ≥ 0``) along ``trajectory``; the DOFs it does not
    name stay at ``base`` (a full DOF vector)."""
    q = np.tile(np.asarray(base, dtype=np.float64), (trajectory.times.size, 1))
    for i, name in enumerate(trajectory.names):
        q[:, model.dof_index(name)] = trajectory.positions[:, i]
    T = frame_poses(model, forward_kinematics(model, q))
    M, F = T.shape[:2]
    quats = np.array([quaternion_from_rotation(R) for R in T[..., :3, :3].reshape(-1, 3, 3)])
    return T[..., :3, 3].copy(), quats.reshape(M, F, 4)


def format_poses_csv(
    times: Array, frames: Sequence[str], positions: Array, orientations: Array
) -> str:
    """MOTION.OUT as CSV: ``t,link,x,y,z,qw,qx,qy,qz``, one row per sample and frame."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["t", "link", "x", "y", "z", "qw", "qx", "qy", "qz"])
    for i, t in enumerate(times.tolist()):
        for f, name in enumerate(frames):
            w.writerow(
                [repr(t), name, *(repr(x) for x in positions[i, f].tolist()),
                 *(repr(x) for x in orientations[i, f].tolist())]
            )  # fmt: skip
    return out.getvalue()


def format_poses_json(
    times: Array,
    frames: Sequence[str],
    positions: Array,
    orientations: Array,
    *,
    rig: str = "",
    clip: str = "",
) -> str:
    """MOTION.OUT as JSON columns (see the module docs)."""
    doc = {
        "rig": rig,
        "clip": clip,
        "units": {"t": "s", "position": "m", "orientation": "unit quaternion w, x, y, z"},
        "frames": list(frames),
        "t": times.tolist(),
        "position": {f: positions[:, i].tolist() for i, f in enumerate(frames)},
        "orientation": {f: orientations[:, i].tolist() for i, f in enumerate(frames)},
    }
    return json.dumps(doc, indent=1) + "\n"
