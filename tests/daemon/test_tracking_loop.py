"""Cartesian tracking through the control loop: ik.track, streamed Pose commands, failures.

The rig is Luxo on ideal servo buses in virtual time (tests/daemon/rig_support.py).  Oracles:
forward kinematics of the loop's reference and of the servos' true positions, the tracking
bounds of the config, the closed-form lag of the smoother, and the joints' limits.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from concurrent.futures import Future
from typing import Any

import numpy as np
import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.local import forward_kinematics, frame_pose
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.rig_loader import load_rig
from motiond.daemon.service import Command, CommandOutcome, Pose, SendEvent, Stop, Torque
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


def _head_closed_form(q: Mapping[str, float]) -> np.ndarray:
    """Luxo's ``head`` frame origin [m] from its joint angles [rad], in closed form from
    luxo.yaml's modified DH parameters (base_yaw d = 0.03; shoulder α = −90°, θ = −90°: q = 0
    upright, + leaning forward; elbow and head a = 0.15; the virtual base at 0): the planar
    shoulder–elbow chain r = 0.15 (sin q2 + sin(q2 + q3)), z = 0.03 + 0.15 (cos q2 +
    cos(q2 + q3)), turned by the base yaw.  Independent of motiond's kinematics."""
    yaw, q2, q3 = q["base_yaw"], q["shoulder"], q["elbow"]
    r = 0.15 * (math.sin(q2) + math.sin(q2 + q3))
    z = 0.03 + 0.15 * (math.cos(q2) + math.cos(q2 + q3))
    return np.array([r * math.cos(yaw), r * math.sin(yaw), z])


def test_the_closed_form_is_luxo_yaml_s_head() -> None:
    rig = _Rig()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(rig.loop.state.limits.lower, rig.loop.state.limits.upper)
        named = {n: float(q[i]) for i, n in enumerate(rig.loop.state.names)}
        np.testing.assert_allclose(rig.frame(q), _head_closed_form(named), atol=1e-12)


_STARTS = {
    # motiond sim's lamp before any command: fallen back onto the shoulder's stop, past its
    # soft limit (−85°) — the quick-start journey's pose when its pose test runs alone
    "fallen back": {"base_yaw": 0.0, "shoulder": -86.1, "elbow": -61.35, "head": 7.65},
    "leaning back on the soft limit": {
        "base_yaw": 0.0, "shoulder": -85.0, "elbow": -60.6, "head": 18.0,
    },
    "after the README's goto": {"base_yaw": 0.0, "shoulder": 30.0, "elbow": 50.0, "head": -30.0},
    "turned away, elbow back": {"base_yaw": 120.0, "shoulder": 40.0, "elbow": -70.0, "head": 0.0},
    "leaning back, yaw on its stop": {
        "base_yaw": -145.0, "shoulder": -60.0, "elbow": -100.0, "head": 45.0,
    },
}  # fmt: skip
_POINTS = ((0.20, 0.05, 0.20), (0.16, -0.04, 0.24), (-0.12, -0.15, 0.10), (0.20, 0.05, 0.20))


@pytest.mark.parametrize("start", sorted(_STARTS))
def test_the_head_reaches_each_point_sent_from_any_start_pose(start: str) -> None:
    """``motionctl pose head X Y Z`` from wherever the lamp is: every point in reach is
    reached — the head at the point within the tracking tolerance by the closed form of the
    servos' true angles — with the reference inside the soft limits and its joint speed
    limits, and the commanded point within the tracking speed bound every tick, whether the
    straight line gets there or the joints must go around (the unreachable core, the other
    elbow branch, the yaw stop, a shoulder past its soft limit).  Before the goal check
    searched beyond the present pose, the lamp on its soft limit had its first point refused
    'stalled (error 73.8 mm)'; past it, 'outside its bounds … move it inside first'."""
    rig = _Rig()
    # the lamp put there by hand, limp (as motiond sim's gravity leaves it), then torque on:
    # the reference starts at the present pose
    assert rig.send(Torque(False)).accepted
    for name, degrees in _STARTS[start].items():
        joint = rig.run.rig.joints[name]
        assert joint.servo is not None
        servo = rig.run.rig.servos[joint.servo]
        bus = rig.run.buses[servo.bus]
        bus.position[bus.ids.index(servo.id)] = joint.servo_from_joint(math.radians(degrees))
    rig.run.run_for(0.1)
    assert rig.send(Torque(True)).accepted
    rig.run.run_for(0.2)
    lim = rig.loop.state
    np.testing.assert_allclose(
        np.degrees(lim.ref), [_STARTS[start][n] for n in lim.names], atol=1e-6
    )
    bound = lim.tracking_limits.max_speed * lim.dt
    for point in _POINTS:
        out = rig.send(Pose("head", point))
        assert out.accepted, (start, point, out.reason)
        assert out.reason.startswith("tracking: head"), out.reason
        tracker = lim.active[0].tracker
        assert tracker is not None
        prev = tracker.commanded_position.copy()
        prev_ref = lim.ref.copy()
        for _ in range(round(8.0 / lim.dt)):
            rig.run.step()
            p = tracker.commanded_position  # the smoothed point, or the transfer's frame
            assert float(np.linalg.norm(p - prev)) <= bound * (1 + 1e-6), (start, point)
            prev = p.copy()
            assert np.all(np.abs(lim.ref_v) <= lim.limits.velocity * (1 + 1e-9))
            # inside the soft limits, or (started past one) on the way in
            assert np.all(lim.ref >= np.minimum(lim.limits.lower, prev_ref) - 1e-12)
            assert np.all(lim.ref <= np.maximum(lim.limits.upper, prev_ref) + 1e-12)
            prev_ref = lim.ref.copy()
            if _tracking(rig.loop.snapshot()) == "reached":
                break
        assert _tracking(rig.loop.snapshot()) == "reached", (start, point, out.reason)
        servos = {n: rig.run.joint_position(n) for n in lim.names}
        error = float(np.linalg.norm(_head_closed_form(servos) - np.array(point)))
        assert error < lim.tracking_limits.position_tolerance, (start, point, error)
        assert np.all(lim.ref >= lim.limits.lower)
        assert np.all(lim.ref <= lim.limits.upper)
    failed = [d for k, d in rig.events if k == "motion" and d.get("status") == "failed"]
    assert failed == []


