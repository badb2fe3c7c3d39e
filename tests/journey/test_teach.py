"""Teach by demonstration as a user does it (docs/motion.md, "Teaching by demonstration"):
``motiond sim luxo`` on a pty, the real ``motiond`` on it in real time, ``motionctl teach`` as a
process — and the hand on the simulator's command line (``hand JOINT ANGLE``, ``release``), as a
person moves the lamp.  The clip file it writes is loaded by the clip loader (the oracle of what
``motionctl play`` sends); the replay is read from the simulator's side (its ``status``).

Each test first takes the lamp to a pose well inside its limits (it stands wherever it slumped
before its torque came on: the shoulder a little past its soft limit, where no clip may start).
The limp session follows the compliant one on the same daemon, whose clip still waits
``planned`` for ``motionctl start``: a teach must start nonetheless (it was refused, "a motion
runs on these joints", until loop_teach counted only plans that start by themselves).
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import pytest

from motiond.controllers.motion import load_clip_text
from tests.journey.support import RigPair, wait_for

pytestmark = [pytest.mark.journey, pytest.mark.flaky(reruns=1)]

IDS = {"shoulder": 2, "elbow": 3}
DIRECTION = {"shoulder": 1.0, "elbow": -1.0}  # luxo.yaml
HELD = math.radians(2.0)  # [rad] an XL330 holding against gravity, against its reference


def _joints(pair: RigPair) -> dict[str, float]:
    """The taught joints' angles [rad] from the simulator's shafts."""
    readings = pair.sim.status()
    return {n: DIRECTION[n] * readings[IDS[n]].position for n in IDS}


def _hand(pair: RigPair, line: str) -> None:
    """Type a hand command on the simulator's stdin (its answer is left in its output)."""
    pair.sim._send(line)


def _settled(pair: RigPair) -> bool:
    """Every joint ok, nothing moving, the daemon running."""
    status = pair.status()
    ok = all(j["status"] == "ok" for j in status["joints"].values())
    return ok and not status["motions"] and status["state"] == "running"


def _teaching(pair: RigPair) -> dict[str, object] | None:
    teach = pair.status().get("teach")
    return teach if isinstance(teach, dict) else None


def _session(pair: RigPair, teach: subprocess.Popen[str]) -> dict[str, object]:
    """The daemon's teach status once ``motionctl teach`` started the session; fails at once,
    with what it printed, if it exited instead (a refusal: the session never starts).  Its
    start-up (Python, the client's imports) takes seconds on a loaded 2-core host."""

    def started() -> dict[str, object] | None:
        if teach.poll() is not None:
            out, err = teach.communicate()
            raise AssertionError(f"motionctl teach exited with {teach.returncode}: {err}{out}")
        return _teaching(pair)

    return wait_for("the teach session started", started, timeout=60.0)


def _from(pair: RigPair, pose: dict[str, float]) -> dict[str, float]:
    """``motionctl goto`` the taught joints to ``pose`` [rad] (well inside their limits: the
    lamp stands wherever it slumped before its torque came on), settled; the joints' angles
    from the simulator's shafts."""
    goto = [f"{j}={x!r}" for j, x in pose.items()]
    moved = pair.ctl("goto", *goto, "--duration", "1.5", "--wait", "20s", timeout=60.0)
    assert moved.code == 0, moved.err
    wait_for("the rig settled, every joint ok", lambda: _settled(pair), timeout=30.0)
    here = _joints(pair)
    for joint, x in pose.items():
        assert abs(here[joint] - x) < HELD, (joint, math.degrees(here[joint]), math.degrees(x))
    return here


def _move_by_hand(pair: RigPair, start: dict[str, float], shift: dict[str, float]) -> None:
    """Take the joints ``shift`` [rad] from ``start`` by hand at 30°/s, and wait until the
    simulator says they are there."""
    for joint, d in shift.items():
        _hand(pair, f"hand {joint} {math.degrees(start[joint] + d):.3f}deg speed=30")
    wait_for(
        "the hand takes the joints there",
        lambda: all(
            abs(_joints(pair)[j] - (start[j] + d)) < math.radians(1.0) for j, d in shift.items()
        ),
        timeout=20.0,
    )


