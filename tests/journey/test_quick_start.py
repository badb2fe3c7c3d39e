"""README "Quick start", as a user does it before buying servos: ``motiond sim luxo`` serves
the lamp's bus on a pty, ``motiond --config`` runs on that pty in real time, and every
``motionctl`` command of the README is run as a process; what it prints and its exit code are
checked, and where the servos are is read from the simulator's side (its ``status``), not from
the daemon.  ``motionctl stop`` ends the daemon, so it has a pair of its own (test_stop.py).
"""

from __future__ import annotations

import math
import re
import signal
import threading
from typing import Any

import pytest

from tests.journey.support import RigPair, ServoReading, luxo_head_position, wait_for

# Real processes in real time on a shared host: a test may rerun once after a host stall (the
# rerun is reported as R in the summary); a failure twice in a row fails the suite.
pytestmark = [pytest.mark.journey, pytest.mark.flaky(reruns=1)]

JOINTS = ("base_yaw", "shoulder", "elbow", "head")
IDS = {"base_yaw": 1, "shoulder": 2, "elbow": 3, "head": 4}
DIRECTION = {"base_yaw": 1.0, "shoulder": 1.0, "elbow": -1.0, "head": 1.0}  # luxo.yaml
HELD = math.radians(1.5)  # [rad] a held joint against its reference (XL330 under gravity)


def joint_angles(readings: dict[int, ServoReading]) -> dict[str, float]:
    """Joint angles [rad] from the simulator's shaft angles (luxo.yaml: no offsets)."""
    return {n: DIRECTION[n] * readings[IDS[n]].position for n in JOINTS}


def motion_entries(pair: RigPair, since: int, motion: str) -> list[dict[str, Any]]:
    """The log's ``motion`` entries of ``motion`` after ``since``."""
    return [
        e for e in pair.log(since) if e["kind"] == "motion" and e["data"].get("motion") == motion
    ]


def settled(pair: RigPair) -> dict[str, Any] | None:
    """The status once nothing moves and every joint is ok (else None)."""
    status = pair.status()
    ok = all(j["status"] == "ok" for j in status["joints"].values())
    return status if ok and not status["motions"] and status["state"] == "running" else None


def test_ready_prints_the_readiness_table_and_arms_every_servo(luxo: RigPair) -> None:
    # printed before READY=1 (docs/operations.md "Start-up")
    first = luxo.daemon.wait_printed("luxo-journey: 4 joints on 1 bus(es), loop 200 Hz")
    header = luxo.daemon.wait_printed("joint ")
    luxo.daemon.wait_printed("head ")
    out = luxo.daemon.output
    assert header == first + 1, out
    assert out[header].split() == [
        "joint", "bus", "id", "model", "fw", "health", "pos", "°", "°C", "V",
    ]  # fmt: skip
    rows = {line.split()[0]: line.split() for line in out[header + 1 : header + 5]}
    assert set(rows) == set(JOINTS), out
    for name, row in rows.items():
        assert row[1:4] == ["main", str(IDS[name]), "XL330-M288"], row
        assert row[5] == "@224", row  # the Indirect Data address found on the servo
    readings = luxo.sim.status()
    assert [readings[i].torque for i in (1, 2, 3, 4)] == [True] * 4
    assert not any(r.watchdog_tripped or r.hardware_error for r in readings.values())


def test_status_shows_the_rig_running_where_the_servos_are(luxo: RigPair) -> None:
    wait_for("the lamp at rest, every joint ok", lambda: settled(luxo))
    done = luxo.ctl("status")
    assert done.code == 0, done.err
    lines = done.out.splitlines()
    assert re.match(
        r"rig luxo-journey   tick \d+ \(t = [\d.]+ s\)   state running   torque on   e-stop no$",
        lines[0],
    ), lines[0]
    assert "ESM: lamp=Idle" in lines
    assert any(line.startswith("loop: rate ") for line in lines), lines
    header = next(i for i, line in enumerate(lines) if line.startswith("joint"))
    assert lines[header].split() == [
        "joint", "position", "velocity", "effort", "goal", "temp", "volt", "age", "status",
    ]  # fmt: skip
    shafts = joint_angles(luxo.sim.status())
    for line in lines[header + 1 :]:
        cells = line.split()
        name = cells[0]
        assert cells[-1] == "ok", line
        shown = float(cells[1].rstrip("°"))
        assert shown == pytest.approx(math.degrees(shafts[name]), abs=0.5), (line, shafts)
    assert [line.split()[0] for line in lines[header + 1 :]] == list(JOINTS)


def test_event_hop_is_accepted_and_the_hop_finishes(luxo: RigPair) -> None:
    wait_for("the lamp at rest", lambda: settled(luxo))
    since = luxo.last_seq()
    done = luxo.ctl("event", "hop")
    assert done.code == 0, done.err
    assert re.fullmatch(r"event hop: accepted \(tick \d+\)\n", done.out), done.out
    started = wait_for("hop started", lambda: motion_entries(luxo, since, "hop"))
    assert started[0]["data"]["status"] == "started"
    # the JUMP clip lasts its duration; it must finish, not be cancelled or fail
    duration = float(started[0]["data"]["duration"])
    ends = wait_for(
        "hop ended",
        lambda: [e for e in motion_entries(luxo, since, "hop") if e["data"]["status"] != "started"],
        timeout=duration + 10.0,
    )
    assert [e["data"]["status"] for e in ends] == ["finished"], ends
    lamp = wait_for("lamp back to Idle", lambda: settled(luxo))
    assert lamp["esm"]["states"] == {"lamp": "Idle"}
    faults = [e for e in luxo.log(since) if e["kind"] == "fault"]
    assert faults == []


