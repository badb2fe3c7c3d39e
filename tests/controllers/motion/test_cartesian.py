"""Cartesian keyframe clips (AUTO_GEN) on the rigs' own kinematics and limits.

Oracles, independent of the planner: the keyframe path evaluated here in closed form (the
smoothstep ``10u³ − 15u⁴ + 6u⁵``, straight lines; scipy's ``Slerp`` for orientation, scipy's
clamped ``CubicSpline`` for a cubic run), the batch forward kinematics (the planner's IK and
start pose use the scalar kinematics), the geometry of Luxo's arm (two 150 mm links: a point
farther than 300 mm from the shoulder is out of reach by the difference), and central finite
differences of the planned samples for their speeds.
Stated tolerances: FK of the planned trajectory on its path within 1 µm at every sample (the
plan's IK tolerance is 0.1 µm) and within 20 µm between samples (the spline's error).
"""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp

from motiond.controllers.config_source import ConfigError
from motiond.controllers.local import KinematicModel, forward_kinematics, frame_poses
from motiond.controllers.motion import JointLimits, KeyframeClip
from motiond.controllers.motion.cartesian import PlannedClip
from motiond.controllers.motion.clip_format import builtin_clip_text, load_clip_text
from motiond.daemon.behaviour import home_pose, joint_limits, load_behaviour
from motiond.daemon.rig_loader import load_rig_file

CONFIGS = Path(__file__).resolve().parents[3] / "configs"
AT_SAMPLES = 1e-6  # [m] FK of the plan vs the path at the plan's samples
BETWEEN = 2e-5  # [m] ... at the midpoints between samples


class Rig:
    """A bundled rig's kinematics, soft limits and home pose."""

    def __init__(self, name: str) -> None:
        rig = load_rig_file(CONFIGS / f"{name}.yaml")
        model = load_behaviour(rig).model
        assert model is not None
        self.model: KinematicModel = model
        self.limits: JointLimits = joint_limits(rig)
        self.base = home_pose(rig, model)

    def plan(self, text: str, file: str = "clip.yaml") -> KeyframeClip:
        return load_clip_text(text, file, self.limits, model=self.model, base=self.base)

    def full(self, names: tuple[str, ...], q: np.ndarray) -> np.ndarray:
        out = np.tile(self.base, (q.shape[0], 1))
        for i, n in enumerate(names):
            out[:, self.model.dof_index(n)] = q[:, i]
        return out

    def fk(self, names: tuple[str, ...], q: np.ndarray, frame: str) -> np.ndarray:
        """World ← frame (M, 4, 4) by the batch kinematics."""
        T = frame_poses(self.model, forward_kinematics(self.model, self.full(names, q)))
        out: np.ndarray = np.asarray(T[:, self.model.frame_names.index(frame)])
        return out


@pytest.fixture(scope="module")
def luxo() -> Rig:
    return Rig("luxo")


@pytest.fixture(scope="module")
def arm() -> Rig:
    return Rig("arm")


def smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    out: np.ndarray = u**3 * (10 - 15 * u + 6 * u**2)
    return out


def rest(rig: Rig, pose: dict[str, float], frame: str) -> np.ndarray:
    names = tuple(pose)
    q = np.radians([[pose[n] for n in names]])
    out: np.ndarray = rig.fk(names, q, frame)[0]
    return out


LUXO_REST = {"base_yaw": 0.0, "shoulder": 20.0, "elbow": 50.0, "head": -30.0}

HEAD_PATH = """
clip: path
joints: [base_yaw, shoulder, elbow, head]
angle_unit: deg
keys:
  - pose: {base_yaw: 0, shoulder: 20, elbow: 50, head: -30}
  - after: 0.8 s
    frames: {head: {shift: [20 mm, 30 mm, -40 mm]}}
    pose: {head: -10}
  - after: 0.6 s
    frames: {head: {position: [0.15, -0.02, 0.20]}}
  - after: 0.9 s
    frames: {head: {shift: [0.02, 0, -0.02]}}
    pose: {head: -30}
"""


