"""Cartesian tracking: FK at the output vs the smoothed point, bounds, lag, retarget, failure.

Oracles: forward kinematics of the output q (independent of the IK that produced it), the
smoother's bounds as vector norms, the closed-form steady lag of a time-optimal follower
behind a goal moving at constant speed, and the joints' limits.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motiond.controllers.local import KinematicModel, examples, forward_kinematics, frame_pose
from motiond.controllers.motion.base import JointLimits, MotionError
from motiond.controllers.motion.tracking import (
    CartesianTracker,
    TrackingLimits,
    TrackingStatus,
    joints_moving_frame,
    with_joint_bounds,
)

DT = 0.005  # the Luxo loop's 200 Hz tick [s]


def _fk(model: KinematicModel, q_model: np.ndarray, frame: str) -> np.ndarray:
    out: np.ndarray = frame_pose(model, forward_kinematics(model, q_model), frame)
    return out


def _l3() -> tuple[KinematicModel, JointLimits, np.ndarray]:
    model = examples.motoman_l3()
    limits = JointLimits.build(model.dof_names, model.lower + 0.05, model.upper - 0.05, 6.0, 60.0)
    q0 = model.q_from({"j2": -0.5, "j3": 1.0, "j4": -0.5})
    return with_joint_bounds(model, limits), limits, q0


def _luxo() -> tuple[KinematicModel, JointLimits, np.ndarray]:
    model = examples.luxo()
    names = joints_moving_frame(model, "head", ("base_yaw", "shoulder", "elbow", "head_tilt"))
    idx = [model.dof_index(n) for n in names]
    limits = JointLimits.build(names, model.lower[idx] + 0.05, model.upper[idx] - 0.05, 5.0, 40.0)
    q0 = model.q_from({"shoulder": -0.6, "elbow": 1.2, "head_tilt": -0.3})
    return with_joint_bounds(model, limits), limits, q0


def _q_model(model: KinematicModel, q0: np.ndarray, tr: CartesianTracker) -> np.ndarray:
    q: np.ndarray = q0.copy()
    q[[model.dof_index(n) for n in tr.joint_names]] = tr.q
    return q


@pytest.mark.parametrize("rig", ["luxo", "l3"])
def test_the_frame_at_the_output_q_is_the_smoothed_point_every_tick(rig: str) -> None:
    model, limits, q0 = _luxo() if rig == "luxo" else _l3()
    frame = "head" if rig == "luxo" else "tool"
    start = _fk(model, q0, frame)[:3, 3]
    goal = start + np.array([-0.04, 0.05, 0.03])
    tr = CartesianTracker(model, frame, limits, q0, goal)
    assert tr.report().position_error == pytest.approx(float(np.linalg.norm(goal - start)))
    q, _, _ = tr.step(DT)  # starts at the present pose, at rest: no jolt
    np.testing.assert_allclose(q, q0[[model.dof_index(n) for n in tr.joint_names]], atol=1e-9)
    worst = 0.0
    for _ in range(400):
        tr.step(DT)
        at = _fk(model, _q_model(model, q0, tr), frame)[:3, 3]
        worst = max(worst, float(np.linalg.norm(at - tr.commanded_position)))
    assert worst < 2e-5  # the IK tolerance (1e-5 m) with margin: no joint bound was binding
    report = tr.report()
    assert report.status is TrackingStatus.REACHED
    assert report.position_error < 2e-5
    np.testing.assert_allclose(tr.qd, 0.0, atol=1e-12)


def test_the_commanded_point_respects_the_cartesian_bounds() -> None:
    model, limits, q0 = _l3()
    bounds = TrackingLimits(max_speed=0.15, max_acceleration=0.8)
    start = _fk(model, q0, "tool")[:3, 3]
    tr = CartesianTracker(
        model, "tool", limits, q0, start + np.array([0.0, 0.1, 0.05]), limits=bounds
    )
    prev_p = tr.commanded_position.copy()
    prev_v = np.zeros(3)
    prev_fk = start
    speeds = []
    for k in range(500):
        if k == 120:
            tr.retarget(start + np.array([-0.05, -0.05, 0.0]))  # mid-motion, a new goal sideways
        tr.step(DT)
        p = tr.commanded_position
        v = (p - prev_p) / DT
        assert np.linalg.norm(v) <= bounds.max_speed * (1 + 1e-9)
        assert np.linalg.norm(v - prev_v) <= bounds.max_acceleration * DT * (1 + 1e-9) + 1e-12
        fk = _fk(model, _q_model(model, q0, tr), "tool")[:3, 3]
        # the frame itself: the same bound up to the IK tolerance over one tick
        assert np.linalg.norm(fk - prev_fk) / DT <= bounds.max_speed + 2 * 1e-5 / DT
        speeds.append(float(np.linalg.norm(v)))
        prev_p, prev_v, prev_fk = p.copy(), v, fk
    assert max(speeds) == pytest.approx(bounds.max_speed, rel=1e-6)  # the bound is reached
    assert tr.report().status is TrackingStatus.REACHED


@pytest.mark.parametrize(("v", "a"), [(0.05, 1.0), (0.1, 1.0), (0.1, 2.0)])
def test_a_goal_moving_at_constant_speed_is_followed_with_the_time_optimal_lag(
    v: float, a: float
) -> None:
    """Han's control behind a goal it takes as still keeps the distance at which
    ``fhan(−d, v) = 0``: ``d = v²/(2a) + 1.5·v·dt`` before a step (solve the far branch for
    a = 0); the step then moves ``v·dt``: ``v²/(2a) + v·dt/2`` after it."""
    model, limits, q0 = _l3()
    bounds = TrackingLimits(max_speed=0.2, max_acceleration=a)
    start = _fk(model, q0, "tool")[:3, 3]
    direction = np.array([-0.6, 0.0, 0.8])
    tr = CartesianTracker(model, "tool", limits, q0, start, limits=bounds)
    for k in range(300):  # 1.5 s
        tr.retarget(start + direction * v * k * DT)
        tr.step(DT)
    lag = tr.report().position_error
    assert lag == pytest.approx(v * v / (2 * a) + 0.5 * v * DT, abs=a * DT * DT + 2e-5)
    assert tr.report().status is TrackingStatus.TRACKING


def test_a_goal_on_a_circle_is_followed_with_bounded_steady_lag() -> None:
    """On a circle (speed v = ρω, centripetal v²/ρ, both below the bounds) the lag settles
    to a constant within 2 % of the straight-line lag v²/(2a) + v·dt/2."""
    model, limits, q0 = _l3()
    a, rho, v = 1.0, 0.04, 0.1
    omega = v / rho
    start = _fk(model, q0, "tool")[:3, 3]
    centre = start - np.array([rho, 0.0, 0.0])
    tr = CartesianTracker(model, "tool", limits, q0, start, limits=TrackingLimits(0.2, a))
    lags = []
    for k in range(1000):
        t = k * DT
        tr.retarget(centre + rho * np.array([math.cos(omega * t), math.sin(omega * t), 0.0]))
        tr.step(DT)
        lags.append(tr.report().position_error)
    steady = np.array(lags[500:])
    assert float(steady.max()) == pytest.approx(v * v / (2 * a) + 0.5 * v * DT, rel=0.02)
    assert float(steady.max() - steady.min()) < 1e-5  # settled: a constant lag


def test_a_retarget_mid_motion_keeps_joint_velocity_continuous() -> None:
    model, limits, q0 = _luxo()
    start = _fk(model, q0, "head")[:3, 3]
    tr = CartesianTracker(model, "head", limits, q0, start + np.array([0.06, 0.0, 0.0]))
    prev = np.zeros(len(tr.joint_names))
    jumps = []
    for k in range(300):
        if k in (40, 41, 90):  # reversals while moving fast, twice in a row
            tr.retarget(start + np.array([-0.05, 0.04, 0.02] if k != 41 else [0.0, -0.05, 0.0]))
        _, qd, qdd = tr.step(DT)
        jumps.append(np.abs(qd - prev) / (limits.acceleration * DT))
        np.testing.assert_allclose(qdd, (qd - prev) / DT, atol=1e-9)
        prev = qd.copy()
    assert float(np.max(jumps)) <= 1.0 + 1e-9
    assert float(np.max(np.abs(np.diff(jumps, axis=0)))) > 0.0  # it did move


def test_an_unreachable_goal_fails_with_the_reason_and_holds_the_last_good_pose() -> None:
    model, limits, q0 = _l3()
    start = _fk(model, q0, "tool")[:3, 3]
    tr = CartesianTracker(model, "tool", limits, q0, [0.5, 0.0, 0.05])  # reach is 0.26 m
    while tr.report().status is not TrackingStatus.UNREACHABLE:
        tr.step(DT)
    report = tr.report()
    assert "frame tool" in report.reason
    assert " mm" in report.reason
    assert "0.5000, 0.0000, 0.0500" in report.reason
    for _ in range(200):  # brakes within the joint limits, then holds
        tr.step(DT)
    held = tr.q.copy()
    tr.step(DT)
    np.testing.assert_array_equal(tr.q, held)
    np.testing.assert_allclose(tr.qd, 0.0, atol=1e-12)
    at = _fk(model, _q_model(model, q0, tr), "tool")[:3, 3]
    assert 0.2 < np.linalg.norm(at[:2]) < 0.27  # stretched out toward the goal, inside reach
    assert tr.report().status is TrackingStatus.UNREACHABLE
    tr.retarget([0.5, 0.0, 0.05])  # the same goal again: still unreachable, still holding
    tr.step(DT)
    assert tr.report().status is TrackingStatus.UNREACHABLE
    np.testing.assert_array_equal(tr.q, held)
    tr.retarget(start)  # a reachable goal again: tracking resumes from the held pose
    assert tr.report().status is TrackingStatus.TRACKING
    for _ in range(600):
        tr.step(DT)
    assert tr.report().status is TrackingStatus.REACHED


def test_a_goal_the_straight_line_cannot_reach_is_reached_through_joint_space() -> None:
    """The lamp's head to the other side of its base: the straight line crosses the core the
    elbow's limit cannot fold into, so IK along it fails; the tracker, given no solution,
    finds one (IK with restarts) and moves there in joint space — joints within their bounds,
    velocity and acceleration limits, the frame (FK of the output, an oracle independent of
    the transfer's timing) within the speed bound give or take the IK tolerance — then holds
    the goal in Cartesian tracking: reached, FK at the goal."""
    model = examples.luxo()
    names = joints_moving_frame(model, "head", ("base_yaw", "shoulder", "elbow", "head_tilt"))
    # the elbow folds at most 2 rad (115°): a core about the shoulder the head cannot reach
    limits = JointLimits.build(names, [-2.5, -2.0, -0.1, -1.0], [2.5, 0.4, 2.0, 1.0], 5.0, 40.0)
    model = with_joint_bounds(model, limits)
    here = model.q_from({"base_yaw": 0.0, "shoulder": -0.6, "elbow": 1.2, "head_tilt": -0.3})
    there = model.q_from({"base_yaw": 2.4, "shoulder": -0.7, "elbow": 1.1, "head_tilt": -0.3})
    start = _fk(model, here, "head")[:3, 3]
    goal = _fk(model, there, "head")[:3, 3]  # reachable: FK of a pose inside the bounds
    bounds = TrackingLimits(max_speed=0.2, max_acceleration=1.0)
    tr = CartesianTracker(model, "head", limits, here, goal, limits=bounds)
    went_around = tr.in_transfer
    assert went_around  # the line was checked first and cannot get there
    prev_fk, prev_qd = start, np.zeros(len(tr.joint_names))
    for _ in range(round(8.0 / DT)):
        q, qd, _ = tr.step(DT)
        assert np.all(q >= limits.lower)
        assert np.all(q <= limits.upper)
        assert np.all(np.abs(qd) <= limits.velocity * (1 + 1e-9))
        assert np.all(np.abs(qd - prev_qd) <= limits.acceleration * DT * (1 + 1e-9))
        fk = _fk(model, _q_model(model, here, tr), "head")[:3, 3]
        assert np.linalg.norm(fk - prev_fk) <= bounds.max_speed * DT + 2e-5
        prev_fk, prev_qd = fk, qd.copy()
        if tr.report().status is TrackingStatus.REACHED:
            break
    assert not tr.in_transfer
    assert tr.report().status is TrackingStatus.REACHED
    assert float(np.linalg.norm(prev_fk - goal)) < bounds.position_tolerance
    near = goal + np.array([0.0, 0.0, 0.01])  # from there a short line: Cartesian again
    tr.retarget(near)
    assert not tr.in_transfer


def test_the_joint_bounds_are_never_left_even_when_ik_may_go_further() -> None:
    model = examples.motoman_l3()  # IK free in ±170°; the tracker's joints much narrower
    q0 = model.q_from({"j2": -0.5, "j3": 1.0, "j4": -0.5})
    limits = JointLimits.build(
        model.dof_names,
        q0 - np.array([0.3, 0.2, 0.2, 0.2, 0.3]),
        q0 + np.array([0.3, 0.2, 0.2, 0.2, 0.3]),
        6.0,
        60.0,
    )
    start = _fk(model, q0, "tool")[:3, 3]
    tr = CartesianTracker(model, "tool", limits, q0, start + np.array([-0.1, 0.1, 0.08]))
    for k in range(800):
        if k == 300:
            tr.retarget(start + np.array([0.05, -0.12, -0.05]))
        q, _, _ = tr.step(DT)
        assert np.all(q >= limits.lower)
        assert np.all(q <= limits.upper)
    assert np.any(np.isclose(tr.q, limits.lower) | np.isclose(tr.q, limits.upper))


def test_a_tracker_started_while_moving_continues_the_present_velocity() -> None:
    model, limits, q0 = _luxo()
    qd0 = np.array([0.0, 0.5, -0.4, 0.0])
    start = _fk(model, q0, "head")[:3, 3]
    tr = CartesianTracker(
        model, "head", limits, q0, start + np.array([0.0, 0.0, 0.05]), velocity=qd0
    )
    _, qd, _ = tr.step(DT)
    assert np.all(np.abs(qd - qd0) <= limits.acceleration * DT + 1e-9)
    assert np.linalg.norm(tr.cartesian_velocity) > 0.05  # the frame's present velocity J·q̇


@pytest.mark.parametrize("arm", ["seven_dof", "l3"])
def test_a_pose_goal_brings_position_and_orientation_within_tolerance(arm: str) -> None:
    """A 7-DOF arm follows the straight pose path; the 5-DOF L-3 cannot (its intermediate
    poses leave its 5-D workspace): there the orientation gives way on the path, the point is
    kept on its line, and the goal's pose — reachable — is met at the end."""
    from motiond.controllers.motion.quaternion import quaternion_from_matrix

    if arm == "seven_dof":
        model = examples.seven_dof_arm()
        limits = JointLimits.build(
            model.dof_names, model.lower + 0.05, model.upper - 0.05, 3.0, 30.0
        )
        model = with_joint_bounds(model, limits)
        q0 = model.q_from({"j2": 0.5, "j4": -1.0, "j6": 0.6})
        q1 = model.q_from({"j1": 0.3, "j2": 0.7, "j4": -1.3, "j5": 0.3, "j6": 0.4, "j7": 0.4})
    else:
        model, limits, q0 = _l3()
        q1 = model.q_from({"j1": 0.6, "j2": -0.2, "j3": 0.7, "j4": -0.9, "j5": 0.8})
    T = _fk(model, q1, "tool")
    tr = CartesianTracker(model, "tool", limits, q0, T[:3, 3], quaternion_from_matrix(T[:3, :3]))
    start = _fk(model, q0, "tool")[:3, 3]
    u = (T[:3, 3] - start) / np.linalg.norm(T[:3, 3] - start)
    for _ in range(1200):
        tr.step(DT)
        assert tr.commanded_orientation is not None
        at = _fk(model, _q_model(model, q0, tr), "tool")[:3, 3]
        off_line = (at - start) - float((at - start) @ u) * u
        assert np.linalg.norm(off_line) < tr.limits.position_tolerance  # on the line
    report = tr.report()
    assert report.status is TrackingStatus.REACHED, report
    at_T = _fk(model, _q_model(model, q0, tr), "tool")
    np.testing.assert_allclose(at_T[:3, 3], T[:3, 3], atol=2e-5)
    np.testing.assert_allclose(at_T[:3, :3], T[:3, :3], atol=2e-4)
    tr.retarget(T[:3, 3])  # orientation dropped: position only from here
    assert tr.commanded_orientation is None


def test_bad_goals_are_refused_and_change_nothing() -> None:
    model, limits, q0 = _l3()
    start = _fk(model, q0, "tool")[:3, 3]
    tr = CartesianTracker(model, "tool", limits, q0, start)
    with pytest.raises(MotionError, match="unit quaternion"):
        tr.retarget(start, (1.0, 1.0, 0.0, 0.0))
    with pytest.raises(MotionError, match="finite"):
        tr.retarget((math.nan, 0.0, 0.0))
    tr.step(DT)
    assert tr.report().status is TrackingStatus.REACHED
    with pytest.raises(MotionError, match="no frame"):
        CartesianTracker(model, "nose", limits, q0, start)
    with pytest.raises(MotionError, match="max_speed"):
        TrackingLimits(max_speed=0.0)
    with pytest.raises(MotionError, match="moves frame"):
        joints_moving_frame(model, "j1", ("j2", "j3"))


def test_a_start_outside_the_bounds_is_brought_inside_or_refused_with_the_joint() -> None:
    """A joint past its bound at the start (a lamp fallen onto its hard stop, beyond the soft
    limit): with a reachable goal a transfer brings it inside — it only ever moves inward,
    within its acceleration limit — and the goal is reached; with an unreachable one the
    tracker is refused naming the joint."""
    model, limits, q0 = _l3()
    q = q0.copy()
    q[0] = float(limits.lower[0]) - 0.01  # j1 below its bound
    goal = _fk(model, q0, "tool")[:3, 3]
    tr = CartesianTracker(model, "tool", limits, q, goal)
    went_around = tr.in_transfer
    assert went_around
    prev_q, prev_qd = q[[model.dof_index(n) for n in tr.joint_names]], np.zeros(5)
    for _ in range(round(4.0 / DT)):
        out, qd, _ = tr.step(DT)
        assert out[0] >= prev_q[0] - 1e-15  # j1 moves inward only
        assert np.all(np.abs(qd - prev_qd) <= limits.acceleration * DT * (1 + 1e-9))
        prev_q, prev_qd = out.copy(), qd.copy()
    assert prev_q[0] >= float(limits.lower[0])
    assert tr.report().status is TrackingStatus.REACHED
    far = goal + np.array([0.5, 0.0, 0.0])  # the L-3 reaches 0.26 m
    with pytest.raises(
        MotionError, match=r"joint j1 is at .* outside its bounds .* move it inside"
    ):
        CartesianTracker(model, "tool", limits, q, far)


_GOALS = st.lists(
    st.tuples(
        st.integers(min_value=0, max_value=150),  # ticks until the next retarget
        st.floats(-0.15, 0.15),
        st.floats(-0.15, 0.15),
        st.floats(-0.15, 0.15),
    ),
    min_size=1,
    max_size=6,
)


@settings(max_examples=25, deadline=None)
@given(_GOALS)
def test_random_retargets_keep_every_bound(goals: list[tuple[int, float, float, float]]) -> None:
    """Whatever goals arrive when (some out of reach): the commanded point within its speed
    bound, joint velocity steps within a·dt, joints within their bounds."""
    model, limits, q0 = _l3()
    bounds = TrackingLimits()
    start = _fk(model, q0, "tool")[:3, 3]
    tr = CartesianTracker(model, "tool", limits, q0, start, limits=bounds)
    prev_qd = np.zeros(len(tr.joint_names))
    for wait, dx, dy, dz in goals:
        tr.retarget(start + np.array([dx, dy, dz]))
        prev_p = tr.commanded_position.copy()  # (an unreachable tracker restarts at rest)
        for _ in range(wait):
            q, qd, _ = tr.step(DT)
            assert np.all(q >= limits.lower)
            assert np.all(q <= limits.upper)
            assert np.all(np.abs(qd - prev_qd) <= limits.acceleration * DT * (1 + 1e-9))
            p = tr.commanded_position
            if tr.report().status is not TrackingStatus.UNREACHABLE:
                v = (p - prev_p) / DT
                assert np.linalg.norm(v) <= bounds.max_speed * (1 + 1e-9)
            prev_p, prev_qd = p.copy(), qd.copy()
