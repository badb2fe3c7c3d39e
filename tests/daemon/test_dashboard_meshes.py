"""The 3-D view's meshes: a rig whose kinematics come from a URDF file that draws its links with
meshes is served that URDF, each mesh renamed to ``/v1/urdf/meshes/<n>/<name>``, and exactly those
files (daemon/urdf_meshes.py). Oracles: the files' own bytes, the URDF as written (XML parsed
here), the rig's model (its joint names), and requests for anything else answered 404."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

from motiond.daemon import exit_codes
from motiond.daemon.api import ApiServer, ApiSettings
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.cli import main
from motiond.daemon.loop_service import LoopService
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.rig_views import RigViews
from motiond.daemon.runner import _diagram, rig_info
from motiond.daemon.urdf_meshes import MESH_URL, serve_meshes
from tests.daemon.test_api_support import short_tmp
from tests.daemon.test_urdf_cli import _urdf_rig

STL = (
    "solid tri\nfacet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 0.05 0 0\n"
    "  vertex 0 0.05 0\n endloop\nendfacet\nendsolid tri\n"
)
_VISUAL_GEOMETRY = re.compile(r"(<visual>.*?<geometry>)(.*?)(</geometry>)", re.S)


def _with_meshes(urdf: str, names: list[str]) -> str:
    """``urdf`` with its first ``len(names)`` visuals drawn by the mesh files ``names``."""
    it = iter(names)

    def swap(m: re.Match[str]) -> str:
        name = next(it, None)
        return m.group(0) if name is None else f'{m.group(1)}<mesh filename="{name}"/>{m.group(3)}'

    return _VISUAL_GEOMETRY.sub(swap, urdf)


@pytest.fixture
def mesh_rig(tmp_path: Path) -> Path:
    return write_mesh_rig(tmp_path)


def write_mesh_rig(tmp_path: Path) -> Path:
    """The arm from a URDF in the ROS layout ``myrig/urdf/robot.urdf`` + ``myrig/meshes/``, its
    visuals: a relative STL, a package:// STL, the same STL again, a missing one, an OBJ."""
    pkg = tmp_path / "myrig"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "meshes").mkdir()
    (pkg / "meshes" / "base.stl").write_text(STL)
    (pkg / "meshes" / "arm.stl").write_bytes(STL.encode() + b"\n")
    (pkg / "meshes" / "tool.obj").write_text("v 0 0 0\n")
    exported = tmp_path / "exported.urdf"
    assert main(["urdf", "arm", "-o", str(exported)]) == exit_codes.OK
    text = _with_meshes(
        exported.read_text(),
        [
            "../meshes/base.stl",
            "package://myrig/meshes/arm.stl",
            "../meshes/base.stl",
            "../meshes/gone.stl",
            "../meshes/tool.obj",
        ],
    )
    (pkg / "urdf" / "robot.urdf").write_text(text)
    return _urdf_rig(pkg, "arm", "urdf/robot.urdf", [])


@contextmanager
def api_of(rig_file: Path) -> Iterator[tuple[httpx.Client, RigViews]]:
    rig = load_rig_file(rig_file)
    behaviour = load_behaviour(rig)
    views = RigViews(rig, behaviour)
    service = LoopService(rig_info(rig, behaviour), _diagram(behaviour))
    service.attach_rig_views(views)
    with short_tmp() as tmp:
        server = ApiServer(service, ApiSettings(socket=tmp / "rig.sock"))
        server.start()
        try:
            transport = httpx.HTTPTransport(uds=str(server.socket_path))
            with httpx.Client(transport=transport, base_url="http://motiond", timeout=30) as c:
                yield c, views
        finally:
            server.stop()


def _mesh_names(urdf: str) -> list[str]:
    return [m.get("filename", "") for m in ET.fromstring(urdf).iter("mesh")]


def test_the_urdf_files_meshes_are_served_and_nothing_else(mesh_rig: Path) -> None:
    pkg = mesh_rig.parent
    with api_of(mesh_rig) as (http, views):
        r = http.get("/v1/urdf")
        assert r.status_code == 200, r.text
        names = _mesh_names(r.text)
        assert names == [
            f"{MESH_URL}/0/base.stl",
            f"{MESH_URL}/1/arm.stl",
            f"{MESH_URL}/0/base.stl",  # one file, one name
            "../meshes/gone.stl",  # left as written: the page draws nothing for it
            "../meshes/tool.obj",
        ]
        skipped = dict(views.skipped_meshes)
        assert "not a readable file" in skipped["../meshes/gone.stl"]
        assert ".stl" in skipped["../meshes/tool.obj"]
        # The page poses the rig by joint name: the URDF's joints are the model's.
        model = load_behaviour(load_rig_file(mesh_rig)).model
        assert model is not None
        joints = {j.get("name") for j in ET.fromstring(r.text).iter("joint")}
        assert set(model.dof_names) <= joints
        for name, file in (("0/base.stl", "base.stl"), ("1/arm.stl", "arm.stl")):
            got = http.get(f"{MESH_URL}/{name}")
            assert got.status_code == 200
            assert got.headers["content-type"] == "model/stl"
            assert got.content == (pkg / "meshes" / file).read_bytes()
        for other in (
            "0/arm.stl",  # a file the URDF names, but not under this index
            "2/base.stl",
            "0/..%2F..%2Furdf%2Frobot.urdf",
            "1/..%2Ftool.obj",
            "0/%2Fetc%2Fpasswd",
        ):
            assert http.get(f"{MESH_URL}/{other}").status_code == 404, other
        assert http.get(f"{MESH_URL}/x/base.stl").status_code == 422


def test_a_rig_without_meshes_keeps_the_simple_shapes(tmp_path: Path) -> None:
    exported = tmp_path / "robot.urdf"
    assert main(["urdf", "arm", "-o", str(exported)]) == exit_codes.OK
    rig = _urdf_rig(tmp_path, "arm", "robot.urdf", [])
    again = tmp_path / "again.urdf"
    assert main(["urdf", str(rig), "-o", str(again)]) == exit_codes.OK
    with api_of(rig) as (http, _):
        text = http.get("/v1/urdf").text
        assert _mesh_names(text) == []
        assert text == again.read_text()  # exactly what motiond urdf writes for this rig


def test_mesh_names_resolve_as_urdf_tools_do(tmp_path: Path) -> None:
    """Relative to the URDF, absolute, file:// and package:// (a folder above the URDF)."""
    pkg = tmp_path / "pkg"
    (pkg / "urdf").mkdir(parents=True)
    mesh = pkg / "m.stl"
    mesh.write_text(STL)
    urdf = pkg / "urdf" / "r.urdf"
    text = "".join(
        f'<mesh filename="{n}"/>'
        for n in (
            "../m.stl",
            str(mesh),
            f"file://{mesh}",
            "package://pkg/m.stl",
            "package://nowhere/m.stl",
            "http://example.com/m.stl",
        )
    )
    served = serve_meshes(f"<robot>{text}</robot>", urdf)
    names = _mesh_names(served.text)
    assert names[:4] == [f"{MESH_URL}/0/m.stl"] * 4
    assert names[4:] == ["package://nowhere/m.stl", "http://example.com/m.stl"]
    assert served.meshes["0/m.stl"].path == mesh.resolve()
    assert next(why for _, why in served.skipped).startswith("no folder 'nowhere' above")