def head_path_oracle(rig: Rig, t: np.ndarray) -> np.ndarray:
    p0 = rest(rig, LUXO_REST, "head")[:3, 3]
    p1 = p0 + np.array([0.02, 0.03, -0.04])
    p2 = np.array([0.15, -0.02, 0.20])
    p3 = p2 + np.array([0.02, 0.0, -0.02])
    keys = [(0.0, p0), (0.8, p1), (1.4, p2), (2.3, p3)]
    out = np.empty((t.size, 3))
    for (ta, pa), (tb, pb) in itertools.pairwise(keys):
        m = (t >= ta) & (t <= tb)
        out[m] = pa + (pb - pa) * smoothstep((t[m] - ta) / (tb - ta))[:, None]
    return out


def test_fk_of_the_planned_trajectory_follows_the_keyframe_path(luxo: Rig) -> None:
    clip = luxo.plan(HEAD_PATH)
    assert isinstance(clip, PlannedClip)
    assert clip.joint_names == ("base_yaw", "shoulder", "elbow", "head")
    t = clip.times
    assert np.max(np.diff(t)) <= 0.01 + 1e-12  # the stated step
    for key_time in (0.0, 0.8, 1.4, 2.3):
        assert np.min(np.abs(t - key_time)) < 1e-12  # keys are samples
    q = clip.sample_grid(t)[0]
    err = np.linalg.norm(
        luxo.fk(clip.joint_names, q, "head")[:, :3, 3] - head_path_oracle(luxo, t), axis=1
    )
    assert err.max() < AT_SAMPLES, err.max()
    mid = 0.5 * (t[1:] + t[:-1])
    q_mid = clip.sample_grid(mid)[0]
    err_mid = np.linalg.norm(
        luxo.fk(clip.joint_names, q_mid, "head")[:, :3, 3] - head_path_oracle(luxo, mid), axis=1
    )
    assert err_mid.max() < BETWEEN, err_mid.max()


def test_a_joint_keyed_in_a_cartesian_clip_follows_its_own_interpolation(luxo: Rig) -> None:
    clip = luxo.plan(HEAD_PATH)
    t = np.linspace(0.0, clip.duration, 777)
    head = clip.sample_grid(t)[0][:, 3]
    keys = [(0.0, -30.0), (0.8, -10.0), (1.4, -10.0), (2.3, -30.0)]
    want = np.empty_like(t)
    for (ta, a), (tb, b) in itertools.pairwise(keys):
        m = (t >= ta) & (t <= tb)
        want[m] = a + (b - a) * smoothstep((t[m] - ta) / (tb - ta))
    # the spline through the 10 ms samples of the smoothstep: within 1e-4° of it
    assert np.max(np.abs(np.degrees(head) - want)) < 1e-4


def test_the_planned_trajectory_is_continuous_and_within_every_limit(luxo: Rig) -> None:
    clip = luxo.plan(HEAD_PATH)
    lim = luxo.limits.subset(clip.joint_names)
    t = np.linspace(0.0, clip.duration, 4601)  # 0.5 ms
    q, qd, qdd = clip.sample_grid(t)
    assert np.all(q >= lim.lower - 1e-9)
    assert np.all(q <= lim.upper + 1e-9)
    assert np.all(np.abs(qd) <= lim.velocity)
    assert np.all(np.abs(qdd) <= lim.acceleration)
    # no jumps: a step of 0.5 ms moves no joint more than its speed allows
    assert np.all(np.abs(np.diff(q, axis=0)) <= lim.velocity * 0.5e-3 * 1.001)
    # the velocity is the derivative of the position (C¹): central differences agree
    fd = (q[2:] - q[:-2]) / (t[2:] - t[:-2])[:, None]
    assert np.max(np.abs(fd - qd[1:-1])) < 1e-3
    # at rest at both ends, so BlendIn and Looped can join it
    assert np.allclose(qd[[0, -1]], 0.0, atol=1e-12)


