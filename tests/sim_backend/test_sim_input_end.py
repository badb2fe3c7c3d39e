"""``motiond sim`` at the end of its standard input (real time, a pty).

In a terminal, ``motiond sim`` reads the hand, plug and fault lines a user types and stops at
``quit``, Ctrl-C or Ctrl-D. Started from a script with ``&``, its standard input is
``/dev/null``: it used to stop at once without a word, and the daemon pointed at its pty found no
servos. Now it says why it stops and what to do; with ``--duration`` it serves for that long
whatever its input does (docs/simulator.md).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import dynamixel_sdk as dxl

from .test_pty import PatientDxlPort


def _start(tmp_path: Path, *extra: str) -> subprocess.Popen[str]:
    config = tmp_path / "bus.yaml"
    config.write_text(
        f"buses:\n  - {{name: main, port: {tmp_path / 'ttySIM0'}, baud: 1000000, "
        "servos: [{id: 1, model: xl330_m288}]}\n"
    )
    return subprocess.Popen(
        # the sub-command's own entry point: the same code as ``motiond sim``
        [sys.executable, "-m", "motiond.daemon.commands.sim", str(config), *extra],
        stdin=subprocess.DEVNULL,  # what `motiond sim ... &` in a script gets
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def test_the_end_of_input_stops_it_and_says_how_to_serve_in_the_background(
    tmp_path: Path,
) -> None:
    proc = _start(tmp_path)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert out.startswith("bus main: /dev/pts/"), out
    assert "end of standard input, stopping" in err, err
    assert "sleep infinity | motiond sim" in err, err
    assert "--duration" in err, err


def test_with_a_duration_it_serves_on_after_the_end_of_input(tmp_path: Path) -> None:
    proc = _start(tmp_path, "--duration", "4")
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("bus main: /dev/pts/"), line
        port = PatientDxlPort(line.split()[2])
        assert port.openPort()
        assert port.setBaudRate(1_000_000)
        assert dxl.PacketHandler(2.0).ping(port, 1) == (1200, dxl.COMM_SUCCESS, 0)
        port.closePort()
        _, err = proc.communicate(timeout=60)  # it ends at its --duration
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "end of standard input" not in err, err  # the input's end did not stop it
