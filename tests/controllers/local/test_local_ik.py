"""Inverse kinematics: round trips on random reachable targets with asserted success rates,
checked independently by forward kinematics; limits, warm starts, restarts, trees."""

from __future__ import annotations

import math

import numpy as np
import pytest

from motiond.controllers.local import (
    Frame,
    FrameTask,
    IKOptions,
    IKStatus,
    Joint,
    JointLimits,
    KinematicModel,
    forward_kinematics,
    frame_pose,
    solve_ik,
    thesis_residual,
)
from motiond.controllers.local.examples import HAND_FINGERS, hand, luxo, motoman_l3, seven_dof_arm
from motiond.controllers.local.frames import exp_so3, log_so3, transform


def _random_q(model: KinematicModel, rng: np.random.Generator) -> np.ndarray:
    lo = np.where(np.isfinite(model.lower), model.lower, -math.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, math.pi)
    return rng.uniform(lo, hi)


def _check(
    model: KinematicModel,
    q: np.ndarray,
    frame: str,
    target: np.ndarray,
    orientation: bool = True,
    tol_p: float = 1e-5,
    tol_o: float = 1e-4,
) -> bool:
    """Independent check of a claimed solution: FK, the rotation angle, the limits."""
    T = frame_pose(model, forward_kinematics(model, q), frame)
    ok = bool(np.linalg.norm(T[:3, 3] - target[:3, 3]) <= tol_p * 1.0001)
    if orientation:
        angle = np.linalg.norm(log_so3(target[:3, :3] @ T[:3, :3].T))
        ok = ok and bool(angle <= tol_o * 1.0001)
    return ok and model.within_limits(q)


def test_thesis_residual_is_tip_frame_error() -> None:
    rng = np.random.default_rng(0)
    R = exp_so3(rng.normal(size=3))
    T = transform(R, rng.normal(size=3))
    assert np.allclose(thesis_residual(T, T), 0.0)
    phi = np.array([0.01, -0.02, 0.015])  # a small rotation in tip axes
    dp = np.array([0.1, 0.2, -0.3])
    target = transform(R @ exp_so3(phi), T[:3, 3] + dp)
    r = thesis_residual(T, target)
    assert np.allclose(r[:3], R.T @ dp)
    assert np.allclose(r[3:], phi, atol=1e-5)
    # large errors: sin(angle)·axis, zero at a half turn (why success uses the true angle)
    half = transform(R @ exp_so3(np.array([0.0, 0.0, math.pi])), T[:3, 3])
    assert np.allclose(thesis_residual(T, half), 0.0, atol=1e-12)


@pytest.mark.parametrize("method", ["lm", "newton"])
def test_l3_full_pose_round_trips(method: str) -> None:
    model = motoman_l3()
    rng = np.random.default_rng(42)
    solved = 0
    trials = 30
    for _ in range(trials):
        target = frame_pose(model, forward_kinematics(model, _random_q(model, rng)), "tool")
        result = solve_ik(
            model,
            FrameTask.pose("tool", target),
            np.zeros(model.n),
            IKOptions(method=method, restarts=25, seed=1),
        )
        if result.success:
            assert _check(model, result.q, "tool", target)
            assert result.status is IKStatus.CONVERGED
            solved += 1
    # LM: every target; the thesis' undamped Newton–Raphson: at least 80 % (it stalls near
    # singular configurations and in the half-turn zeros of (4.7) more often)
    assert solved >= (trials if method == "lm" else int(0.8 * trials))


def test_newton_converges_quadratically_near_the_solution() -> None:
    model = motoman_l3()
    q_true = np.array([0.4, -0.6, 0.9, 0.3, -0.5])
    target = frame_pose(model, forward_kinematics(model, q_true), "tool")
    result = solve_ik(
        model,
        FrameTask.pose("tool", target),
        q_true + 0.05,
        IKOptions(method="newton", position_tolerance=1e-10, orientation_tolerance=1e-9),
    )
    assert result.success
    assert result.iterations <= 6


def test_seven_dof_with_limits() -> None:
    model = seven_dof_arm()
    rng = np.random.default_rng(8)
    solved, trials = 0, 30
    for _ in range(trials):
        target = frame_pose(model, forward_kinematics(model, _random_q(model, rng)), "tool")
        result = solve_ik(
            model,
            FrameTask.pose("tool", target),
            _random_q(model, rng),
            IKOptions(restarts=10, seed=2),
        )
        if result.success:
            assert _check(model, result.q, "tool", target)
            solved += 1
        assert model.within_limits(result.q)
    assert solved >= trials - 1


def test_hand_five_fingertips_at_once() -> None:
    model = hand()
    rng = np.random.default_rng(4)
    tips = [f"{f}_tip" for f in HAND_FINGERS]
    solved, trials = 0, 15
    for _ in range(trials):
        kin = forward_kinematics(model, _random_q(model, rng))
        targets = {t: frame_pose(model, kin, t) for t in tips}
        tasks = [FrameTask.position(t, targets[t][:3, 3]) for t in tips]
        result = solve_ik(model, tasks, np.zeros(model.n), IKOptions(restarts=5, seed=3))
        if result.success:
            assert all(_check(model, result.q, t, targets[t], orientation=False) for t in tips)
            solved += 1
    assert solved >= trials - 1


