"""The meshes a rig's own URDF file draws its links with, served to the dashboard's 3-D view.

A rig whose ``kinematics: {urdf: FILE}`` names a URDF with ``<mesh filename="…"/>`` visuals is
drawn with those meshes rather than with the simple shapes ``motiond urdf`` writes: the URDF's
text goes to the page with each mesh's file name rewritten to ``/v1/urdf/meshes/<n>/<name>``,
and exactly those files are served — an index of the files the URDF names, never a path from
a request (so no request can reach another file). File names may be relative to the URDF,
absolute, ``file://…`` or ``package://PKG/…`` (PKG found as a folder above the URDF, the ROS
layout ``PKG/urdf/robot.urdf`` + ``PKG/meshes/…``). A mesh that cannot be served — missing, of
a kind the page cannot draw (only STL and COLLADA: urdf-loader's), or larger than
:data:`MAX_MESH_BYTES` — is left as written and listed in :attr:`ServedUrdf.skipped` with why;
the page draws nothing for it. Textures a COLLADA file names are not served.
"""

from __future__ import annotations

import re
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["MAX_MESH_BYTES", "MESH_TYPES", "MESH_URL", "MeshFile", "ServedUrdf", "serve_meshes"]

MESH_URL = "/v1/urdf/meshes"
"""Where the served meshes are (``MESH_URL/<n>/<file name>``)."""

MESH_TYPES = {".stl": "model/stl", ".dae": "model/vnd.collada+xml"}
"""Mesh files the page can draw (urdf-loader's STL and COLLADA loaders) and their media types."""

MAX_MESH_BYTES = 64 * 1024 * 1024
"""Largest mesh file served [bytes] (a browser on a Raspberry Pi draws far less)."""

_MESH = re.compile(r"""(<mesh\b[^>]*?\bfilename\s*=\s*)(["'])(.*?)\2""", re.S)


@dataclass(frozen=True)
class MeshFile:
    """One served mesh: its file and media type."""

    path: Path
    media_type: str


@dataclass(frozen=True)
class ServedUrdf:
    """A URDF's text with its meshes' names rewritten, and the files behind them.

    Attributes:
        text: the URDF, each servable mesh named ``MESH_URL/<n>/<file name>``.
        meshes: served name (``<n>/<file name>``) → file.
        skipped: (file name as written, why it is not served).
    """

    text: str
    meshes: dict[str, MeshFile] = field(default_factory=dict)
    skipped: tuple[tuple[str, str], ...] = ()


def _mesh_path(filename: str, urdf_file: Path) -> Path | str:
    """The file a mesh name means, or why it means none."""
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://") :].partition("/")
        for folder in urdf_file.resolve().parents:
            if folder.name == package:
                return folder / rest
        return f"no folder {package!r} above {urdf_file} (package:// is looked up there)"
    if filename.startswith("file://"):
        return Path(urllib.parse.unquote(filename[len("file://") :]))
    if "://" in filename:
        return "only relative, absolute, file:// and package:// names are served"
    path = Path(filename)
    return path if path.is_absolute() else urdf_file.parent / path


def serve_meshes(text: str, urdf_file: Path) -> ServedUrdf:
    """``text`` (the URDF at ``urdf_file``) with its servable meshes renamed for the page."""
    meshes: dict[str, MeshFile] = {}
    by_file: dict[Path, str] = {}
    skipped: list[tuple[str, str]] = []

    def rename(m: re.Match[str]) -> str:
        written = m.group(3)
        path = _mesh_path(written, urdf_file)
        if isinstance(path, str):
            skipped.append((written, path))
            return m.group(0)
        media = MESH_TYPES.get(path.suffix.lower())
        if media is None:
            skipped.append((written, f"the page draws only {', '.join(MESH_TYPES)} meshes"))
            return m.group(0)
        try:
            size = path.stat().st_size if path.is_file() else -1
        except OSError:
            size = -1
        if size < 0:
            skipped.append((written, f"{path} is not a readable file"))
            return m.group(0)
        if size > MAX_MESH_BYTES:
            skipped.append((written, f"{size} bytes, more than {MAX_MESH_BYTES} served"))
            return m.group(0)
        real = path.resolve()
        name = by_file.get(real)
        if name is None:
            name = f"{len(meshes)}/{path.name}"
            meshes[name] = MeshFile(real, media)
            by_file[real] = name
        quoted = "/".join(urllib.parse.quote(part) for part in name.split("/", 1))
        return f"{m.group(1)}{m.group(2)}{MESH_URL}/{quoted}{m.group(2)}"

    renamed = _MESH.sub(rename, text)
    return ServedUrdf(renamed, meshes, tuple(skipped))
