"""Start-up and the exit a user asks for, each on a simulator and daemon of its own.

docs/operations.md "Start-up": a servo that is not what the config says (another model, two
servos answering to one ID) fails bring-up: exit code 3, a message naming the bus and the
servo, and no servo left with torque on.  "Exit paths": ``motionctl stop`` parks (minimum-jerk
to ``shutdown.park``), then turns torque off, and the daemon exits with code 0.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from motiond.daemon.rigs import bundled_configs
from tests.journey.support import (
    READY_TIMEOUT,
    Daemon,
    ServoReading,
    Simulator,
    journey_config,
    rig_pair,
    wait_for,
)

# Real processes in real time on a shared host: a test may rerun once after a host stall (the
# rerun is reported as R in the summary); a failure twice in a row fails the suite.
pytestmark = [pytest.mark.journey, pytest.mark.flaky(reruns=1)]

LUXO = yaml.safe_load(bundled_configs()["luxo"].read_text(encoding="utf-8"))
IDS = {name: LUXO["servos"][name]["id"] for name in LUXO["servos"]}


@pytest.mark.parametrize(
    ("fault", "servo"),
    [
        ("wrong_model 2 model_number=1060", 2),  # an XL430's model number where an XL330 is
        ("duplicate_id 4 source=3", 3),  # servo 3 answers as 4: ID 3 is missing
    ],
)
def test_a_servo_that_is_not_the_configured_one_fails_bring_up_safely(
    tmp_path: Path, fault: str, servo: int
) -> None:
    sim = Simulator("luxo", tmp_path, faults=[fault])
    try:
        daemon = Daemon(journey_config("luxo", sim.ports, tmp_path), tmp_path)
        try:
            code = daemon.wait_exit(timeout=READY_TIMEOUT)
        finally:
            daemon.close()
        assert code == 3, daemon.text
        failure = next(line for line in daemon.output if "bring-up failed" in line)
        assert "bus main" in failure, failure
        assert re.search(rf"servo ID [{servo}4]\b", failure), failure
        assert not any(n.startswith("READY=1") for n in daemon.notifications)
        readings = sim.readings()  # every simulated servo, the duplicate's twin included
        assert len(readings) == len(IDS), readings
        assert not any(r.torque for r in readings), readings
    finally:
        sim.close()


def _angle(text: str) -> float:
    value, unit = str(text).split()
    assert unit == "deg", text
    return math.radians(float(value))


def test_motionctl_stop_parks_then_turns_torque_off_and_the_daemon_exits(tmp_path: Path) -> None:
    park = {name: _angle(v) for name, v in LUXO["shutdown"]["park"].items()}
    direction = {name: float(j.get("direction", 1)) for name, j in LUXO["joints"].items()}
    with rig_pair("luxo", tmp_path) as luxo:
        done = luxo.ctl("stop")
        assert done.code == 0, done.err
        assert re.fullmatch(r"stop: parking.*torque off.*\(tick \d+\)\n", done.out), done.out
        # Watch the servos while it parks: the last reading with torque on is the park pose.
        held: dict[int, ServoReading] = {}
        while True:
            readings = luxo.sim.status()
            if not all(r.torque for r in readings.values()):
                break  # torque going off (one write per servo)
            held = readings
        assert luxo.daemon.wait_exit(timeout=30) == 0, luxo.daemon.text
        assert "stopped (" in luxo.daemon.text
        assert held, f"torque went off before the first reading (no park?):\n{luxo.daemon.text}"
        wait_for("every servo limp", lambda: not any(r.torque for r in luxo.sim.status().values()))
        for name, q in park.items():
            shaft = held[IDS[name]].position * direction[name]
            # XL330 under gravity with the clip of the feedforward: within 3° of the pose
            assert shaft == pytest.approx(q, abs=math.radians(3)), (name, math.degrees(shaft))
        after = luxo.sim.status()
        assert not any(r.watchdog_tripped for r in after.values()), after  # an orderly stop


def test_a_port_that_does_not_exist_is_named_once_with_the_reason(tmp_path: Path) -> None:
    # the bundled luxo as a user edits it, with a port that is not there (a cable not plugged)
    port = str(tmp_path / "ttyUSB-not-there")
    daemon = Daemon(journey_config("luxo", {"main": port}, tmp_path), tmp_path)
    try:
        code = daemon.wait_exit(timeout=READY_TIMEOUT)
    finally:
        daemon.close()
    assert code == 3, daemon.text  # docs/operations.md: 3 the rig could not be brought up
    failure = next(line for line in daemon.output if "cannot open" in line)
    assert failure == (
        f"motiond: bus main: cannot open {port}: No such file or directory; check the cable, "
        "the device name and that you are in the dialout group (or use --sim)"
    ), failure  # the port named once; its own line (the reader splits on newlines)
    assert "Traceback" not in daemon.text, daemon.text


def test_sim_link_dir_is_created_when_missing(tmp_path: Path) -> None:
    links = tmp_path / "not" / "yet"
    sim = subprocess.run(
        [sys.executable, "-m", "motiond.daemon.cli", "sim", "luxo", "--link-dir", str(links),
         "--duration", "0.5"],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )  # fmt: skip
    assert sim.returncode == 0, sim.stderr
    assert "Traceback" not in sim.stderr, sim.stderr
    assert f"(link {links / 'main'})" in sim.stdout, sim.stdout
    assert links.is_dir()
