"""The clip YAML format: units, held joints, errors with file:line:key, the shipped clips."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.motion import (
    BlendIn,
    Interpolation,
    JointLimits,
    Looped,
    builtin_clip_names,
    builtin_clip_text,
    load_clip_text,
)

CLIP = """\
clip: wave
joints: [shoulder, head]
angle_unit: deg
keys:
  - pose: {shoulder: 10, head: "0.1 rad"}
  - after: 500 ms
    pose: {shoulder: "30 deg"}
    interpolation: min_jerk
  - at: 1.5 s
    pose: {shoulder: 0, head: 0}
    interpolation: smoothstep
"""


def test_units_defaults_and_held_joints(luxo_limits: JointLimits) -> None:
    clip = load_clip_text(CLIP, "wave.yaml", luxo_limits)
    assert clip.name == "wave"
    assert clip.joint_names == ("shoulder", "head")
    np.testing.assert_allclose(clip.times, [0.0, 0.5, 1.5])
    np.testing.assert_allclose(
        clip.positions,
        [[math.radians(10), 0.1], [math.radians(30), 0.1], [0.0, 0.0]],  # head held at key 1
        rtol=1e-12,
    )
    assert clip.interpolations == (Interpolation.MIN_JERK, Interpolation.MIN_JERK)
    assert clip.limits is not None
    assert clip.limits.names == ("shoulder", "head")


def _error(text: str, limits: JointLimits | None = None) -> ConfigError:
    with pytest.raises(ConfigError, match=r"^wave\.yaml(:\d+)?: ") as info:
        load_clip_text(text, "wave.yaml", limits)
    return info.value


@pytest.mark.parametrize(
    ("old", "new", "line", "key", "message"),
    [
        (
            "joints: [shoulder, head]",
            "joints: [shoulder, knee]",
            2,
            "joints[1]",
            "unknown joint 'knee'; this rig's joints: base_yaw, shoulder, elbow, head",
        ),
        (
            '    pose: {shoulder: "30 deg"}',
            '    pose: {shoulder: "30 furlongs"}',
            7,
            "keys[1].pose.shoulder",
            "unknown angle unit 'furlongs'",
        ),
        (
            "    interpolation: min_jerk",
            "    interpolation: bezier",
            8,
            "keys[1].interpolation",
            "unknown interpolation 'bezier'; use one of linear, min_jerk, cubic, pchip",
        ),
        ("  - at: 1.5 s", "  - at: 0.2 s", 9, "keys[2].at", "is not after the previous key"),
        (
            "  - after: 500 ms",
            "  - after: 500 ms\n    speed: 2",
            7,
            "keys[1].speed",
            "unknown key; expected one of: at, after, pose, frames, interpolation",
        ),
        (
            '    pose: {shoulder: "30 deg"}',
            "    pose: {shoulder: 30, elbow: 3}",
            7,
            "keys[1].pose.elbow",
            "unknown key; expected one of: shoulder, head",
        ),
        (
            '  - pose: {shoulder: 10, head: "0.1 rad"}',
            "  - pose: {shoulder: 10}",
            5,
            "keys[0].pose",
            "the first pose must give every joint; missing: head",
        ),
        (
            '  - pose: {shoulder: 10, head: "0.1 rad"}',
            "  - after: 1 s\n    pose: {shoulder: 10, head: 0}",
            5,
            "keys[0].after",
            "the first key is the start",
        ),
        (
            "  - at: 1.5 s",
            "  - pose: {head: 1}\n  - at: 1.5 s",
            9,
            "keys[2]",
            "needs 'at' (absolute time) or 'after'",
        ),
        ("angle_unit: deg", "angle_unit: grad", 3, "angle_unit", "must be rad or deg"),
        ("clip: wave", "clip: wave\njoints: [head]", 3, "joints", "duplicate key"),
        # Limits: the shoulder's upper limit is 90°; the error names the key's line and joint.
        (
            '    pose: {shoulder: "30 deg"}',
            '    pose: {shoulder: "95 deg"}',
            7,
            "keys[1].pose.shoulder",
            "joint shoulder reaches 1.65806 rad (95.0°), outside its limits [-60.0°, 90.0°]",
        ),
        # Too fast for 6 rad/s: 60° in 0.1 s, min-jerk peak 1.875·1.0472/0.1 = 19.63 rad/s.
        (
            '  - after: 500 ms\n    pose: {shoulder: "30 deg"}',
            '  - after: 100 ms\n    pose: {shoulder: "-50 deg"}',
            7,
            "keys[1].pose.shoulder",
            "joint shoulder reaches 19.63 rad/s, above its velocity limit 6 rad/s",
        ),
    ],
)
def test_errors_name_file_line_and_key(
    luxo_limits: JointLimits, old: str, new: str, line: int, key: str, message: str
) -> None:
    assert old in CLIP
    err = _error(CLIP.replace(old, new), luxo_limits)
    assert err.file == "wave.yaml"
    assert (err.line, err.key) == (line, key), str(err)
    assert message in err.problem, str(err)
    assert str(err).startswith(f"wave.yaml:{line}: {key}: ")


def test_limit_error_on_a_held_joint_names_the_key(luxo_limits: JointLimits) -> None:
    # head is held (not listed) at key 2, but the cubic run bulges past its 80° limit
    # between keys 1 and 2: the error points at key 2 itself.
    text = """\