def test_the_goal_checks_restarts_are_built_when_the_model_is_attached() -> None:
    """The IK's restart table (a Sobol sequence, ~70 ms to build) exists before the first
    pose, so a goal check that needs restarts does not build it inside a control tick; a
    solve with restarts from a start that stalls uses exactly that table."""
    from motiond.controllers.local import FrameTask, IKOptions, solve_ik

    rig = _Rig()
    cartesian = rig.loop.cartesian.model
    assert cartesian is not None
    draws = cartesian.ik_model.cache["ik_spread_draws"]
    assert isinstance(draws, dict)
    table = draws[0]
    fallen = rig.model.q_from({"shoulder": math.radians(-85.0), "elbow": math.radians(-60.6)})
    options = IKOptions(locked=("base_x", "base_y", "base_z"), restarts=8)
    res = solve_ik(
        cartesian.ik_model, FrameTask.position("head", (0.2, 0.05, 0.2)), fallen, options
    )
    assert res.success
    assert res.attempts > 1  # the present pose stalled: a restart from the table reached it
    assert draws[0] is table  # not rebuilt
    assert cartesian.ik_model.cache["ik_spread_draws"] is draws


def test_a_path_through_the_unreachable_core_goes_around_through_joint_space() -> None:
    """From one side of the shoulder to the other the straight line crosses the core the
    elbow's soft limit (±115°) cannot reach: the answer says the joints go around, the head
    gets there, and the Cartesian tracking resumes (a small step after it is a straight line
    again)."""
    rig = _Rig()
    a, b = (0.12, 0.15, 0.03), (0.12, -0.15, 0.03)  # both 0.19 m from the shoulder
    assert rig.send(Pose("head", a)).accepted
    rig.run.run_for(2.5)
    np.testing.assert_allclose(rig.frame(rig.loop.state.ref), a, atol=1e-3)
    out = rig.send(Pose("head", b))  # the goal itself is reachable
    assert out.accepted
    assert "through joint space" in out.reason, out.reason
    assert out.data["transfer"] is True
    rig.run.run_for(4.0)
    assert _tracking(rig.loop.snapshot()) == "reached"
    np.testing.assert_allclose(rig.frame(rig.loop.state.ref), b, atol=1e-3)
    assert [d for k, d in rig.events if k == "motion" and d.get("status") == "failed"] == []
    near = (0.12, -0.15, 0.05)
    out = rig.send(Pose("head", near))
    assert out.accepted
    assert "through joint space" not in out.reason
    assert out.data["transfer"] is False
    start_point = rig.frame(rig.loop.state.ref)
    u = (np.array(near) - start_point) / np.linalg.norm(np.array(near) - start_point)
    for _ in range(200):
        rig.run.step()
        p = rig.frame(rig.loop.state.ref) - start_point
        assert np.linalg.norm(p - float(p @ u) * u) < 1e-4  # on the straight line
    np.testing.assert_allclose(rig.frame(rig.loop.state.ref), near, atol=2e-5)


@pytest.mark.parametrize(
    ("point", "why"),
    [((0.30, 0.10, 0.20), "beyond the arm's 0.30 m"), ((0.03, 0.0, 0.08), "inside the core")],
)
def test_a_point_out_of_reach_is_refused_saying_so(
    point: tuple[float, float, float], why: str
) -> None:
    rig = _Rig()
    assert math.dist(point, (0.0, 0.0, 0.03)) > 0.30 or math.dist(point, (0.0, 0.0, 0.03)) < 0.16
    held = rig.loop.state.ref.copy()
    out = rig.send(Pose("head", point))
    assert not out.accepted, why
    assert out.reason.startswith("no IK solution for head at ["), out.reason
    assert "within the soft limits: out of reach" in out.reason
    assert "nothing changed" in out.reason
    assert re.search(r"nearest the frame got is \d+\.\d mm away", out.reason), out.reason
    assert rig.loop.snapshot().motions == []
    rig.run.run_for(0.2)
    np.testing.assert_array_equal(rig.loop.state.ref, held)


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
