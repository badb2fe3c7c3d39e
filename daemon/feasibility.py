"""The load-time feasibility check of a rig config: its servos can hold every pose, play every
clip and honour every goto limit it names (:mod:`motiond.controllers.motion.feasibility`).

The points the behaviour tracks frames to (``ik.track(frame, target)`` in ``behaviour:``) are
checked too: a target name that ``targets:`` lacks is refused at the transition's line, and
each used target must be reachable by the daemon's IK and holdable, refused at its line in
``targets:``.

The ratings come from the one motor table the simulator's motor model reads
(``sim_backend/tables/motors.json`` through :func:`motiond.sim_backend.motor.motor_params`), so a
config this check passes is one the simulated servos hold without overload or overheating.  A
servo model without a rating there cannot be checked: that is a config error too (and the
simulator could not run it either).  The first finding becomes a :class:`ConfigError` with the
file and line of the key it is about; the others are listed after it.
"""

from __future__ import annotations

import difflib
import re

import numpy as np

from motiond.controllers.config_source import ConfigError, format_key_path
from motiond.controllers.motion.base import JointLimits
from motiond.controllers.motion.cartesian import PlannedClip
from motiond.controllers.motion.clip import KeyframeClip
from motiond.controllers.motion.clip_format import plan_clip_text
from motiond.controllers.motion.feasibility import (
    Finding,
    JointDrive,
    ServoRating,
    TrackedTarget,
    check_clip,
    check_rig,
)
from motiond.daemon.behaviour import (
    RigBehaviour,
    home_pose,
    joint_limits,
    load_behaviour,
)
from motiond.daemon.rig_config import RigConfig
from motiond.sim_backend.models import SUPPORTED_MODELS, UnknownModel, model_info
from motiond.sim_backend.motor import motor_params

__all__ = [
    "check_feasibility",
    "findings",
    "joint_drives",
    "plan_checked_clip",
    "servo_rating",
    "tracked_targets",
    "validate_rig",
]

_RATED = ", ".join(n.upper().replace("_", "-") for n in SUPPORTED_MODELS)


def servo_rating(model: str) -> ServoRating:
    """The ratings of servo ``model`` (as the config spells it) from the motor table.

    Raises:
        KeyError: no rating for it (the message names the rated models).
    """
    try:
        name = model_info(model).name
    except UnknownModel:
        raise KeyError(model) from None
    m = motor_params(name)
    return ServoRating(
        model=model,
        stall_torque=m.stall_torque,
        peak_torque=m.peak_torque,
        continuous_torque=m.continuous_torque,
        no_load_speed=m.no_load_speed,
        torque_constant=m.kt,
        resistance=m.resistance,
        thermal_resistance=m.thermal_resistance,
        ambient=m.ambient,
        rotor_inertia=m.inertia,
        source=m.continuous_source,
    )


