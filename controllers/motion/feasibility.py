"""Can the servos do it?  Inverse dynamics of a rig's poses, clips and goto limits against each
servo's ratings, before anything moves (pure computation; the daemon feeds the ratings).

What is checked, per actuated joint (torques and speeds at the servo: ``τ_servo = |τ_joint| /
gear_ratio``, ``ω_servo = |q̇|·gear_ratio``; ``τ_joint`` from RNEA with gravity, the joint
springs and the payloads of the model — :func:`~motiond.controllers.local.inverse_dynamics`):

* **holding a pose** (every named pose, the start-up pose, the end pose of a clip, the park
  pose when the rig holds there): ``τ_servo`` ≤ the servo's *continuous* torque, and the
  winding's steady temperature ``T_amb + R_th·R·(τ/k_t)²`` at least ``thermal_margin`` below
  the rig's derate point;
* **a clip** (sampled every ``step`` seconds, with its own velocities and accelerations):
  ``τ_servo(t)`` ≤ what the motor gives at that speed, ``min(τ_peak, τ_stall·(1 − ω/ω₀))``
  (the DC motor's torque–speed line, capped at the overload threshold), ``ω_servo`` ≤ ω₀, and —
  played back to back, as a looping or a cycled clip is — its RMS torque within the continuous
  rating and the thermal margin;
* **goto limits**: the joint's torque limit ≤ the servo's peak torque; its velocity limit ≤ the
  no-load speed; and its acceleration limit, started from rest at the worst gravity pose of a
  deterministic sample of the soft-limit box (plus the named poses), within the peak torque:
  ``|τ_static(q)| + (M_ii(q) + J_rotor·gear²)·a_max`` ≤ ``τ_peak·gear``.

* **a tracked target** (each ``ik.track(frame, target)`` of the behaviour): the daemon's own
  IK for tracking — one damped-least-squares attempt within the soft limits, the DOFs without a
  servo locked — brings the frame to the point from the start-up pose or from a named pose
  (else, with :data:`REACH_RESTARTS` restarts, whether it is reachable at all, and how far out
  of reach it is), and every pose it finds is one the servos hold (the pose rule above).

Each problem is a :class:`Finding` naming the config key path, the joint, the figures needed and
available, the time into a clip, and what to do; the daemon turns it into a config error with
file and line.  Units: SI (N·m, rad/s, °C).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import (
    FrameTask,
    IKOptions,
    IKResult,
    KinematicModel,
    inverse_dynamics,
    mass_matrix,
    solve_ik,
)

from .base import JointLimits
from .tracking import with_joint_bounds

__all__ = [
    "Finding",
    "JointDrive",
    "SampledClip",
    "ServoRating",
    "TrackedTarget",
    "check_clip",
    "check_goto_limits",
    "check_hold",
    "check_rig",
    "check_target",
    "solve_target",
]

KeyPath = tuple[str | int, ...]
Array = npt.NDArray[np.float64]

DEFAULT_STEP = 0.005  # [s] clip sampling (one 200 Hz tick)
DEFAULT_MARGIN = 10.0  # [K] below the derate point for anything held
GRAVITY_SAMPLES = 512  # poses sampled for the worst gravity pose of a goto
REACH_RESTARTS = 60  # IK restarts telling an unreachable target from one the daemon misses


class SampledClip(Protocol):
    """What the check needs of a clip: a keyframe clip, a planned Cartesian clip, a joint
    trajectory — anything sampled on a time grid.  A clip may also offer
    ``describe_time(t) -> str`` (where ``t`` is in its source: the key, the frame's path),
    which the findings then quote."""

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints it drives, in the order of the sampled columns."""
        ...

    @property
    def duration(self) -> float:
        """Length [s]."""
        ...

    def sample_grid(self, t: npt.ArrayLike) -> tuple[Array, Array, Array]:
        """q [rad], q̇ [rad/s], q̈ [rad/s²] (M, joints) at times ``t`` (M,) [s]."""
        ...


@dataclass(frozen=True)
class ServoRating:
    """What one servo model can do, at its output shaft and nominal supply.

    Attributes:
        model: its name as the config spells it (``XL330-M288``).
        stall_torque: [N·m].
        peak_torque: the most it gives without its overload protection counting [N·m].
        continuous_torque: what it may hold indefinitely [N·m].
        no_load_speed: [rad/s].
        torque_constant: k_t [N·m/A].
        resistance: winding resistance R [Ω].
        thermal_resistance: winding to ambient R_th [K/W].
        ambient: [°C].
        rotor_inertia: reflected rotor and gear inertia [kg·m²].
        source: where the continuous rating comes from (maker's figure or assumption).
    """

    model: str
    stall_torque: float
    peak_torque: float
    continuous_torque: float
    no_load_speed: float
    torque_constant: float
    resistance: float
    thermal_resistance: float
    ambient: float
    rotor_inertia: float = 0.0
    source: str = ""

    def steady_temperature(self, torque: float) -> float:
        """Winding temperature [°C] holding ``torque`` [N·m] (I²R against R_th to ambient)."""
        current = abs(torque) / self.torque_constant
        return self.ambient + self.thermal_resistance * self.resistance * current * current

    def available(self, speed: Array) -> Array:
        """The most torque [N·m] it gives at output ``speed`` [rad/s] (≥ 0)."""
        line = self.stall_torque * (1.0 - np.abs(speed) / self.no_load_speed)
        out: Array = np.clip(line, 0.0, self.peak_torque)
        return out


@dataclass(frozen=True)
class JointDrive:
    """One actuated joint and its servo.

    Attributes:
        joint: the joint's name (a DOF of the model).
        rating: its servo's ratings.
        gear_ratio: servo turns per joint turn.
        torque_limit: the joint's configured torque limit [N·m, at the joint].
        velocity_limit: [rad/s, at the joint].
        acceleration_limit: [rad/s², at the joint].
        lower: soft lower limit [rad].
        upper: soft upper limit [rad].
    """

    joint: str
    rating: ServoRating
    gear_ratio: float
    torque_limit: float
    velocity_limit: float
    acceleration_limit: float
    lower: float
    upper: float


@dataclass(frozen=True)
class Finding:
    """One thing the servos cannot do.

    Attributes:
        path: the config key path it is about (``("poses", "rest")``).
        joint: the joint concerned.
        problem: what is needed, what is available, and what to do.
        time: seconds into the clip, for a clip.
    """

    path: KeyPath
    joint: str
    problem: str
    time: float | None = None


@dataclass(frozen=True)
class TrackedTarget:
    """A named point that the behaviour sends a frame to (``ik.track(frame, target)``).

    Attributes:
        frame: the tracked frame of the model.
        name: the target's name.
        point: where, in the world frame [m].
        path: the config key path the finding is about (``("targets", "desk")``).
        use: how the config uses it, for the messages (``"ik.track(head, desk) (luxo.yaml:145)"``).
    """

    frame: str
    name: str
    point: tuple[float, float, float]
    path: KeyPath
    use: str = ""


def _nm(x: float) -> str:
    return f"{x:.2f} N·m" if abs(x) >= 0.095 else f"{x:.3f} N·m"


def _servo_torques(
    drives: Sequence[JointDrive], model: KinematicModel, tau: Array
) -> dict[str, Array]:
    return {d.joint: np.abs(tau[..., model.dof_index(d.joint)]) / d.gear_ratio for d in drives}


def check_hold(
    model: KinematicModel,
    drives: Sequence[JointDrive],
    q: Array,
    path: KeyPath,
    what: str,
    derate_temperature: float,
    margin: float = DEFAULT_MARGIN,
    advice: str = "add a spring, lighten the load or lower the pose",
) -> list[Finding]:
    """Holding ``q`` (a full DOF vector [rad | m]) indefinitely.

    Args:
        what: a prefix naming it in the messages (``"the start-up pose: "``; "" for a
            named pose, whose key path names it).
        advice: what to do when a joint cannot hold it.
    """
    zero = np.zeros(model.n)
    tau = inverse_dynamics(model, q, zero, zero)
    found = []
    for d in drives:
        need = float(abs(tau[model.dof_index(d.joint)]) / d.gear_ratio)
        r = d.rating
        temperature = r.steady_temperature(need)
        if need > r.continuous_torque:
            found.append(
                Finding(
                    path,
                    d.joint,
                    f"{what}{d.joint} needs {_nm(need)} to hold, {r.model} gives "
                    f"{_nm(r.continuous_torque)} continuous [{r.source}] — {advice}",
                )
            )
        elif temperature > derate_temperature - margin:
            found.append(
                Finding(
                    path,
                    d.joint,
                    f"{what}holding it ({_nm(need)}) warms {d.joint}'s {r.model} to "
                    f"{temperature:.0f} °C, less than {margin:g} K below the derate point "
                    f"{derate_temperature:g} °C — {advice}",
                )
            )
    return found


def _clip_states(
    model: KinematicModel, clip: SampledClip, base: Array, step: float
) -> tuple[Array, Array, Array, Array]:
    n_samples = max(2, math.ceil(clip.duration / step) + 1)
    t = np.linspace(0.0, clip.duration, n_samples)
    qc, qdc, qddc = clip.sample_grid(t)
    q = np.tile(base, (len(t), 1))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    for i, name in enumerate(clip.joint_names):
        k = model.dof_index(name)
        q[:, k], qd[:, k], qdd[:, k] = qc[:, i], qdc[:, i], qddc[:, i]
    return t, q, qd, qdd


def _clip_rates(
    clip: SampledClip,
    drives: Sequence[JointDrive],
    model: KinematicModel,
    t: Array,
    q: Array,
    qd: Array,
    qdd: Array,
    path: KeyPath,
    at: Callable[[float], str],
) -> tuple[list[Finding], set[str]]:
    """Each moved joint's sampled position, velocity and acceleration against its soft limits
    and rates (a keyframe clip was checked exactly at load; a sampled clip is checked here)."""
    found: list[Finding] = []
    bad: set[str] = set()
    moved = set(clip.joint_names)
    tol = 1e-9
    for d in drives:
        if d.joint not in moved:
            continue
        k = model.dof_index(d.joint)
        x_q, x_v, x_a = q[:, k], np.abs(qd[:, k]), np.abs(qdd[:, k])
        problem = ""
        i = 0
        outside = (x_q < d.lower - tol) | (x_q > d.upper + tol)
        if np.any(outside):
            i = int(np.argmax(outside))
            problem = (
                f"reaches {x_q[i]:.4g} rad ({math.degrees(x_q[i]):.1f}°), outside its soft "
                f"limits [{math.degrees(d.lower):.1f}°, {math.degrees(d.upper):.1f}°] — keep "
                "the clip within them"
            )
        elif np.any(x_v > d.velocity_limit * (1 + tol)):
            i = int(np.argmax(x_v))
            problem = (
                f"needs {x_v[i]:.4g} rad/s, above its velocity limit {d.velocity_limit:.4g} "
                "rad/s — slow the clip down"
            )
        elif np.any(x_a > d.acceleration_limit * (1 + tol)):
            i = int(np.argmax(x_a))
            problem = (
                f"needs {x_a[i]:.4g} rad/s², above its acceleration limit "
                f"{d.acceleration_limit:.4g} rad/s² — soften its accelerations or slow it down"
            )
        if problem:
            ti = float(t[i])
            found.append(
                Finding(path, d.joint, f"at t = {ti:.2f} s{at(ti)} {d.joint} {problem}", ti)
            )
            bad.add(d.joint)
    return found, bad


def _describer(clip: SampledClip) -> Callable[[float], str]:
    describe = getattr(clip, "describe_time", None)
    if not callable(describe):
        return lambda t: ""

    def at(t: float) -> str:
        text = str(describe(t))
        return f" ({text})" if text else ""

    return at


def check_clip(
    model: KinematicModel,
    drives: Sequence[JointDrive],
    clip: SampledClip,
    base: Array,
    path: KeyPath,
    derate_temperature: float,
    *,
    name: str = "",
    step: float = DEFAULT_STEP,
    margin: float = DEFAULT_MARGIN,
) -> list[Finding]:
    """Playing ``clip`` (the DOFs it does not move at ``base`` [rad | m]) — and, back to back,
    cycling it — then holding its last pose.

    Any sampled clip (:class:`SampledClip`): its joints' positions, velocities and
    accelerations against their soft limits and rates, then the servos' speed and torque.
    A clip with ``describe_time`` (a planned Cartesian clip) has each finding say where in
    its source the time is (the key, the frame's path); one with ``key_at(t)`` has a finding at
    a time name that key's path (``clips.jump.keys[3]``: the key's line when the clip is
    inline, the clip's entry otherwise)."""
    t, q, qd, qdd = _clip_states(model, clip, base, step)
    at = _describer(clip)
    found, bad = _clip_rates(clip, drives, model, t, q, qd, qdd, path, at)
    tau = inverse_dynamics(model, q, qd, qdd)
    need = _servo_torques(drives, model, tau)
    moved = set(clip.joint_names) - bad
    for d in drives:
        if d.joint not in moved:
            continue
        r = d.rating
        k = model.dof_index(d.joint)
        speed = np.abs(qd[:, k]) * d.gear_ratio
        fast = int(np.argmax(speed))
        if speed[fast] > r.no_load_speed:
            found.append(
                Finding(
                    path,
                    d.joint,
                    f"at t = {t[fast]:.2f} s{at(float(t[fast]))} {d.joint} turns its servo at "
                    f"{speed[fast]:.2f} rad/s, faster than {r.model}'s no-load speed "
                    f"{r.no_load_speed:.2f} rad/s — slow the clip down",
                    float(t[fast]),
                )
            )
            continue
        avail = r.available(speed)
        excess = need[d.joint] - avail
        worst = int(np.argmax(excess))
        if excess[worst] > 0.0:
            found.append(
                Finding(
                    path,
                    d.joint,
                    f"at t = {t[worst]:.2f} s{at(float(t[worst]))} {d.joint} needs "
                    f"{_nm(float(need[d.joint][worst]))} at {speed[worst]:.2f} rad/s, "
                    f"{r.model} gives {_nm(float(avail[worst]))} there (peak "
                    f"{_nm(r.peak_torque)}, none at {r.no_load_speed:.2f} rad/s) — slow the "
                    "clip down, soften its accelerations, add a spring or lighten the load",
                    float(t[worst]),
                )
            )
            continue
        rms = float(np.sqrt(np.mean(need[d.joint] ** 2)))
        temperature = r.steady_temperature(rms)
        if rms > r.continuous_torque or temperature > derate_temperature - margin:
            found.append(
                Finding(
                    path,
                    d.joint,
                    f"played back to back, {d.joint} needs {_nm(rms)} RMS, warming "
                    f"{r.model} to {temperature:.0f} °C ({_nm(r.continuous_torque)} "
                    f"continuous; derate {derate_temperature:g} °C less {margin:g} K) — add a "
                    "spring, lighten the load or give the clip a rest at a lighter pose",
                )
            )
    key_at = getattr(clip, "key_at", None)
    if callable(key_at):  # a planned clip: a finding at a time is about the key it leads to
        found = [
            replace(f, path=(*path, "keys", int(key_at(f.time)))) if f.time is not None else f
            for f in found
        ]
    end = q[-1].copy()
    found += check_hold(model, drives, end, path, "at its last pose, ", derate_temperature, margin)
    return found


def _poses_for_gravity(
    model: KinematicModel,
    drives: Sequence[JointDrive],
    base: Array,
    extra: Sequence[Array],
    samples: int,
) -> Array:
    rng = np.random.default_rng(20_11)  # fixed: the check is deterministic
    q = np.tile(base, (samples, 1))
    for d in drives:
        q[:, model.dof_index(d.joint)] = rng.uniform(d.lower, d.upper, samples)
    corners = np.tile(base, (2 * len(drives), 1))
    for i, d in enumerate(drives):  # each joint at either end, the others at base
        k = model.dof_index(d.joint)
        corners[2 * i, k], corners[2 * i + 1, k] = d.lower, d.upper
    rows = [q, corners, *(np.atleast_2d(e) for e in extra), np.atleast_2d(base)]
    return np.concatenate(rows)


def check_goto_limits(
    model: KinematicModel,
    drives: Sequence[JointDrive],
    base: Array,
    poses: Sequence[Array] = (),
    *,
    samples: int = GRAVITY_SAMPLES,
) -> list[Finding]:
    """Each joint's configured torque, velocity and acceleration limits against its servo."""
    found: list[Finding] = []
    q = _poses_for_gravity(model, drives, base, poses, samples)
    zero = np.zeros_like(q)
    static = inverse_dynamics(model, q, zero, zero)
    diag = np.diagonal(mass_matrix(model, q), axis1=-2, axis2=-1)
    for d in drives:
        r = d.rating
        limits = ("joints", d.joint, "limits")
        peak_joint = r.peak_torque * d.gear_ratio
        if d.torque_limit > peak_joint * (1.0 + 1e-9):
            found.append(
                Finding(
                    (*limits, "torque"),
                    d.joint,
                    f"{d.joint}'s torque limit {_nm(d.torque_limit)} is more than {r.model} "
                    f"gives without tripping its overload protection ({_nm(peak_joint)} at the "
                    f"joint) — lower it to at most {_nm(peak_joint)}",
                )
            )
        top = r.no_load_speed / d.gear_ratio
        if d.velocity_limit > top * (1.0 + 1e-9):
            found.append(
                Finding(
                    (*limits, "velocity"),
                    d.joint,
                    f"{d.joint}'s velocity limit {math.degrees(d.velocity_limit):.0f}°/s is "
                    f"above {r.model}'s no-load speed {math.degrees(top):.0f}°/s at the joint "
                    f"— lower it to at most {math.degrees(top):.0f}°/s",
                )
            )
        k = model.dof_index(d.joint)
        inertia = diag[:, k] + r.rotor_inertia * d.gear_ratio**2
        need = np.abs(static[:, k]) + inertia * d.acceleration_limit
        worst = int(np.argmax(need))
        if need[worst] > peak_joint:
            room = max(0.0, (peak_joint - abs(float(static[worst, k]))) / float(inertia[worst]))
            pose = ", ".join(
                f"{x.joint} {math.degrees(q[worst, model.dof_index(x.joint)]):.0f}°" for x in drives
            )
            still = "" if room > 0.0 else " (holding that pose alone takes all of it)"
            found.append(
                Finding(
                    (*limits, "acceleration"),
                    d.joint,
                    f"accelerating {d.joint} at its limit "
                    f"{math.degrees(d.acceleration_limit):.0f}°/s² from rest at the worst "
                    f"gravity pose ({pose}) needs {_nm(float(need[worst]))}, {r.model} gives "
                    f"{_nm(peak_joint)}{still} — lower the acceleration limit to "
                    f"{math.degrees(room):.0f}°/s² "
                    "or less, add a spring or lighten the load",
                )
            )
    return found


def _soft_limited(model: KinematicModel, drives: Sequence[JointDrive]) -> KinematicModel:
    """``model`` with its servo joints narrowed to their soft limits, as the daemon's IK has it."""
    limits = JointLimits.build(
        [d.joint for d in drives],
        [d.lower for d in drives],
        [d.upper for d in drives],
        [max(d.velocity_limit, 1e-9) for d in drives],
        [max(d.acceleration_limit, 1e-9) for d in drives],
    )
    return with_joint_bounds(model, limits)


def _locked(model: KinematicModel, drives: Sequence[JointDrive]) -> tuple[str, ...]:
    driven = {d.joint for d in drives}
    return tuple(n for n in model.dof_names if n not in driven)


def solve_target(
    model: KinematicModel,
    drives: Sequence[JointDrive],
    target: TrackedTarget,
    starts: Mapping[str, Array],
    *,
    restarts: int = 0,
) -> dict[str, IKResult]:
    """The daemon's IK for ``ik.track`` — a position task on ``target.frame``, one attempt
    (plus ``restarts``), within the soft limits of ``drives``, every DOF without a servo locked
    — from each of ``starts`` (name → full DOF vector [rad | m])."""
    ik_model = _soft_limited(model, drives)
    task = FrameTask.position(target.frame, target.point)
    options = IKOptions(locked=_locked(model, drives), restarts=restarts)
    return {name: solve_ik(ik_model, task, q0=q, options=options) for name, q in starts.items()}


def _where(point: tuple[float, float, float]) -> str:
    return "[" + ", ".join(f"{x:.3f}" for x in point) + "] m"


def check_target(
    model: KinematicModel,
    drives: Sequence[JointDrive],
    target: TrackedTarget,
    starts: Mapping[str, Array],
    derate_temperature: float,
    margin: float = DEFAULT_MARGIN,
) -> list[Finding]:
    """Tracking ``target``: reachable by the daemon's IK from one of ``starts`` (name → full
    DOF vector), and every pose the IK finds from them held as a named pose is.

    Raises:
        ValueError: no start.
    """
    if not starts:
        raise ValueError(f"check_target({target.name}): no start pose to solve the IK from")
    use = f"{target.use}: " if target.use else ""
    frame, name = target.frame, target.name
    results = solve_target(model, drives, target, starts)
    reached = {s: r for s, r in results.items() if r.success}
    if not reached:
        first = next(iter(starts.values()))
        (wide,) = solve_target(model, drives, target, {"": first}, restarts=REACH_RESTARTS).values()
        tried = " or ".join(starts)
        if wide.success:
            pose = ", ".join(
                f"{d.joint} {math.degrees(wide.q[model.dof_index(d.joint)]):.0f}°" for d in drives
            )
            problem = (
                f"{use}the daemon's IK (one attempt from where the rig is, within the soft "
                f"limits) does not bring {frame} to {name} {_where(target.point)} from {tried} "
                f"(nearest {min(r.position_error for r in results.values()) * 1000:.1f} mm), "
                f"though it is reachable ({pose}) — add a pose near that to poses: and go there "
                "before tracking, or move the target"
            )
        else:
            problem = (
                f"{use}{frame} cannot reach {name} {_where(target.point)} within the joints' "
                f"soft limits: out of reach by {wide.position_error * 1000:.1f} mm (the nearest "
                f"{frame} gets, best of {wide.attempts} IK attempts) — move the target nearer "
                "or widen the joint limits"
            )
        return [Finding(target.path, frame, problem)]
    found: list[Finding] = []
    held: list[Array] = []
    for start, r in reached.items():
        if any(np.allclose(r.q, q, atol=1e-6) for q in held):
            continue
        held.append(r.q)
        pose = ", ".join(
            f"{d.joint} {math.degrees(r.q[model.dof_index(d.joint)]):.0f}°" for d in drives
        )
        found += check_hold(
            model,
            drives,
            r.q,
            target.path,
            f"{use}tracking {frame} to {name} from {start} ({pose}): ",
            derate_temperature,
            margin,
            "move the target, add a spring or lighten the load",
        )
    return found


def check_rig(
    model: KinematicModel,
    drives: Sequence[JointDrive],
    *,
    start: Array,
    poses: Mapping[str, Mapping[str, float]],
    clips: Mapping[str, SampledClip],
    derate_temperature: float,
    park: Mapping[str, float] | None = None,
    park_held: bool = False,
    targets: Sequence[TrackedTarget] = (),
    margin: float = DEFAULT_MARGIN,
    step: float = DEFAULT_STEP,
) -> list[Finding]:
    """Everything of one rig: the start-up pose, each named pose, each clip, the park pose,
    each tracked target (from the start-up pose and from each named pose) and the goto limits.

    Args:
        start: the full DOF vector the rig starts at and holds when left alone [rad | m]; the
            DOFs a pose or clip does not name stay there.
        poses: named poses, joint → position.
        clips: clips by name.
        park: the shutdown park pose; held indefinitely when ``park_held`` (``then: hold``),
            else only on the way to torque-off (peak torque).
        targets: the points the behaviour tracks frames to.
    """

    def full(pose: Mapping[str, float]) -> Array:
        q: Array = np.array(start, dtype=np.float64)
        for name, x in pose.items():
            q[model.dof_index(name)] = x
        return q

    found = check_hold(
        model,
        drives,
        start,
        ("joints",),
        "the start-up pose (every joint at its home:): ",
        derate_temperature,
        margin,
        "add a spring, lighten the load or give the joints a lighter home:",
    )
    for name, pose in poses.items():
        found += check_hold(
            model, drives, full(pose), ("poses", name), "", derate_temperature, margin
        )
    for name, clip in clips.items():
        found += check_clip(
            model, drives, clip, start, ("clips", name), derate_temperature,
            name=name, step=step, margin=margin,
        )  # fmt: skip
    if park:
        q = full(park)
        if park_held:
            found += check_hold(
                model, drives, q, ("shutdown", "park"), "held after shutdown (then: hold): ",
                derate_temperature, margin,
            )  # fmt: skip
        else:
            zero = np.zeros(model.n)
            tau = inverse_dynamics(model, q, zero, zero)
            for d in drives:
                need = float(abs(tau[model.dof_index(d.joint)]) / d.gear_ratio)
                if need > d.rating.peak_torque:
                    found.append(
                        Finding(
                            ("shutdown", "park"),
                            d.joint,
                            f"{d.joint} needs {_nm(need)} there, "
                            f"{d.rating.model} gives {_nm(d.rating.peak_torque)} at most — "
                            "choose a park pose nearer the rig's rest on its stops",
                        )
                    )
    starts = {"the start-up pose": start, **{f"poses.{n}": full(p) for n, p in poses.items()}}
    for target in targets:
        found += check_target(model, drives, target, starts, derate_temperature, margin)
    extra = [full(p) for p in poses.values()]
    found += check_goto_limits(model, drives, start, extra)
    return found