def test_orientation_only_and_weighted_tasks() -> None:
    model = motoman_l3()
    q_true = np.array([0.3, -0.4, 0.8, -0.2, 0.6])
    target = frame_pose(model, forward_kinematics(model, q_true), "tool")
    ori = solve_ik(
        model, FrameTask.orientation("tool", target[:3, :3]), np.zeros(5), IKOptions(restarts=5)
    )
    assert ori.success
    T = frame_pose(model, forward_kinematics(model, ori.q), "tool")
    assert np.linalg.norm(log_so3(target[:3, :3] @ T[:3, :3].T)) <= 1e-4
    assert ori.position_error == 0.0  # not a task
    # an unreachable position with a low orientation weight: no exception, the best q found
    far = target.copy()
    far[:3, 3] = [1.0, 0.0, 0.0]  # 1 m away: beyond the 0.26 m reach
    res = solve_ik(model, FrameTask("tool", far, 1.0, 0.01), np.zeros(5), IKOptions(restarts=2))
    assert not res.success
    assert res.status in (IKStatus.STALLED, IKStatus.MAX_ITERATIONS)
    assert res.attempts == 3
    tip = frame_pose(model, forward_kinematics(model, res.q), "tool")[:3, 3]
    # the arm is stretched towards the target: within 1 cm of the closest reachable point
    assert np.linalg.norm(tip - far[:3, 3]) < 1.0 - 0.22 + 0.01


def test_a_solution_outside_the_limits_is_not_a_success() -> None:
    # a one-link arm whose limits [0, 1] rad exclude the target's angle 2 rad
    model = KinematicModel(
        [Joint("a", limits=JointLimits(0.0, 1.0))],
        [Frame("tip", "a", transform(None, (0.1, 0, 0)))],
    )
    target = frame_pose(model, forward_kinematics(model, np.array([2.0])), "tip")
    res = solve_ik(model, FrameTask.position("tip", target[:3, 3]), None, IKOptions(restarts=3))
    assert not res.success
    assert model.within_limits(res.q)
    assert np.isclose(res.q[0], 1.0)
    free = solve_ik(
        model, FrameTask.position("tip", target[:3, 3]), None, IKOptions(respect_limits=False)
    )
    assert free.success
    assert np.isclose(free.q[0], 2.0)


def test_warm_start_tracks_a_moving_target_in_few_iterations() -> None:
    model = motoman_l3()
    q = np.array([0.2, -0.5, 0.9, 0.4, 0.1])
    for k in range(20):  # a smooth joint-space path, one IK per tick seeded with the last
        q_true = np.array([0.2, -0.5, 0.9, 0.4, 0.1]) + 0.01 * k
        target = frame_pose(model, forward_kinematics(model, q_true), "tool")
        res = solve_ik(model, FrameTask.pose("tool", target), q)
        assert res.success
        assert res.iterations <= 4
        q = res.q


def test_restarts_are_seeded_and_deterministic() -> None:
    model = seven_dof_arm()
    rng = np.random.default_rng(17)
    target = frame_pose(model, forward_kinematics(model, _random_q(model, rng)), "tool")
    a = solve_ik(
        model, FrameTask.pose("tool", target), np.full(7, 2.0), IKOptions(restarts=4, seed=9)
    )
    b = solve_ik(
        model, FrameTask.pose("tool", target), np.full(7, 2.0), IKOptions(restarts=4, seed=9)
    )
    assert np.array_equal(a.q, b.q)
    assert a.iterations == b.iterations


def test_locked_virtual_joints_stay_put() -> None:
    model = luxo()
    q0 = model.q_from({"base_x": 0.05, "shoulder": -0.4, "elbow": 0.8})
    q_true = model.q_from(
        {"base_x": 0.05, "base_yaw": 0.5, "shoulder": -0.6, "elbow": 1.1, "head_tilt": 0.2}
    )
    head = frame_pose(model, forward_kinematics(model, q_true), "head")
    res = solve_ik(
        model,
        FrameTask.position("head", head[:3, 3]),
        q0,
        IKOptions(locked=("base_x", "base_y", "base_z"), restarts=5),
    )
    assert res.success
    assert np.array_equal(res.q[:3], q0[:3])


def test_bad_requests_raise_clear_errors() -> None:
    model = motoman_l3()
    with pytest.raises(ValueError, match="no frame 'hand'"):
        solve_ik(model, FrameTask.position("hand", np.zeros(3)))
    with pytest.raises(ValueError, match="method"):
        IKOptions(method="ccd")
    with pytest.raises(ValueError, match="q0 must have 5"):
        solve_ik(model, FrameTask.position("tool", np.zeros(3)), np.zeros(3))
    with pytest.raises(ValueError, match="weights"):
        FrameTask("tool", np.eye(4), 0.0, 0.0)
    with pytest.raises(ValueError, match="no movable joint"):
        solve_ik(model, FrameTask.position("tool", np.zeros(3)), None, IKOptions(locked=("x",)))


def test_iteration_budget_bounds_the_restarts() -> None:
    model = motoman_l3()
    far = np.eye(4)
    far[:3, 3] = [1.0, 0.0, 0.0]  # unreachable: every attempt fails
    free = solve_ik(model, FrameTask.position("tool", far[:3, 3]), None, IKOptions(restarts=8))
    assert free.attempts == 9
    capped = solve_ik(
        model,
        FrameTask.position("tool", far[:3, 3]),
        None,
        IKOptions(restarts=8, iteration_budget=1),
    )
    assert capped.attempts == 1
    assert not capped.success
    assert capped.iterations < free.iterations
