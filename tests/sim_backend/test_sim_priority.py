"""``motiond sim``'s serving threads run under SCHED_FIFO where the system allows it.

The simulated servos stand in for hardware whose answers a busy host never delays; served at
normal priority on a loaded two-core host they answered late, and their Bus Watchdogs tripped
on a daemon (itself under SCHED_FIFO 50) that had sent in time — joints rebooted and disabled
by the simulator's own starvation.  ``--priority auto`` (the default) serves each pty from a
thread at SCHED_FIFO 60 when allowed (root, CAP_SYS_NICE), silently normal otherwise;
``--priority 0`` keeps normal scheduling; a bad value is refused by the command line.
The thread's policy is read from the kernel (``sched_getscheduler`` of each of its threads).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from pathlib import Path

import pytest


def _fifo_allowed() -> bool:
    """Whether this system lets a process take SCHED_FIFO 60 (tried in a throw-away one)."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(60))"
    return subprocess.run([sys.executable, "-c", probe], check=False).returncode == 0


def _fifo_threads(pid: int) -> list[int]:
    """The SCHED_FIFO priorities of process ``pid``'s threads."""
    out = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        with contextlib.suppress(ProcessLookupError, FileNotFoundError):
            if os.sched_getscheduler(int(tid)) == os.SCHED_FIFO:
                out.append(os.sched_getparam(int(tid)).sched_priority)
    return out


def _serve(tmp_path: Path, *extra: str) -> tuple[list[int], str, int]:
    config = tmp_path / "bus.yaml"
    config.write_text(
        f"buses:\n  - {{name: main, port: {tmp_path / 'ttySIM0'}, baud: 1000000, "
        "servos: [{id: 1, model: xl330_m288}]}\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "motiond.daemon.commands.sim", str(config), *extra],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("bus main: /dev/pts/"), line
        # the pty is announced once its serving thread has run its set-up
        fifo = _fifo_threads(proc.pid)
        _, err = proc.communicate("quit\n", timeout=60)
    finally:  # a failed assertion must not leave the simulator serving
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return fifo, err, proc.returncode


def test_by_default_the_pty_is_served_at_fifo_60_where_allowed(tmp_path: Path) -> None:
    fifo, err, rc = _serve(tmp_path)
    assert rc == 0, err
    assert err == ""  # auto: silent either way
    assert fifo == ([60] if _fifo_allowed() else [])


def test_priority_0_keeps_normal_scheduling(tmp_path: Path) -> None:
    fifo, err, rc = _serve(tmp_path, "--priority", "0")
    assert (rc, fifo) == (0, []), err


@pytest.mark.parametrize("bad", ["100", "-1", "high"])
def test_a_priority_outside_0_99_is_refused(tmp_path: Path, bad: str) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "motiond.daemon.commands.sim", "luxo", "--priority", bad],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert f"--priority: must be auto or 0..99 (got {bad!r})" in done.stderr