def test_goto_reaches_its_target_on_the_servo(luxo: RigPair) -> None:
    wait_for("the lamp at rest", lambda: settled(luxo))
    before = joint_angles(luxo.sim.status())
    since = luxo.last_seq()
    done = luxo.ctl("goto", "shoulder=30deg", "--duration", "1")
    assert done.code == 0, done.err
    assert re.fullmatch(r"goto: moving \(tick \d+, 1\.00 s\)\n", done.out), done.out
    wait_for(
        "goto finished",
        lambda: any(e["data"]["status"] == "finished" for e in motion_entries(luxo, since, "goto")),
        timeout=11.0,
    )
    statuses = [e["data"]["status"] for e in motion_entries(luxo, since, "goto")]
    assert statuses == ["started", "finished"]
    after = wait_for(
        "the shoulder at 30° on the servo",
        lambda: (
            a
            if abs((a := joint_angles(luxo.sim.status()))["shoulder"] - math.radians(30)) < HELD
            else None
        ),
        timeout=5.0,
    )
    for name in ("base_yaw", "elbow", "head"):  # the others stayed where they were
        assert after[name] == pytest.approx(before[name], abs=HELD), name


def test_pose_tracks_the_head_to_each_point_sent(luxo: RigPair) -> None:
    wait_for("the lamp at rest", lambda: settled(luxo))
    first = (0.20, 0.05, 0.20)  # the README's point [m], in front of the standing lamp
    done = luxo.ctl("pose", "head", *map(str, first))
    assert done.code == 0, done.err
    assert re.fullmatch(r"pose: tracking: head moves toward .*\(tick \d+\)\n", done.out), done.out

    seen: list[object] = []

    def reached_on_servos(target: tuple[float, float, float]) -> float | None:
        status = luxo.status()
        tracking = [m["tracking"] for m in status["motions"] if m["motion"] == "pose:head"]
        seen[:] = [tracking, {n: j["position"] for n, j in status["joints"].items()}]
        if not tracking or tracking[0]["status"] != "reached":
            return None
        head = luxo_head_position({i: r.position for i, r in luxo.sim.status().items()})
        return math.dist(head, target)

    # the head's frame on the servos' shafts, by the closed-form kinematics: within 5 mm
    error = wait_for(
        "head at the first point", lambda: reached_on_servos(first), describe=lambda: seen
    )
    assert error < 0.005, error
    second = (0.16, -0.04, 0.24)  # "send more to move it"
    done = luxo.ctl("pose", "head", *map(str, second))
    assert done.code == 0, done.err
    assert "retargeted" in done.out, done.out
    error = wait_for(
        "head at the second point", lambda: reached_on_servos(second), describe=lambda: seen
    )
    assert error < 0.005, error
    done = luxo.ctl("hold")  # stop tracking, hold the pose
    assert done.code == 0, done.err
    wait_for("tracking ended", lambda: settled(luxo))


def test_watch_prints_tables_and_leaves_on_ctrl_c(luxo: RigPair) -> None:
    watch = luxo.ctl.popen("watch")
    killer = threading.Timer(30.0, watch.kill)  # never hang the suite on a stuck watch
    killer.start()
    try:
        assert watch.stdout is not None
        lines: list[str] = []
        tables = 0
        while tables < 2:  # two refreshes: a live table, not one print
            line = watch.stdout.readline()
            assert line, f"motionctl watch ended: {watch.wait()} {lines}"
            lines.append(line.rstrip("\n"))
            if line.startswith("head "):  # the last joint row closes a table
                tables += 1
        watch.send_signal(signal.SIGINT)
        _, err = watch.communicate(timeout=20)
    finally:
        killer.cancel()
        if watch.poll() is None:  # it did not leave: do not leak it (or its pipes)
            watch.kill()
            watch.communicate()
    assert watch.returncode == 0, err
    assert "Traceback" not in err, err
    assert lines[0].startswith("rig luxo-journey   tick "), lines
    rows = [line.split()[0] for line in lines if line.split() and line.split()[0] in JOINTS]
    assert rows[:4] == list(JOINTS)
    ticks = [int(m.group(1)) for line in lines if (m := re.match(r"rig \S+   tick (\d+)", line))]
    assert len(ticks) >= 2, lines
    assert ticks[1] > ticks[0], ticks  # it refreshed: time went on


def test_the_daemon_is_still_up_after_the_journey(luxo: RigPair) -> None:
    assert luxo.daemon.proc.poll() is None, luxo.daemon.text
    done = luxo.ctl("faults")
    assert done.code == 0, done.err
    assert done.out.splitlines()[0] == "no active faults", done.out
    assert "Traceback" not in luxo.daemon.text
