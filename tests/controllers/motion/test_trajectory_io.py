"""JOINT.OUT / MOTION.OUT: joint trajectory CSV, link poses, and the dense-trajectory clip.

Oracles: the written numbers read back by the ``csv`` module and numpy; the Motoman L-3's
closed-form wrist position and ``r33 = cos(θ2 + θ3 + θ4)`` (thesis §10.3) for the poses; the
keyframe clip's own exact check (roots of the derivative polynomials) for the vectorised
check of the dense trajectory clip; a fine sampling of the spline for its figures.
"""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.local import KinematicModel
from motiond.controllers.motion import JointLimits, MotionError
from motiond.controllers.motion.clip import Interpolation, KeyframeClip
from motiond.controllers.motion.trajectory_io import (
    JointTrajectory,
    TrajectoryClip,
    format_joint_csv,
    format_poses_csv,
    format_poses_json,
    link_poses,
    parse_joint_csv,
    trajectory_clip,
)
from motiond.daemon.behaviour import home_pose, joint_limits, load_behaviour
from motiond.daemon.rig_loader import load_rig_file

CONFIGS = Path(__file__).resolve().parents[3] / "configs"
NAMES = ("a", "b", "c")


def wavy(n: int = 120, seed: int = 3) -> JointTrajectory:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.004, 0.012, n))
    t -= t[0]
    phase = rng.uniform(0, 2 * np.pi, 3)
    q = 0.6 * np.sin(2.0 * t[:, None] + phase) * np.array([1.0, -0.5, 0.8])
    return JointTrajectory(NAMES, t, q)


def test_joint_csv_round_trip_is_exact() -> None:
    traj = wavy()
    text = format_joint_csv(traj)
    header, *rows = text.splitlines()
    assert header == "t,a,b,c"
    assert len(rows) == traj.times.size
    back = parse_joint_csv(text, "j.csv")
    assert back.names == NAMES
    assert np.array_equal(back.times, traj.times)
    assert np.array_equal(back.positions, traj.positions)
    loaded = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)  # what numpy reads
    assert np.array_equal(loaded[:, 0], traj.times)
    assert np.array_equal(loaded[:, 1:], traj.positions)


def test_a_csv_clip_plays_the_trajectory_it_was_written_from() -> None:
    traj = wavy()
    clip = trajectory_clip(traj, name="w")
    again = trajectory_clip(parse_joint_csv(format_joint_csv(traj), "w.csv"), name="w")
    t = np.linspace(-0.1, traj.times[-1] + 0.1, 997)
    for a, b in zip(clip.sample_grid(t), again.sample_grid(t), strict=True):
        assert np.array_equal(a, b)
    q = again.sample_grid(traj.times)[0]
    assert np.max(np.abs(q - traj.positions)) < 1e-12  # through every sample


def test_times_are_taken_from_the_first_row() -> None:
    text = "t,a\n10.5,0.1\n10.6,0.2\n10.8,0.3\n"
    traj = parse_joint_csv(text, "rec.csv")
    assert np.allclose(traj.times, [0.0, 0.1, 0.3])


@pytest.mark.parametrize(
    ("text", "line", "key", "problem"),
    [
        ("", 0, "(header)", "empty"),
        ("time,a\n0,1\n1,2\n", 1, "(header)", "first column must be t"),
        ("t\n0\n1\n", 1, "(header)", "no joint columns"),
        ("t,a,a\n0,1,1\n1,2,2\n", 1, "a", "given twice"),
        ("t,a,b\n0,1,2\n0.1,1\n", 3, "(row)", "has 2 values, the header 3"),
        ("t,a\n0,1\n0.1,nan\n", 3, "a", "not finite"),
        ("t,a\n0,1\n0.1,inf\n", 3, "a", "not finite"),
        ("t,a\n0,1\n0.1,x\n", 3, "a", "'x' is not a number"),
        ("t,a\n0,1\n0.2,1\n0.1,1\n", 4, "t", "not after the previous row's"),
        ("t,a\n0,1\n0,1\n", 3, "t", "not after the previous row's"),
        ("t,a\n0,1\n", 2, "(rows)", "at least two rows"),
    ],
)
def test_bad_joint_csv_is_refused_with_file_and_line(
    text: str, line: int, key: str, problem: str
) -> None:
    with pytest.raises(ConfigError, match=re.escape(problem)) as err:
        parse_joint_csv(text, "bad.csv")
    e = err.value
    assert (e.file, e.line, e.key) == ("bad.csv", line, key)
    assert problem in e.problem


