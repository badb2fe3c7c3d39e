"""Obstacles: signed distances against brute force, capsule distances against dense sampling,
the rig config's obstacles: section and its errors at file:line."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from motiond.controllers.config_source import ConfigError, load_yaml_text
from motiond.controllers.local import forward_kinematics, frame_poses, load_kinematics
from motiond.controllers.planning.body import body_capsules, worst_clash
from motiond.controllers.planning.obstacles import (
    Box,
    HalfSpace,
    Sphere,
    obstacles_from_data,
    parse_obstacles,
    point_margins,
    segment_margins,
)

CONFIGS = Path(__file__).resolve().parents[3] / "configs"


def _surface(box: Box, n: int = 41) -> np.ndarray:
    """Points on the box's six faces (world frame), ``n × n`` per face."""
    h = 0.5 * box.size
    u = np.linspace(-1.0, 1.0, n)
    a, b = np.meshgrid(u, u, indexing="ij")
    faces = []
    for axis in range(3):
        others = [k for k in range(3) if k != axis]
        for sign in (-1.0, 1.0):
            f = np.zeros((n * n, 3))
            f[:, axis] = sign * h[axis]
            f[:, others[0]] = a.ravel() * h[others[0]]
            f[:, others[1]] = b.ravel() * h[others[1]]
            faces.append(f)
    local = np.concatenate(faces)
    out: np.ndarray = local @ box.rotation.T + box.centre
    return out


def _inside(box: Box, p: np.ndarray) -> np.ndarray:
    local = (p - box.centre) @ box.rotation
    out: np.ndarray = np.all(np.abs(local) <= 0.5 * box.size, axis=-1)
    return out


def _box(yaw: float, pitch: float, size: tuple[float, float, float]) -> Box:
    R = Rotation.from_euler("ZY", [yaw, pitch]).as_matrix()
    return Box("b", np.array([0.1, -0.2, 0.3]), np.array(size), R, 0.0)


@settings(max_examples=40, deadline=None)
@given(
    yaw=st.floats(-math.pi, math.pi),
    pitch=st.floats(-1.0, 1.0),
    size=st.tuples(*[st.floats(0.02, 0.3)] * 3),
    point=st.tuples(*[st.floats(-0.4, 0.4)] * 3),
)
def test_box_distance_is_the_distance_to_its_surface_signed_by_inside(
    yaw: float, pitch: float, size: tuple[float, float, float], point: tuple[float, ...]
) -> None:
    box = _box(yaw, pitch, size)
    p = box.centre + np.array(point)
    surface = _surface(box)
    brute = float(np.min(np.linalg.norm(surface - p, axis=1)))
    spacing = 2.0 * max(size) / 40 * 0.5 * math.sqrt(2.0)  # half a face cell's diagonal
    d = float(box.distance(p))
    assert abs(abs(d) - brute) <= spacing + 1e-12
    assert (d < 0) == bool(_inside(box, p)) or abs(d) < 1e-12


def test_sphere_and_plane_distances_are_closed_forms() -> None:
    s = Sphere("s", np.array([1.0, 2.0, 3.0]), 0.5, 0.01)
    assert float(s.distance([1.0, 2.0, 4.0])) == pytest.approx(0.5)
    assert float(s.distance([1.0, 2.0, 3.0])) == pytest.approx(-0.5)
    n = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    h = HalfSpace("h", n, 0.2, 0.0)
    assert float(h.distance([1.0, 1.0, 7.0])) == pytest.approx(math.sqrt(2.0) - 0.2)
    assert float(h.distance([0.0, 0.0, 0.0])) == pytest.approx(-0.2)


@settings(max_examples=40, deadline=None)
@given(
    yaw=st.floats(-math.pi, math.pi),
    size=st.tuples(*[st.floats(0.02, 0.3)] * 3),
    a=st.tuples(*[st.floats(-0.5, 0.5)] * 3),
    b=st.tuples(*[st.floats(-0.5, 0.5)] * 3),
    kind=st.sampled_from(["box", "sphere", "plane"]),
)
def test_segment_distance_is_the_least_point_distance_along_it(
    yaw: float,
    size: tuple[float, float, float],
    a: tuple[float, ...],
    b: tuple[float, ...],
    kind: str,
) -> None:
    if kind == "box":
        ob: Box | Sphere | HalfSpace = _box(yaw, 0.3, size)
    elif kind == "sphere":
        ob = Sphere("s", np.array([0.1, -0.2, 0.3]), size[0], 0.0)
    else:
        ob = HalfSpace("p", np.array([math.cos(yaw), math.sin(yaw), 0.0]), 0.1, 0.0)
    A = np.array([0.1, -0.2, 0.3]) + np.array(a)
    B = np.array([0.1, -0.2, 0.3]) + np.array(b)
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    sampled = float(np.min(ob.distance(A + t * (B - A))))
    got = float(ob.segment_distance(A, B))
    step = float(np.linalg.norm(B - A)) / 4000
    assert got <= sampled + 1e-9  # never above what a sample shows
    assert got >= sampled - step - 1e-9  # and no lower than the samples allow (1-Lipschitz)


