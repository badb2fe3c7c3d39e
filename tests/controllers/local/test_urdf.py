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
