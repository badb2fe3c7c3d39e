"""The URDF a rig's ``kinematics: {urdf: FILE}`` names, read for the I/O-free model loader.

:func:`motiond.controllers.local.load_kinematics` takes the file's text (``controllers`` does no
file I/O); this reads it — relative to the rig file, bounded and UTF-8 like a config.
"""

from __future__ import annotations

from pathlib import Path

from motiond.controllers.config_source import ConfigDocument, ConfigError
from motiond.daemon.config_file import read_config_file

__all__ = ["urdf_path_of", "urdf_text_of"]


def urdf_path_of(kinematics: ConfigDocument, rig_file: str | Path) -> Path | None:
    """The URDF file the ``kinematics:`` section names (relative to the rig file), or None."""
    data = kinematics.data
    if not isinstance(data, dict) or not isinstance(data.get("urdf"), str):
        return None
    path = Path(data["urdf"])
    return path if path.is_absolute() else Path(rig_file).parent / path


def urdf_text_of(kinematics: ConfigDocument, rig_file: str | Path) -> str | None:
    """The text of the URDF the ``kinematics:`` section names, or None when it names none.

    Raises:
        ConfigError: naming the section's ``urdf:`` line when the file cannot be read.
    """
    data = kinematics.data
    if not isinstance(data, dict) or "urdf" not in data:
        return None
    value = data["urdf"]
    if not isinstance(value, str):
        return None  # the loader refuses it at its line
    path = Path(value)
    if not path.is_absolute():
        path = Path(rig_file).parent / path
    try:
        return read_config_file(path, value)
    except ConfigError as exc:
        raise kinematics.error(("urdf",), f"{path}: {exc.problem}") from None
