"""AUTO_GEN: a Cartesian keyframe clip planned into a dense joint trajectory (thesis ch. 4).

A Cartesian clip keys the poses of named frames (the lamp's ``head``/``shade`` and its virtual
base ``base_z``, the arm's tool, the hand's tips) — and, where that is the natural authoring,
joint angles — at given times (the format: :mod:`.clip_format`).  The plan:

1. **the path** of each keyed frame (:class:`~.cartesian_path.FramePath`): its pose at the
   first key is the forward kinematics of the first key's joint pose; at a later key it is
   what the key gives (``position``, ``shift`` from the previous key, ``orientation``) or
   else the previous key's; between keys the segment's interpolation in space (linear,
   min_jerk, cubic, pchip; slerp for orientation).  A joint keyed in ``pose:`` of a later key
   follows its own joint-space interpolation; the other joints of ``joints:`` are found by IK;
   the model's degrees of freedom outside ``joints:`` stay at the base pose;
2. **sampling** every ``step`` seconds (default 10 ms, 100 Hz; the key times are samples
   too; at least :data:`MIN_SEGMENT_SAMPLES` per segment), each sample solved by IK
   (:func:`~motiond.controllers.local.solve_ik`, every task at once, the keyed joints and
   the DOFs outside the clip locked, the servo joints within their soft limits) **seeded
   from the previous samples** (their linear extrapolation, else the previous sample — the
   thesis' fig. 4.4);
3. **continuity**: a sample whose solution moves a joint more than :data:`JUMP_FACTOR` times
   what its velocity limit allows in one step is a change of IK branch: it is solved again
   from the previous samples' extrapolation, and refused when that too jumps; a sample the
   IK cannot reach is solved again with :data:`REACH_RESTARTS` restarts — refused with the
   frame, the time and how far out of reach it is (or, when only another branch reaches it,
   the jump that would take);
4. **the clip** (:class:`PlannedClip`): a C² cubic spline through the samples of the servo
   joints (at rest at both ends), checked exactly against their position, velocity and
   acceleration limits (a failure names the time, the key and the figures); the virtual
   joints (Luxo's base translations, which no servo moves) stay in :attr:`PlannedClip.
   trajectory` with the rest, for the exported poses.

The torque check (:func:`~.feasibility.check_clip`) runs on the result like on any clip.
Pure computation: no I/O, no clock.  Errors are :class:`CartesianError`, naming the key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import (
    FrameTask,
    IKOptions,
    IKResult,
    KinematicModel,
    forward_kinematics,
    frame_pose,
    solve_ik,
)
from motiond.controllers.local.frames import quaternion_from_rotation, rotation_from_quaternion

from .base import JointLimits, MotionError
from .cartesian_path import FramePath
from .clip import Interpolation, KeyframeClip
from .quaternion import quaternion_conjugate, quaternion_log, quaternion_multiply
from .tracking import with_joint_bounds
from .trajectory_io import JointTrajectory, TrajectoryClip

__all__ = [
    "DEFAULT_STEP",
    "JUMP_FACTOR",
    "MIN_SEGMENT_SAMPLES",
    "PLAN_IK",
    "REACH_RESTARTS",
    "CartesianError",
    "CartesianSpec",
    "FrameKey",
    "PlannedClip",
    "frame_paths",
    "plan_cartesian",
    "sample_times",
]

Array = npt.NDArray[np.float64]

DEFAULT_STEP = 0.01
"""[s] the path's sampling step (100 Hz); the key times are samples too."""
MIN_SEGMENT_SAMPLES = 16
"""Samples per segment at least, whatever the step (a 0.1 s segment: every 6.25 ms)."""
JUMP_FACTOR = 3.0
"""A joint moving more than this times ``velocity limit × step`` between samples has jumped."""
REACH_RESTARTS = 20
"""IK restarts telling a sample out of reach from one the seeded solve misses."""
PLAN_IK = IKOptions(position_tolerance=1e-7, orientation_tolerance=1e-6)
"""The plan's IK settings: tighter than the daemon's tracking (1e-5 m) so the samples carry no
staircase of the tolerance into the spline's accelerations (a warm start costs ~1 more step)."""
_OUT_OF_REACH = 0.05  # [mm + °] a sample this far off its path, at best, is out of reach
_LOOP_CLOSE = 1e-3  # [rad | m] a looping plan's end this near its start is its start (IK noise)


