"""``motiond render`` (daemon/render/, daemon/commands/render.py): pictures of a clip, a plan and
a recording.  Oracles: the project's forward kinematics of the clip planner's own samples (the
picture's red tool dot is where FK puts the tool, to a pixel, through the view's camera), the
dashboard's vendored files (inlined unchanged), the recorded snapshots, the planner's goal."""

from __future__ import annotations

import base64
import itertools
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from PIL import Image

from motiond.controllers.local import forward_kinematics, frame_pose
from motiond.controllers.motion.trajectory_io import TrajectoryClip
from motiond.daemon import cli
from motiond.daemon.behaviour import home_pose
from motiond.daemon.recording import RecordingHeader, RecordingWriter
from motiond.daemon.render import picture
from motiond.daemon.render.motion import RenderMotion, clip_motion, load_scene
from motiond.daemon.render.page import VENDOR, vendor_modules
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.rigs import resolve_config
from motiond.daemon.service import SendEvent
from motiond.daemon.telemetry import LogEntryModel, RigInfoResponse, Status
from tests.daemon.lockstep_daemon import LockstepDaemon

Array = npt.NDArray[np.float64]


class Rig:
    """A bundled rig's model and clips, loaded as the daemon loads them."""

    def __init__(self, name: str) -> None:
        self.rig: RigConfig = load_rig_file(resolve_config(name))
        scene = load_scene(self.rig)
        self.clips = scene.clips
        self.model = scene.model
        self.home = home_pose(self.rig, self.model)

    def motion(self, clip: str) -> RenderMotion:
        return clip_motion(self.rig, self.model, self.clips[clip], self.home)

    def fk(self, q: Array, frame: str) -> Array:
        """``frame``'s world origin at the full DOF vector ``q`` [m] (the project's FK)."""
        return np.asarray(frame_pose(self.model, forward_kinematics(self.model, q), frame)[:3, 3])


@pytest.fixture(scope="module")
def luxo() -> Rig:
    return Rig("luxo")


def render(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    """``motiond render ARGV``: its exit code and standard error."""
    capsys.readouterr()
    code = cli.main(["render", *argv])
    return code, capsys.readouterr().err


def red_centroid(rgb: Array) -> Array:
    """The centre of the tool dot's pixels (the only red in a picture): column, row [px] from
    the image's top-left corner (pixel k spans k to k + 1).  Agg draws a marker at a whole
    pixel, so it lands within a pixel of the projected point on each axis."""
    r, g, b = (rgb[..., k].astype(float) for k in range(3))
    mask = (r > 150) & (g < 90) & (b < 90)
    assert mask.sum() > 10, "no tool dot in the picture"
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean() + 0.5, rows.mean() + 0.5])


# --- PNG and GIF --------------------------------------------------------------------------


