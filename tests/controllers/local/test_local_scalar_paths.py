"""The plain-float fast paths against numpy oracles: the generated damped and SPD solvers
against ``np.linalg.solve``, the fused IK pass (FK, error, Jacobian) against
:func:`frames_jacobian` and ``log_so3``, the active-set step against the numpy step, and the
single-state RNEA, passive torques and forward dynamics against the vectorised batch forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from motiond.controllers.local import (
    FrameTask,
    Friction,
    IKOptions,
    Inertia,
    Joint,
    JointCharacteristics,
    JointLimits,
    KinematicModel,
    Placement,
    forward_dynamics,
    forward_kinematics,
    frames_jacobian,
    inverse_dynamics,
    passive_torques,
)
from motiond.controllers.local.damped_solve import MAX_GENERATED, damped_solver
from motiond.controllers.local.examples import HAND_FINGERS, hand, luxo, motoman_l3, seven_dof_arm
from motiond.controllers.local.frames import exp_so3, log_so3
from motiond.controllers.local.ik import _lm_step, _Problem
from motiond.controllers.local.ik_scalar import rotation_vector


def _random_q(model: KinematicModel, rng: np.random.Generator) -> np.ndarray:
    lo = np.where(np.isfinite(model.lower), model.lower, -math.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, math.pi)
    return rng.uniform(lo, hi)


@pytest.mark.parametrize(
    ("k", "r"), [(1, 1), (1, 3), (3, 1), (4, 3), (5, 6), (6, 6), (7, 6), (20, 15), (14, 13)]
)
def test_damped_solver_matches_the_normal_equations(k: int, r: int) -> None:
    rng = np.random.default_rng(k * 100 + r)
    solve = damped_solver(k, r)
    for d in (1e-9, 1e-3, 2.0):
        C = rng.normal(size=(k, r))  # k columns of r rows
        e = rng.normal(size=r)
        expected = np.linalg.solve(C @ C.T + d * np.eye(k), C @ e)
        got = solve(C.tolist(), e.tolist(), d)
        assert got is not None
        assert np.allclose(got, expected, rtol=1e-7, atol=1e-9 / d)


def test_damped_solver_sizes_beyond_the_generated_ones_use_the_loop_form() -> None:
    k = r = MAX_GENERATED + 1
    assert damped_solver(k, r) is not damped_solver(k - 1, r - 1)
    rng = np.random.default_rng(5)
    C, e = rng.normal(size=(k, r)), rng.normal(size=r)
    got = damped_solver(k, r)(C.tolist(), e.tolist(), 0.1)
    assert got is not None
    assert np.allclose(got, np.linalg.solve(C @ C.T + 0.1 * np.eye(k), C @ e))


def test_damped_solver_reports_a_system_that_is_not_positive_definite() -> None:
    C = [[1.0, 0.0], [0.0, 1.0]]
    assert damped_solver(2, 2)(C, [1.0, 1.0], -2.0) is None
    assert (
        damped_solver(MAX_GENERATED + 1, MAX_GENERATED + 1)(
            np.eye(MAX_GENERATED + 1).tolist(), [1.0] * (MAX_GENERATED + 1), -2.0
        )
        is None
    )
    with pytest.raises(ValueError, match="k ≥ 1"):
        damped_solver(0, 3)


def test_rotation_vector_matches_log_so3_including_near_half_turns() -> None:
    rng = np.random.default_rng(3)
    for angle in (0.0, 1e-8, 0.3, 2.0, math.pi - 1e-6, math.pi):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = exp_so3(axis * angle)
        got = np.array(rotation_vector(R.reshape(-1).tolist()))
        ref = log_so3(R)
        if angle > math.pi - 1e-3:  # ±axis·π are the same rotation
            assert np.isclose(np.linalg.norm(got), np.linalg.norm(ref), atol=1e-6)
            assert np.allclose(exp_so3(got), R, atol=1e-6)
        else:
            assert np.allclose(got, ref, atol=1e-9)


def _tasks(model: KinematicModel, q: np.ndarray) -> list[FrameTask]:
    kin = forward_kinematics(model, q)
    if model.name == "hand" or "thumb_tip" in model.frame_names:
        tips = [f"{f}_tip" for f in HAND_FINGERS]
        T, _ = frames_jacobian(model, kin, tips)
        return [FrameTask.position(t, T[i, :3, 3]) for i, t in enumerate(tips)]
    frame = "head" if "head" in model.frame_names else "tool"
    T, _ = frames_jacobian(model, kin, [frame])
    return [FrameTask(frame, T[0], 2.0, 0.5)]  # weighted: checks the weights too


@pytest.mark.parametrize("make", [motoman_l3, seven_dof_arm, hand, luxo])
def test_fused_pass_matches_numpy_kinematics(make: object) -> None:
    assert callable(make)
    model: KinematicModel = make()
    rng = np.random.default_rng(11)
    locked = ("base_x", "base_z") if "base_x" in model.dof_names else ()
    tasks = _tasks(model, _random_q(model, rng))
    problem = _Problem(model, tasks, locked)
    st = problem.scalar
    for _ in range(5):
        q = _random_q(model, rng)
        e, pe, oe, pose = st.evaluate(q.tolist(), problem.scalar_targets)
        cols = st.full_jacobian(st.jacobian(pose))  # (rows, n)
        kin = forward_kinematics(model, q)
        T, J = frames_jacobian(model, kin, [t.frame for t in tasks])
        e_ref: list[float] = []
        J_ref: list[np.ndarray] = []
        pe_ref: list[float] = []
        oe_ref: list[float] = []
        for i, t in enumerate(tasks):
            dp = t.target[:3, 3] - T[i, :3, 3]
            dw = log_so3(t.target[:3, :3] @ T[i, :3, :3].T)
            if t.position_weight > 0:
                e_ref += list(dp * t.position_weight)
                J_ref += list(J[i, :3] * t.position_weight)
            if t.orientation_weight > 0:
                e_ref += list(dw * t.orientation_weight)
                J_ref += list(J[i, 3:] * t.orientation_weight)
            pe_ref.append(float(np.linalg.norm(dp)) if t.position_weight > 0 else 0.0)
            oe_ref.append(float(np.linalg.norm(dw)) if t.orientation_weight > 0 else 0.0)
        J_ref_a = np.array(J_ref) * problem.active  # locked joints: zero columns
        assert np.allclose(e, e_ref, atol=1e-12)
        assert np.allclose(pe, pe_ref, atol=1e-12)
        assert np.allclose(oe, oe_ref, atol=1e-9)
        assert np.allclose(cols, J_ref_a, atol=1e-12)


@pytest.mark.parametrize("make", [motoman_l3, seven_dof_arm, hand])
def test_active_set_step_matches_the_numpy_step(make: object) -> None:
    assert callable(make)
    model: KinematicModel = make()
    rng = np.random.default_rng(12)
    tasks = _tasks(model, _random_q(model, rng))
    problem = _Problem(model, tasks, ())
    st = problem.scalar
    options = IKOptions()
    for trial in range(8):
        q = _random_q(model, rng)
        if trial % 2:  # put some joints on their limits (the active set's case)
            at = rng.random(model.n) < 0.4
            q = np.where(at, np.where(rng.random(model.n) < 0.5, model.lower, model.upper), q)
        e, _, _, pose = st.evaluate(q.tolist(), problem.scalar_targets)
        blocks = st.jacobian(pose)
        for mu in (1e-6, 1e-2, 10.0):
            got = st.lm_step(blocks, e, q.tolist(), mu, True, options.max_step)
            assert got is not None
            J = st.full_jacobian(blocks)
            ref = _lm_step(model, J, np.array(e), q, mu, options, st.groups)
            assert np.allclose(got, ref, rtol=1e-6, atol=1e-10)


def _passive_model() -> KinematicModel:
    """Two links with every joint characteristic and friction, limits ±0.5 rad."""
    ch = JointCharacteristics(
        stiffness=0.3, rest=0.1, damping=0.02, limit_stiffness=5.0, limit_damping=0.4
    )
    fr = Friction(coulomb=0.05, viscous=0.01, velocity_scale=0.02)
    link = Inertia(0.2, (0.05, 0.0, 0.0), np.diag([1e-4, 2e-4, 2e-4]))
    lim = JointLimits(-0.5, 0.5)
    return KinematicModel(
        [
            Joint("a", characteristics=ch, friction=fr, inertia=link, limits=lim),
            Joint(
                "b",
                parent="a",
                placement=Placement.modified_dh(0.1, math.pi / 2, 0.0, 0.0),
                characteristics=ch,
                friction=fr,
                inertia=link,
                limits=lim,
            ),
        ]
    )


def test_single_state_dynamics_match_the_batch_forms_with_passive_torques() -> None:
    rng = np.random.default_rng(21)
    for model in (_passive_model(), motoman_l3(), hand()):
        Q = rng.uniform(-1.0, 1.0, (6, model.n))  # beyond ±0.5: the limit terms act
        QD, QDD = rng.normal(size=(6, model.n)), rng.normal(size=(6, model.n))
        tau_batch = inverse_dynamics(model, Q, QD, QDD)  # the vectorised RNEA
        qdd_batch = forward_dynamics(model, Q, QD, tau_batch)  # numpy M and LU solve
        for k in range(6):
            tau = inverse_dynamics(model, Q[k], QD[k], QDD[k])  # scalar RNEA + passive
            assert np.allclose(tau, tau_batch[k], atol=1e-10)
            qdd = forward_dynamics(model, Q[k], QD[k], tau)  # scalar CRBA + Cholesky
            assert np.allclose(qdd, qdd_batch[k], rtol=1e-8, atol=1e-8)
            assert np.allclose(qdd, QDD[k], rtol=1e-7, atol=1e-7)
        assert np.any(passive_torques(model, Q, QD))


@pytest.mark.parametrize("make", [motoman_l3, seven_dof_arm, hand, luxo])
def test_single_state_forward_kinematics_matches_the_batch_form(make: object) -> None:
    assert callable(make)
    model: KinematicModel = make()
    rng = np.random.default_rng(31)
    Q = np.array([_random_q(model, rng) for _ in range(4)])  # luxo: prismatic base joints too
    batch = forward_kinematics(model, Q).body  # the per-level 4×4 products
    for k in range(4):
        single = forward_kinematics(model, Q[k]).body
        assert single.shape == (model.n + 1, 4, 4)
        assert np.allclose(single, batch[k], atol=1e-14)


@pytest.mark.parametrize("make", [motoman_l3, hand, luxo])
def test_batch_rnea_on_joint_columns_matches_the_stacked_form(make: object) -> None:
    from motiond.controllers.local.dynamics import COLUMNS_MIN_STATES

    assert callable(make)
    model: KinematicModel = make()
    rng = np.random.default_rng(41)
    N = 7 * (COLUMNS_MIN_STATES // 7 + 1)  # the column form; its halves: the stacked form
    Q = np.array([_random_q(model, rng) for _ in range(N)]).reshape(N // 7, 7, model.n)
    QD, QDD = rng.normal(size=Q.shape), rng.normal(size=Q.shape)
    tau = inverse_dynamics(model, Q, QD, QDD)
    assert tau.shape == Q.shape
    flat = tau.reshape(-1, model.n)
    Qf, QDf, QDDf = (x.reshape(-1, model.n) for x in (Q, QD, QDD))
    for part in (slice(0, N // 2), slice(N // 2, N)):
        ref = inverse_dynamics(model, Qf[part], QDf[part], QDDf[part])
        assert np.allclose(flat[part], ref, atol=1e-10)
    # broadcasting (one velocity for every state) and a gravity override, without passive
    g = np.array([0.5, -1.0, -3.0])
    one = inverse_dynamics(model, Qf, QDf[0], QDDf, gravity=g, passive=False)
    ref = inverse_dynamics(
        model, Qf[:10], np.broadcast_to(QDf[0], (10, model.n)), QDDf[:10], gravity=g, passive=False
    )
    assert np.allclose(one[:10], ref, atol=1e-10)
