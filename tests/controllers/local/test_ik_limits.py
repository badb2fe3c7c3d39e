"""IK under tight, asymmetric joint limits (issue 15 point 3): the box-constrained damped
least-squares step against scipy's bounded least squares, steps and iterates that never leave
the limits, and the success rate on random reachable targets of the Panda-like arm, every
success re-checked by a product of modified-DH matrices written here."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from motiond.controllers.local import (
    FrameTask,
    IKOptions,
    IKStatus,
    forward_kinematics,
    frame_pose,
    solve_ik,
)
from motiond.controllers.local.examples import PANDA_LIMITS, panda_like_arm
from motiond.controllers.local.ik import _attempt_lm, _lm_step, _Problem, _spread_draws
from motiond.controllers.local.ik_box import box_damped_step, box_damped_step_numpy
from motiond.controllers.local.ik_seeds import seed_table

# Franka Emika Panda, modified DH (Craig): (a_{i-1}, α_{i-1}, d_i) [m, rad]; flange 0.107 m on z7
_PANDA_DH = [
    (0.0, 0.0, 0.333),
    (0.0, -math.pi / 2, 0.0),
    (0.0, math.pi / 2, 0.316),
    (0.0825, math.pi / 2, 0.0),
    (-0.0825, -math.pi / 2, 0.384),
    (0.0, math.pi / 2, 0.0),
    (0.088, math.pi / 2, 0.0),
]
_LOWER = np.array([lo for lo, _ in PANDA_LIMITS])
_UPPER = np.array([hi for _, hi in PANDA_LIMITS])


def _dh_flange(q: np.ndarray) -> np.ndarray:
    """World ← flange of the Panda by ``Π Rx(α) Tx(a) Rz(θ) Tz(d)`` — independent of the
    model's placements, kinematics and IK code."""
    T = np.eye(4)
    for (a, alpha, d), theta in zip(_PANDA_DH, q, strict=True):
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
        T = T @ np.array(
            [
                [ct, -st, 0.0, a],
                [st * ca, ct * ca, -sa, -d * sa],
                [st * sa, ct * sa, ca, d * ca],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    flange: np.ndarray = T @ np.array(
        [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.107], [0, 0, 0, 1.0]]
    )
    return flange


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """The rotation angle between two rotations [rad] (acos of the trace)."""
    c = (float(np.trace(Ra.T @ Rb)) - 1.0) / 2.0
    return math.acos(min(1.0, max(-1.0, c)))


def _objective(J: np.ndarray, e: np.ndarray, d: float, x: np.ndarray) -> float:
    return 0.5 * float(np.sum((J @ x - e) ** 2)) + 0.5 * d * float(x @ x)


def _random_box_problem(
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]:
    r, k = int(rng.integers(2, 7)), int(rng.integers(1, 9))
    J = rng.normal(size=(r, k)) * rng.uniform(0.05, 2.0)
    e = rng.normal(size=r) * rng.uniform(0.01, 3.0)
    d = 10 ** rng.uniform(-8, 0)
    lo = -rng.uniform(0.0, 1.0, k) * rng.uniform(0.0, 2.0)
    hi = rng.uniform(0.0, 1.0, k) * rng.uniform(0.0, 2.0)
    lo[rng.random(k) < 0.2] = 0.0  # a joint on its lower limit
    hi[(rng.random(k) < 0.1) & (lo < 0.0)] = 0.0  # … or on its upper
    hi[rng.random(k) < 0.1] = np.inf  # no limit
    return J, e, d, lo, hi


def test_the_box_step_is_scipy_bounded_least_squares() -> None:
    """``argmin ½‖Jx − e‖² + ½d‖x‖²`` on ``lo ≤ x ≤ hi`` is ``lsq_linear`` on ``[J; √d I] x ≈
    [e; 0]`` with those bounds (BVLS): the same minimum (the problem is strictly convex, so
    the same minimiser), within the box exactly, in both the plain-float and numpy forms."""
    rng = np.random.default_rng(15)
    active = 0
    for _ in range(600):
        J, e, d, lo, hi = _random_box_problem(rng)
        k = J.shape[1]
        A = np.vstack([J, math.sqrt(d) * np.eye(k)])
        b = np.concatenate([e, np.zeros(k)])
        ref = lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-14).x
        f_ref = _objective(J, e, d, ref)
        for x in (
            np.array(box_damped_step(J.T.tolist(), e.tolist(), d, lo.tolist(), hi.tolist())),
            box_damped_step_numpy(J, e, d, lo, hi),
        ):
            assert np.all(x >= lo)
            assert np.all(x <= hi)
            assert _objective(J, e, d, x) <= f_ref + 1e-11 * (1.0 + f_ref)
            if d >= 1e-3:  # well conditioned: the unique minimiser itself
                assert np.allclose(x, ref, atol=1e-7)
        active += bool(np.any((ref <= lo + 1e-12) | (ref >= hi - 1e-12)))
    assert active > 300  # most problems have bounds active: the test exercises the QP


