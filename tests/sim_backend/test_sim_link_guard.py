"""``motiond sim`` never replaces what it did not make at a bus's ``port:`` path.

A bare bus list's ``port:`` is where ``motiond sim`` puts a symlink to the bus's pty, removed at
exit. Pointed by mistake at a real adapter (``/dev/ttyUSB0``, a udev ``/dev/serial/by-id/``
link) or at a file, it used to replace it and delete it at exit — a device node gone until
reboot. Now it refuses with the path, what is there and what to do, before any pty is made, and
leaves the path as it was. (Regular files and symlinks in a temporary folder stand in for the
device nodes: the guard's test must not risk a real one.)
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


def _run(tmp_path: Path, port: Path) -> subprocess.CompletedProcess[str]:
    config = tmp_path / "bus.yaml"
    config.write_text(
        f"buses:\n  - {{name: main, port: {port}, baud: 1000000, "
        "servos: [{id: 1, model: xl330_m288}]}\n"
    )
    return subprocess.run(
        [sys.executable, "-m", "motiond.daemon.commands.sim", str(config), "--duration", "30"],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        check=False,
    )


def test_a_file_at_the_port_path_is_refused_and_kept(tmp_path: Path) -> None:
    port = tmp_path / "ttyUSB0"
    port.write_text("not a pty\n")
    done = _run(tmp_path, port)
    assert done.returncode == 2, done.stderr
    assert done.stdout == ""  # no pty served
    assert f"motiond sim: bus main: {port} is a file or folder, not a link" in done.stderr
    assert "Give the bus another port: path" in done.stderr
    assert port.read_text() == "not a pty\n"
    assert not port.is_symlink()


@pytest.mark.parametrize("kind", ["a real adapter's udev link", "a link to a file"])
def test_a_symlink_to_something_else_than_a_pty_is_refused_and_kept(
    tmp_path: Path, kind: str
) -> None:
    target = tmp_path / ("ttyUSB0" if kind.startswith("a real") else "notes.txt")
    target.write_text("x")
    port = tmp_path / "by-id"
    port.symlink_to(target)
    done = _run(tmp_path, port)
    assert done.returncode == 2, done.stderr
    assert f"{port} is a symlink to {target}, not a link this simulator made" in done.stderr
    assert os.readlink(port) == str(target)


def test_an_earlier_runs_dangling_link_is_taken_and_removed_at_exit(tmp_path: Path) -> None:
    port = tmp_path / "ttySIM0"
    port.symlink_to("/dev/pts/999999")  # a pty long gone: what a killed run leaves behind
    config = tmp_path / "bus.yaml"
    config.write_text(
        f"buses:\n  - {{name: main, port: {port}, baud: 1000000, "
        "servos: [{id: 1, model: xl330_m288}]}\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "motiond.daemon.commands.sim", str(config)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("bus main: /dev/pts/"), line
    assert os.readlink(port) == line.split()[2]  # pointed anew at this run's pty
    _, err = proc.communicate("quit\n", timeout=60)
    assert proc.returncode == 0, err
    assert not os.path.lexists(port)  # its own link removed at exit
