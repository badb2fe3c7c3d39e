"""URDF out: every bundled rig's URDF loads in yourdfpy (an independent parser and FK) with
the project's link poses, masses, centres of mass and inertias."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from motiond.controllers.config_source import load_yaml_text
from motiond.controllers.local import KinematicModel, load_kinematics
from motiond.controllers.local.joint import Joint, JointKind
from motiond.controllers.local.kinematics import forward_kinematics, frame_poses
from motiond.controllers.local.placement import Placement
from motiond.controllers.local.urdf_out import urdf_text

yourdfpy = pytest.importorskip("yourdfpy")

CONFIGS = Path(__file__).resolve().parents[3] / "configs"
RIGS = ("arm", "hand", "luxo", "luxo-feetech")


def _model(rig: str) -> KinematicModel:
    path = CONFIGS / f"{rig}.yaml"
    return load_kinematics(load_yaml_text(path.read_text(encoding="utf-8"), str(path)), name=rig)


def _load(text: str) -> object:
    return yourdfpy.URDF.load(
        io.StringIO(text),
        load_meshes=False,
        build_collision_scene_graph=False,
        load_collision_meshes=False,
    )


def _random_q(model: KinematicModel, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(np.maximum(model.lower, -3.0), np.minimum(model.upper, 3.0))


def _check_fk(model: KinematicModel, text: str, seed: int) -> None:
    robot = _load(text)
    rng = np.random.default_rng(seed)
    for _ in range(20):
        q = _random_q(model, rng)
        robot.update_cfg(dict(zip(model.dof_names, q, strict=True)))  # type: ignore[attr-defined]
        poses = frame_poses(model, forward_kinematics(model, q))
        for k, name in enumerate(model.frame_names):
            theirs = robot.get_transform(name, "base")  # type: ignore[attr-defined]
            np.testing.assert_allclose(theirs, poses[k], rtol=0, atol=1e-9, err_msg=name)


@pytest.mark.parametrize("rig", RIGS)
def test_fk_of_every_link_equals_the_projects(rig: str) -> None:
    model = _model(rig)
    _check_fk(model, urdf_text(model), seed=16)


@pytest.mark.parametrize("rig", RIGS)
def test_inertias_equal_the_models(rig: str) -> None:
    model = _model(rig)
    robot = _load(urdf_text(model))
    links = {link.name: link for link in robot.robot.links}  # type: ignore[attr-defined]
    for joint in model.joints:
        link = links[joint.name]
        if joint.inertia.mass == 0.0:
            assert link.inertial is None, joint.name
            continue
        inertial = link.inertial
        assert inertial.mass == joint.inertia.mass
        np.testing.assert_allclose(inertial.origin[:3, 3], joint.inertia.com, atol=1e-15)
        np.testing.assert_allclose(inertial.origin[:3, :3], np.eye(3), atol=0)
        np.testing.assert_allclose(inertial.inertia, joint.inertia.tensor, rtol=1e-15, atol=0)


@pytest.mark.parametrize("rig", RIGS)
def test_limits_and_dynamics_are_the_configs(rig: str) -> None:
    model = _model(rig)
    robot = _load(urdf_text(model))
    joints = {j.name: j for j in robot.robot.joints}  # type: ignore[attr-defined]
    for i, name in enumerate(model.dof_names):
        j = joints[name]
        spec = next(x for x in model.joints if x.name == name)
        assert j.type == spec.kind.value
        assert j.limit.lower == model.lower[i]
        assert j.limit.upper == model.upper[i]
        if np.isfinite(model.effort_limit[i]):
            assert j.limit.effort == model.effort_limit[i]
        if np.isfinite(model.velocity_limit[i]):
            assert j.limit.velocity == model.velocity_limit[i]
        if model.coulomb[i] or model.viscous[i] or model.damping[i]:
            assert float(j.dynamics.friction) == model.coulomb[i]  # yourdfpy keeps text
            assert float(j.dynamics.damping) == pytest.approx(model.damping[i] + model.viscous[i])


def test_what_urdf_cannot_say_is_in_comments() -> None:
    text = urdf_text(_model("luxo"))
    assert "base_x is a virtual joint" in text
    assert "shoulder has a spring" in text
    for custom in ("<spring", "<virtual", "motiond:"):
        assert custom not in text


def test_standard_dh_with_a_translated_after_and_offsets() -> None:
    """Standard DH (a ≠ 0 after the motion), joint offsets, a continuous joint, a fixed joint:
    FK still equal (the revolute joint split into the motion and a fixed joint)."""
    joints = [
        Joint("j1", placement=Placement.dh(0.1, 0.3, 0.05, 0.2), offset=0.4),
        Joint("j2", parent="j1", placement=Placement.dh(0.07, -1.2, 0.0, 0.0), offset=-0.3),
        Joint("fix", JointKind.FIXED, Placement.general((0.01, 0.02, 0.03), rpy=(0.1, 0.2, 0.3)),
              parent="j2"),
        Joint("slide", JointKind.PRISMATIC, Placement.dh(0.02, 0.5, 0.01, 0.3), parent="fix",
              offset=0.05),
    ]  # fmt: skip
    model = KinematicModel(joints, name="dh")
    text = urdf_text(model)
    assert 'type="continuous"' in text
    assert "j1__after" in text
    _check_fk(model, text, seed=3)


@pytest.mark.parametrize("rig", RIGS)
def test_export_then_import_is_the_same_model(rig: str) -> None:
    from dataclasses import replace

    from motiond.controllers.local.dynamics import inverse_dynamics
    from motiond.controllers.local.joint import Friction, JointCharacteristics
    from motiond.controllers.local.urdf_in import model_from_urdf

    model = _model(rig)
    virtual = [j.name for j in model.joints if j.virtual]
    back = model_from_urdf(urdf_text(model), name=rig, virtual=virtual)
    assert back.dof_names == model.dof_names
    np.testing.assert_array_equal(back.actuated, model.actuated)
    for a in ("T_before", "frame_offset", "mass", "com", "inertia_com"):
        np.testing.assert_allclose(getattr(back, a), getattr(model, a), rtol=0, atol=1e-12)
    for a in ("lower", "upper", "velocity_limit", "effort_limit", "coulomb", "revolute"):
        np.testing.assert_array_equal(getattr(back, a), getattr(model, a))
    assert back.frame_names == model.frame_names
    # URDF carries one viscous coefficient and no springs: the oracle is the model without them
    plain = KinematicModel(
        [replace(j, characteristics=JointCharacteristics(damping=j.characteristics.damping
                                                         + j.friction.viscous),
                 friction=Friction(coulomb=j.friction.coulomb)) for j in model.joints],
        model.extra_frames, name=rig,
    )  # fmt: skip
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = _random_q(model, rng)
        qd, qdd = rng.normal(size=model.n), rng.normal(size=model.n)
        tau = inverse_dynamics(back, q, qd, qdd)
        np.testing.assert_allclose(tau, inverse_dynamics(plain, q, qd, qdd), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("<robot name='r'><link name='a'>", ":1: not XML"),
        ("<robot name='r'><link name='a'/><link name='b'/>\n"
         "<joint name='f' type='floating'><parent link='a'/><child link='b'/></joint></robot>",
         ":2: joint 'f': type 'floating' is not supported"),
        ("<robot name='r'><link name='a'/><link name='b'/><link name='c'/>\n\n"
         "<joint name='j' type='fixed'><parent link='a'/><child link='b'/></joint>\n"
         "<joint name='k' type='fixed'><parent link='c'/><child link='b'/></joint></robot>",
         ":4: link 'b' is the child of joints 'j' and 'k'"),
        ("<robot name='r'><link name='a'/><link name='b'/></robot>",
         r"one root link .* \['a', 'b'\]"),
        ("<robot name='r'><link name='a'/><link name='b'/>\n"
         "<joint name='v' type='revolute'><parent link='a'/><child link='b'/>"
         "<limit lower='1' upper='0' effort='1' velocity='1'/></joint></robot>",
         ":2: joint 'v': limits: lower 1.0 must be ≤ upper 0.0"),
    ],
)  # fmt: skip
def test_a_malformed_urdf_is_refused_with_its_line(text: str, says: str) -> None:
    from motiond.controllers.local.joint import ModelError
    from motiond.controllers.local.urdf_in import model_from_urdf

    with pytest.raises(ModelError, match=says):
        model_from_urdf(text, file="bad.urdf")


FOREIGN = """<?xml version="1.0"?>
<robot name="two">
  <link name="world"/>
  <link name="upper"><inertial><origin xyz="0.1 0 0" rpy="0.3 -0.2 0.5"/><mass value="0.4"/>
    <inertia ixx="0.002" ixy="0.0001" ixz="0" iyy="0.003" iyz="0.0002" izz="0.004"/></inertial>
  </link>
  <link name="lower"/>
  <link name="tool0"/>
  <joint name="hip" type="continuous"><origin xyz="0 0.02 0.1" rpy="0.1 0.2 0.3"/>
    <parent link="world"/><child link="upper"/><axis xyz="0 0.6 0.8"/>
    <dynamics damping="0.01" friction="0.02"/></joint>
  <joint name="knee" type="prismatic"><origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
    <parent link="upper"/><child link="lower"/><axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.2" effort="5" velocity="0.5"/></joint>
  <joint name="tool_joint" type="fixed"><origin xyz="0 0 0.05"/>
    <parent link="lower"/><child link="tool0"/></joint>