def test_the_gif_of_a_clip_moves(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "hop.gif"
    code, err = render(capsys, "luxo", "hop", "-o", str(out), "--fps", "10", "--size", "240x240")
    assert code == 0, err
    assert "36 frames at 10 fps" in err
    with Image.open(out) as gif:
        assert gif.n_frames == 36  # 3.5 s at 10 frames per second, both ends drawn
        frames = []
        for k in range(gif.n_frames):
            gif.seek(k)
            frames.append(np.asarray(gif.convert("RGB"), dtype=np.int16))
            assert gif.info["duration"] == 100
    changed = [int(np.any(a != b)) for a, b in itertools.pairwise(frames)]
    assert sum(changed) >= 25  # hop moves through most of its frames (it rests at its ends)
    moved = np.abs(frames[0] - frames[len(frames) // 3]).sum(axis=2) > 60
    assert moved.sum() > 100  # whole links, not a pixel of noise


def test_the_gif_draws_the_tool_where_fk_puts_it(luxo: Rig, tmp_path: Path) -> None:
    clip = luxo.clips["hop"]
    motion = luxo.motion("hop")
    pic = picture.render_gif(motion, tmp_path / "hop.gif", fps=4, size=(300, 300))
    assert pic.frames == 15
    view = pic.views[0]
    with Image.open(pic.path) as gif:
        for k in (0, 5, 9, 14):
            gif.seek(k)
            t = k / 4
            q = luxo.home.copy()
            for j, name in enumerate(clip.joint_names):  # the clip's own sample: the oracle
                q[luxo.model.dof_index(name)] = clip.sample(t)[0][j]
            expected = view.pixel_of(luxo.fk(q, "shade"))[0]
            got = red_centroid(np.asarray(gif.convert("RGB")))
            assert np.all(np.abs(got - expected) < 1.0), (t, got, expected)


@pytest.mark.parametrize("clip_name", ["hop", "jump"])
def test_the_png_draws_the_tool_where_fk_puts_it(luxo: Rig, tmp_path: Path, clip_name: str) -> None:
    clip = luxo.clips[clip_name]
    motion = luxo.motion(clip_name)
    if isinstance(clip, TrajectoryClip):  # jump: planned, its virtual base lifts the lamp
        traj = clip.trajectory
        k = int(np.argmax(traj.positions[:, traj.names.index("base_z")]))
        t = float(traj.times[k])
        q = luxo.home.copy()
        for j, name in enumerate(traj.names):
            q[luxo.model.dof_index(name)] = traj.positions[k, j]
        assert q[luxo.model.dof_index("base_z")] > 0.04  # the hop's top: 4 cm up
    else:
        t = float(motion.times[60])
        q = luxo.home.copy()
        for j, name in enumerate(clip.joint_names):
            q[luxo.model.dof_index(name)] = clip.sample(t)[0][j]
    pic = picture.render_png(motion, tmp_path / "at.png", at=t, size=(400, 520))
    (view,) = pic.views
    assert view.t == t
    rgb = np.asarray(Image.open(pic.path).convert("RGB"))
    assert rgb.shape == (520, 400, 3)
    expected = view.pixel_of(luxo.fk(q, "shade"))[0]
    assert np.all(np.abs(red_centroid(rgb) - expected) < 1.0)
    # jump's lift is in the picture: the shade drawn 4 cm higher than with the base down
    if clip_name == "jump":
        down = q.copy()
        down[luxo.model.dof_index("base_z")] = 0.0
        assert view.pixel_of(luxo.fk(down, "shade"))[0][1] - expected[1] > 5.0


def test_a_png_strip_of_key_frames(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "strip.png"
    code, err = render(capsys, "luxo", "jump", "-o", str(out), "--frames", "3")
    assert code == 0, err
    with Image.open(out) as png:
        assert png.size == (900, 560)
        rgb = np.asarray(png.convert("RGB"))
    thirds = [rgb[:350, k * 300 : (k + 1) * 300] for k in range(3)]
    for part in thirds:  # each view has its tool dot
        red_centroid(part)
    assert np.any(thirds[0] != thirds[1])


# --- HTML ---------------------------------------------------------------------------------


def page_parts(text: str) -> tuple[dict[str, str], dict[str, Any]]:
    """The page's import map and its embedded motion."""
    found = re.search(r'<script type="importmap">(.*?)</script>', text, re.S)
    assert found is not None
    imports = json.loads(found.group(1))["imports"]
    found = re.search(r'<script type="application/json" id="motion">(.*?)</script>', text, re.S)
    assert found is not None
    return imports, json.loads(found.group(1))


def test_the_page_is_self_contained(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "hop.html"
    code, err = render(capsys, "luxo", "hop", "-o", str(out))
    assert code == 0, err
    text = out.read_text(encoding="utf-8")
    assert re.findall(r"https?://", text) == []  # no address of another host, anywhere
    assert re.findall(r"<script[^>]*\ssrc=|<link[^>]*\shref=|@import|url\(", text) == []
    imports, _ = page_parts(text)
    assert set(imports) == {
        "three",
        "three/core",
        "three/addons/controls/OrbitControls.js",
        "uplot",
    }
    prefix = "data:text/javascript;base64,"
    inlined = {}
    for spec, url in imports.items():
        assert url.startswith(prefix)
        inlined[spec] = base64.b64decode(url[len(prefix) :]).decode("utf-8")
    # the dashboard's vendored files, unchanged but for the core's import renamed
    files = {
        "three/core": "three/build/three.core.js",
        "three/addons/controls/OrbitControls.js": "three/examples/jsm/controls/OrbitControls.js",
        "uplot": "uplot/dist/uPlot.esm.js",
    }
    for spec, rel in files.items():
        assert inlined[spec] == (VENDOR / rel).read_text(encoding="utf-8")
    module = (VENDOR / "three/build/three.module.js").read_text(encoding="utf-8")
    assert inlined["three"] == module.replace("from './three.core.js'", "from 'three/core'")
    assert "./three.core.js" not in inlined["three"]
    assert inlined == vendor_modules()
    assert (VENDOR / "uplot/dist/uPlot.min.css").read_text(encoding="utf-8") in text


def test_the_page_embeds_the_clip_planners_samples(
    luxo: Rig, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    for name in ("hop", "jump"):
        out = tmp_path / f"{name}.html"
        code, err = render(capsys, "luxo", name, "-o", str(out))
        assert code == 0, err
        _, data = page_parts(out.read_text(encoding="utf-8"))
        clip = luxo.clips[name]
        t = np.array(data["t"])
        q = np.array(data["q"])
        assert data["dof_names"] == list(luxo.model.dof_names)
        if isinstance(clip, TrajectoryClip):  # jump: the planner's samples, the base's too
            traj = clip.trajectory
            assert np.array_equal(t, traj.times)
            for j, joint in enumerate(traj.names):
                assert np.array_equal(q[:, luxo.model.dof_index(joint)], traj.positions[:, j])
            assert q[:, luxo.model.dof_index("base_z")].max() > 0.04
        else:  # hop: the keyframe clip sampled every 20 ms
            assert np.array_equal(t, np.linspace(0.0, clip.duration, 176))
            values = clip.sample_grid(t)[0]
            for j, joint in enumerate(clip.joint_names):
                assert np.array_equal(q[:, luxo.model.dof_index(joint)], values[:, j])
                assert data["series"]["position"][joint] == values[:, j].tolist()
        others = [i for i, n in enumerate(luxo.model.dof_names) if n not in clip.joint_names]
        if not isinstance(clip, TrajectoryClip):
            assert np.array_equal(q[:, others], np.tile(luxo.home[others], (t.size, 1)))
        origins = np.array(data["origins"])
        frames = list(data["frames"])
        for k in (0, t.size // 2, t.size - 1):
            for f in ("shade", "elbow", "base_yaw"):
                assert np.allclose(origins[k, frames.index(f)], luxo.fk(q[k], f), atol=1e-6)


def test_the_page_of_a_plan_reaches_its_goal(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "plan.html"
    code, err = render(capsys, "arm", "--plan", "tool", "0.2", "0", "100mm", "-o", str(out))
    assert code == 0, err
    assert "plan of tool to [0.200, 0.000, 0.100] m" in err
    _, data = page_parts(out.read_text(encoding="utf-8"))
    arm = Rig("arm")
    q = np.array(data["q"])
    assert np.linalg.norm(arm.fk(q[-1], "tool") - [0.2, 0.0, 0.1]) < 1e-3  # FK, not the page's
    assert np.linalg.norm(arm.fk(q[0], "tool") - arm.fk(arm.home, "tool")) < 1e-9  # from home
    code, err = render(capsys, "arm", "--plan", "nosuch", "0.2", "0", "0.1", "-o", str(out))
    assert code == 2
    assert "no frame 'nosuch'" in err


# --- recordings ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Status]]:
    """A recording of Luxo nodding in lock-step, written by the writer, and its snapshots."""
    daemon = LockstepDaemon()
    info = RigInfoResponse.of(daemon.mailbox.info())
    path = tmp_path_factory.mktemp("rec") / "nod.jsonl"
    frames: list[Status] = []
    seq = daemon.mailbox.events_since(0)[0]
    with open(path, "w", encoding="utf-8", newline="") as f:
        writer = RecordingWriter(f, RecordingHeader.of(info, 200.0, "test"))
        for k in range(120):
            if k == 5:
                assert daemon.service.submit(SendEvent("nod")).result(timeout=0).accepted
            daemon.step()
            seq, entries = daemon.mailbox.events_since(seq)
            for entry in entries:
                writer.event(LogEntryModel.of(entry))
            snap = daemon.mailbox.snapshot()
            if frames and snap.tick == frames[-1].tick:
                continue  # the loop publishes at its telemetry rate, not every tick
            assert writer.frame(snap)
            frames.append(snap)
        writer.end("duration")
    return path, frames


def test_a_recording_renders_its_measured_motion(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, recorded: tuple[Path, list[Status]]
) -> None:
    path, frames = recorded
    out = tmp_path / "run.html"
    code, err = render(capsys, "luxo", "--recording", str(path), "-o", str(out))
    assert code == 0, err
    _, data = page_parts(out.read_text(encoding="utf-8"))
    assert data["source"] == "recording"
    assert data["t"] == [f.time - frames[0].time for f in frames]
    dofs = list(data["dof_names"])
    q = np.array(data["q"])
    for joint in frames[0].joints:
        measured = [f.joints[joint].position for f in frames]
        assert q[:, dofs.index(joint)].tolist() == measured
        assert data["series"]["position"][joint] == measured
        assert data["series"]["goal"][joint] == [f.joints[joint].goal for f in frames]
        assert data["series"]["effort"][joint] == [f.joints[joint].effort for f in frames]
    texts = [m["text"] for m in data["marks"]]
    assert "lamp: Idle → Nodding" in texts[0]
    code, err = render(capsys, "luxo", "--recording", str(path), "-o", str(tmp_path / "r.png"))
    assert code == 0, err


def test_a_bad_recording_is_refused_at_its_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, recorded: tuple[Path, list[Status]]
) -> None:
    lines = recorded[0].read_text(encoding="utf-8").splitlines(keepends=True)
    cut = tmp_path / "cut.jsonl"
    cut.write_text("".join(lines[:30]) + lines[30][:40], encoding="utf-8")
    code, err = render(capsys, "luxo", "--recording", str(cut), "-o", str(tmp_path / "x.html"))
    assert code == 2
    assert f"{cut}:31: the line is cut short" in err
    other = tmp_path / "other.jsonl"
    head = json.loads(lines[0])
    other.write_text(json.dumps({**head, "rig": "arm"}) + "\n" + "".join(lines[1:]))
    code, err = render(capsys, "luxo", "--recording", str(other), "-o", str(tmp_path / "x.html"))
    assert code == 2
    assert "a recording of the rig 'arm', not of 'luxo'" in err
    assert not (tmp_path / "x.html").exists()


# --- bad arguments ------------------------------------------------------------------------


def test_bad_arguments_are_refused_with_the_reason(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = str(tmp_path / "x.png")
    code, err = render(capsys, "luxo", "flip", "-o", out)
    assert code == 2
    assert "no clip 'flip' (clips: hop, nod, jump, walking, shy)" in err
    code, err = render(capsys, "luxo", "hop", "-o", str(tmp_path / "x.svg"))
    assert code == 2
    assert "write .html, .png, .gif" in err
    code, err = render(capsys, "luxo", "hop", "-o", str(tmp_path / "nowhere" / "x.png"))
    assert code == 2
    assert "no folder" in err
    folder = tmp_path / "taken.html"
    folder.mkdir()  # the output's name is a folder: it cannot be written
    code, err = render(capsys, "luxo", "hop", "-o", str(folder))
    assert code == 2
    assert f"-o {folder}:" in err
    code, err = render(capsys, "luxo", "-o", out)
    assert code == 2
    assert "give one of" in err
    code, err = render(capsys, "luxo", "hop", "--recording", "r.jsonl", "-o", out)
    assert code == 2
    assert "give one of" in err
    code, err = render(capsys, "luxo", "hop", "--at", "9s", "-o", out)
    assert code == 2
    assert "--at 9 s is outside the motion (0 to 3.500 s)" in err
    code, err = render(capsys, "nosuchrig", "hop", "-o", out)
    assert code == 2
    assert "nosuchrig" in err
    assert not Path(out).exists()


def test_png_without_matplotlib_says_what_to_install(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import motiond.daemon.render

    monkeypatch.setitem(sys.modules, "motiond.daemon.render.picture", None)  # import fails
    monkeypatch.delattr(motiond.daemon.render, "picture")
    code, err = render(capsys, "luxo", "hop", "-o", str(tmp_path / "x.gif"))
    assert code == 2
    assert "pip install 'motiond[render]'" in err
    code, err = render(capsys, "luxo", "hop", "-o", str(tmp_path / "x.html"))
    assert code == 0, err  # HTML needs nothing more