class CartesianError(MotionError):
    """A Cartesian clip that cannot be planned.

    Attributes:
        key: the index of the key concerned (the key the failing segment arrives at).
        frame: the frame whose path cannot be followed, when one is.
        time: [s] into the clip, when it is about one moment.
    """

    def __init__(
        self,
        problem: str,
        *,
        key: int,
        frame: str | None = None,
        joint: str | None = None,
        time: float | None = None,
    ) -> None:
        super().__init__(problem, joint=joint, key=key)
        self.frame = frame
        self.time = time


@dataclass(frozen=True)
class FrameKey:
    """What one key says about one frame (each None: kept from the previous key).

    Attributes:
        position: the frame's origin in the world [m].
        shift: the frame's origin relative to where it was at the previous key [m].
        orientation: world ← frame as a unit quaternion ``[w, x, y, z]``.
    """

    position: Array | None = None
    shift: Array | None = None
    orientation: Array | None = None


@dataclass(frozen=True)
class CartesianSpec:
    """A parsed Cartesian clip (the format: :mod:`.clip_format`).

    Attributes:
        name: the clip's name.
        joints: the degrees of freedom the clip moves (servo joints and virtual ones).
        times: (K,) key times [s], strictly increasing, the first 0.
        joint_keys: (K, len(joints)) each joint's value at each key [rad | m] (the first
            key's pose, later keys' or the previous key's value).
        keyed_joints: the joints given in ``pose:`` of a key after the first: they follow
            their joint-space interpolation and the IK holds them there.
        frame_keys: per key, the frames it gives (the first key: none).
        interpolations: (K − 1,) the kind of each segment (given on the key it arrives at).
        step: the sampling step [s].
        loop: the clip is meant to be looped (it must end where it starts).
        key_sources: per key, where it was written (``"clips/jump.yaml:25"``), for messages.
    """

    name: str
    joints: tuple[str, ...]
    times: Array
    joint_keys: Array
    keyed_joints: frozenset[str]
    frame_keys: tuple[Mapping[str, FrameKey], ...]
    interpolations: tuple[Interpolation, ...]
    step: float = DEFAULT_STEP
    loop: bool = False
    key_sources: tuple[str, ...] = field(default=())

    def key_at(self, t: float) -> int:
        """The key the segment holding ``t`` [s] arrives at (0 at the start)."""
        if t <= self.times[0]:
            return 0
        k = int(np.searchsorted(self.times, t, side="left"))
        return min(k, int(self.times.size) - 1)

    def where(self, key: int) -> str:
        """``key 3 (clips/jump.yaml:25)`` — the key, and where it was written when known."""
        src = self.key_sources[key] if key < len(self.key_sources) else ""
        return f"key {key} ({src})" if src else f"key {key}"

    def frames(self) -> tuple[str, ...]:
        """The keyed frames, in order of first appearance."""
        seen: dict[str, None] = {}
        for keys in self.frame_keys:
            for f in keys:
                seen.setdefault(f, None)
        return tuple(seen)


