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