</robot>
"""


def test_a_foreign_urdf_has_yourdfpys_fk_and_its_inertia() -> None:
    from motiond.controllers.local.urdf_in import model_from_urdf

    model = model_from_urdf(FOREIGN, file="two.urdf", name="two")
    assert model.dof_names == ("hip", "knee")
    assert np.isinf(model.lower[0])
    assert (model.lower[1], model.upper[1], model.effort_limit[1]) == (-0.1, 0.2, 5.0)
    assert (model.damping[0], model.coulomb[0]) == (0.01, 0.02)
    robot = _load(FOREIGN)
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = rng.uniform(-1.0, 1.0, 2) * (1.0, 0.1)
        robot.update_cfg({"hip": q[0], "knee": q[1]})  # type: ignore[attr-defined]
        poses = frame_poses(model, forward_kinematics(model, q))
        for ours, theirs in (("hip", "upper"), ("knee", "lower"), ("tool0", "tool0"),
                             ("upper", "upper"), ("world", "world")):  # fmt: skip
            expected = robot.get_transform(theirs, "world")  # type: ignore[attr-defined]
            np.testing.assert_allclose(poses[model.frame_index(ours)], expected, atol=1e-12)
    # the inertial's rotated frame: the tensor in the link's axes is R I Rᵀ (closed form)
    from motiond.controllers.local.frames import rotation_from_rpy

    R = rotation_from_rpy(0.3, -0.2, 0.5)
    I_rot = np.array([[0.002, 0.0001, 0], [0.0001, 0.003, 0.0002], [0, 0.0002, 0.004]])
    hip = model.joints[0].inertia  # in the link frame (the model's body frame turns z to the axis)
    np.testing.assert_allclose(hip.tensor, R @ I_rot @ R.T, atol=1e-15)
    np.testing.assert_allclose(hip.com, (0.1, 0, 0), atol=1e-15)
    assert hip.mass == 0.4


def test_a_standard_dh_model_round_trips() -> None:
    from motiond.controllers.local.urdf_in import model_from_urdf

    joints = [
        Joint("j1", placement=Placement.dh(0.1, 0.3, 0.05, 0.2), offset=0.4),
        Joint("j2", parent="j1", placement=Placement.dh(0.07, -1.2, 0.0, 0.0)),
    ]
    model = KinematicModel(joints, name="dh")
    back = model_from_urdf(urdf_text(model), name="dh")
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = rng.uniform(-3, 3, 2)
        ours = frame_poses(model, forward_kinematics(model, q))
        theirs = frame_poses(back, forward_kinematics(back, q))
        for k, name in enumerate(model.frame_names):
            np.testing.assert_allclose(theirs[back.frame_index(name)], ours[k], atol=1e-12)