class PlannedClip(TrajectoryClip):
    """The joint trajectory of a Cartesian clip: a C² spline through the IK samples of its
    servo joints (:class:`~.trajectory_io.TrajectoryClip`), with the plan it came from.

    Attributes:
        spec: the parsed clip.
        trajectory: every joint of ``spec.joints`` at every sample, virtual ones included.
        paths: the keyed frames' paths.
        base: the full DOF vector the DOFs outside the clip stay at [rad | m].
        full: the spline through every DOF of ``trajectory`` (the clip itself when it has no
            virtual joints), built with the plan so that nothing playing it builds one.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        trajectory: JointTrajectory,
        *,
        spec: CartesianSpec,
        paths: Sequence[FramePath],
        base: Array,
        limits: JointLimits | None,
    ) -> None:
        idx = [trajectory.names.index(j) for j in joint_names]
        super().__init__(
            joint_names,
            trajectory.times,
            trajectory.positions[:, idx],
            trajectory=trajectory,
            limits=limits,
            name=spec.name,
            loop=spec.loop,
        )
        self.spec = spec
        self.paths = tuple(paths)
        self.base = base
        self.full: KeyframeClip = (
            self if tuple(trajectory.names) == tuple(joint_names) else trajectory.spline()
        )

    def key_at(self, t: float) -> int:
        """The key the segment holding ``t`` [s] arrives at (0 at the start)."""
        return self.spec.key_at(t)

    def describe_time(self, t: float) -> str:
        """``on the way to key 3 (clips/jump.yaml:25), the path of head`` for time ``t``."""
        k = self.spec.key_at(t)
        frames = list(self.spec.frames())
        what = f", the path of {', '.join(frames)}" if frames else ""
        return f"on the way to {self.spec.where(k)}{what}"


def sample_times(key_times: Array, step: float) -> Array:
    """The samples of a path: each segment between keys cut into equal steps of at most
    ``step`` [s], and into at least :data:`MIN_SEGMENT_SAMPLES` (a short segment's
    accelerations resolved); the key times are samples."""
    pieces = [key_times[:1]]
    for t0, t1 in zip(key_times[:-1].tolist(), key_times[1:].tolist(), strict=True):
        n = max(MIN_SEGMENT_SAMPLES, math.ceil((t1 - t0) / step - 1e-9))
        pieces.append(np.linspace(t0, t1, n + 1)[1:])
    out: Array = np.concatenate(pieces)
    return out


def frame_paths(spec: CartesianSpec, model: KinematicModel, q_start: Array) -> list[FramePath]:
    """The keyed frames' paths; their pose at the first key is the FK of ``q_start``."""
    kin = forward_kinematics(model, q_start)
    K = spec.times.size
    out = []
    for f in spec.frames():
        keys = [spec.frame_keys[k].get(f) for k in range(K)]
        T0 = frame_pose(model, kin, f)
        has_pos = any(k is not None and (k.position is not None or k.shift is not None)
                      for k in keys)  # fmt: skip
        has_ori = any(k is not None and k.orientation is not None for k in keys)
        P: Array | None = None
        Q: Array | None = None
        if has_pos:
            P = np.empty((K, 3))
            P[0] = T0[:3, 3]
            for k in range(1, K):
                key = keys[k]
                if key is not None and key.position is not None:
                    P[k] = key.position
                elif key is not None and key.shift is not None:
                    P[k] = P[k - 1] + key.shift
                else:
                    P[k] = P[k - 1]
        if has_ori:
            Q = np.empty((K, 4))
            Q[0] = quaternion_from_rotation(T0[:3, :3])
            for k in range(1, K):
                key = keys[k]
                q = key.orientation if key is not None and key.orientation is not None else None
                if q is None:
                    Q[k] = Q[k - 1]
                else:
                    Q[k] = q if float(q @ Q[k - 1]) >= 0.0 else -q
        out.append(FramePath(f, spec.times, spec.interpolations, P, Q))
    return out


def _tasks(
    paths: Sequence[FramePath], P: Sequence[Array | None], Q: Sequence[Array | None], i: int
) -> list[FrameTask]:
    tasks = []
    for f, path in enumerate(paths):
        p, q = P[f], Q[f]
        T = np.eye(4)
        if p is not None:
            T[:3, 3] = p[i]
        if q is not None:
            T[:3, :3] = rotation_from_quaternion(q[i])
        w_pos = 1.0 if p is not None else 0.0
        w_ori = 1.0 if q is not None else 0.0
        tasks.append(FrameTask(path.frame, T, w_pos, w_ori))
    return tasks


def _errors(
    model: KinematicModel, tasks: Sequence[FrameTask], q: Array
) -> list[tuple[float, float]]:
    """Each task's position [m] and orientation [rad] error at ``q``."""
    kin = forward_kinematics(model, q)
    out = []
    for task in tasks:
        T = frame_pose(model, kin, task.frame)
        pe = float(np.linalg.norm(T[:3, 3] - task.target[:3, 3])) if task.position_weight else 0.0
        oe = 0.0
        if task.orientation_weight:
            qa = quaternion_from_rotation(T[:3, :3])
            qb = quaternion_from_rotation(task.target[:3, :3])
            turn = quaternion_multiply(quaternion_conjugate(qa), qb)
            oe = float(np.linalg.norm(quaternion_log(turn)))
        out.append((pe, oe))
    return out