@pytest.fixture(scope="module")
def luxo() -> tuple[KinematicModel, JointLimits, np.ndarray]:
    rig = load_rig_file(CONFIGS / "luxo.yaml")
    model = load_behaviour(rig).model
    assert model is not None
    return model, joint_limits(rig), home_pose(rig, model)


def test_an_unknown_joint_column_is_refused_at_the_header(
    luxo: tuple[KinematicModel, JointLimits, np.ndarray],
) -> None:
    model, limits, _ = luxo
    traj = parse_joint_csv("t,shoulder,elbw\n0,0,0\n1,0,0\n", "rec.csv")
    with pytest.raises(ConfigError, match="unknown joint 'elbw'") as err:
        trajectory_clip(traj, file="rec.csv", limits=limits, model=model)
    e = err.value
    assert (e.file, e.line, e.key) == ("rec.csv", 1, "elbw")
    assert "unknown joint 'elbw'" in e.problem
    assert "elbow" in e.problem
    assert "base_z" in e.problem  # virtual columns are allowed and named


def test_virtual_columns_are_kept_but_not_played(
    luxo: tuple[KinematicModel, JointLimits, np.ndarray],
) -> None:
    model, limits, _ = luxo
    text = "t,base_z,shoulder\n0,0,0.3\n0.5,0.01,0.35\n1,0,0.3\n"
    clip = trajectory_clip(parse_joint_csv(text, "r.csv"), file="r.csv", limits=limits, model=model)
    assert clip.joint_names == ("shoulder",)
    assert clip.trajectory.names == ("base_z", "shoulder")


def test_a_csv_beyond_a_joint_limit_is_refused_at_the_row(
    luxo: tuple[KinematicModel, JointLimits, np.ndarray],
) -> None:
    model, limits, _ = luxo
    rows = "\n".join(f"{0.01 * i},{0.3 + (1.2 if i == 5 else 0.0)}" for i in range(10))
    with pytest.raises(ConfigError, match=r"joint shoulder reaches .* outside its limits") as err:
        trajectory_clip(
            parse_joint_csv("t,shoulder\n" + rows, "r.csv"),
            file="r.csv",
            limits=limits,
            model=model,
        )
    e = err.value
    assert e.file == "r.csv"
    assert e.key == "shoulder"
    assert 2 <= e.line <= 11
    assert "shoulder" in e.problem


def _kind(problem: str) -> str:
    for kind in ("outside its limits", "velocity limit", "acceleration limit"):
        if kind in problem:
            return kind
    raise AssertionError(problem)


@pytest.mark.parametrize("kind", ["outside its limits", "velocity limit", "acceleration limit"])
@pytest.mark.parametrize("seed", range(6))
def test_the_vectorised_check_agrees_with_the_keyframe_clip_exact_check(
    seed: int, kind: str
) -> None:
    """Random trajectories against random limits of one kind (the others out of the way): the
    dense clip's closed-form check and the keyframe clip's polynomial-roots check refuse the
    same clips; the figure given is the worst over the clip, which a 200-point sampling per
    segment of the spline meets within 0.1 %."""
    rng = np.random.default_rng(seed)
    traj = wavy(40, seed)
    wide, fast = np.full(3, 10.0), np.full(3, 1e6)
    lower, upper, velocity, acceleration = -wide, wide, fast, fast
    if kind == "outside its limits":
        lower, upper = -rng.uniform(0.3, 0.7, 3), rng.uniform(0.3, 0.7, 3)
    elif kind == "velocity limit":
        velocity = rng.uniform(0.6, 1.4, 3)
    else:
        acceleration = rng.uniform(1.5, 3.5, 3)
    limits = JointLimits.build(NAMES, lower, upper, velocity, acceleration)
    kinds = [Interpolation.CUBIC] * (traj.times.size - 1)
    exact: MotionError | None = None
    ours: MotionError | None = None
    try:
        KeyframeClip(NAMES, traj.times, traj.positions, kinds, limits=limits)
    except MotionError as exc:
        exact = exc
    try:
        TrajectoryClip(NAMES, traj.times, traj.positions, limits=limits)
    except MotionError as exc:
        ours = exc
    assert (exact is None) == (ours is None)
    if exact is None or ours is None:
        return
    assert _kind(ours.problem) == _kind(exact.problem) == kind
    s = np.linspace(0, 1, 200)
    tt = (traj.times[:-1, None] + s * np.diff(traj.times)[:, None]).ravel()
    q, qd, qdd = traj.spline().sample_grid(tt)
    j = NAMES.index(ours.joint or "")
    figure = float(ours.problem.split(" reaches ")[1].split(" ")[0])
    if kind == "velocity limit":
        ratio = np.abs(qd) / limits.velocity
        assert int(np.argmax(ratio.max(axis=0))) == j  # the worst joint
        assert figure == pytest.approx(np.max(np.abs(qd[:, j])), rel=1e-3)
    elif kind == "acceleration limit":
        ratio = np.abs(qdd) / limits.acceleration
        assert int(np.argmax(ratio.max(axis=0))) == j
        assert figure == pytest.approx(np.max(np.abs(qdd[:, j])), rel=1e-3)
    else:
        excess = np.maximum(limits.lower - q, q - limits.upper)
        assert int(np.argmax(excess.max(axis=0))) == j
        worst = q[np.argmax(excess[:, j]), j]
        assert figure == pytest.approx(worst, abs=1e-5)


