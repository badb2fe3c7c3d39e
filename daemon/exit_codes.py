"""Exit codes of ``motiond``'s offline tools, and what an internal error leaves behind.

``motiond check``, ``check-config``, ``trace`` and ``diagram`` tell a CI job three things
apart (docs/global-control.md §9 and docs/configuration.md, "Limits"):

- :data:`OK` (0) — accepted / verified;
- :data:`FAILED` (1) — ``motiond check``: the behaviour loaded but failed (or was not
  exhaustively verified within its budget);
- :data:`REFUSED` (2) — the input was refused: a file that cannot be read, is too large, is not
  UTF-8, or does not load (ConfigError with file:line); for ``check-config``, any reason the
  daemon would refuse the config;
- :data:`INTERNAL` (70, ``EX_SOFTWARE``) — a bug in motiond, not in the input: one line on
  stderr says where the traceback went (:func:`report_internal_error`).

A closed stdout (``motiond check … | head``) is no error: the verdict's code stands, or
:data:`BROKEN_PIPE` (141, as a shell reports SIGPIPE) when it was not known yet.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

__all__ = [
    "BROKEN_PIPE",
    "FAILED",
    "INTERNAL",
    "OK",
    "REFUSED",
    "crash_dir",
    "quiet_stdout",
    "report_internal_error",
]

OK = 0
FAILED = 1
REFUSED = 2
INTERNAL = 70  # sysexits.h EX_SOFTWARE
BROKEN_PIPE = 141  # 128 + SIGPIPE


def crash_dir() -> Path:
    """Where tracebacks go: ``$XDG_STATE_HOME/motiond`` (default ``~/.local/state/motiond``)."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "motiond"


def report_internal_error(exc: BaseException, command: str) -> int:
    """Write ``exc``'s traceback to a file, print one line naming it; return :data:`INTERNAL`."""
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    stamp = time.strftime("%Y%m%d-%H%M%S")
    name = f"crash-{command or 'motiond'}-{stamp}-{os.getpid()}.txt"
    where = "nowhere (no writable state directory or /tmp)"
    for folder in (crash_dir(), Path(tempfile.gettempdir())):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / name
            path.write_text(f"motiond {' '.join(sys.argv[1:])}\n\n{text}", encoding="utf-8")
        except OSError:
            continue
        where = str(path)
        break
    summary = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
    with contextlib.suppress(OSError):
        print(
            f"motiond: internal error ({summary}); this is a bug in motiond, not in your input "
            f"— the traceback is in {where}; please report it with that file",
            file=sys.stderr,
        )
    return INTERNAL


def quiet_stdout() -> None:
    """After a BrokenPipeError: point stdout at /dev/null so the exit-time flush is silent."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass
