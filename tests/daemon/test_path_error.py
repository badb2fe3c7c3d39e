"""The path error of a Cartesian clip while it plays, as the loop reports it.

The L-3 arm on ideal servo buses in virtual time, playing a straight line of its tool (a
Cartesian clip planned by the clip format).  With the feedforward off the ideal servos are
where the loop sends them, so the tool is on its path to the IK's tolerance; with it on, the
ideal servos (no gravity of their own) sit at the goal offsets, off the path by a few mm.
Oracles: forward kinematics of the measured joints recomputed here (the frame's world position
against the clip's own path at the same clip time), and the count of samples at 50 Hz.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from motiond.controllers.local import forward_kinematics, frame_pose
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.path_error import PATH_CHECK_RATE, planned_clip_of
from motiond.daemon.rig_loader import load_rig
from motiond.daemon.service import ClipPlay, Goto
from tests.daemon.rig_support import CONFIGS, start

LINE = """
  line:
    clip: line
    joints: [waist, shoulder, elbow, wrist_pitch]
    angle_unit: deg
    interpolation: min_jerk
    keys:
      - pose: {waist: 0, shoulder: -20, elbow: 60, wrist_pitch: -30}
      - after: 2 s
        frames:
          tool: {shift: [0, 40 mm, 0]}
"""


def _arm(feedforward: bool) -> Any:
    text = (CONFIGS / "arm.yaml").read_text()
    if not feedforward:
        text = text.replace(
            "feedforward: {enabled: true, max_offset: 10 deg, ramp: 500 ms}",
            "feedforward: {enabled: false}",
        )
    assert "\n  line: builtin" in text  # the arm's own line program, swapped for this one
    text = text.replace("\n  line: builtin", LINE.rstrip("\n"), 1)
    run = start(load_rig(text, "arm.yaml"))
    run.loop.attach_behaviour(load_behaviour(run.rig))
    events: list[tuple[str, dict[str, Any]]] = []

    def record(tick: int, t: float, kind: str, data: Mapping[str, Any]) -> int:
        events.append((kind, dict(data)))
        return len(events)

    run.loop.log_event = record
    return run, events


def _play_line(feedforward: bool) -> tuple[Any, list[tuple[str, dict[str, Any]]], list[float]]:
    run, events = _arm(feedforward)
    s = run.loop.state
    ready = {"waist": 0.0, "shoulder": np.radians(-20), "elbow": np.radians(60),
             "wrist_pitch": np.radians(-30)}  # fmt: skip
    assert run.send(Goto(ready, duration=1.5)).accepted
    run.run_for(2.5)
    assert run.send(ClipPlay("line")).accepted
    active = s.active[0]
    clip = planned_clip_of(active.motion)
    assert clip is not None
    assert active.monitor is not None
    model = run.loop.behaviour.model
    path = next(p for p in clip.paths if p.frame == "tool")
    mine: list[float] = []
    for _ in range(round(2.0 / s.dt) + 20):
        before = active.monitor.samples
        run.step()
        latest = active.monitor.latest
        if active.monitor.samples != before:  # measured this tick: recompute it here
            local = s.time - active.start
            q = clip.base.copy()
            traj = clip.trajectory
            full = traj.spline().sample(min(local, clip.duration))[0]
            for k, n in enumerate(traj.names):
                q[model.dof_index(n)] = full[k]
            for n in clip.joint_names:
                q[model.dof_index(n)] = s.q[s.index[n]]
            got = frame_pose(model, forward_kinematics(model, q), "tool")[:3, 3]
            want = path.sample_positions(np.array([min(local, clip.duration)]))[0]
            mine.append(float(np.linalg.norm(got - want)))
            assert abs(latest["tool"] - mine[-1]) < 1e-12
        if not s.active:
            break
    run.run_for(0.2)
    return run, events, mine


def test_the_tool_stays_on_its_line_when_the_servos_go_where_they_are_sent() -> None:
    _, events, mine = _play_line(feedforward=False)
    done = [d for k, d in events if k == "motion" and d.get("status") == "finished"]
    report = done[-1]["path_error"]["tool"]
    # One STS3215 step (2π/4096 rad) at the arm's ~0.3 m reach is 0.46 mm, and the measured
    # joints are one tick behind the reference (the line peaks at 37.5 mm/s: 0.19 mm a tick).
    assert report["max_mm"] < 1.0
    assert report["samples"] == len(mine)  # (t = 0 is the blend-in's, not counted)
    assert abs(report["samples"] - 2.0 * PATH_CHECK_RATE) <= 2
    assert report["max_mm"] == round(1000 * max(mine), 3)
    rms = 1000 * float(np.sqrt(np.mean(np.square(mine))))
    assert abs(report["rms_mm"] - rms) < 1e-3


def test_an_offset_from_the_plan_shows_as_path_error_while_it_plays() -> None:
    _, events, mine = _play_line(feedforward=True)
    done = [d for k, d in events if k == "motion" and d.get("status") == "finished"]
    report = done[-1]["path_error"]["tool"]
    assert report["max_mm"] > 1.0  # the goal offsets move the ideal servos off the path
    assert report["max_mm"] == round(1000 * max(mine), 3)


def test_the_published_motion_carries_the_latest_path_error() -> None:
    run, _ = _arm(feedforward=True)
    assert run.send(ClipPlay("line")).accepted
    run.run_for(float(run.loop.state.active[0].motion.blend_time) + 0.3)  # past the blend-in
    snap = run.loop.snapshot()
    entry = next(m for m in snap.motions if m.motion == "line")
    assert entry.path_error_mm is not None
    assert set(entry.path_error_mm) == {"tool"}
    assert entry.path_error_mm["tool"] >= 0.0


def test_the_blend_in_from_elsewhere_is_not_counted_as_path_error() -> None:
    """Started from the arm's start pose, far from the line's first key, the clip blends in
    first: the joints go from where they were to the clip, not along its path.  The error is
    measured from the end of the blend on, and there the tool is on its line."""
    run, events = _arm(feedforward=False)
    run.run_for(0.5)
    assert run.send(ClipPlay("line")).accepted
    active = run.loop.state.active[0]
    blend = float(active.motion.blend_time)
    assert blend > 0.2  # far from the clip's start: a real blend
    duration = float(active.motion.duration)
    run.run_for(duration + 0.5)
    done = [d for k, d in events if k == "motion" and d.get("status") == "finished"]
    report = done[-1]["path_error"]["tool"]
    assert report["max_mm"] < 1.0
    expected = (duration - blend) * PATH_CHECK_RATE
    assert abs(report["samples"] - expected) <= 2
