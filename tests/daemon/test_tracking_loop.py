"""Cartesian tracking through the control loop: ik.track, streamed Pose commands, failures.

The rig is Luxo on ideal servo buses in virtual time (tests/daemon/rig_support.py).  Oracles:
forward kinematics of the loop's reference and of the servos' true positions, the tracking
bounds of the config, the closed-form lag of the smoother, and the joints' limits.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from concurrent.futures import Future
from typing import Any

import numpy as np
import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.local import forward_kinematics, frame_pose
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.rig_loader import load_rig
from motiond.daemon.service import Command, CommandOutcome, Pose, SendEvent, Stop
from motiond.daemon.telemetry import Status
from tests.daemon.rig_support import CONFIGS, Running, start

Pending = list[tuple[Command, "Future[CommandOutcome]"]]


def _off(p: np.ndarray, dx: float, dy: float, dz: float) -> tuple[float, float, float]:
    """The point ``p`` [m] moved by (dx, dy, dz) [m]."""
    return (float(p[0] + dx), float(p[1] + dy), float(p[2] + dz))


class _Rig:
    """Luxo with its network, a command inbox and a record of the loop's events."""

    def __init__(self, text: str | None = None) -> None:
        rig = load_rig(text, "luxo.yaml") if text is not None else "luxo"
        self.run: Running = start(rig)
        self.loop = self.run.loop
        self.loop.attach_behaviour(load_behaviour(self.run.rig))
        self.pending: Pending = []
        self.events: list[tuple[str, Mapping[str, Any]]] = []

        def take() -> Pending:
            out = list(self.pending)
            self.pending.clear()
            return out

        def record(tick: int, t: float, kind: str, data: Mapping[str, Any]) -> int:
            self.events.append((kind, dict(data)))
            return len(self.events)

        self.loop.take_commands = take
        self.loop.log_event = record
        model = self.loop.behaviour.model
        assert model is not None
        self.model = model

    def send(self, c: Command) -> CommandOutcome:
        f: Future[CommandOutcome] = Future()
        self.pending.append((c, f))
        self.run.step()
        return f.result(timeout=0)

    def frame(self, q: np.ndarray, name: str = "head") -> np.ndarray:
        """FK of a loop-ordered joint vector (virtual joints at home: 0)."""
        qm = self.model.q_from({n: float(q[i]) for i, n in enumerate(self.loop.state.names)})
        out: np.ndarray = frame_pose(self.model, forward_kinematics(self.model, qm), name)[:3, 3]
        return out

    def servos(self) -> np.ndarray:
        return np.array([self.run.joint_position(n) for n in self.loop.state.names])

    def state(self) -> str:
        snap = self.loop.snapshot().esm
        assert snap is not None
        return snap.states["lamp"]


def _tracking(snap: Status) -> str:
    """The status of the first motion's tracker."""
    tracking = snap.motions[0].tracking
    assert tracking is not None
    return tracking.status