def test_slerp_of_the_tool_orientation_on_the_arm(arm: Rig) -> None:
    """The tool's orientation keyed alone: the plan's FK equals scipy's Slerp between the
    keys, at the min_jerk timing on one segment and linear timing on the next."""
    text = """
clip: turn
joints: [waist, shoulder, elbow, wrist_pitch, wrist_roll]
angle_unit: deg
keys:
  - pose: {waist: 0, shoulder: -20, elbow: 60, wrist_pitch: -30, wrist_roll: 0}
  - after: 1.2 s
    frames: {tool: {orientation: {axis: [0.3, 0.5, 1], angle: 40}}}
  - after: 1.0 s
    frames: {tool: {orientation: {rpy: [10, -20, 30]}}}
    interpolation: linear
"""
    pose = {"waist": 0.0, "shoulder": -20.0, "elbow": 60.0, "wrist_pitch": -30.0, "wrist_roll": 0.0}
    start = Rotation.from_matrix(rest(arm, pose, "tool")[:3, :3])
    k1 = Rotation.from_rotvec(math.radians(40) * np.array([0.3, 0.5, 1]) / math.sqrt(1.34))
    k2 = Rotation.from_euler("xyz", [10, -20, 30], degrees=True)  # fixed axes: Rz·Ry·Rx
    # A linear segment ends at speed: the corner at the last key is a velocity step, which
    # the joints' acceleration limits refuse (with a hint); the path itself is planned
    # without the rate limits.
    with pytest.raises(ConfigError, match="key 2 is a corner of a linear segment"):
        arm.plan(text)
    clip = load_clip_text(text, "turn.yaml", None, model=arm.model, base=arm.base)
    t = clip.times
    R = Rotation.from_matrix(arm.fk(clip.joint_names, clip.sample_grid(t)[0], "tool")[:, :3, :3])
    first = t <= 1.2
    want_1 = Slerp([0.0, 1.0], Rotation.concatenate([start, k1]))(smoothstep(t[first] / 1.2))
    want_2 = Slerp([1.2, 2.2], Rotation.concatenate([k1, k2]))(t[~first])
    err_1 = (want_1.inv() * R[first]).magnitude()
    err_2 = (want_2.inv() * R[~first]).magnitude()
    assert max(err_1.max(), err_2.max()) < 1e-5  # [rad]


def test_a_cubic_run_is_a_clamped_spline_through_the_keys_in_space(arm: Rig) -> None:
    text = """
clip: arc
joints: [waist, shoulder, elbow, wrist_pitch, wrist_roll]
angle_unit: deg
interpolation: cubic
keys:
  - pose: {waist: 0, shoulder: -20, elbow: 60, wrist_pitch: -30, wrist_roll: 0}
  - after: 0.6 s
    frames: {tool: {shift: [0, 30 mm, 20 mm]}}
  - after: 0.6 s
    frames: {tool: {shift: [0, 30 mm, -20 mm]}}
  - after: 0.8 s
    frames: {tool: {shift: [0, -60 mm, 0]}}
"""
    pose = {"waist": 0.0, "shoulder": -20.0, "elbow": 60.0, "wrist_pitch": -30.0, "wrist_roll": 0.0}
    p0 = rest(arm, pose, "tool")[:3, 3]
    keys = np.array([p0, p0 + np.array([0, 0.03, 0.02]), p0 + np.array([0, 0.06, 0.0]), p0])
    oracle = CubicSpline([0.0, 0.6, 1.2, 2.0], keys, axis=0, bc_type="clamped")
    clip = arm.plan(text)
    t = clip.times
    p = arm.fk(clip.joint_names, clip.sample_grid(t)[0], "tool")[:, :3, 3]
    assert np.max(np.linalg.norm(p - oracle(t), axis=1)) < AT_SAMPLES