def joint_drives(rig: RigConfig) -> list[JointDrive]:
    """Each actuated joint with its servo's ratings and the joint's limits.

    Raises:
        ConfigError: at the servo's model, for a model the motor table has no ratings for.
    """
    drives = []
    for j in rig.actuated():
        assert j.servo is not None
        model = rig.servos[j.servo].model
        try:
            rating = servo_rating(model)
        except KeyError:
            close = difflib.get_close_matches(model.upper(), _RATED.split(", "), n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            raise rig.document.error(
                ("servos", j.servo, "model"),
                f"no ratings for {model!r} in the motor table (sim_backend/tables/motors.json: "
                f"{_RATED}), so the load check cannot tell whether it holds the rig and the "
                f"simulator cannot run it — {hint}use a rated model or add its stall torque, "
                "stall current, no-load speed and continuous torque to the table",
            ) from None
        drives.append(
            JointDrive(
                j.name,
                rating,
                j.gear_ratio,
                j.limits.torque,
                j.limits.velocity,
                j.limits.acceleration,
                j.soft_lower,
                j.soft_upper,
            )
        )
    return drives


_TRACK = re.compile(r"\bik\.track\(\s*([\w.]+)\s*,\s*([\w.]+)\s*\)")


def tracked_targets(rig: RigConfig, behaviour: RigBehaviour) -> list[TrackedTarget]:
    """The (frame, target) pairs of the behaviour's ``ik.track`` commands, in declaration order.

    An argument written as a name is that frame or target; one held in a variable (an
    enumeration) could be any: then every frame the network may track is paired with every
    ``targets:`` entry.

    Raises:
        ConfigError: at the transition's line, for a target name ``targets:`` lacks.
    """
    network = behaviour.network
    if network is None or behaviour.model is None:
        return []
    pairs: dict[tuple[str, str], str] = {}
    for t in network.transitions:
        for c in t.commands:
            if c.name != "ik.track" or len(c.args) != 2:
                continue
            frame, name = (str(a(network.initial_memory)) for a in c.args)
            where = f"{rig.file}:{t.span.line}"
            written = _TRACK.search(t.text)
            if written is None or written.groups() != (frame, name):
                for f in sorted(network.frames_tracked):
                    for n in behaviour.targets:
                        pairs.setdefault((f, n), f"ik.track({f}, {n}) ({where})")
                continue
            if name not in behaviour.targets:
                close = difflib.get_close_matches(name, list(behaviour.targets), n=1)
                hint = f"did you mean {close[0]}? " if close else ""
                raise ConfigError(
                    rig.file,
                    t.span.line,
                    "behaviour",
                    f"{t.text}: no target {name!r} in targets: "
                    f"({', '.join(behaviour.targets) or 'none'}) — {hint}add it to targets: "
                    "as [x, y, z] in the world frame",
                )
            pairs.setdefault((frame, name), f"ik.track({frame}, {name}) ({where})")
    return [
        TrackedTarget(frame, name, behaviour.targets[name], ("targets", name), use)
        for (frame, name), use in pairs.items()
    ]


def findings(rig: RigConfig, behaviour: RigBehaviour | None = None) -> list[Finding]:
    """Everything ``rig``'s servos cannot do (empty: feasible); no kinematics → nothing to check."""
    loaded = behaviour if behaviour is not None else load_behaviour(rig)
    model = loaded.model
    drives = joint_drives(rig)
    if model is None:
        return []
    start = np.zeros(model.n)
    for name, joint in rig.joints.items():
        start[model.dof_index(name)] = joint.home
    return check_rig(
        model,
        drives,
        start=start,
        poses=loaded.poses,
        clips=loaded.clips,
        derate_temperature=rig.safety.temperature_derate,
        park=rig.shutdown.park,
        park_held=rig.shutdown.then == "hold",
        targets=tracked_targets(rig, loaded),
    )


def check_feasibility(rig: RigConfig, behaviour: RigBehaviour | None = None) -> None:
    """Raise a :class:`ConfigError` (file:line of the first finding, the others listed) when
    ``rig``'s servos cannot do what the config asks."""
    found = findings(rig, behaviour)
    if not found:
        return
    first = found[0]
    problem = first.problem
    if len(found) > 1:
        problem += f"\n  and {len(found) - 1} more:\n" + "\n".join(
            f"  {_where(rig, f)}: {format_key_path(f.path)}: {f.problem}" for f in found[1:]
        )
    raise _error(rig, first, problem)


def _where(rig: RigConfig, f: Finding) -> str:
    span = rig.document.where(f.path)
    return f"{rig.file}:{span.line}" if span.line else rig.file


def _error(rig: RigConfig, f: Finding, problem: str) -> ConfigError:
    return rig.document.error(f.path, problem)


def validate_rig(rig: RigConfig) -> None:
    """``check_sections`` hook of the rig loader for the daemon and ``check-config``: the
    delegated sections load and check, and the servos can do what they ask.  The sections are
    loaded once for both (the Cartesian clips are planned once)."""
    check_feasibility(rig, load_behaviour(rig))


def plan_checked_clip(
    rig: RigConfig,
    behaviour: RigBehaviour,
    text: str,
    source_name: str,
    *,
    limits: JointLimits | None = None,
) -> KeyframeClip:
    """A clip sent through the API, made ready to play exactly as the config's clips are: parsed
    (a clip YAML, or a joint trajectory CSV when ``source_name`` ends in ``.csv``), planned (a
    Cartesian clip by IK at every sample, on ``behaviour.model`` with its payloads, the DOFs it
    does not move at the joints' home), checked against the joints' limits and then the
    servos' torque, speed and temperature (:func:`check_clip`).  Pure computation, ~10–50 ms
    per second of a Cartesian clip: call it off the control tick.

    Args:
        rig: the running rig's config.
        behaviour: its loaded sections (the kinematics).
        text: the clip's text.
        source_name: the name errors give as the file (``"api:jump.yaml"``).
        limits: the joints' limits in force (default the config's soft limits; pass the
            narrowed ones after bring-up adopted the servos' own).

    Raises:
        ConfigError: ``source_name:line: key: problem`` — the first thing the servos cannot do,
            at the line of the key for a planned clip, the others listed after it.
    """
    model = behaviour.model
    base = home_pose(rig, model) if model is not None else None
    lim = limits if limits is not None else joint_limits(rig)
    clip = plan_clip_text(text, source_name, model, lim, base)
    if model is None or base is None:
        return clip  # no kinematics: no dynamics to check (the limits were)
    found = check_clip(
        model, joint_drives(rig), clip, base, (), rig.safety.temperature_derate, name=clip.name
    )
    if not found:
        return clip
    first, line = found[0], _clip_line(clip, found[0])
    problem = first.problem
    if len(found) > 1:
        problem += f"\n  and {len(found) - 1} more:\n" + "\n".join(
            f"  {format_key_path(f.path)}: {f.problem}" for f in found[1:]
        )
    raise ConfigError(source_name, line, format_key_path(first.path), problem)


def _clip_line(clip: KeyframeClip, f: Finding) -> int:
    """The line of the key a finding of a planned clip is about (0 when unknown)."""
    if isinstance(clip, PlannedClip) and len(f.path) == 2 and f.path[0] == "keys":
        k = f.path[1]
        sources = clip.spec.key_sources
        if isinstance(k, int) and k < len(sources) and ":" in sources[k]:
            tail = sources[k].rsplit(":", 1)[1]
            return int(tail) if tail.isdigit() else 0
    return 0