def test_look_makes_the_head_track_the_desk_target_in_straight_bounded_steps() -> None:
    rig = _Rig()
    desk = np.array(rig.loop.behaviour.targets["desk"])
    start_point = rig.frame(rig.loop.state.ref)
    assert rig.send(SendEvent("look")).accepted
    assert rig.state() == "Looking"
    bound = rig.loop.state.tracking_limits.max_speed
    prev = rig.frame(rig.loop.state.ref)
    for _ in range(round(3.0 / rig.loop.state.dt)):
        rig.run.step()
        p = rig.frame(rig.loop.state.ref)
        assert np.linalg.norm(p - prev) <= bound * rig.loop.state.dt + 1e-6  # Cartesian speed bound
        # on the straight line from the start to the desk (the smoother's path)
        u = (desk - start_point) / np.linalg.norm(desk - start_point)
        off_line = (p - start_point) - float((p - start_point) @ u) * u
        assert np.linalg.norm(off_line) < 1e-4
        prev = p
    np.testing.assert_allclose(rig.frame(rig.loop.state.ref), desk, atol=2e-5)
    np.testing.assert_allclose(rig.frame(rig.servos()), desk, atol=1e-3)  # the rig got there
    motions = rig.loop.snapshot().motions
    assert [m.motion for m in motions] == ["pose:head"]
    tracking = motions[0].tracking
    assert tracking is not None
    assert tracking.status == "reached"
    assert motions[0].duration is None
    # what the API sends: strict JSON (no NaN), the motion's duration null
    wire = json.loads(rig.loop.snapshot().model_dump_json())
    json.dumps(wire, allow_nan=False)
    assert wire["motions"][0]["duration"] is None
    reached = [d for k, d in rig.events if k == "motion" and d.get("status") == "reached"]
    assert len(reached) == 1
    assert reached[0]["error_mm"] < 1.0
    # rest: ik.stop(head) then pose.goto(rest) — the tracker ends without a failed() fact
    assert rig.send(SendEvent("rest")).accepted
    assert [m.motion for m in rig.loop.snapshot().motions] == ["rest"]
    rig.run.run_for(3.0)
    assert rig.state() == "Idle"


def test_a_pose_stream_at_50_hz_is_followed_by_one_tracker_with_bounded_lag() -> None:
    rig = _Rig()
    centre = rig.frame(rig.loop.state.ref) + np.array([-0.08, 0.0, 0.04])
    rho, v = 0.04, 0.05  # speed v, centripetal v²/ρ = 0.06 m/s²: within the bounds
    omega = v / rho
    every = round(rig.run.rig.loop.rate / 50.0)  # a client streaming at 50 Hz
    a_max = rig.loop.state.tracking_limits.max_acceleration
    answers: list[CommandOutcome] = []
    lags = []
    t0 = rig.loop.state.time
    for k in range(round(4.0 / rig.loop.state.dt)):
        t = rig.loop.state.time - t0
        target = centre + rho * np.array([math.cos(omega * t), math.sin(omega * t), 0.0])
        if k % every == 0:
            answers.append(rig.send(Pose("head", (target[0], target[1], target[2]))))
        else:
            rig.run.step()
        if k * rig.loop.state.dt > 2.5:
            lags.append(float(np.linalg.norm(rig.frame(rig.servos()) - target)))
    assert all(a.accepted for a in answers), [a.reason for a in answers if not a.accepted]
    assert answers[0].reason.startswith("tracking")
    assert answers[0].data["retarget"] is False
    assert all(a.data["retarget"] is True for a in answers[1:])
    assert len(rig.loop.snapshot().motions) == 1  # retargeted, never restarted
    # The goal is a staircase at most one stream period behind the target; behind the goal
    # the smoother lags v²/(2a) + v·dt/2 (test_tracking.py); the ideal servos add < 1 mm.
    period = every * rig.loop.state.dt
    bound = v * period + v * v / (2 * a_max) + 0.5 * v * rig.loop.state.dt + 1e-3
    assert max(lags) < bound
    starts = [d for k, d in rig.events if k == "motion" and d.get("status") == "started"]
    assert len(starts) == 1


def test_a_retarget_while_moving_keeps_the_joint_velocity_continuous() -> None:
    rig = _Rig()
    here = rig.frame(rig.loop.state.ref)
    assert rig.send(Pose("head", _off(here, -0.05, -0.04, 0.03))).accepted
    rig.run.run_for(0.25)
    moving = rig.loop.state.ref_v.copy()
    assert np.linalg.norm(moving) > 0.1
    assert rig.send(Pose("head", _off(here, -0.02, 0.03, -0.06))).accepted
    prev = moving
    for _ in range(200):
        step = np.abs(rig.loop.state.ref_v - prev)
        assert np.all(step <= rig.loop.state.limits.acceleration * rig.loop.state.dt * (1 + 1e-9))
        prev = rig.loop.state.ref_v.copy()
        rig.run.step()
    assert np.all(rig.loop.state.ref >= rig.loop.state.limits.lower)
    assert np.all(rig.loop.state.ref <= rig.loop.state.limits.upper)