def _reach_clip(after: str, shift: str = "", position: str = "") -> str:
    target = f"{{shift: {shift}}}" if shift else f"{{position: {position}}}"
    return f"""
clip: reach
joints: [base_yaw, shoulder, elbow, head]
angle_unit: deg
keys:
  - pose: {{base_yaw: 0, shoulder: 20, elbow: 50, head: -30}}
  - after: {after}
    frames: {{head: {target}}}
"""


def test_a_key_out_of_reach_is_refused_with_frame_time_and_distance(luxo: Rig) -> None:
    """Luxo's head is 300 mm at most from the shoulder (two 150 mm links, elbow straight):
    a key 308 mm away is out of reach by the difference — the figure the refusal gives —
    and the path leaves the workspace when its distance passes 300 mm."""
    target = np.array([0.30, 0.0, 0.10])
    with pytest.raises(ConfigError, match="out of reach by up to") as err:
        luxo.plan(_reach_clip("2 s", position="[0.30, 0, 0.10]"), "reach.yaml")
    e = err.value
    assert (e.file, e.line, e.key) == ("reach.yaml", 8, "keys[1].frames.head")
    shoulder = rest(luxo, LUXO_REST, "shoulder")[:3, 3]
    out_by = (np.linalg.norm(target - shoulder) - 0.30) * 1000.0
    assert out_by > 5.0
    m = re.search(
        r"from t = ([\d.]+) s: out of reach by up to ([\d.]+) mm at t = ([\d.]+) s", e.problem
    )
    assert m is not None, e.problem
    assert float(m.group(2)) == pytest.approx(out_by, abs=0.05)
    assert float(m.group(3)) == pytest.approx(2.0)
    p0 = rest(luxo, LUXO_REST, "head")[:3, 3]
    t = np.linspace(0.0, 2.0, 200_001)
    path = p0 + (target - p0) * smoothstep(t / 2.0)[:, None]
    crossing = t[np.argmax(np.linalg.norm(path - shoulder, axis=1) > 0.30)]
    assert crossing - 0.02 <= float(m.group(1)) <= crossing + 0.02
    assert "head" in e.problem
    assert "key 1" in e.problem


@pytest.mark.parametrize("what", ["velocity", "acceleration"])
def test_a_path_faster_than_a_joint_is_refused_with_joint_time_and_figure(
    luxo: Rig, what: str
) -> None:
    """A 72 mm move of the head in 0.12 s needs more than the joints give: refused at the key
    with the joint, the time and the figure — the peak of central differences (first for the
    speed, second for the acceleration) of the same path planned every 1 ms without limits.
    The other rate limit is relaxed 100× so the one under test is the one exceeded."""
    text = _reach_clip("0.12 s", shift="[0.06, 0, -0.04]")
    rig = luxo.limits
    v, a = (1.0, 100.0) if what == "velocity" else (100.0, 1.0)
    lim = JointLimits.build(rig.names, rig.lower, rig.upper, rig.velocity * v, rig.acceleration * a)
    with pytest.raises(ConfigError, match=f"above its {what} limit") as err:
        load_clip_text(text, "fast.yaml", lim, model=luxo.model, base=luxo.base)
    e = err.value
    assert (e.file, e.line) == ("fast.yaml", 7)
    unit = "rad/s" if what == "velocity" else "rad/s²"
    m = re.search(
        rf"at ([\d.]+)–([\d.]+) s, .*joint (\w+) reaches ([\d.]+) {unit}, above its {what} "
        r"limit ([\d.]+)",
        e.problem,
    )
    assert m is not None, e.problem
    joint = m.group(3)
    # the same path sampled every 1 ms and planned without limits; differences of its IK
    # samples themselves, not of the spline
    fine = text.replace("keys:", "step: 1 ms\nkeys:")
    free = load_clip_text(fine, "fast.yaml", None, model=luxo.model, base=luxo.base)
    assert isinstance(free, PlannedClip)
    j = free.joint_names.index(joint)
    t, q = free.times, free.positions[:, j]
    h = float(t[1] - t[0])
    assert h == pytest.approx(0.001)
    assert np.allclose(np.diff(t), h)
    fd = np.zeros_like(q)
    if what == "velocity":
        fd[1:-1] = (q[2:] - q[:-2]) / (2 * h)
    else:
        fd[1:-1] = (q[2:] - 2 * q[1:-1] + q[:-2]) / h**2
    peak = float(np.max(np.abs(fd)))
    assert float(m.group(4)) == pytest.approx(peak, rel=0.05)
    limit = lim.velocity if what == "velocity" else lim.acceleration
    assert float(m.group(5)) == pytest.approx(limit[lim.index(joint)], rel=1e-3)
    peak_t = t[np.argmax(np.abs(fd))]
    assert float(m.group(1)) - 0.02 <= peak_t <= float(m.group(2)) + 0.02


