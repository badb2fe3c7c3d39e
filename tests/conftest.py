"""Test-suite settings shared by every package's tests."""

from __future__ import annotations

import atexit
import os
import shutil
import signal
import tempfile

from hypothesis import HealthCheck, settings

# No test, nor any process it starts (they inherit the environment), writes or reads the
# developer's own state folder (~/.local/state/motiond: calibration files, setup-motors
# progress, crash tracebacks): the state folder is a fresh temporary one for the whole run.
# A test that needs its own sets XDG_STATE_HOME again (monkeypatch, a child's env).
_STATE_HOME = tempfile.mkdtemp(prefix="motiond-tests-state-")
os.environ["XDG_STATE_HOME"] = _STATE_HOME
os.environ.pop("STATE_DIRECTORY", None)
atexit.register(shutil.rmtree, _STATE_HOME, ignore_errors=True)

# A test run started in the background by a non-interactive shell (`cmd &`, nohup, some CI
# runners) inherits SIGINT ignored, and so would every process it starts: the tests of Ctrl-C
# (the runner's stop flag, `motionctl watch`) need it delivered, as in a terminal.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# Deterministic property tests: the same examples on every run and every machine.
settings.register_profile(
    "motiond",
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("motiond")
