"""``motiond export``, and joint-trajectory CSV clips in a rig config.

Oracles: the clip as the daemon loads it (``load_behaviour``) sampled at the exported times;
numpy reading the files; the batch forward kinematics of the exported joints for the exported
poses; a Cartesian clip's keyed frame path (the head held still in the world while the
virtual base rises, so the lamp's exported head pose does not move).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.local import forward_kinematics, frame_poses
from motiond.controllers.motion.cartesian import PlannedClip
from motiond.controllers.motion.clip_format import builtin_clip_text
from motiond.controllers.motion.trajectory_io import TrajectoryClip
from motiond.daemon import cli
from motiond.daemon.behaviour import home_pose, load_behaviour
from motiond.daemon.rig_loader import load_rig_file

LUXO = Path(__file__).resolve().parents[2] / "configs" / "luxo.yaml"

RISE = """
  rise:
    clip: rise
    joints: [base_z, base_yaw, shoulder, elbow, head]
    angle_unit: deg
    keys:
      - pose: {base_z: 0, base_yaw: 0, shoulder: 20, elbow: 50, head: -30}
      - after: 1 s
        pose: {base_z: 20 mm}
        frames: {head: {shift: [0, 0, 0]}}
"""


def rig_file(tmp_path: Path, extra: str = "") -> Path:
    """luxo.yaml with the shipped stretch clip (from a file, as ``p4_stretch``), the rise clip
    and ``extra`` added to its clips."""
    stretch, _ = builtin_clip_text("stretch")
    (tmp_path / "stretch.yaml").write_text(stretch, encoding="utf-8")
    text = LUXO.read_text(encoding="utf-8")
    assert "\nclips:\n" in text
    ours = "  p4_stretch: {file: stretch.yaml}\n" + RISE.lstrip("\n") + extra
    text = text.replace("\nclips:\n", "\nclips:\n" + ours, 1)
    path = tmp_path / "luxo.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def export(*argv: str) -> int:
    return cli.main(["export", *argv])


def test_export_writes_the_joint_trajectory_and_every_link_pose(tmp_path: Path) -> None:
    config = rig_file(tmp_path)
    joints, poses = tmp_path / "stretch.csv", tmp_path / "stretch.json"
    assert export(str(config), "p4_stretch", "--joints", str(joints), "--poses", str(poses)) == 0
    rig = load_rig_file(config)
    behaviour = load_behaviour(rig)
    clip = behaviour.clips["p4_stretch"]
    assert isinstance(clip, PlannedClip)
    data = np.loadtxt(joints, delimiter=",", skiprows=1)
    header = joints.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header == ["t", "base_yaw", "shoulder", "elbow", "head"]
    t = data[:, 0]
    assert np.array_equal(t, clip.times)
    assert np.array_equal(data[:, 1:], clip.sample_grid(t)[0])
    doc = json.loads(poses.read_text(encoding="utf-8"))
    model = behaviour.model
    assert model is not None
    assert doc["frames"] == list(model.frame_names)
    q = np.tile(home_pose(rig, model), (t.size, 1))
    for i, name in enumerate(header[1:]):
        q[:, model.dof_index(name)] = data[:, i + 1]
    T = frame_poses(model, forward_kinematics(model, q))
    shade = np.array(doc["position"]["shade"])
    assert np.max(np.abs(shade - T[:, model.frame_names.index("shade"), :3, 3])) < 1e-12


def test_a_virtual_base_exports_with_the_base_moving(tmp_path: Path) -> None:
    """The rise clip: the virtual base goes up 20 mm and the head stays in the world — the
    exported poses show base_z rising and the head still; the joint CSV has base_z too."""
    config = rig_file(tmp_path)
    joints, poses = tmp_path / "rise.csv", tmp_path / "rise_poses.csv"
    assert export(str(config), "rise", "--joints", str(joints), "--poses", str(poses)) == 0
    header = joints.read_text(encoding="utf-8").splitlines()[0]
    assert header == "t,base_z,base_yaw,shoulder,elbow,head"
    rows = [line.split(",") for line in poses.read_text(encoding="utf-8").splitlines()[1:]]
    base = np.array([[float(x) for x in r[2:5]] for r in rows if r[1] == "base_z"])
    head = np.array([[float(x) for x in r[2:5]] for r in rows if r[1] == "head"])
    assert base[0, 2] == 0.0
    assert base[-1, 2] == pytest.approx(0.02)
    assert np.max(np.linalg.norm(head - head[0], axis=1)) < 1e-6


def test_an_exported_csv_plays_as_a_clip_and_exports_the_same(tmp_path: Path) -> None:
    """JOINT.OUT → clips: {name: file.csv} → the same joint trajectory, sample for sample,
    and exported again, the same file."""
    config = rig_file(tmp_path)
    first = tmp_path / "rise.csv"
    assert export(str(config), "rise", "--joints", str(first)) == 0
    config = rig_file(tmp_path, "  replay: rise.csv\n  replay2: {file: rise.csv}\n")
    rig = load_rig_file(config)
    behaviour = load_behaviour(rig)
    replay, original = behaviour.clips["replay"], behaviour.clips["rise"]
    assert isinstance(replay, TrajectoryClip)
    assert replay.joint_names == original.joint_names  # base_z is virtual: not played
    assert replay.trajectory.names[0] == "base_z"
    t = np.linspace(-0.05, original.duration + 0.05, 1234)
    for a, b in zip(replay.sample_grid(t), original.sample_grid(t), strict=True):
        assert np.max(np.abs(a - b)) < 1e-12
    assert behaviour.clips["replay2"].duration == original.duration
    again = tmp_path / "again.csv"
    assert export(str(config), "replay", "--joints", str(again)) == 0
    assert again.read_text(encoding="utf-8") == first.read_text(encoding="utf-8")
    # a file given on the command line loads the same way
    third = tmp_path / "third.csv"
    assert export(str(config), str(first), "--joints", str(third)) == 0
    assert third.read_text(encoding="utf-8") == first.read_text(encoding="utf-8")


def test_export_resamples_on_request(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = rig_file(tmp_path)
    assert export(str(config), "hop", "--step", "20 ms") == 0  # a joint clip, to stdout
    out = capsys.readouterr().out.splitlines()
    data = np.array([[float(x) for x in line.split(",")] for line in out[1:]])
    clip = load_behaviour(load_rig_file(config)).clips["hop"]
    assert np.allclose(np.diff(data[:, 0]), 0.02)
    assert data[-1, 0] == pytest.approx(clip.duration)
    assert np.array_equal(data[:, 1:], clip.sample_grid(data[:, 0])[0])


def test_export_refuses_bad_input_with_file_and_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = rig_file(tmp_path)
    assert export(str(config), "nope") == 2
    assert "no clip 'nope'" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("t,shoulder\n0,0.3\n0.1,nan\n", encoding="utf-8")
    assert export(str(config), str(bad)) == 2
    assert f"{bad}:3: shoulder:" in capsys.readouterr().err
    assert export(str(config), "hop", "--poses", str(tmp_path / "x.txt")) == 2
    assert "write .csv or .json" in capsys.readouterr().err


def test_a_bad_csv_clip_in_the_config_is_a_config_error(tmp_path: Path) -> None:
    (tmp_path / "rec.csv").write_text("t,shoulder,elbw\n0,0.3,0\n1,0.3,0\n", encoding="utf-8")
    config = rig_file(tmp_path, "  rec: rec.csv\n")
    with pytest.raises(ConfigError, match="unknown joint 'elbw'") as err:
        load_behaviour(load_rig_file(config))
    assert err.value.file == str(tmp_path / "rec.csv")
    assert err.value.line == 1
    assert "unknown joint 'elbw'" in err.value.problem


def test_a_clip_sent_through_the_api_is_planned_and_checked_like_the_configs(
    tmp_path: Path,
) -> None:
    """plan_checked_clip (the API's entry point, off the tick): the same plan as the config's
    clip; a path out of reach refused at the line of its key in the sent text; a joint CSV."""
    from motiond.daemon.feasibility import plan_checked_clip

    config = rig_file(tmp_path)
    rig = load_rig_file(config)
    behaviour = load_behaviour(rig)
    text, _ = builtin_clip_text("stretch")
    sent = plan_checked_clip(rig, behaviour, text, "api:stretch.yaml")
    loaded = behaviour.clips["p4_stretch"]
    t = np.linspace(0.0, loaded.duration, 501)
    assert np.array_equal(sent.sample_grid(t)[0], loaded.sample_grid(t)[0])
    far = text.replace("head: {shift: [-20 mm, 0, 40 mm]}", "head: {shift: [200 mm, 0, 40 mm]}")
    with pytest.raises(ConfigError, match="head cannot follow its path") as err:
        plan_checked_clip(rig, behaviour, far, "api:far.yaml")
    e = err.value
    assert e.file == "api:far.yaml"
    assert e.line == far.splitlines().index("      head: {shift: [200 mm, 0, 40 mm]}") + 1
    assert "head cannot follow its path" in e.problem
    assert "out of reach by up to" in e.problem
    csv = "t,shoulder,elbow\n0,0.35,0.87\n0.5,0.4,0.9\n1,0.35,0.87\n"
    replay = plan_checked_clip(rig, behaviour, csv, "api:wave.csv")
    assert isinstance(replay, TrajectoryClip)
    assert replay.joint_names == ("shoulder", "elbow")