def test_a_change_of_ik_branch_is_refused(luxo: Rig) -> None:
    """The head, 40 mm from the base's axis, swings from azimuth 130° to 175°: the lamp's
    yaw stops at its soft limit 145°, and past it only the other branch reaches the head —
    yaw 180° round, the arm leaning back (shoulder −40°, elbow −80° instead of 40°, 80°).
    Refused as a jump of base_yaw by ~π, at the sample after the path passes 145°."""
    s, e = math.radians(40), math.radians(80)
    z = 0.03 + 0.15 * (math.cos(s) + math.cos(s + e))  # the shoulder is 30 mm up, 0 upright
    radius = 0.15 * (math.sin(s) + math.sin(s + e))
    end = radius * np.array([math.cos(math.radians(175)), math.sin(math.radians(175))])
    text = f"""
clip: flip
joints: [base_yaw, shoulder, elbow, head]
angle_unit: deg
keys:
  - pose: {{base_yaw: 130, shoulder: 40, elbow: 80, head: -30}}
  - after: 2 s
    frames: {{head: {{position: [{end[0]:.9f}, {end[1]:.9f}, {z:.9f}]}}}}
"""
    with pytest.raises(ConfigError, match="jumping base_yaw") as err:
        luxo.plan(text, "flip.yaml")
    e_ = err.value
    assert (e_.line, e_.key) == (8, "keys[1].frames.head")
    m = re.search(r"at t = ([\d.]+) s, .* jumping base_yaw ([\d.]+) rad", e_.problem)
    assert m is not None, e_.problem
    assert float(m.group(2)) == pytest.approx(math.pi, abs=0.05)
    start = radius * np.array([math.cos(math.radians(130)), math.sin(math.radians(130))])
    t = np.linspace(0.0, 2.0, 200_001)
    xy = start + (end - start) * smoothstep(t / 2.0)[:, None]
    yaw_limit = luxo.limits.upper[luxo.limits.index("base_yaw")]
    crossing = t[np.argmax(np.arctan2(xy[:, 1], xy[:, 0]) > yaw_limit)]
    assert crossing < float(m.group(1)) <= crossing + 0.02


def test_virtual_base_joints_are_planned_but_not_played(luxo: Rig) -> None:
    """Luxo's virtual base rises 25 mm while the head stays put in the world: the servos (not
    base_z) fold the arm down to it; the full trajectory keeps base_z for the exported
    poses.  (40 mm would put the head 301 mm from the shoulder: out of reach.)"""
    text = """
clip: hold_head
joints: [base_z, base_yaw, shoulder, elbow, head]
angle_unit: deg
keys:
  - pose: {base_z: 0, base_yaw: 0, shoulder: 20, elbow: 50, head: -30}
  - after: 1 s
    pose: {base_z: 25 mm}
    frames: {head: {shift: [0, 0, 0]}}
"""
    clip = luxo.plan(text)
    assert isinstance(clip, PlannedClip)
    assert clip.joint_names == ("base_yaw", "shoulder", "elbow", "head")
    full = clip.trajectory
    assert full.names == ("base_z", "base_yaw", "shoulder", "elbow", "head")
    z = full.positions[:, 0]
    assert z[-1] == pytest.approx(0.025)
    assert z[0] == 0.0
    head = luxo.fk(full.names, full.positions, "head")[:, :3, 3]
    assert np.max(np.linalg.norm(head - head[0], axis=1)) < AT_SAMPLES
    # with the base, the servo joints differ from the fixed-base start: the lamp crouches
    assert abs(clip.positions[-1, 2] - clip.positions[0, 2]) > math.radians(5)