def test_time_scaled_dense_clip_stays_a_dense_clip() -> None:
    clip = trajectory_clip(wavy(), name="w")
    slow = clip.time_scaled(3.0)
    assert isinstance(slow, TrajectoryClip)
    assert np.allclose(slow.trajectory.times, 3 * clip.trajectory.times)
    t = np.linspace(0, clip.duration, 50)
    assert np.allclose(slow.sample_grid(3 * t)[0], clip.sample_grid(t)[0], atol=1e-12)
    with pytest.raises(MotionError, match="time scale"):
        clip.time_scaled(0.0)


def test_link_poses_match_the_l3_closed_form() -> None:
    """Thesis §10.3: the L-3's wrist at ``(c1·r, s1·r, d1 − l1·s2 − l2·s23)``, ``r = l1·c2 +
    l2·c23`` (l1 = 120 mm, l2 = 100 mm, the waist 50 mm up), and the wrist roll frame's
    ``r33 = cos(θ2 + θ3 + θ4)`` — written as CSV and JSON and read back."""
    rig = load_rig_file(CONFIGS / "arm.yaml")
    model = load_behaviour(rig).model
    assert model is not None
    rng = np.random.default_rng(7)
    names = ("waist", "shoulder", "elbow", "wrist_pitch", "wrist_roll")
    t = np.arange(25, dtype=np.float64) * 0.02
    q = rng.uniform(-1.2, 1.2, (25, 5))
    traj = JointTrajectory(names, t, q)
    positions, orientations = link_poses(model, traj, home_pose(rig, model))
    frames = model.frame_names
    l1, l2, d1 = 0.12, 0.10, 0.05
    c1, s1 = np.cos(q[:, 0]), np.sin(q[:, 0])
    r = l1 * np.cos(q[:, 1]) + l2 * np.cos(q[:, 1] + q[:, 2])
    z = d1 - l1 * np.sin(q[:, 1]) - l2 * np.sin(q[:, 1] + q[:, 2])
    wrist = np.stack([c1 * r, s1 * r, z], axis=1)
    w = frames.index("wrist_pitch")
    assert np.max(np.abs(positions[:, w] - wrist)) < 1e-12
    quat = orientations[:, frames.index("wrist_roll")]
    r33 = 1.0 - 2.0 * (quat[:, 1] ** 2 + quat[:, 2] ** 2)
    assert np.max(np.abs(r33 - np.cos(q[:, 1] + q[:, 2] + q[:, 3]))) < 1e-12
    assert np.allclose(np.linalg.norm(orientations, axis=-1), 1.0)
    assert np.all(orientations[..., 0] >= 0.0)

    text = format_poses_csv(t, frames, positions, orientations)
    header, *rows = text.splitlines()
    assert header == "t,link,x,y,z,qw,qx,qy,qz"
    assert len(rows) == t.size * len(frames)
    cells = rows[5 * len(frames) + w].split(",")
    assert float(cells[0]) == t[5]
    assert cells[1] == "wrist_pitch"
    assert np.allclose([float(c) for c in cells[2:5]], wrist[5], atol=1e-15)

    doc = json.loads(format_poses_json(t, frames, positions, orientations, rig="arm", clip="x"))
    assert doc["frames"] == list(frames)
    assert doc["t"] == t.tolist()
    assert np.allclose(np.array(doc["position"]["wrist_pitch"]), wrist, atol=1e-15)
    assert math.isclose(doc["orientation"]["wrist_roll"][3][0], quat[3, 0])
