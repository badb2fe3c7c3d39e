"""The feasibility check on planned and sampled clips: torque, speed and the joints' rates.

Oracles: the scalar inverse dynamics (RNEA of one state, a different code path from the
check's batch RNEA) at the time the finding names, for the torque; a sine clip's closed-form
peak speed ``A·ω`` and acceleration ``A·ω²`` for the sampled rate checks; the planned clip's
own keys for where a finding is in its source.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.local import inverse_dynamics
from motiond.controllers.motion.cartesian import PlannedClip
from motiond.controllers.motion.clip_format import load_clip_text
from motiond.controllers.motion.feasibility import (
    JointDrive,
    ServoRating,
    check_clip,
)
from motiond.daemon.behaviour import home_pose, joint_limits, load_behaviour
from motiond.daemon.feasibility import joint_drives
from motiond.daemon.rig_loader import load_rig_file

LUXO = Path(__file__).resolve().parents[3] / "configs" / "luxo.yaml"

SWING = """
clip: swing
joints: [base_yaw, shoulder, elbow, head]
angle_unit: deg
keys:
  - pose: {base_yaw: 0, shoulder: 20, elbow: 50, head: -30}
  - after: 0.6 s
    frames: {head: {shift: [40 mm, 0, -30 mm]}}
  - after: 0.6 s
    frames: {head: {shift: [-40 mm, 0, 30 mm]}}
"""


def weaker(drive: JointDrive, peak: float) -> JointDrive:
    r = drive.rating
    rating = ServoRating(
        r.model, peak * 1.2, peak, min(r.continuous_torque, peak), r.no_load_speed,
        r.torque_constant, r.resistance, r.thermal_resistance, r.ambient, r.rotor_inertia,
        r.source,
    )  # fmt: skip
    return JointDrive(
        drive.joint, rating, drive.gear_ratio, drive.torque_limit, drive.velocity_limit,
        drive.acceleration_limit, drive.lower, drive.upper,
    )  # fmt: skip


def test_a_planned_path_needing_more_torque_is_refused_with_time_key_and_figure() -> None:
    """The lamp's elbow on a servo giving only 60 % of what the swing needs at its worst:
    refused at that time, naming the key and the head's path, with the torque the scalar
    inverse dynamics gives there."""
    rig = load_rig_file(LUXO)
    model = load_behaviour(rig).model
    assert model is not None
    base = home_pose(rig, model)
    clip = load_clip_text(SWING, "swing.yaml", joint_limits(rig), model=model, base=base)
    assert isinstance(clip, PlannedClip)
    drives = joint_drives(rig)
    assert not check_clip(model, drives, clip, base, ("clips", "swing"), 80.0)
    t = np.arange(0.0, clip.duration + 1e-9, 0.005)
    q, qd, qdd = clip.sample_grid(t)
    k = model.dof_index("elbow")
    elbow = next(d for d in drives if d.joint == "elbow")

    def need(i: int) -> float:
        full = base.copy()
        full_v, full_a = np.zeros(model.n), np.zeros(model.n)
        for c, name in enumerate(clip.joint_names):
            full[model.dof_index(name)] = q[i, c]
            full_v[model.dof_index(name)] = qd[i, c]
            full_a[model.dof_index(name)] = qdd[i, c]
        return abs(float(inverse_dynamics(model, full, full_v, full_a)[k])) / elbow.gear_ratio

    peak = max(need(i) for i in range(t.size))
    weak = [weaker(d, 0.6 * peak) if d.joint == "elbow" else d for d in drives]
    found = [f for f in check_clip(model, weak, clip, base, ("clips", "swing"), 80.0) if f.time]
    f = found[0]
    assert f.joint == "elbow"
    assert f.time is not None
    m = re.search(r"at t = ([\d.]+) s \(on the way to key (\d) \(swing\.yaml:(\d+)\), the path "
                  r"of head\) elbow needs ([\d.]+) N·m", f.problem)  # fmt: skip
    assert m is not None, f.problem
    i = round(f.time / 0.005)
    assert float(m.group(4)) == pytest.approx(need(i), abs=0.006)
    key = 1 if f.time <= 0.6 else 2
    assert int(m.group(2)) == key
    assert f.path == ("clips", "swing", "keys", key)  # the daemon's error: that key's line
    assert int(m.group(3)) == (7 if key == 1 else 9)


class Sine:
    """``A·sin(ω t)`` on one joint: a sampled clip that is not a keyframe clip."""

    def __init__(self, joint: str, amplitude: float, omega: float, duration: float) -> None:
        self.joint_names = (joint,)
        self.duration = duration
        self.a, self.w = amplitude, omega

    def sample_grid(
        self, t: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        tt = np.asarray(t, dtype=np.float64)[:, None]
        s, c = np.sin(self.w * tt), np.cos(self.w * tt)
        return self.a * s, self.a * self.w * c, -self.a * self.w**2 * s


@pytest.mark.parametrize(
    ("amplitude", "omega", "what"),
    [(0.3, 30.0, "velocity"), (0.05, 40.0, "acceleration"), (2.0, 1.0, "position")],
)
def test_a_sampled_clip_is_held_to_the_joints_rates_and_soft_limits(
    amplitude: float, omega: float, what: str
) -> None:
    rig = load_rig_file(LUXO)
    model = load_behaviour(rig).model
    assert model is not None
    drives = joint_drives(rig)
    d = next(x for x in drives if x.joint == "shoulder")
    clip = Sine("shoulder", amplitude, omega, 2 * math.pi / omega)
    found = check_clip(model, drives, clip, home_pose(rig, model), ("clips", "sine"), 80.0)
    f = found[0]
    assert f.joint == "shoulder"
    assert f.time is not None
    if what == "velocity":
        assert amplitude * omega > d.velocity_limit
        m = re.search(r"needs ([\d.]+) rad/s, above its velocity limit", f.problem)
        assert m is not None, f.problem
        assert float(m.group(1)) == pytest.approx(amplitude * omega, rel=1e-3)
    elif what == "acceleration":
        assert amplitude * omega < d.velocity_limit < amplitude * omega**2
        m = re.search(r"needs ([\d.]+) rad/s², above its acceleration limit", f.problem)
        assert m is not None, f.problem
        assert float(m.group(1)) == pytest.approx(amplitude * omega**2, rel=1e-3)
    else:
        assert "outside its soft limits" in f.problem
        x = amplitude * math.sin(omega * f.time)
        assert x > d.upper
        # the first sample past the limit (5 ms steps)
        assert amplitude * math.sin(omega * (f.time - 0.005)) <= d.upper


DOCS_JUMP = """
clip: jump
description: Luxo's JUMP — crouch, spring with the base leaving the desk, land, settle
joints: [base_z, base_yaw, shoulder, elbow, head]
angle_unit: deg
keys:
  - pose: {base_z: 0, base_yaw: 0, shoulder: 20, elbow: 50, head: -30}   # rest
  - after: 0.6 s                                   # crouch
    frames: {head: {shift: [0, 0, -30 mm]}}
    pose: {head: -50}
  - after: 0.4 s                                   # spring
    frames: {head: {shift: [10 mm, 0, 90 mm]}}
    pose: {base_z: 50 mm, head: 0}
  - after: 0.5 s                                   # land
    frames: {head: {shift: [-10 mm, 0, -80 mm]}}
    pose: {base_z: 0, head: -45}
  - after: 1.1 s                                   # settle
    frames: {head: {position: [0.192257, 0, 0.222257]}}
    pose: {head: -30}