def test_a_cartesian_clip_needs_kinematics_and_known_frames(luxo: Rig) -> None:
    with pytest.raises(ConfigError, match="needs the rig's kinematics"):
        load_clip_text(_reach_clip("1 s", shift="[0, 0, 0.01]"), "c.yaml", luxo.limits)
    with pytest.raises(ConfigError, match="unknown frame 'hed'") as err:
        luxo.plan(
            _reach_clip("1 s", shift="[0, 0, 0.01]").replace("head: {shift", "hed: {shift"),
            "c.yaml",
        )
    assert err.value.line == 8
    assert "unknown frame 'hed'" in err.value.problem
    assert "shade" in err.value.problem
    bad_quaternion = _reach_clip("1 s", shift="[0, 0, 0]").replace(
        "{shift: [0, 0, 0]}", "{orientation: [1, 1, 0, 0]}"
    )
    with pytest.raises(ConfigError, match="norm 1"):
        luxo.plan(bad_quaternion, "c.yaml")
    both = _reach_clip("1 s", shift="[0, 0, 0]").replace("{shift:", "{position: [0, 0, 0], shift:")
    with pytest.raises(ConfigError, match="either position"):
        luxo.plan(both, "c.yaml")


def test_a_looping_cartesian_clip_ends_where_it_starts(luxo: Rig) -> None:
    text = """
clip: bob
joints: [base_yaw, shoulder, elbow, head]
angle_unit: deg
loop: true
keys:
  - pose: {base_yaw: 0, shoulder: 20, elbow: 50, head: -30}
  - after: 0.5 s
    frames: {head: {shift: [0, 0, 15 mm]}}
  - after: 0.5 s
    frames: {head: {shift: [0, 0, -15 mm]}}
"""
    clip = luxo.plan(text)
    assert np.array_equal(clip.positions[-1], clip.positions[0])
    with pytest.raises(ConfigError, match="must end where it starts"):
        luxo.plan(text.replace("-15 mm", "-5 mm"))


def test_the_shipped_example_plans_on_luxo(luxo: Rig) -> None:
    text, file = builtin_clip_text("stretch")
    clip = luxo.plan(text, file)
    assert isinstance(clip, PlannedClip)
    assert clip.duration == pytest.approx(2.0)
    head = luxo.fk(clip.joint_names, clip.sample_grid(np.array([0.8]))[0], "head")[0, :3, 3]
    start = rest(luxo, LUXO_REST, "head")[:3, 3]
    assert np.allclose(head - start, [-0.02, 0.0, 0.04], atol=AT_SAMPLES)


def test_time_scaled_plays_the_same_path_slower(luxo: Rig) -> None:
    clip = luxo.plan(HEAD_PATH)
    slow = clip.time_scaled(2.0)
    assert slow.duration == pytest.approx(2 * clip.duration)
    t = np.linspace(0.0, clip.duration, 301)
    q, qd, _ = clip.sample_grid(t)
    q2, qd2, _ = slow.sample_grid(2 * t)
    assert np.allclose(q, q2, atol=1e-12)
    assert np.allclose(qd, 2 * qd2, atol=1e-9)