def test_the_box_step_keeps_the_unconstrained_step_inside_the_box() -> None:
    rng = np.random.default_rng(3)
    J = rng.normal(size=(6, 7))
    e = 0.01 * rng.normal(size=6)
    d = 1e-3
    x = box_damped_step(J.T.tolist(), e.tolist(), d, [-10.0] * 7, [10.0] * 7)
    assert x is not None
    unconstrained = np.linalg.solve(J.T @ J + d * np.eye(7), J.T @ e)
    assert np.allclose(x, unconstrained, atol=1e-12)


def test_the_working_set_carried_between_steps_does_not_change_the_answer() -> None:
    """A wrong guess of the active bounds (the previous LM step's) still ends at the
    minimiser."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        J, e, d, lo, hi = _random_box_problem(rng)
        k = J.shape[1]
        cold = box_damped_step(J.T.tolist(), e.tolist(), d, lo.tolist(), hi.tolist())
        guess: list[int] = np.asarray(rng.integers(-1, 2, size=k)).tolist()
        warm = box_damped_step(J.T.tolist(), e.tolist(), d, lo.tolist(), hi.tolist(), working=guess)
        assert cold is not None
        assert warm is not None
        f_cold = _objective(J, e, d, np.array(cold))
        assert _objective(J, e, d, np.array(warm)) <= f_cold + 1e-11 * (1.0 + f_cold)
        assert np.all(np.array(warm) >= lo)
        assert np.all(np.array(warm) <= hi)


def test_lm_steps_stay_within_the_limits_and_the_step_bound() -> None:
    """From configurations inside and on the limits, every LM step (plain floats and its
    numpy fallback) lands within the limits without any clamp, and moves no joint more than
    ``max_step``."""
    model = panda_like_arm()
    rng = np.random.default_rng(21)
    options = IKOptions()
    for _ in range(60):
        target = _dh_flange(rng.uniform(_LOWER, _UPPER))
        problem = _Problem(model, [FrameTask.pose("flange", target)], ())
        st = problem.scalar
        q = rng.uniform(_LOWER, _UPPER)
        at = rng.random(7) < 0.3
        q = np.where(at, np.where(rng.random(7) < 0.5, _LOWER, _UPPER), q)
        e, _, _, pose = st.evaluate(q.tolist(), problem.scalar_targets)
        blocks = st.jacobian(pose)
        for mu in (1e-6, 1e-3, 1.0):
            step = st.lm_step(blocks, e, q.tolist(), mu, True, options.max_step)
            assert step is not None
            J = st.full_jacobian(blocks)
            fallback = _lm_step(model, J, np.array(e), q, mu, options, st.groups)
            for s in (np.array(step), fallback):
                assert np.all(q + s >= _LOWER - 1e-12)
                assert np.all(q + s <= _UPPER + 1e-12)
                assert np.max(np.abs(s)) <= options.max_step * (1 + 1e-12)
            assert np.allclose(step, fallback, atol=1e-9)


@pytest.mark.parametrize("method", ["lm", "newton"])
def test_a_solve_never_leaves_the_limits_at_any_iteration(method: str) -> None:
    """The iterate after k iterations (the solve cut at ``max_iterations = k``: deterministic,
    so the same path) is within the limits for every k, from a start on the limits."""
    model = panda_like_arm()
    rng = np.random.default_rng(4)
    for _ in range(4):
        target = _dh_flange(rng.uniform(_LOWER, _UPPER))
        q0 = np.where(rng.random(7) < 0.5, _LOWER, _UPPER)
        for k in range(1, 25):
            res = solve_ik(
                model,
                FrameTask.pose("flange", target),
                q0,
                IKOptions(method=method, max_iterations=k),
            )
            assert np.all(res.q >= _LOWER), (k, res.q)
            assert np.all(res.q <= _UPPER), (k, res.q)
            if res.status is not IKStatus.MAX_ITERATIONS:
                break


def test_restart_seeds_lie_within_the_limits_and_lean_toward_their_middle() -> None:
    model = panda_like_arm()
    frames = [model.frame_index("flange")]
    table = seed_table(model, frames, seed=0)
    draws = _spread_draws(model, 0)
    for q in (table.q, draws):
        assert np.all(q >= _LOWER)
        assert np.all(q <= _UPPER)
    # the table within the central 70 % of each range, the sequence over the whole range
    mid, half = 0.5 * (_LOWER + _UPPER), 0.5 * (_UPPER - _LOWER)
    assert np.all(np.abs(table.q - mid) <= 0.7 * half + 1e-12)
    u = (draws - _LOWER) / (_UPPER - _LOWER)
    assert np.all(u.min(axis=0) < 0.05)
    assert np.all(u.max(axis=0) > 0.95)
    # low discrepancy: each tenth of the table's box holds 10 ± 0.1 % of it on every joint
    # (Sobol: ± 0.04 %; 4096 uniform random draws: ± 1.6 % at worst over 70 tenths)
    v = (table.q - (mid - 0.7 * half)) / (1.4 * half)
    counts = np.stack([np.histogram(v[:, j], 10, (0.0, 1.0))[0] for j in range(7)])
    assert np.all(np.abs(counts / len(table.q) - 0.1) <= 0.001)


def _solve_and_check(
    model: object, target: np.ndarray, q0: np.ndarray, seed: int
) -> tuple[bool, int]:
    assert hasattr(model, "n")
    res = solve_ik(
        model,  # type: ignore[arg-type]
        FrameTask.pose("flange", target),
        q0,
        IKOptions(restarts=25, seed=seed),
    )
    assert np.all(res.q >= _LOWER)
    assert np.all(res.q <= _UPPER)
    if res.success:  # re-checked by the independent DH product
        T = _dh_flange(res.q)
        assert np.linalg.norm(T[:3, 3] - target[:3, 3]) <= 1e-5 * 1.0001
        assert _angle(T[:3, :3], target[:3, :3]) <= 1e-4 * 1.0001
        assert res.status is IKStatus.CONVERGED
    return res.success, res.iterations


def test_the_panda_like_arm_reaches_random_targets_within_its_limits() -> None:
    """Random reachable targets (FK of random configurations within the limits), half from
    the limits' middle, half from random starts, 25 restarts: the benchmark measures 99.8 %
    on 2000 (``tests/bench/bench_ik.py``, the issue's ≥ 99.5 %); 300 targets cannot tell
    99.5 % from 99 %, so at most 3 may fail here."""
    model = panda_like_arm()
    rng = np.random.default_rng(2026)
    mid = 0.5 * (_LOWER + _UPPER)
    solved, trials, iterations = 0, 300, []
    for i in range(trials):
        target = _dh_flange(rng.uniform(_LOWER, _UPPER))
        q0 = mid if i % 2 == 0 else rng.uniform(_LOWER, _UPPER)
        ok, its = _solve_and_check(model, target, q0, seed=i % 3)
        solved += ok
        iterations.append(its)
    assert solved >= trials - 3
    assert float(np.median(iterations)) <= 20  # restarts included (measured: 10 to 13)


def test_targets_with_joints_on_their_limits_are_reached() -> None:
    """Configurations with several joints exactly on a limit (the elbow q4 at −4°, q6 at −1°:
    Panda's hardest corners) are targets like any other."""
    model = panda_like_arm()
    rng = np.random.default_rng(9)
    mid = 0.5 * (_LOWER + _UPPER)
    solved, trials = 0, 40
    for _ in range(trials):
        q_true = rng.uniform(_LOWER, _UPPER)
        at = rng.random(7) < 0.4
        q_true = np.where(at, np.where(rng.random(7) < 0.5, _LOWER, _UPPER), q_true)
        ok, _ = _solve_and_check(model, _dh_flange(q_true), mid, seed=0)
        solved += ok
    assert solved >= trials - 1


def test_the_model_and_the_dh_oracle_agree() -> None:
    """The oracle is the model (so the success checks above test the IK, not the oracle)."""
    model = panda_like_arm()
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(_LOWER, _UPPER)
        assert np.allclose(frame_pose(model, forward_kinematics(model, q), "flange"), _dh_flange(q))
    assert np.array_equal(model.lower, _LOWER)
    assert np.array_equal(model.upper, _UPPER)


def test_giving_up_on_a_stagnating_attempt_needs_a_restart_left() -> None:
    """An attempt hands over early (STALLED, fewer iterations) only when another start is left;
    without restarts the single attempt runs to its end, as before."""
    model = panda_like_arm()
    rng = np.random.default_rng(30)
    shorter = converged = kept = 0
    for _ in range(40):
        target = _dh_flange(rng.uniform(_LOWER, _UPPER))
        q0 = rng.uniform(_LOWER, _UPPER)
        problem = _Problem(model, [FrameTask.pose("flange", target)], ())
        full = _attempt_lm(problem, q0, IKOptions())
        early = _attempt_lm(problem, q0, IKOptions(), give_up=True)
        single = solve_ik(model, FrameTask.pose("flange", target), q0, IKOptions())
        assert single.iterations == full[2]
        assert np.array_equal(single.q, full[0])
        assert early[2] <= full[2]
        if full[1] is IKStatus.CONVERGED:
            converged += 1
            kept += early[1] is IKStatus.CONVERGED
        else:
            assert early[1] is IKStatus.STALLED
            shorter += early[2] < full[2]
    assert shorter >= 10  # the failing attempts are cut short …
    assert kept >= converged - 1  # … the converging ones are (nearly) all kept


def test_a_cold_solve_starts_from_the_nearest_seed() -> None:
    """No ``q0``: the first attempt starts from the seed-table entry whose pose is nearest the
    target (so it needs fewer iterations than from the limits' middle); with locked joints
    the start is zeros, clamped, as before."""
    model = panda_like_arm()
    rng = np.random.default_rng(12)
    mid = 0.5 * (_LOWER + _UPPER)
    cold_its, mid_its = [], []
    for _ in range(40):
        target = _dh_flange(rng.uniform(_LOWER, _UPPER))
        task = FrameTask.pose("flange", target)
        cold = solve_ik(model, task, None, IKOptions(restarts=25))
        problem = _Problem(model, [task], ())
        table = seed_table(model, problem.frames, 0)
        nearest = table.q[table.nearest(problem.targets, problem.wp, problem.wo, count=1)[0]]
        first = solve_ik(model, task, None, IKOptions())  # the first attempt alone
        assert np.array_equal(first.q, solve_ik(model, task, nearest, IKOptions()).q)
        cold_its.append(cold.iterations)
        mid_its.append(solve_ik(model, task, mid, IKOptions(restarts=25)).iterations)
    assert np.median(cold_its) < np.median(mid_its)
    locked = solve_ik(
        model, FrameTask.pose("flange", _dh_flange(mid)), None, IKOptions(locked=("j1",))
    )
    assert locked.q[0] == 0.0
