"""Finding a rig configuration by path or by the name of a bundled rig."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["ConfigNotFound", "bundled_configs", "resolve_config"]


class ConfigNotFound(FileNotFoundError):
    """Neither a file nor a bundled rig has the requested name."""


def bundled_configs() -> dict[str, Path]:
    """The rig configs shipped with the package, by name (file name without ``.yaml``)."""
    root = resources.files("motiond.configs")
    found: dict[str, Path] = {}
    for entry in root.iterdir():
        name = entry.name
        if name.endswith(".yaml") and entry.is_file():
            found[name[: -len(".yaml")]] = Path(str(entry))
    return dict(sorted(found.items()))


def resolve_config(name_or_path: str) -> Path:
    """Return the config file meant by ``name_or_path``.

    A path to an existing file wins; otherwise a bundled rig of that name (with or without the
    ``.yaml`` suffix).

    Raises:
        ConfigNotFound: with the list of bundled rigs, when neither exists.
    """
    path = Path(name_or_path).expanduser()
    if path.is_file():
        return path
    bundled = bundled_configs()
    key = path.name[: -len(".yaml")] if path.name.endswith(".yaml") else path.name
    if key in bundled and (path.parent == Path(".") or not path.exists()):
        return bundled[key]
    choices = ", ".join(bundled) or "(none)"
    raise ConfigNotFound(
        f"no config file {name_or_path!r}: not a file, and not a bundled rig "
        f"(bundled rigs: {choices}); pass a path to a rig YAML or one of those names"
    )
