"""The planner's job for a taught motion: its samples simplified into the keys of a clip file.

Runs in the planner's worker (:mod:`motiond.daemon.planner`), never on the tick: the keys are
chosen by :func:`motiond.controllers.motion.keyframes.simplify` against the joints' limits,
written as a clip file (:func:`~motiond.controllers.motion.keyframes.clip_yaml`), and that
*text* is then planned and checked exactly as a clip sent with ``POST /v1/clip`` is
(:func:`motiond.daemon.plan_jobs.clip_text`: the clip loader, the joints' rates, the servos'
speed, torque and temperature along it).  So the clip shown — and replayed by ``POST /v1/start``
— is the file's, and its deviation from the samples is measured on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from motiond.controllers.local import KinematicModel
from motiond.controllers.motion.base import JointLimits, MotionError
from motiond.controllers.motion.clip import KeyframeClip
from motiond.controllers.motion.clip_format import plan_clip_text
from motiond.controllers.motion.feasibility import JointDrive
from motiond.controllers.motion.keyframes import clip_yaml, simplify
from motiond.daemon.loop_state import FloatArray
from motiond.daemon.planner import Planned
from motiond.daemon.service import MAX_CLIP_TEXT

__all__ = ["taught_clip"]


def taught_clip(
    names: Sequence[str],
    times: FloatArray,
    samples: FloatArray,
    tolerance: FloatArray,
    limits: JointLimits,
    name: str,
    rate: float,
    model: KinematicModel | None,
    base: FloatArray | None,
    drives: tuple[JointDrive, ...],
    derate_temperature: float,
) -> Planned:
    """The clip of a taught motion and its figures.

    Args:
        names: the taught joints (the columns of ``samples``).
        times: the sample times [s] (loop time).
        samples: (samples, joints) measured positions [rad or m].
        tolerance: per joint, the largest deviation allowed [rad or m].
        limits: the rig's joints' limits.
        name: the clip's name.
        rate: the recording rate [Hz] (for the file's description).
        model, base, drives, derate_temperature: the rig's model, its DOFs where the clip
            does not move them, the joints' drives and the derating temperature — the servo
            check of :func:`~motiond.daemon.plan_jobs.clip_text`; ``model`` None (a rig without
            kinematics): the joints' limits only.

    Raises:
        MotionError: no clip within the tolerance and the limits (the taught motion too fast
            for them), a clip too long to be sent back, or one the servo check refuses.
    """
    keys = simplify(names, times, samples, tolerance, limits=limits, name=name)
    worst = ", ".join(
        f"{j} {math.degrees(float(d)):.3g}°" for j, d in zip(names, keys.max_deviation, strict=True)
    )
    text = clip_yaml(
        keys,
        f"taught by hand: {keys.samples} samples at {rate:.4g} Hz, {keys.keys} keys, "
        f"deviating at most {worst}",
    )
    if len(text) > MAX_CLIP_TEXT:
        raise MotionError(
            f"clip {name}: {keys.keys} keys make {len(text)} characters, more than a clip "
            f"sent back to the daemon may have ({MAX_CLIP_TEXT}); stop with a larger tolerance"
            " or teach the motion in parts"
        )
    file = f"{name}.yaml"
    if model is not None and base is not None:
        from motiond.daemon.plan_jobs import clip_text  # the planner's own path for a clip

        planned = clip_text(text, file, model, limits, base, drives, derate_temperature, 1.0)
        assert isinstance(planned.motion, KeyframeClip)
        clip = planned.motion
    else:
        clip = plan_clip_text(text, f"<api>/{file}", None, limits)
    replayed = clip.sample_grid(times - times[0])[0]
    deviation = np.max(np.abs(replayed - samples), axis=0)
    figures = {
        "planner": "teach",
        "clip": name,
        "file": file,
        "text": text,
        "joints": list(names),
        "samples": keys.samples,
        "keys": keys.keys,
        "rate": rate,
        "duration": clip.duration,
        "tolerance": dict(zip(names, keys.tolerance.tolist(), strict=True)),
        "max_deviation": dict(zip(names, deviation.tolist(), strict=True)),
    }
    return Planned(clip, figures)