def test_margins_subtract_radius_and_clearance_per_obstacle() -> None:
    obs = (Sphere("s", np.zeros(3), 0.1, 0.02), HalfSpace("desk", np.eye(3)[2], -0.5, 0.01))
    m = point_margins(obs, np.array([[0.3, 0.0, 0.0]]), radius=0.05)
    assert m.shape == (2, 1)
    assert m[:, 0] == pytest.approx([0.3 - 0.1 - 0.05 - 0.02, 0.5 - 0.05 - 0.01])
    seg = segment_margins(obs, np.array([[0.3, 0.0, 0.0]]), np.array([[-0.3, 0.0, 0.0]]), 0.05)
    assert seg[:, 0] == pytest.approx([-0.1 - 0.05 - 0.02, 0.5 - 0.05 - 0.01])


GOOD = """\
obstacles:
  - {name: desk, type: plane, height: 2 cm, clearance: 10 mm}
  - name: mug
    type: box
    centre: [0.16, "40 mm", 0.05]
    size: [0.06, 0.06, "10 cm"]
    yaw: 90 deg
    clearance: 15 mm
    potential: 2
  - {name: ball, type: sphere, center: [0.1, -0.1, 0.1], radius: 30 mm, clearance: 1 cm}
  - {type: box, centre: [0, 0, 0], size: [1, 1, 1], rpy: [90 deg, 0, 0], clearance: 0}
"""


def test_a_config_section_parses_with_units() -> None:
    desk, mug, ball, anon = parse_obstacles(load_yaml_text(GOOD, "rig.yaml"))
    assert isinstance(desk, HalfSpace)
    assert desk.height == pytest.approx(0.02)
    assert desk.normal.tolist() == [0.0, 0.0, 1.0]
    assert desk.clearance == pytest.approx(0.01)
    assert isinstance(mug, Box)
    assert mug.centre == pytest.approx([0.16, 0.04, 0.05])
    assert mug.size == pytest.approx([0.06, 0.06, 0.1])
    assert mug.potential == 2.0
    assert mug.rotation == pytest.approx(Rotation.from_euler("z", 90, degrees=True).as_matrix())
    assert isinstance(ball, Sphere)
    assert ball.radius == pytest.approx(0.03)
    assert anon.name == "obstacle 3"
    assert isinstance(anon, Box)
    assert anon.rotation == pytest.approx(Rotation.from_euler("x", 90, degrees=True).as_matrix())


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


BAD = [
    ("  - {name: a, type: box, centre: [0, 0, 0], size: [1, 1, 1]}", "needs a clearance", "a,"),
    ("  - {name: a, type: cube, clearance: 0}", "one of box, sphere, plane", "cube"),
    ("  - {name: a, type: sphere, centre: [0, 0, 0], radius: -1, clearance: 0}", "> 0", "-1"),
    ("  - {name: a, type: box, centre: [0, 0], size: [1, 1, 1], clearance: 0}", "3 values", "a,"),
    ("  - {name: a, type: box, centre: [0, 0, 0], size: [1, 0, 1], clearance: 0}", "> 0", "a,"),
    ("  - {name: a, type: plane, normal: [0, 0, 0], clearance: 0}", "must not be zero", "a,"),
    ("  - {name: a, type: plane, clearance: -1 mm}", "≥ 0", "-1 mm"),
    ("  - {name: a, type: plane, clearance: 1, colour: red}", "unknown key", "colour"),
    ("  - {name: a, type: plane, clearance: 1, potential: 0}", "> 0", "potential"),
    ("  - {name: a, type: plane, clearance: 1 furlong}", "unknown length unit", "furlong"),
    (
        "  - {name: a, type: box, centre: [0, 0, 0], size: [1, 1, 1], yaw: 1, rpy: [0, 0, 0],"
        " clearance: 0}",
        "yaw or rpy",
        "rpy",
    ),
]


@pytest.mark.parametrize(("line", "words", "needle"), BAD)
def test_bad_specs_are_refused_at_their_file_and_line(line: str, words: str, needle: str) -> None:
    text = "name: rig\nobstacles:\n  - {name: ok, type: plane, clearance: 0}\n" + line + "\n"
    with pytest.raises(ConfigError, match=re.escape(words)) as err:
        parse_obstacles(load_yaml_text(text, "rig.yaml"))
    assert words in err.value.problem
    assert err.value.file == "rig.yaml"
    assert err.value.line == _line_of(text, needle)
    assert err.value.key.startswith("obstacles[1]")
    assert str(err.value).startswith(f"rig.yaml:{err.value.line}: obstacles[1]")


def test_repeated_names_and_a_non_list_are_refused() -> None:
    item = "  - {name: a, type: plane, clearance: 0}\n"
    text = "obstacles:\n" + item + item
    with pytest.raises(ConfigError, match="used twice") as err:
        parse_obstacles(load_yaml_text(text, "r.yaml"))
    assert err.value.line == 3
    with pytest.raises(ConfigError, match="must be a list") as err:
        parse_obstacles(load_yaml_text("obstacles: {desk: 1}\n", "r.yaml"))
    assert err.value.line == 1


