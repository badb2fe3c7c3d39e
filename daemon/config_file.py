"""Reading a config or behaviour file: bounded, UTF-8, a :class:`ConfigError` naming the file.

A module of its own, importing nothing of the daemon, so that the offline tools
(``motiond check``, ``trace``, ``diagram``) read files without importing the drivers.
"""

from __future__ import annotations

import os
from pathlib import Path

from motiond.controllers.config_source import MAX_CONFIG_BYTES, ConfigError, decode_config_bytes

__all__ = ["read_config_file"]


def read_config_file(path: str | Path, name: str | None = None) -> str:
    """The text of a config or behaviour file: at most ``MAX_CONFIG_BYTES`` bytes of UTF-8.

    Never reads more than one byte past the limit (a 50 MB file costs 1 MiB to refuse).

    Args:
        path: the file.
        name: the name errors are reported under (default: the path).

    Raises:
        ConfigError: when it cannot be read, is too large, or is not UTF-8 (with the byte
            offset and line of the first bad byte).
    """
    file = str(path) if name is None else name
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_CONFIG_BYTES + 1)
            size = os.fstat(f.fileno()).st_size
    except OSError as exc:
        raise ConfigError(file, 0, "(file)", f"cannot read it: {exc.strerror or exc}") from None
    return decode_config_bytes(raw, file, size)
