"""``motiond urdf``: writes a file yourdfpy loads, with every link of the rig; refuses a rig
without kinematics naming the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from motiond.daemon import exit_codes
from motiond.daemon.cli import main

yourdfpy = pytest.importorskip("yourdfpy")


def test_writes_a_urdf_that_loads(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "luxo.urdf"
    assert main(["urdf", "luxo", "-o", str(out)]) == exit_codes.OK
    robot = yourdfpy.URDF.load(str(out), load_meshes=False, build_collision_scene_graph=False)
    links = {link.name for link in robot.robot.links}
    assert {"base", "base_x", "base_yaw", "shoulder", "elbow", "shade"} <= links
    assert "→" in capsys.readouterr().err


def test_refuses_a_rig_without_kinematics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source = (Path(__file__).resolve().parents[2] / "configs" / "luxo.yaml").read_text()
    rig = tmp_path / "bare.yaml"
    rig.write_text(source.split("\nkinematics:", 1)[0] + "\n")  # the rig before its kinematics
    code = main(["urdf", str(rig)])
    err = capsys.readouterr().err
    assert code == exit_codes.REFUSED, err
    assert str(rig) in err


CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _urdf_rig(tmp_path: Path, rig: str, urdf: str, virtual: list[str]) -> Path:
    """The bundled ``rig`` with ``kinematics: {urdf: ...}`` in place of its YAML kinematics."""
    import yaml

    data = yaml.safe_load((CONFIGS / f"{rig}.yaml").read_text(encoding="utf-8"))
    source = data["kinematics"]
    extras = {  # what URDF cannot say, kept in the YAML
        name: {k: v for k, v in spec.items() if k in ("spring", "limit_torque")}
        for name, spec in source["joints"].items()
        if "spring" in spec or "limit_torque" in spec
    }
    data["kinematics"] = {"urdf": urdf, "virtual": virtual}
    if extras:
        data["kinematics"] |= {"angle_unit": source.get("angle_unit", "rad"), "joints": extras}
    path = tmp_path / f"{rig}-urdf.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@pytest.mark.parametrize("rig", ["arm", "luxo"])
def test_a_rig_from_its_urdf_is_the_yaml_rigs_model(rig: str, tmp_path: Path) -> None:
    import numpy as np

    from motiond.controllers.local.dynamics import inverse_dynamics
    from motiond.daemon.behaviour import load_behaviour
    from motiond.daemon.rig_loader import load_rig_file

    assert main(["urdf", rig, "-o", str(tmp_path / "robot.urdf")]) == exit_codes.OK
    yaml_model = load_behaviour(load_rig_file(CONFIGS / f"{rig}.yaml")).model
    assert yaml_model is not None
    virtual = [j.name for j in yaml_model.joints if j.virtual]
    path = _urdf_rig(tmp_path, rig, "robot.urdf", virtual)
    model = load_behaviour(load_rig_file(path)).model
    assert model is not None
    assert model.dof_names == yaml_model.dof_names
    assert model.frame_names == yaml_model.frame_names
    np.testing.assert_array_equal(model.actuated, yaml_model.actuated)
    for a in ("T_before", "frame_offset", "mass", "com", "inertia_com"):
        np.testing.assert_allclose(getattr(model, a), getattr(yaml_model, a), rtol=0, atol=1e-12)
    for a in ("lower", "upper", "velocity_limit", "effort_limit", "coulomb"):
        np.testing.assert_array_equal(getattr(model, a), getattr(yaml_model, a))
    for a in ("stiffness", "rest", "limit_stiffness", "limit_damping"):
        np.testing.assert_array_equal(getattr(model, a), getattr(yaml_model, a))
    rng = np.random.default_rng(11)
    for _ in range(5):  # beyond the limits too (the limit torques act there)
        q = rng.uniform(np.maximum(model.lower, -2) - 0.2, np.minimum(model.upper, 2) + 0.2)
        qd, qdd = rng.normal(size=model.n), rng.normal(size=model.n)
        for passive in (False, True):
            ours = inverse_dynamics(model, q, qd, qdd, passive=passive)
            theirs = inverse_dynamics(yaml_model, q, qd, qdd, passive=passive)
            np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)
    # the load-time feasibility check sees the same rig (Luxo holds up only with its spring)
    assert main(["check-config", str(path)]) == exit_codes.OK


def test_a_missing_or_malformed_urdf_is_refused_at_its_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rig = _urdf_rig(tmp_path, "arm", "gone.urdf", [])
    assert main(["urdf", str(rig)]) == exit_codes.REFUSED
    err = capsys.readouterr().err
    assert f"{rig}:" in err, err
    assert "kinematics.urdf" in err, err
    assert "gone.urdf" in err, err
    (tmp_path / "bad.urdf").write_text("<robot name='r'>\n<link name='a'>\n</robot>\n")
    rig = _urdf_rig(tmp_path, "arm", "bad.urdf", [])
    assert main(["urdf", str(rig)]) == exit_codes.REFUSED
    err = capsys.readouterr().err
    assert "bad.urdf:3: not XML" in err, err


def test_a_spring_for_a_joint_the_urdf_lacks_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import yaml

    assert main(["urdf", "arm", "-o", str(tmp_path / "robot.urdf")]) == exit_codes.OK
    rig = _urdf_rig(tmp_path, "arm", "robot.urdf", [])
    data = yaml.safe_load(rig.read_text(encoding="utf-8"))
    data["kinematics"]["joints"] = {"wrist": {"spring": {"stiffness": 0.1}}}
    rig.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    assert main(["urdf", str(rig)]) == exit_codes.REFUSED
    err = capsys.readouterr().err
    assert "kinematics.joints.wrist: unknown key 'wrist'; allowed: " in err, err
    assert "shoulder" in err, err
