"""Planned motions as a user runs them, on the L-3 arm: ``motiond --config arm --sim`` as the
README's quick start runs it (a real process in real time, the simulated bus in the daemon's own
process), and ``motionctl`` run as a process.

* ``goto … --profile min_effort --wait``: planned in the daemon's worker process while the loop
  runs, then played; what motionctl prints (the plan's figures) and the joints' measured end
  positions are checked (the loop's timing while plans compute is measured by
  tests/bench/bench_planning.py, not asserted here).
* ``plan tool X Y Z --yes --wait``: a path of the tool around the obstacles of arm.yaml (the
  desk, a block), shown, started and finished; the tool ends at the goal (FK of the measured
  joints).
* ``record``: the run's joints into a CSV that ``motiond export`` turns into link poses.

Not over a ``motiond sim`` pty (the other journeys' pair): there the six STS3215s' replies on a
loaded 2-core host come late now and then, the daemon — rightly — reports stale joints and
cancels the motion, and the journey would measure the host instead of the planning.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from motiond.controllers.local import forward_kinematics, frame_pose
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.rigs import bundled_configs
from tests.journey.support import Daemon, Motionctl, wait_for

pytestmark = [pytest.mark.journey, pytest.mark.flaky(reruns=1)]

READY = ("shoulder=-20deg", "elbow=60deg", "wrist_pitch=-30deg")  # arm.yaml's ready pose
GOAL = {"shoulder": math.radians(-35), "elbow": math.radians(75)}  # clear of the desk and block
HELD = math.radians(3.0)  # [rad] a held STS3215 joint against its reference (P gain, gravity)


@dataclass
class ArmSim:
    """``motiond --config arm --sim`` and motionctl pointed at it."""

    daemon: Daemon
    ctl: Motionctl

    def status(self) -> dict[str, Any]:
        """``GET /v1/status``."""
        with self.daemon.client() as c:
            return c.status().model_dump(mode="json")


@pytest.fixture(scope="module")
def arm(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ArmSim]:
    """The bundled arm config, its API socket in a temporary folder, run with ``--sim``."""
    tmp = tmp_path_factory.mktemp("arm")
    data = yaml.safe_load(bundled_configs()["arm"].read_text(encoding="utf-8"))
    data["name"] = "arm-journey"
    data["api"] = {"socket": str(tmp / "api.sock")}
    config = tmp / "arm-journey.yaml"
    config.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    daemon = Daemon(config, tmp, extra=("--sim",))
    try:
        daemon.wait_ready()
        yield ArmSim(daemon, Motionctl(daemon.socket))
    finally:
        daemon.close()


def _settled(pair: ArmSim) -> dict[str, Any] | None:
    status = pair.status()
    ok = all(j["status"] == "ok" for j in status["joints"].values())
    return status if ok and not status["motions"] and status["state"] == "running" else None


def _ready(arm: ArmSim) -> None:
    """The arm at rest in its ready pose (clear of the desk and the block)."""
    wait_for("the arm at rest", lambda: _settled(arm), 30.0)
    result = arm.ctl("goto", *READY, "--duration", "1.5", "--wait", timeout=30.0)
    assert result.code == 0, result.out + result.err
    wait_for("the arm at rest in its ready pose", lambda: _settled(arm), 10.0)


def test_a_min_effort_goto_is_planned_off_the_loop_and_played(arm: ArmSim) -> None:
    _ready(arm)
    result = arm.ctl(
        "goto",
        *(f"{n}={q}" for n, q in GOAL.items()),
        "--duration",
        "2",
        "--profile",
        "min_effort",
        "--wait",
        timeout=90.0,
    )
    assert result.code == 0, result.out + result.err
    lines = result.out.splitlines()
    assert lines[0].startswith("goto: planning (tick "), lines
    assert any(line.startswith("motion ") and line.endswith("goto: finished") for line in lines)
    figures = dict(line.strip().split(": ", 1) for line in lines if line.startswith("  "))
    assert figures["planner"] == "min_effort"
    assert float(figures["saving"]) > 0.0  # less effort than the min-jerk goto
    status = wait_for("the arm at rest at the goal", lambda: _settled(arm), 10.0)
    joints = status["joints"]
    for name, q in GOAL.items():
        assert abs(joints[name]["reference"] - q) < 1e-9
        assert abs(joints[name]["position"] - q) < HELD, (name, joints[name])


def test_a_path_around_the_obstacles_is_shown_then_run_to_its_goal(arm: ArmSim) -> None:
    _ready(arm)
    goal = (0.2, 0.0, 0.1)
    result = arm.ctl("plan", "tool", "0.2", "0", "10cm", "--yes", "--wait", timeout=90.0)
    assert result.code == 0, result.out + result.err
    lines = result.out.splitlines()
    assert lines[0].startswith("plan "), lines
    assert "path:tool: planned" in lines[0], lines
    assert "  planner: potential_field" in lines
    assert any(line.startswith("start: moving") for line in lines), lines
    assert any(line.endswith("path:tool: finished") for line in lines), lines
    status = wait_for("the arm at rest at the goal", lambda: _settled(arm), 10.0)
    # Where the tool is, by FK of the measured joints on the rig's own model.
    rig = load_rig_file(arm.daemon.config)
    model = load_behaviour(rig).model
    assert model is not None
    q = model.q_from({n: j["position"] for n, j in status["joints"].items()})
    tool = frame_pose(model, forward_kinematics(model, q), "tool")[:3, 3]
    assert math.dist(tool, goal) < 0.01, tool  # within the STS3215s' hold under gravity


def test_a_recorded_run_exports_to_link_poses(arm: ArmSim, tmp_path: Path) -> None:
    _ready(arm)
    csv_path = tmp_path / "run.csv"
    recorder = arm.ctl.popen("record", str(csv_path), "--duration", "3s", "--rate", "50")
    moved = threading.Event()

    def move() -> None:
        result = arm.ctl("goto", "shoulder=-40deg", "elbow=80deg", "--duration", "1.5", "--wait")
        assert result.code == 0, result.out + result.err
        moved.set()

    mover = threading.Thread(target=move)
    mover.start()
    out, _ = recorder.communicate(timeout=60.0)
    mover.join(timeout=60.0)
    assert moved.is_set()
    assert recorder.returncode == 0, out
    assert out.startswith("recorded "), out
    with csv_path.open() as f:
        rows = list(csv.reader(f))
    header, data = rows[0], rows[1:]
    assert header == ["t", "waist", "shoulder", "elbow", "wrist_pitch", "wrist_roll", "gripper"]
    assert len(data) > 100  # 3 s at 50 Hz, less what the stream skipped
    times = [float(r[0]) for r in data]
    assert times[0] == 0.0
    assert all(b > a for a, b in itertools.pairwise(times))
    shoulder = [float(r[2]) for r in data]
    assert max(shoulder) - min(shoulder) > 0.1  # the goto is in it
    poses = tmp_path / "poses.json"
    config = arm.daemon.config
    done = subprocess.run(
        [sys.executable, "-m", "motiond.daemon.cli", "export", str(config), str(csv_path),
         "--poses", str(poses)],
        capture_output=True, text=True, timeout=120.0, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    data_out = json.loads(poses.read_text())
    assert "tool" in data_out["frames"]
    assert len(data_out["t"]) >= len(data) - 1