def test_an_unreachable_goal_is_refused_and_a_tracker_keeps_its_goal() -> None:
    rig = _Rig()
    here = rig.frame(rig.loop.state.ref)
    goal = here + np.array([-0.03, -0.03, 0.02])
    assert rig.send(Pose("head", (goal[0], goal[1], goal[2]))).accepted
    out = rig.send(Pose("head", (2.0, 0.0, 0.0)))
    assert not out.accepted
    assert "no IK solution for head" in out.reason
    assert "nothing changed" in out.reason
    bad_frame = rig.send(Pose("nose", (0.1, 0.0, 0.0)))
    assert not bad_frame.accepted
    assert "no frame 'nose'" in bad_frame.reason
    timed = rig.send(Pose("nose", (0.1, 0.0, 0.0), duration=1.0))  # the goto path, too
    assert not timed.accepted
    assert "no frame 'nose'" in timed.reason
    rig.run.run_for(1.5)
    np.testing.assert_allclose(rig.frame(rig.loop.state.ref), goal, atol=2e-5)


def test_a_path_through_the_unreachable_core_fails_and_holds() -> None:
    """From one side of the shoulder to the other through the core the elbow's soft limit
    (±115°) cannot reach: the tracker reports failed with the reason and holds."""
    rig = _Rig()
    a, b = (0.12, 0.15, 0.03), (0.12, -0.15, 0.03)  # both 0.19 m from the shoulder
    assert rig.send(Pose("head", a)).accepted
    rig.run.run_for(2.5)
    np.testing.assert_allclose(rig.frame(rig.loop.state.ref), a, atol=1e-3)
    assert rig.send(Pose("head", b)).accepted  # the goal itself is reachable
    rig.run.run_for(2.5)
    failed = [d for k, d in rig.events if k == "motion" and d.get("status") == "failed"]
    assert len(failed) == 1
    assert "frame head" in failed[0]["reason"]
    assert " mm" in failed[0]["reason"]
    entry = rig.loop.snapshot().motions[0].tracking
    assert entry is not None
    assert entry.status == "unreachable"
    held = rig.loop.state.ref.copy()
    rig.run.run_for(0.5)
    np.testing.assert_array_equal(rig.loop.state.ref, held)
    np.testing.assert_allclose(rig.loop.state.ref_v, 0.0, atol=1e-12)
    assert np.all(held >= rig.loop.state.limits.lower)
    assert np.all(held <= rig.loop.state.limits.upper)
    for k in range(5):  # a stream that keeps asking across the core: one failure reported
        assert rig.send(Pose("head", (0.12, -0.15 - 0.002 * k, 0.03))).accepted
        rig.run.run_for(0.1)
    assert len([d for k, d in rig.events if k == "motion" and d.get("status") == "failed"]) == 1
    assert rig.send(Pose("head", a)).accepted  # back where it came from: reachable again
    rig.run.run_for(2.5)
    np.testing.assert_allclose(rig.frame(rig.loop.state.ref), a, atol=2e-5)
    assert _tracking(rig.loop.snapshot()) == "reached"


def test_the_network_hears_failed_when_its_target_cannot_be_tracked() -> None:
    """``ik.track`` to a target out of reach: refused, ``failed(head)`` queued for the
    network's next step, and the client's ``look`` answered not accepted with the IK's reason
    (the network took it, but what it started cannot run)."""
    from motiond.controllers.esm import MotionFailed

    text = (CONFIGS / "luxo.yaml").read_text()
    text = text.replace("desk: [0.216, 0.043, 0.187]", "desk: [0.9, 0.0, 0.0]")
    rig = _Rig(text)
    out = rig.send(SendEvent("look"))
    assert not out.accepted
    assert "'look' was taken by the network, but pose:head" in out.reason
    assert "no IK solution for head" in out.reason
    queued = [i for i in rig.loop.state.esm_inputs if isinstance(i, MotionFailed)]
    assert [i.motion for i in queued] == ["head"]
    assert "no IK solution for head" in queued[0].reason
    assert rig.loop.snapshot().motions == []
    ik = [d for k, d in rig.events if k == "ik"]
    assert ik[0]["status"] == "failed"