clip: bulge
joints: [shoulder, head]
interpolation: cubic
keys:
  - pose: {shoulder: 0, head: 0}
  - after: 0.4 s
    pose: {head: 1.3}
  - after: 1 s
    pose: {shoulder: 0.2}
  - after: 0.4 s
    pose: {head: 0}
"""
    err = _error(text, luxo_limits)
    assert (err.line, err.key) == (8, "keys[2]"), str(err)
    assert "joint head reaches" in err.problem
    assert "use pchip" in err.problem
    load_clip_text(text.replace("cubic", "pchip"), "bulge.yaml", luxo_limits)


def test_empty_and_malformed_files() -> None:
    assert _error("").problem == "the clip file is empty"
    assert _error("clip: [unclosed").key == "(syntax)"
    err = _error("clip: x\njoints: [a]\n")
    assert "missing 'keys'" in err.problem
    err = _error("clip: x\njoints: [a]\nkeys: [{pose: {a: 0}}]\n")
    assert (err.line, err.key) == (3, "keys")


def test_shipped_clips_load_for_the_luxo_lamp(luxo_limits: JointLimits) -> None:
    assert set(builtin_clip_names()) >= {"hop", "nod"}
    for name in ("hop", "nod"):
        text, file = builtin_clip_text(name)
        clip = load_clip_text(text, file, luxo_limits)
        assert clip.joint_names == ("base_yaw", "shoulder", "elbow", "head")
        # At rest at both ends, and comfortably inside the XL330's ≈ 6 rad/s.
        for at in (0.0, clip.duration):
            np.testing.assert_allclose(clip.sample(at)[1], 0.0, atol=1e-12)
        t = np.linspace(0.0, clip.duration, 20001)
        _, qd, _ = clip.sample_grid(t)
        assert np.max(np.abs(qd)) < 0.8 * 6.0
    hop = load_clip_text(*builtin_clip_text("hop"), luxo_limits)
    # The hop crouches (elbow folds past 80°) before it stretches (elbow under 30°).
    q = hop.sample_grid(np.linspace(0.0, hop.duration, 2001))[0]
    i_crouch = int(np.argmax(q[:, 2]))
    assert math.degrees(q[i_crouch, 2]) > 80.0
    assert math.degrees(np.min(q[i_crouch:, 2])) < 30.0
    nod = load_clip_text(*builtin_clip_text("nod"), luxo_limits)
    assert nod.loop
    Looped(nod, 3)  # joins end to start
    # Started from a different pose, the clip blends in without a jump.
    start = nod.positions[0] + np.radians([5.0, -3.0, 4.0, 10.0])
    played = BlendIn(nod, start, limits=luxo_limits)
    np.testing.assert_allclose(played.sample(0.0)[0], start, atol=1e-12)
    with pytest.raises(KeyError, match=r"built-in clips: (\w+, )*hop, (\w+, )*nod\b"):
        builtin_clip_text("moonwalk")


def test_the_format_example_in_the_docs_loads(luxo_limits: JointLimits) -> None:
    page = (Path(__file__).resolve().parents[3] / "docs" / "motion.md").read_text("utf-8")
    example = page.split("```yaml\n", 1)[1].split("```", 1)[0]
    clip = load_clip_text(example, "docs/motion.md", luxo_limits)
    assert clip.name == "hop"
    np.testing.assert_allclose(clip.times, [0.0, 0.5, 1.2])
    assert clip.positions[1, 3] == pytest.approx(math.radians(-50.0))