def _jump(
    q: Array, prev: Array, allowed: Array, names: Sequence[str]
) -> tuple[str, float, float] | None:
    """The DOF that moved most beyond ``allowed`` from ``prev`` (name, move, allowed)."""
    d = np.abs(q - prev)
    over = d - allowed
    if over.max() <= 0.0:  # the common case, cheaply
        return None
    k = int(over.argmax())
    return names[k], float(d[k]), float(allowed[k])


def _jump_speeds(model: KinematicModel, limits: JointLimits | None) -> Array:
    """Per DOF (n,) the speed [rad/s | m/s] a jump is measured against: the servo joint's
    velocity limit, else the model's, else 2π rad/s or 1 m/s."""
    speed = np.empty(model.n)
    for k, name in enumerate(model.dof_names):
        v = float(model.velocity_limit[k])
        if limits is not None and name in limits.names:
            v = float(limits.velocity[limits.index(name)])
        if not (math.isfinite(v) and v > 0.0):
            v = 2.0 * math.pi if model.revolute[k] else 1.0
        speed[k] = v
    return speed


def plan_cartesian(
    spec: CartesianSpec,
    model: KinematicModel,
    *,
    limits: JointLimits | None = None,
    base: npt.ArrayLike | None = None,
    options: IKOptions | None = None,
) -> PlannedClip:
    """Plan ``spec`` on ``model`` (see the module docs).

    Args:
        spec: the parsed clip; its joints are DOFs of ``model``.
        model: the rig's kinematics.
        limits: the servo joints' soft limits and rates (the IK stays within the position
            limits, the clip is checked against all of them); None: the model's own bounds,
            no rate check.
        base: the full DOF vector the DOFs outside ``spec.joints`` stay at (default zeros).
        options: IK settings (default :data:`PLAN_IK`); ``locked`` is set by the plan.

    Raises:
        CartesianError: a frame out of reach, a change of IK branch, a limit exceeded, a
            looping clip that does not end where it starts — with the key, frame, time and
            figures.
    """
    q_base = np.zeros(model.n) if base is None else np.array(base, dtype=np.float64)
    col = {j: model.dof_index(j) for j in spec.joints}
    q_start = q_base.copy()
    for i, j in enumerate(spec.joints):
        q_start[col[j]] = spec.joint_keys[0, i]
    ik_model = with_joint_bounds(model, limits) if limits is not None else model
    free = [j for j in spec.joints if j not in spec.keyed_joints]
    locked = tuple(n for n in model.dof_names if n not in free)
    base_opts = options if options is not None else PLAN_IK
    opts = IKOptions(
        method=base_opts.method,
        max_iterations=base_opts.max_iterations,
        position_tolerance=base_opts.position_tolerance,
        orientation_tolerance=base_opts.orientation_tolerance,
        damping=base_opts.damping,
        max_step=base_opts.max_step,
        locked=locked,
    )
    t = sample_times(spec.times, spec.step)
    M = t.size
    paths = frame_paths(spec, model, q_start)
    P = [p.sample_positions(t) if p.positions is not None else None for p in paths]
    Q = [p.sample_orientations(t) if p.orientations is not None else None for p in paths]
    keyed = [j for j in spec.joints if j in spec.keyed_joints]
    keyed_cols = np.array([col[j] for j in keyed], dtype=np.intp)
    keyed_values: Array = np.zeros((M, 0))
    if keyed:
        jk = [spec.joints.index(j) for j in keyed]
        joint_clip = KeyframeClip(keyed, spec.times, spec.joint_keys[:, jk], spec.interpolations)
        keyed_values = joint_clip.sample_grid(t)[0]
    speed = _jump_speeds(model, limits)
    qs = np.empty((M, model.n))
    qs[0] = q_start
    for i in range(1, M):
        dt = float(t[i] - t[i - 1])
        allowed = JUMP_FACTOR * speed * dt + 1e-6
        tasks = _tasks(paths, P, Q, i) if paths else []
        # the previous samples' extrapolation first (nearer: fewer iterations), then the
        # previous sample itself
        seeds = [qs[i - 1]]
        if i >= 2:
            ahead = qs[i - 1] + (qs[i - 1] - qs[i - 2]) * (dt / float(t[i - 1] - t[i - 2]))
            seeds.insert(0, ahead)
        found: Array | None = None
        for seed in seeds:
            q0 = seed.copy()
            q0[keyed_cols] = keyed_values[i]
            if not tasks:
                found = q0
                break
            r = solve_ik(ik_model, tasks, q0=q0, options=opts)
            if r.success and _jump(r.q, qs[i - 1], allowed, model.dof_names) is None:
                found = r.q
                break
        if found is None:
            sampled = _Sampled(t, paths, P, Q, keyed_cols, keyed_values)
            raise _unfollowable(spec, model, ik_model, sampled, i, qs[i - 1], allowed, opts)
        qs[i] = found
    names = tuple(spec.joints)
    traj_q = qs[:, [col[j] for j in names]]
    if spec.loop:
        gap = np.abs(traj_q[-1] - traj_q[0])
        worst = int(np.argmax(gap))
        if gap[worst] > _LOOP_CLOSE:
            joint = names[worst]
            unit = "rad" if model.revolute[col[joint]] else "m"
            raise CartesianError(
                f"clip {spec.name}: a looping clip must end where it starts; {joint} ends "
                f"{gap[worst]:.4g} {unit} from its start — end the last key "
                f"({spec.where(spec.times.size - 1)}) at the first key's pose",
                key=spec.times.size - 1,
                joint=joint,
            )
        traj_q[-1] = traj_q[0]
    trajectory = JointTrajectory(names, t, traj_q)
    servo = [j for j in names if model.actuated[col[j]] and (limits is None or j in limits.names)]
    if not servo:
        raise CartesianError(
            f"clip {spec.name}: moves no servo joint ({', '.join(names)} are virtual) — list "
            "the servo joints in joints:",
            key=0,
        )
    try:
        return PlannedClip(servo, trajectory, spec=spec, paths=paths, base=q_base, limits=limits)
    except MotionError as exc:
        raise _limit_error(spec, t, exc) from None