def test_stop_ends_tracking_and_holds() -> None:
    rig = _Rig()
    here = rig.frame(rig.loop.state.ref)
    assert rig.send(Pose("head", _off(here, -0.05, 0.0, 0.0))).accepted
    rig.run.run_for(0.2)
    assert rig.send(Stop()).accepted
    assert rig.loop.snapshot().motions == []
    held = rig.loop.state.ref.copy()
    rig.run.run_for(0.3)
    np.testing.assert_array_equal(rig.loop.state.ref, held)


def test_the_tracking_section_sets_the_bounds_and_bad_values_name_file_and_line() -> None:
    text = (CONFIGS / "luxo.yaml").read_text() + "tracking: {max_speed: 50 mm/s}\n"
    rig = _Rig(text)
    assert rig.loop.state.tracking_limits.max_speed == pytest.approx(0.05)
    here = rig.frame(rig.loop.state.ref)
    assert rig.send(Pose("head", _off(here, -0.06, -0.02, 0.04))).accepted
    prev, fastest = rig.frame(rig.loop.state.ref), 0.0
    for _ in range(300):
        rig.run.step()
        p = rig.frame(rig.loop.state.ref)
        fastest = max(fastest, float(np.linalg.norm(p - prev)) / rig.loop.state.dt)
        prev = p
    assert fastest == pytest.approx(0.05, rel=1e-3)
    lines = text.count("\n")
    for bad, message in (
        ("{max_speed: 0}", "tracking.max_speed: must be > 0"),
        ("{max_acceleration: 1 m/s}", "tracking.max_acceleration: '1 m/s' is not an acceleration"),
        ("{max_sped: 1}", "tracking.max_sped: unknown key; did you mean 'max_speed'?"),
    ):
        base = (CONFIGS / "luxo.yaml").read_text()
        with pytest.raises(ConfigError, match=f"luxo.yaml:{lines}: {message}"):
            load_rig(base + f"tracking: {bad}\n", "luxo.yaml")


def test_the_json_schema_knows_the_tracking_section() -> None:
    import jsonschema
    import yaml

    schema = json.loads((CONFIGS / "rig.schema.json").read_text(encoding="utf-8"))
    base = yaml.safe_load((CONFIGS / "luxo.yaml").read_text(encoding="utf-8"))
    good = "tracking: {max_speed: 150 mm/s, max_acceleration: 800 mm/s^2, tolerance: 2 mm}\n"
    jsonschema.validate({**base, **yaml.safe_load(good)}, schema)
    load_rig((CONFIGS / "luxo.yaml").read_text() + good, "luxo.yaml")  # the loader agrees
    with pytest.raises(jsonschema.ValidationError, match="'max_sped' was unexpected"):
        jsonschema.validate({**base, "tracking": {"max_sped": 1.0}}, schema)


