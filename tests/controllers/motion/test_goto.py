"""Point-to-point moves: boundary conditions, closed-form peaks, limits, finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from motiond.controllers.motion import (
    JointGoto,
    JointLimits,
    Motion,
    MotionError,
    minimum_jerk_goto,
    quintic_goto,
)


def _fd_check(m: JointGoto, n_samples: int = 4001) -> None:
    """Reported q̇, q̈ equal central finite differences of q (an independent derivative)."""
    t = np.linspace(0.0, m.duration, n_samples)
    q, qd, qdd = m.sample_grid(t)
    dt = t[1] - t[0]
    fd_v = (q[2:] - q[:-2]) / (2 * dt)
    fd_a = (qd[2:] - qd[:-2]) / (2 * dt)
    scale_v = max(1.0, float(np.max(np.abs(qd))))
    scale_a = max(1.0, float(np.max(np.abs(qdd))))
    np.testing.assert_allclose(fd_v, qd[1:-1], atol=1e-4 * scale_v)
    np.testing.assert_allclose(fd_a, qdd[1:-1], atol=1e-4 * scale_a)


def test_min_jerk_boundary_conditions_and_closed_form_peaks() -> None:
    lim = JointLimits.build(["a", "b"], -3.0, 3.0, 6.0, 60.0)
    m = minimum_jerk_goto([0.0, 1.0], [1.2, -0.5], lim, duration=2.0)
    assert isinstance(m, Motion)
    assert m.duration == 2.0
    assert not m.stretched
    q, qd, qdd = m.sample(0.0)
    np.testing.assert_array_equal(q, [0.0, 1.0])
    np.testing.assert_array_equal(qd, [0.0, 0.0])
    np.testing.assert_array_equal(qdd, [0.0, 0.0])
    q, qd, qdd = m.sample(2.0)
    np.testing.assert_allclose(q, [1.2, -0.5], atol=1e-12)
    np.testing.assert_allclose(qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-12)
    # Closed forms: v_max = 1.875·Δ/T at the midpoint, a_max = 5.7735·Δ/T² at s = ½ ∓ √3/6.
    d = np.array([1.2, 1.5])
    _, qd_mid, _ = m.sample(1.0)
    np.testing.assert_allclose(np.abs(qd_mid), 1.875 * d / 2.0, rtol=1e-12)
    _, _, qdd_pk = m.sample(2.0 * (0.5 - np.sqrt(3) / 6))
    np.testing.assert_allclose(np.abs(qdd_pk), 5.7735027 * d / 4.0, rtol=1e-7)
    v, a = m.peaks()
    np.testing.assert_allclose(v, 1.875 * d / 2.0, rtol=1e-9)
    np.testing.assert_allclose(a, 10 / np.sqrt(3) * d / 4.0, rtol=1e-9)
    _fd_check(m)


def test_before_start_and_after_end_hold_the_boundary_states() -> None:
    lim = JointLimits.build(["a"], -3.0, 3.0, 6.0, 60.0)
    m = minimum_jerk_goto([0.5], [1.0], lim)
    np.testing.assert_array_equal(m.sample(-1.0)[0], [0.5])
    np.testing.assert_allclose(m.sample(m.duration + 5.0)[0], [1.0], atol=1e-12)
    assert not m.done(m.duration * 0.999)
    assert m.done(m.duration)


def test_requested_duration_is_stretched_when_too_short() -> None:
    lim = JointLimits.build(["a", "b"], -3.0, 3.0, [2.0, 6.0], [100.0, 100.0])
    m = minimum_jerk_goto([0.0, 0.0], [2.0, 0.1], lim, duration=0.5)
    assert m.stretched
    assert m.requested_duration == 0.5
    # Joint a is the slow one: T = 1.875·2/2 = 1.875 s (acceleration needs only 0.48 s).
    assert m.duration == pytest.approx(1.875, rel=1e-12)


@given(
    st.lists(
        st.tuples(
            st.floats(-2.0, 2.0),  # start
            st.floats(-2.0, 2.0),  # goal
            st.floats(0.2, 8.0),  # velocity limit
            st.floats(1.0, 100.0),  # acceleration limit
        ),
        min_size=1,
        max_size=6,
    )
)
def test_min_jerk_never_exceeds_limits_and_is_tight(rows: list[tuple[float, ...]]) -> None:
    q0, q1, v, a = (np.array(c) for c in zip(*rows, strict=True))
    lim = JointLimits.build([f"j{i}" for i in range(len(rows))], -2.0, 2.0, v, a)
    m = minimum_jerk_goto(q0, q1, lim)
    t = np.linspace(0.0, m.duration, 2001)
    _, qd, qdd = m.sample_grid(t)
    assert np.all(np.abs(qd) <= v * (1 + 1e-9))
    assert np.all(np.abs(qdd) <= a * (1 + 1e-9))
    if np.max(np.abs(q1 - q0)) > 1e-6:
        # The shortest duration: some joint is at one of its limits (exact peaks).
        pv, pa = m.peaks()
        assert max(np.max(pv / v), np.max(pa / a)) == pytest.approx(1.0, rel=1e-9)


@given(
    st.lists(
        st.tuples(
            st.floats(-1.0, 1.0),
            st.floats(-1.0, 1.0),
            st.floats(-1.0, 1.0),  # start velocity
            st.floats(-1.0, 1.0),  # goal velocity
            st.floats(-5.0, 5.0),  # start acceleration
            st.floats(-5.0, 5.0),  # goal acceleration
        ),
        min_size=1,
        max_size=4,
    ),
    st.floats(0.0, 2.0),
)
def test_quintic_meets_boundaries_and_limits(rows: list[tuple[float, ...]], wish: float) -> None:
    q0, q1, v0, v1, a0, a1 = (np.array(c) for c in zip(*rows, strict=True))
    lim = JointLimits.build([f"j{i}" for i in range(len(rows))], -4.0, 4.0, 3.0, 30.0)
    failure: MotionError | None = None
    try:
        m = quintic_goto(
            q0,
            q1,
            lim,
            wish,
            start_velocity=v0,
            goal_velocity=v1,
            start_acceleration=a0,
            goal_acceleration=a1,
        )
    except MotionError as exc:
        failure = exc
    if failure is not None:
        assert failure.joint in lim.names  # an infeasible move names its joint
        return
    assert m.duration >= wish
    for at, (bq, bv, ba) in ((0.0, (q0, v0, a0)), (m.duration, (q1, v1, a1))):
        sq, sv, sa = m.sample(at)
        np.testing.assert_allclose(sq, bq, atol=1e-9)
        np.testing.assert_allclose(sv, bv, atol=1e-9)
        np.testing.assert_allclose(sa, ba, atol=1e-7)
    grid = np.linspace(0.0, m.duration, 3001)
    q, qd, qdd = m.sample_grid(grid)
    assert np.all(np.abs(qd) <= 3.0 * (1 + 1e-9))
    assert np.all(np.abs(qdd) <= 30.0 * (1 + 1e-9))
    assert np.all((q >= -4.0 - 1e-9) & (q <= 4.0 + 1e-9))


def test_quintic_derivatives_match_finite_differences() -> None:
    lim = JointLimits.build(["a", "b", "c"], -4.0, 4.0, 3.0, 30.0)
    m = quintic_goto(
        [0.0, 1.0, -1.0],
        [1.0, 0.0, 0.5],
        lim,
        1.0,
        start_velocity=[0.5, -0.2, 0.0],
        goal_velocity=[0.0, 0.3, -0.4],
        start_acceleration=[1.0, 0.0, -2.0],
    )
    _fd_check(m)


def test_quintic_with_no_feasible_duration_names_the_joint() -> None:
    # At its speed limit and still accelerating outward: over the limit for any duration.
    lim = JointLimits.build(["a", "b"], -4.0, 4.0, 0.5, 30.0)
    with pytest.raises(MotionError, match="joint b: no duration") as info:
        quintic_goto(
            [0.0, 0.0], [0.0, 0.5], lim, start_velocity=[0.0, 0.5], start_acceleration=[0.0, 29.0]
        )
    assert info.value.joint == "b"


def test_bad_input_is_rejected_naming_the_joint() -> None:
    lim = JointLimits.build(["shoulder", "elbow"], -1.0, 1.0, 6.0, 60.0)
    with pytest.raises(MotionError, match=r"joint elbow: goal 1\.5 rad .* outside its limits"):
        minimum_jerk_goto([0.0, 0.0], [0.5, 1.5], lim)
    with pytest.raises(MotionError, match="joint shoulder: start velocity 7 rad/s exceeds"):
        quintic_goto([0.0, 0.0], [0.5, 0.5], lim, start_velocity=[7.0, 0.0])
    with pytest.raises(MotionError, match="finite"):
        minimum_jerk_goto([0.0, np.nan], [0.5, 0.5], lim)
    with pytest.raises(MotionError, match="2 values"):
        minimum_jerk_goto([0.0, 0.0, 0.0], [0.5, 0.5], lim)
    with pytest.raises(MotionError, match="duration"):
        minimum_jerk_goto([0.0, 0.0], [0.5, 0.5], lim, duration=-1.0)
    with pytest.raises(MotionError, match="lower limit"):
        JointLimits.build(["a"], 1.0, 0.0, 1.0, 1.0)
    with pytest.raises(MotionError, match="unknown joint 'knee'; known joints: shoulder, elbow"):
        lim.subset(["knee"])


def test_zero_move_is_well_defined() -> None:
    lim = JointLimits.build(["a"], -1.0, 1.0, 6.0, 60.0)
    m = minimum_jerk_goto([0.3], [0.3], lim)
    q, qd, qdd = m.sample(0.5)
    assert q[0] == pytest.approx(0.3)
    assert qd[0] == 0.0
    assert qdd[0] == 0.0
    assert m.done(0.0 + m.duration)


def test_scalar_and_grid_samplers_agree() -> None:
    lim = JointLimits.build(["a", "b", "c"], -4.0, 4.0, 3.0, 30.0)
    m = quintic_goto([0.0, 1.0, -1.0], [1.0, 0.0, 0.5], lim, start_velocity=[0.5, -0.2, 0.0])
    t = np.linspace(-0.1, m.duration + 0.1, 57)
    grid = m.sample_grid(t)
    for i, ti in enumerate(t):
        for scalar, g in zip(m.sample(float(ti)), grid, strict=True):
            np.testing.assert_allclose(scalar, g[i], rtol=1e-12, atol=1e-12)