"""


@pytest.mark.parametrize("config", ["luxo", "luxo-feetech"])
def test_the_jump_of_the_docs_passes_the_check_on_both_lamps(config: str) -> None:
    """docs/motion.md's step-by-step JUMP, as a clip of each Luxo config: planned at load,
    within every limit, no finding; its variants in the docs are refused as they say."""
    from motiond.daemon.feasibility import findings
    from motiond.daemon.rig_loader import load_rig

    path = LUXO.with_name(f"{config}.yaml")
    inline = "\n".join("    " + line for line in DOCS_JUMP.strip().splitlines())
    text = path.read_text(encoding="utf-8")
    assert "\nclips:\n" in text
    text = text.replace("\nclips:\n", "\nclips:\n  docs_jump:\n" + inline + "\n", 1)
    rig = load_rig(text, str(path))
    behaviour = load_behaviour(rig)
    clip = behaviour.clips["docs_jump"]
    assert isinstance(clip, PlannedClip)
    assert clip.joint_names == ("base_yaw", "shoulder", "elbow", "head")
    assert clip.trajectory.positions[:, 0].max() == pytest.approx(0.05)  # base_z, not played
    assert findings(rig, behaviour) == []
    model = behaviour.model
    assert model is not None
    limits, base = joint_limits(rig), home_pose(rig, model)
    far = DOCS_JUMP.replace("shift: [10 mm, 0, 90 mm]", "shift: [10 mm, 0, 120 mm]")
    # the standing lamp's head at rest: 0.15·(sin 20° + sin 70°) out, as much above the
    # shoulder; at the spring 10 mm further out and 40 mm higher relative to the risen base
    # (−30 + 120 − 50 mm), past the arm's 300 mm by the difference
    rest = 0.15 * (math.sin(math.radians(20)) + math.sin(math.radians(70)))
    out_by = (math.hypot(rest + 0.010, rest + 0.040) - 0.30) * 1000.0
    with pytest.raises(ConfigError, match=r"out of reach by up to ([\d.]+) mm") as err:
        load_clip_text(far, "jump.yaml", limits, model=model, base=base)
    m = re.search(r"out of reach by up to ([\d.]+) mm at t = 1\.000 s", err.value.problem)
    assert m is not None, err.value.problem
    assert float(m.group(1)) == pytest.approx(out_by, abs=0.05)
    fast = DOCS_JUMP.replace("after: 0.4 s", "after: 0.2 s")
    with pytest.raises(ConfigError, match=r"joint \w+ reaches [\d.]+ rad/s, above its velocity"):
        load_clip_text(fast, "jump.yaml", limits, model=model, base=base)
