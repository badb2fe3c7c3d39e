"""IK restart seeds: the table's ranking against a per-state brute force, restarts from it
against uniform random restarts, and determinism."""

from __future__ import annotations

import numpy as np

from motiond.controllers.local import (
    FrameTask,
    IKOptions,
    IKStatus,
    forward_kinematics,
    frame_pose,
    solve_ik,
)
from motiond.controllers.local.examples import HAND_FINGERS, hand, motoman_l3
from motiond.controllers.local.ik import _attempt_lm, _Problem
from motiond.controllers.local.ik_seeds import seed_table


def test_nearest_ranks_the_table_by_weighted_task_distance() -> None:
    model = hand()
    tips = [f"{f}_tip" for f in HAND_FINGERS[:2]]
    frames = [model.frame_index(t) for t in tips]
    table = seed_table(model, frames, seed=3)
    assert seed_table(model, frames, seed=3) is table  # cached
    rng = np.random.default_rng(0)
    targets = np.array([np.eye(4), np.eye(4)])
    targets[:, :3, 3] = rng.normal(scale=0.05, size=(2, 3))
    wp, wo = [1.0, 2.0], [0.0, 0.5]
    order = table.nearest(targets, wp, wo)
    # brute force: FK of each entry alone, distances written out per task
    dist = []
    for q in table.q:
        kin = forward_kinematics(model, q)
        d = 0.0
        for i, tip in enumerate(tips):
            T = frame_pose(model, kin, tip)
            d += wp[i] ** 2 * float(np.sum((T[:3, 3] - targets[i, :3, 3]) ** 2))
            d += wo[i] ** 2 * float(np.sum((T[:3, :3] - targets[i, :3, :3]) ** 2))
        dist.append(d)
    assert np.array_equal(order, np.argsort(dist, kind="stable"))
    assert np.all(table.q >= model.lower - 1e-12)
    assert np.all(table.q <= model.upper + 1e-12)


def test_a_nearest_seed_converges_far_more_often_than_a_uniform_one() -> None:
    model = motoman_l3()  # ±170° limits: many local minima from uniform seeds
    rng = np.random.default_rng(7)
    table = seed_table(model, [model.frame_index("tool")], seed=0)
    near = uniform = 0
    trials = 40
    for _ in range(trials):
        target = frame_pose(
            model, forward_kinematics(model, rng.uniform(model.lower, model.upper)), "tool"
        )
        problem = _Problem(model, [FrameTask.pose("tool", target)], ())
        q_near = table.q[table.nearest(problem.targets, problem.wp, problem.wo)[0]]
        q_uniform = rng.uniform(model.lower, model.upper)
        near += _attempt_lm(problem, q_near, IKOptions())[1] is IKStatus.CONVERGED
        uniform += _attempt_lm(problem, q_uniform, IKOptions())[1] is IKStatus.CONVERGED
        # the nearest entry is near in task space too: within the arm's reach of the target
        assert np.linalg.norm(table.positions[0, 0] - target[:3, 3]) < 1.0
    assert near >= 0.6 * trials
    assert near >= 2 * uniform


def test_restarts_with_locked_joints_keep_them_and_stay_deterministic() -> None:
    model = motoman_l3()
    far = np.eye(4)
    far[:3, 3] = [1.0, 0.0, 0.0]  # unreachable: every restart is used
    q0 = np.array([0.3, 0.0, 0.0, 0.0, 0.0])
    opts = IKOptions(restarts=4, locked=(model.dof_names[0],))
    a = solve_ik(model, FrameTask.position("tool", far[:3, 3]), q0, opts)
    b = solve_ik(model, FrameTask.position("tool", far[:3, 3]), q0, opts)
    assert a.attempts == 5
    assert not a.success
    assert a.q[0] == 0.3
    assert np.array_equal(a.q, b.q)