def _end(proc: subprocess.Popen[str]) -> None:
    """Kill ``proc`` if it still runs, and close its pipes."""
    if proc.poll() is None:
        proc.kill()
        proc.wait(timeout=10)
    for stream in (proc.stdin, proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


def _released(pair: RigPair) -> None:
    for joint in IDS:
        _hand(pair, f"release {joint}")


def _replayed_to_its_end(pair: RigPair, path: Path) -> None:
    """Back to another pose, then ``motionctl play FILE --wait``: the simulator's shafts end at
    the clip's last key."""
    clip = load_clip_text(path.read_text(encoding="utf-8"), path.name)
    end = dict(zip(clip.joint_names, clip.positions[-1].tolist(), strict=True))
    start = dict(zip(clip.joint_names, clip.positions[0].tolist(), strict=True))
    goto = [f"{j}={x!r}" for j, x in start.items()]
    assert pair.ctl("goto", *goto, "--duration", "1.5", "--wait", "10s").code == 0
    played = pair.ctl("play", str(path), "--wait", "60s", timeout=90.0)
    assert played.code == 0, played.err
    assert "finished" in played.out, played.out
    here = _joints(pair)
    for joint, x in end.items():
        assert abs(here[joint] - x) < HELD, (joint, math.degrees(here[joint]), math.degrees(x))


def test_motionctl_teach_compliant_for_a_duration_then_play(luxo: RigPair, tmp_path: Path) -> None:
    wait_for("the rig settled, every joint ok", lambda: _settled(luxo), timeout=30.0)
    start = _from(luxo, {"shoulder": 0.0, "elbow": math.radians(40.0)})
    out = tmp_path / "wave.yaml"
    teach = luxo.ctl.popen(
        "teach", str(out), "--joints", "shoulder", "elbow", "--mode", "compliant",
        "--rate", "50", "--tolerance", "1deg", "--duration", "6s",
    )  # fmt: skip
    try:
        _session(luxo, teach)
        shift = {"shoulder": math.radians(20.0), "elbow": math.radians(-25.0)}
        _move_by_hand(luxo, start, shift)
        _released(luxo)  # compliant: it stays where the hand left it
        stdout, stderr = teach.communicate(timeout=60.0)
    finally:
        _end(teach)
    assert teach.returncode == 0, stderr
    assert "teaching shoulder, elbow (compliant, 50 Hz): move the rig by hand; for 6 s" in stdout
    assert f"wrote {out}:" in stdout, stdout
    assert "the clip deviates from the taught motion by at most" in stdout
    assert _teaching(luxo) is None
    status = luxo.status()
    assert all(j["status"] == "ok" for j in status["joints"].values())
    # the clip file: what `motionctl play` sends, within the joints' limits, ending where the
    # hand left the joints
    clip = load_clip_text(out.read_text(encoding="utf-8"), out.name)
    assert clip.name == "wave"
    assert clip.joint_names == ("shoulder", "elbow")
    for i, (joint, d) in enumerate(shift.items()):
        assert abs(clip.positions[-1, i] - (start[joint] + d)) < HELD, joint
    _replayed_to_its_end(luxo, out)


def test_motionctl_teach_limp_until_enter(luxo: RigPair, tmp_path: Path) -> None:
    wait_for("the rig settled, every joint ok", lambda: _settled(luxo), timeout=30.0)
    start = _from(luxo, {"shoulder": math.radians(-10.0), "elbow": math.radians(30.0)})
    for joint, x in start.items():  # hold the lamp before it goes limp, as a person does
        _hand(luxo, f"hand {joint} {math.degrees(x):.3f}deg speed=30")
    out = tmp_path / "lift.yaml"
    teach = subprocess.Popen(
        luxo.ctl.command("teach", str(out), "--joints", "shoulder", "elbow", "--json"),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        teaching = _session(luxo, teach)
        assert teaching["mode"] == "limp"
        joints = luxo.status()["joints"]
        assert (joints["shoulder"]["status"], joints["elbow"]["status"]) == ("off", "off")
        assert joints["head"]["status"] == "ok"  # the rest holds
        _move_by_hand(luxo, start, {"shoulder": math.radians(15.0), "elbow": math.radians(20.0)})
        stdout, stderr = teach.communicate("\n", timeout=60.0)  # Enter
    finally:
        _end(teach)
    _released(luxo)
    assert teach.returncode == 0, stderr
    assert "move the rig by hand; Enter to stop" in stderr  # --json: the prompt on stderr
    answer = json.loads(stdout)
    assert answer["file"] == str(out)
    assert answer["keys"] < answer["samples"]
    assert all(d <= math.radians(1.0) for d in answer["max_deviation"].values())
    joints = luxo.status()["joints"]  # re-armed at the present pose
    assert (joints["shoulder"]["status"], joints["elbow"]["status"]) == ("ok", "ok")
    _replayed_to_its_end(luxo, out)
    # stop without teach: refused, exit 1, with what to do
    again = luxo.ctl("send", "teach/stop")
    assert again.code == 1
    assert "not teaching" in again.err