@dataclass(frozen=True)
class _Sampled:
    """The sampled path: what each sample's IK is given."""

    t: Array
    paths: Sequence[FramePath]
    P: Sequence[Array | None]
    Q: Sequence[Array | None]
    keyed_cols: npt.NDArray[np.intp]
    keyed_values: Array

    def tasks(self, i: int) -> list[FrameTask]:
        return _tasks(self.paths, self.P, self.Q, i)

    def seed(self, q: Array, i: int) -> Array:
        out: Array = q.copy()
        out[self.keyed_cols] = self.keyed_values[i]
        return out


def _score(errors: Sequence[tuple[float, float]]) -> float:
    """One figure for how far off a sample is: mm + degrees of its worst frame."""
    return max(pe * 1000.0 + math.degrees(oe) for pe, oe in errors)


def _unfollowable(
    spec: CartesianSpec,
    model: KinematicModel,
    ik_model: KinematicModel,
    sampled: _Sampled,
    i: int,
    prev: Array,
    allowed: Array,
    opts: IKOptions,
) -> CartesianError:
    """Why sample ``i`` cannot be followed: the path leaves the workspace (how far, at worst,
    along the rest of its segment), or it is reachable only on another IK branch."""
    t = sampled.t
    k = spec.key_at(float(t[i]))
    end = int(np.searchsorted(t, spec.times[k], side="left"))
    wide_opts = replace(opts, restarts=REACH_RESTARTS, seed=k)
    # Follow the nearest approach along the rest of the segment (seeded least squares), then
    # ask the wide search at the worst sample how far out of reach the path really is.
    q = prev
    worst_i, worst_score, first_out = i, -1.0, None
    for j in range(i, end + 1):
        tasks = sampled.tasks(j)
        r = solve_ik(ik_model, tasks, q0=sampled.seed(q, j), options=opts)
        q = r.q
        score = _score(_errors(model, tasks, r.q))
        if not r.success and first_out is None and score > _OUT_OF_REACH:
            first_out = j
        if score > worst_score:
            worst_i, worst_score = j, score
    tasks = sampled.tasks(worst_i)
    wide: IKResult = solve_ik(ik_model, tasks, q0=sampled.seed(q, worst_i), options=wide_opts)
    errors = _errors(model, tasks, wide.q)
    if not wide.success and _score(errors) > _OUT_OF_REACH:
        f = max(range(len(tasks)), key=lambda n: _score([errors[n]]))
        pe, oe = errors[f]
        frame = tasks[f].frame
        parts = []
        if tasks[f].position_weight:
            parts.append(f"{pe * 1000:.1f} mm")
        if tasks[f].orientation_weight:
            parts.append(f"{math.degrees(oe):.1f}°")
        start = float(t[first_out if first_out is not None else i])
        return CartesianError(
            f"clip {spec.name}: on the way to {spec.where(k)}, {frame} cannot follow its path "
            f"from t = {start:.3f} s: out of reach by up to {' and '.join(parts)} at t = "
            f"{float(t[worst_i]):.3f} s (the nearest it gets with the joints within their "
            f"limits, best of {wide.attempts} IK attempts) — move key {k} nearer, keep the path "
            "inside the workspace or free more joints",
            key=k,
            frame=frame,
            time=start,
        )
    tasks = sampled.tasks(i)
    here = solve_ik(ik_model, tasks, q0=sampled.seed(prev, i), options=wide_opts)
    jump = _jump(here.q, prev, allowed, model.dof_names)
    frames = ", ".join(task.frame for task in tasks)
    if jump is None:  # reachable, and without a jump from the previous sample: the step itself
        return CartesianError(
            f"clip {spec.name}: at t = {float(t[i]):.3f} s, on the way to {spec.where(k)}, the "
            f"IK does not converge on {frames} from the previous sample within its step "
            f"(a wider search does) — the path turns too fast there or passes near a "
            f"singularity; slow the clip down (a later time for key {k}) or add a key before it",
            key=k,
            frame=tasks[0].frame if tasks else None,
            time=float(t[i]),
        )
    name, d, a = jump
    unit = "rad" if model.revolute[model.dof_index(name)] else "m"
    return CartesianError(
        f"clip {spec.name}: at t = {float(t[i]):.3f} s, on the way to {spec.where(k)}, the IK "
        f"follows {frames} only by jumping {name} {d:.3g} {unit} in one "
        f"{float(t[i] - t[i - 1]) * 1000:.3g} ms step (its velocity limit allows "
        f"{a / JUMP_FACTOR:.3g} {unit}) — a change of IK branch: the path passes a singularity "
        f"or a joint limit stops the branch it is on; move key {k} or give the path a way round",
        key=k,
        frame=tasks[0].frame if tasks else None,
        joint=name,
        time=float(t[i]),
    )