def test_a_pose_stream_through_the_service_moves_the_simulated_lamp_along() -> None:
    """The whole daemon (runner, service mailbox, real drivers) on the simulated bus with the
    lamp's physics under gravity: a client streams a target on a 4 cm circle at 50 Hz; the
    loop's reference lags it by at most the closed-form bound (as above) and the simulated
    head — FK of the servos' shaft angles — stays within 1 cm of it (the XL330 position loops
    add a few mm of dynamic lag: under 2° per joint here)."""
    from motiond.daemon.control_loop import ControlLoop
    from motiond.daemon.loop_service import LoopService
    from motiond.daemon.runner import StopFlag
    from tests.daemon.rig_support import load
    from tests.daemon.sim_support import SimRig

    sim = SimRig(load("luxo"), physics=True)
    model = load_behaviour(sim.rig).model
    assert model is not None
    stop = StopFlag()
    answers: list[Future[CommandOutcome]] = []
    ref_lag: list[float] = []
    head_error: list[float] = []
    joint_error: list[float] = []
    rho, v = 0.04, 0.05
    state: dict[str, Any] = {}

    def head(values: Mapping[str, float]) -> np.ndarray:
        out: np.ndarray = frame_pose(model, forward_kinematics(model, model.q_from(values)), "head")
        return out[:3, 3]

    def on_tick(loop: ControlLoop, service: LoopService) -> None:
        k = loop.state.tick_count
        ref = {n: float(loop.state.ref[i]) for i, n in enumerate(loop.state.names)}
        if k == 50:  # from the present pose (the arm upright): 12 cm out, 8 cm down, around
            state["centre"] = head(ref) + np.array([0.12, 0.0, -0.08])
            state["t0"] = loop.state.time
        if 50 <= k < 1050 and k % 4 == 2:
            t = loop.state.time - state["t0"]
            c = state["centre"] + rho * np.array([math.cos(v / rho * t), math.sin(v / rho * t), 0])
            state["target"] = c
            answers.append(service.submit(Pose("head", (float(c[0]), float(c[1]), float(c[2])))))
        if 650 < k <= 1050:  # after 3 s
            shafts = {n: sim.shaft(n) for n in loop.state.names}
            ref_lag.append(float(np.linalg.norm(head(ref) - state["target"])))
            head_error.append(float(np.linalg.norm(head(shafts) - state["target"])))
            joint_error.append(max(abs(shafts[n] - ref[n]) for n in loop.state.names))
        if k == 1050:
            stop.request("test done")

    sim.run(on_tick, stop)
    outcomes = [a.result(timeout=0) for a in answers]
    assert all(o.accepted for o in outcomes), [o.reason for o in outcomes if not o.accepted]
    assert outcomes[0].reason.startswith("tracking")
    period, dt = 4 * sim.rig.loop.period, sim.rig.loop.period
    a_max = sim.rig.tracking.max_acceleration
    assert max(ref_lag) < v * period + v * v / (2 * a_max) + 0.5 * v * dt + 1e-3
    assert max(joint_error) < math.radians(2.0)
    assert max(head_error) < 0.01


def test_the_arm_tracks_a_full_pose_of_its_tool() -> None:
    """The 5-DOF arm: position and orientation of the tool, the target an FK pose inside the
    soft limits (so reachable); the orientation gives way on the path, the goal is met."""
    from motiond.controllers.motion.quaternion import quaternion_from_matrix
    from tests.daemon.rig_support import start as start_rig

    run = start_rig("arm")
    run.loop.attach_behaviour(load_behaviour(run.rig))
    model = run.loop.behaviour.model
    assert model is not None
    pending: Pending = []
    run.loop.take_commands = lambda: [pending.pop() for _ in range(len(pending))]
    goal_q = {"waist": -0.4, "shoulder": -0.3, "elbow": 0.9, "wrist_pitch": -0.5, "wrist_roll": 0.6}
    T = frame_pose(model, forward_kinematics(model, model.q_from(goal_q)), "tool")
    w, x, y, z = (float(c) for c in quaternion_from_matrix(T[:3, :3]))
    f: Future[CommandOutcome] = Future()
    position = (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]))
    pending.append((Pose("tool", position, (w, x, y, z)), f))
    run.step()
    assert f.result(timeout=0).accepted, f.result(timeout=0).reason
    run.run_for(5.0)
    q = {n: float(run.loop.state.ref[i]) for i, n in enumerate(run.loop.state.names)}
    at = frame_pose(model, forward_kinematics(model, model.q_from(q)), "tool")
    np.testing.assert_allclose(at[:3, 3], T[:3, 3], atol=1e-4)
    np.testing.assert_allclose(at[:3, :3], T[:3, :3], atol=2e-3)
    assert _tracking(run.loop.snapshot()) == "reached"