def test_plain_data_from_the_api_is_parsed_with_the_same_rules() -> None:
    (box,) = obstacles_from_data(
        [{"type": "box", "centre": [0, 0, 0.1], "size": [0.1, 0.1, 0.2], "clearance": 0.01}]
    )
    assert isinstance(box, Box)
    assert box.size == pytest.approx([0.1, 0.1, 0.2])
    with pytest.raises(ConfigError, match="needs a clearance") as err:
        obstacles_from_data(
            [{"type": "plane", "clearance": 0}, {"type": "box", "centre": [0, 0, 0]}],
            where="POST /v1/plan",
        )
    assert str(err.value).startswith("POST /v1/plan: obstacles[1]: box")
    assert "needs a clearance" in err.value.problem
    assert obstacles_from_data(None) == ()


_ATOMS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-3, 3),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["", "x", "1 mm", "3 furlong", "box", "sphere", "plane", "30 deg"]),
)
_KEYS = st.sampled_from(
    ["name", "type", "clearance", "potential", "centre", "center", "size", "yaw", "rpy",
     "radius", "normal", "height", "colour"]
)  # fmt: skip
_JUNK = st.recursive(
    _ATOMS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_KEYS, inner, max_size=5),
    max_leaves=12,
)


@settings(max_examples=150, deadline=None)
@given(
    data=st.lists(
        st.dictionaries(_KEYS, _JUNK, max_size=7)
        | st.fixed_dictionaries(
            {"type": st.sampled_from(["box", "sphere", "plane"]), "clearance": _JUNK},
            optional={"centre": _JUNK, "size": _JUNK, "radius": _JUNK, "yaw": _JUNK},
        ),
        max_size=3,
    )
    | _JUNK
)
def test_hostile_data_is_refused_with_a_config_error_or_parsed(data: object) -> None:
    refused: ConfigError | None = None
    try:
        obstacles = obstacles_from_data(data)
    except ConfigError as exc:  # the only way it may fail
        refused = exc
    if refused is not None:
        assert str(refused).startswith("request")
        return
    for o in obstacles:  # what parses is finite and of sane size
        assert math.isfinite(o.clearance)
        assert o.clearance >= 0.0


def test_absurd_sizes_are_typos() -> None:
    with pytest.raises(ConfigError, match="within ±1000 m"):
        obstacles_from_data(
            [{"type": "sphere", "centre": [0, 0, 0], "radius": 1e308, "clearance": 0}]
        )


def test_the_arm_config_declares_its_desk_and_every_named_pose_is_clear_of_it() -> None:
    text = (CONFIGS / "arm.yaml").read_text()
    doc = load_yaml_text(text, "arm.yaml")
    obstacles = parse_obstacles(doc)
    assert [o.name for o in obstacles] == ["desk", "block"]
    model = load_kinematics(doc, name="arm")
    joints = ["waist", "shoulder", "elbow", "wrist_pitch", "wrist_roll"]
    caps = body_capsules(model, joints, 0.015)
    poses = [doc.data["poses"]["home"], doc.data["poses"]["ready"], doc.data["shutdown"]["park"]]
    for pose in poses:
        q = model.q_from({j: math.radians(float(str(v).split()[0])) for j, v in pose.items()})
        clash = worst_clash(model, caps, obstacles, q[None])
        assert clash is not None
        assert clash.margin > 0.0, clash
    # the target of 'reach' too
    target = np.array(doc.data["targets"]["target"])
    assert float(np.min(point_margins(obstacles, target, 0.015))) > 0.0


def test_capsules_follow_the_links_and_skip_the_mount() -> None:
    doc = load_yaml_text((CONFIGS / "arm.yaml").read_text(), "arm.yaml")
    model = load_kinematics(doc, name="arm")
    caps = body_capsules(model, ["waist", "shoulder", "elbow"], 0.02, {"tool": 0.01})
    assert caps.names == (
        "waist→shoulder",
        "shoulder→elbow",
        "elbow→wrist_pitch",
        "wrist_pitch→wrist_roll",
        "wrist_roll→gripper",
        "wrist_roll→tool",
    )
    assert caps.radius.tolist() == [0.02] * 5 + [0.01]
    q = np.radians([10.0, -30.0, 45.0, 5.0, 0.0, 0.0])
    a, b = caps.segments(model, q)
    origins = frame_poses(model, forward_kinematics(model, q))[:, :3, 3]
    assert b[2] == pytest.approx(origins[model.frame_index("wrist_pitch")])
    assert float(np.linalg.norm(b[1] - a[1])) == pytest.approx(0.12)  # the upper arm
    with pytest.raises(ValueError, match="no capsule"):
        body_capsules(model, ["waist"], 0.02, {"elbow→tool": 0.01})