def _limit_error(spec: CartesianSpec, t: Array, exc: MotionError) -> CartesianError:
    i = exc.key if exc.key is not None and 0 < exc.key < t.size else 1
    t0, t1 = float(t[i - 1]), float(t[i])
    k = spec.key_at(t1)
    detail = exc.problem
    cut = detail.find(": joint ")
    if cut >= 0:
        detail = detail[cut + 2 :]
    detail = detail.replace("give the segment more time", f"give key {k} more time")
    frames = spec.frames()
    path = f" (the path of {', '.join(frames)})" if frames else ""
    corner = _linear_corner(spec, t0, t1)
    if corner is not None and "acceleration" in detail:
        detail += (
            f" — key {corner} is a corner of a linear segment (constant speed in space): its "
            "speed steps there; make the segments meeting it min_jerk or cubic"
        )
    return CartesianError(
        f"clip {spec.name}: at {t0:.3f}–{t1:.3f} s, on the way to {spec.where(k)}{path}: " + detail,
        key=k,
        joint=exc.joint,
        time=t0,
    )


def _linear_corner(spec: CartesianSpec, t0: float, t1: float) -> int | None:
    """The key within [t0, t1] (one sample step) that starts or ends a linear segment."""
    for k, tk in enumerate(spec.times.tolist()):
        if t0 - 1e-9 <= tk <= t1 + 1e-9:
            before = spec.interpolations[k - 1] if k > 0 else None
            after = spec.interpolations[k] if k < len(spec.interpolations) else None
            if Interpolation.LINEAR in (before, after) and before is not after:
                return k
    return None
