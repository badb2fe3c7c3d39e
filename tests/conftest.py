"""Test-suite settings shared by every package's tests."""

from __future__ import annotations

import signal

from hypothesis import HealthCheck, settings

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