def test_five_fingertips_follow_their_paths_together_on_the_hand() -> None:
    """The hand's five tips keyed at once (from the forward kinematics of curled poses) on a
    cubic run, the distal joints keyed in joints (they take each finger's redundant DOF): the
    batch FK of every tip equals scipy's clamped CubicSpline through its keys."""
    hand = Rig("hand")
    fingers = ("thumb", "index", "middle", "ring", "little")
    parts = ("abduction", "proximal", "middle", "distal")
    joints = [f"{f}_{p}" for f in fingers for p in parts]

    def curl(flex: float) -> dict[str, float]:
        return {j: (flex / 10 if j.endswith("abduction") else flex) for j in joints}

    curls = (15.0, 25.0, 35.0, 25.0)
    names = tuple(joints)
    tips = {f: np.array([rest(hand, curl(c), f"{f}_tip")[:3, 3] for c in curls]) for f in fingers}
    start = ", ".join(f"{j}: {v}" for j, v in curl(curls[0]).items())
    keys = ""
    for k, c in enumerate(curls[1:], start=1):
        frames = ", ".join(
            f"{f}_tip: {{position: [{', '.join(f'{x:.9f}' for x in tips[f][k])}]}}" for f in fingers
        )
        distal = ", ".join(f"{f}_distal: {c}" for f in fingers)
        keys += f"  - after: 0.4 s\n    frames: {{{frames}}}\n    pose: {{{distal}}}\n"
    text = f"""
clip: curl
joints: [{", ".join(joints)}]
angle_unit: deg
interpolation: cubic
keys:
  - pose: {{{start}}}
{keys}"""
    clip = hand.plan(text)
    assert clip.joint_names == names
    t = clip.times
    q = clip.sample_grid(t)[0]
    key_times = [0.0, 0.4, 0.8, 1.2]
    for f in fingers:
        oracle = CubicSpline(key_times, tips[f], axis=0, bc_type="clamped")
        p = hand.fk(names, q, f"{f}_tip")[:, :3, 3]
        assert np.max(np.linalg.norm(p - oracle(t), axis=1)) < AT_SAMPLES, f


@pytest.mark.parametrize(
    ("edit", "line", "key", "problem"),
    [
        (
            ("  - pose: {base_yaw", "  - frames: {head: {shift: [0, 0, 0]}}\n    pose: {base_yaw"),
            6,
            "keys[0].frames",
            "the first key is the start pose",
        ),
        (("keys:", "step: 0.5 ms\nkeys:"), 5, "step", "within 1 ms and 100 ms"),
        (
            ("{shift: [0, 0, 0.01]}", "{shift: [0, 0]}"),
            8,
            "keys[1].frames.head.shift",
            "must be a list of 3 values",
        ),
        (
            ("{shift: [0, 0, 0.01]}", "{shift: [0, 0, 0.01], speed: 1}"),
            8,
            "keys[1].frames.head.speed",
            "unknown key; expected one of: position, shift",
        ),
        (
            ("{shift: [0, 0, 0.01]}", "{orientation: {rpy: [0, 0]}}"),
            8,
            "keys[1].frames.head.orientation.rpy",
            "must be a list of 3 values",
        ),
        (
            ("{shift: [0, 0, 0.01]}", "{shift: [0, 0, 1 kg]}"),
            8,
            "keys[1].frames.head.shift[2]",
            "m",
        ),
        (("joints: [base_yaw", "joints: [kneee, base_yaw"), 3, "joints[0]", "unknown joint"),
    ],
)
def test_cartesian_format_errors_name_file_line_and_key(
    luxo: Rig, edit: tuple[str, str], line: int, key: str, problem: str
) -> None:
    text = _reach_clip("1 s", shift="[0, 0, 0.01]").replace(*edit)
    with pytest.raises(ConfigError, match=re.escape(problem)) as err:
        luxo.plan(text, "bad.yaml")
    e = err.value
    assert (e.file, e.line, e.key) == ("bad.yaml", line, key), e
    assert problem in e.problem


def test_step_belongs_to_cartesian_clips_only(luxo: Rig) -> None:
    text = """
clip: j
joints: [head]
step: 5 ms
keys:
  - pose: {head: 0}
  - after: 1 s
    pose: {head: 0.1}
"""
    with pytest.raises(ConfigError, match="only a Cartesian clip"):
        luxo.plan(text)
