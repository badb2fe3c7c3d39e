"""Safety shaping: rate limiter bounds and convergence, soft limits, derating, torque limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from motiond.controllers.motion import (
    Derating,
    JointLimits,
    KeyframeClip,
    MotionError,
    ReferenceRateLimiter,
    SoftJointLimits,
    TorqueLimiter,
)


@given(
    st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=40),
    st.floats(0.5, 8.0),
    st.floats(2.0, 100.0),
    st.sampled_from([0.001, 0.005, 0.01]),
    st.floats(-10.0, 10.0),
)
def test_rate_limiter_never_exceeds_its_bounds(
    refs: list[float], vmax: float, amax: float, dt: float, v_start: float
) -> None:
    lim = ReferenceRateLimiter([vmax, vmax], [amax, amax / 2], [0.0, 0.0], [v_start, 0.0])
    x_prev, v_prev = lim.position.copy(), lim.velocity.copy()
    for r in refs:
        for _ in range(25):  # each reference held for 25 ticks: steps and jumps
            x, v, a = lim.update(np.array([r, -r]), dt)
            dv = v - v_prev
            assert np.all(np.abs(dv) <= dt * np.array([amax, amax / 2]) * (1 + 1e-12) + 1e-15)
            np.testing.assert_allclose(a, dv / dt, rtol=1e-9, atol=1e-9)
            # Speed: within the bound, or (when it started above it) slowing at the bound.
            assert np.all((np.abs(v) <= vmax * (1 + 1e-12)) | (np.abs(v) < np.abs(v_prev)))
            assert np.all(np.abs(x - x_prev) <= dt * np.maximum(np.abs(v_prev), 0.0) + 1e-15)
            x_prev, v_prev = x.copy(), v.copy()


@given(st.floats(-3.0, 3.0), st.floats(0.5, 8.0), st.floats(2.0, 100.0))
def test_rate_limiter_reaches_a_set_point_in_near_optimal_time_with_no_real_overshoot(
    goal: float, vmax: float, amax: float
) -> None:
    dt = 0.005
    lim = ReferenceRateLimiter(vmax, amax, [0.0])
    d = abs(goal)
    # Time-optimal rest-to-rest time under |v| ≤ vmax, |a| ≤ amax (bang-bang / trapezoid).
    t_opt = 2 * math.sqrt(d / amax) if d <= vmax**2 / amax else d / vmax + vmax / amax
    steps = math.ceil(1.15 * t_opt / dt) + 10
    xs = []
    for _ in range(steps):
        x, v, _ = lim.update(np.array([goal]), dt)
        xs.append(float(x[0]))
    assert xs[-1] == pytest.approx(goal, abs=1e-9)
    assert abs(float(v[0])) < 1e-9
    # Overshoot is a discretisation effect, below one tick's worth of acceleration, a·dt².
    if goal >= 0:
        assert max(xs) <= goal + amax * dt * dt
    else:
        assert min(xs) >= goal - amax * dt * dt


def test_rate_limiter_tracks_a_moving_reference_with_its_velocity() -> None:
    dt = 0.005
    lim = ReferenceRateLimiter(6.0, 60.0, [0.5])  # starts 0.5 rad off the reference
    errors = []
    for k in range(400):
        t = k * dt
        r = np.array([0.3 * math.sin(2 * t)])
        rv = np.array([0.6 * math.cos(2 * t)])
        x, v, _ = lim.update(r, dt, rv)
        # The output is the state at the end of the tick: compare with the reference there.
        errors.append(abs(float(x[0]) - 0.3 * math.sin(2 * (t + dt))))
    assert errors[0] > 0.4
    assert max(errors[200:]) < 1e-4  # converged: no steady lag
    assert float(v[0]) == pytest.approx(0.6 * math.cos(2 * 400 * dt), abs=1e-2)


def test_rate_limiter_rejects_bad_input() -> None:
    with pytest.raises(MotionError, match="> 0"):
        ReferenceRateLimiter(0.0, 1.0, [0.0])
    lim = ReferenceRateLimiter(1.0, 1.0, [0.0])
    with pytest.raises(MotionError, match="step must be > 0"):
        lim.update(np.array([1.0]), 0.0)


def _limits() -> JointLimits:
    return JointLimits.build(["a", "b"], [-1.0, -2.0], [1.0, 0.5], [4.0, 6.0], [40.0, 20.0])


def test_soft_limits_clamp_position_and_velocity_into_the_limit() -> None:
    soft = SoftJointLimits(_limits(), 0.1)
    q, qd = soft.apply(np.array([0.0, 0.0]), np.array([1.0, -1.0]))
    np.testing.assert_array_equal(q, [0.0, 0.0])
    np.testing.assert_array_equal(qd, [1.0, -1.0])  # far from the limits: untouched
    assert not soft.clamped.any()
    q, qd = soft.apply(np.array([1.5, -3.0]), np.array([3.0, -3.0]))
    np.testing.assert_array_equal(q, [0.9, -1.9])
    np.testing.assert_array_equal(qd, [0.0, 0.0])  # at the soft limit: no speed toward it
    assert soft.clamped.all()
    q, qd = soft.apply(np.array([0.85, 0.0]), np.array([4.0, 6.0]))
    # √(2·a·d): can still stop at the soft limit.
    np.testing.assert_allclose(qd, [math.sqrt(2 * 40 * 0.05), math.sqrt(2 * 20 * 0.4)])
    with pytest.raises(MotionError, match="joint b: soft-limit margin"):
        SoftJointLimits(_limits(), [0.1, 1.3])


@given(
    st.lists(st.tuples(st.floats(-4.0, 4.0), st.floats(-8.0, 8.0)), min_size=1, max_size=30),
    st.integers(1, 60),
)
def test_soft_limits_and_rate_limiter_keep_the_joint_inside(
    refs: list[tuple[float, float]], hold: int
) -> None:
    lim = _limits()
    soft = SoftJointLimits(lim, 0.05)
    rate = ReferenceRateLimiter(
        lim.velocity, lim.acceleration, [0.0, 0.0], lower=soft.lower, upper=soft.upper
    )
    v_prev = np.zeros(2)
    for r, rv in refs:
        for _ in range(hold):
            # Position and velocity deliberately inconsistent (a static reference that
            # claims to move): the output must stay inside anyway.
            q, qd = soft.apply(np.array([r, -r]), np.array([rv, -rv]))
            assert np.all((q >= soft.lower) & (q <= soft.upper))
            x, v, _ = rate.update(q, 0.005, qd)
            assert np.all(x >= soft.lower - 1e-12), x  # to floating-point rounding
            assert np.all(x <= soft.upper + 1e-12), x
            assert np.all(np.abs(v) <= lim.velocity * (1 + 1e-12))
            assert np.all(np.abs(v - v_prev) <= 0.005 * lim.acceleration * (1 + 1e-12))
            v_prev = v.copy()


def test_a_clip_through_the_safety_stage_is_unchanged_when_within_limits() -> None:
    lim = _limits()
    keys = np.array([[0.0, 0.0], [0.5, -1.0], [0.0, 0.0]])
    clip = KeyframeClip(["a", "b"], [0.0, 1.0, 2.0], keys, ["pchip"] * 2)
    soft = SoftJointLimits(lim, 0.05)
    rate = ReferenceRateLimiter(lim.velocity, lim.acceleration, [0.0, 0.0])
    worst = 0.0
    for k in range(401):
        q_ref, qd_ref, _ = clip.sample(k * 0.005)
        q, qd = soft.apply(q_ref, qd_ref)
        x, _, _ = rate.update(q, 0.005, qd)
        # The output is the state at the end of the tick: the reference at t + dt.
        worst = max(worst, float(np.max(np.abs(x - clip.sample((k + 1) * 0.005)[0]))))
    assert worst < 5e-4  # a feasible reference passes through (vs up to 7.5e-3 per tick)


def test_derating_is_monotone_with_hysteresis_and_a_latched_shutdown() -> None:
    d = Derating(start=60.0, shutdown=70.0, hysteresis=2.0, n=1)
    up = np.linspace(20.0, 69.0, 200)
    rising = np.array([d.update(np.array([x]))[0] for x in up])
    assert rising[0] == 1.0
    assert np.all(np.diff(rising) <= 0.0)  # monotone: hotter never gives more torque
    np.testing.assert_allclose(rising, np.clip((70.0 - up) / 10.0, 0.0, 1.0), atol=1e-12)
    falling = np.array([d.update(np.array([x]))[0] for x in up[::-1]])[::-1]
    assert np.all(np.diff(falling) <= 0.0)
    assert np.all(falling <= rising + 1e-12)  # recovering lags: hysteresis
    # On the way down the curve is the rising one shifted by the hysteresis width.
    np.testing.assert_allclose(
        falling[up < 66.0], np.clip((70.0 - (up[up < 66.0] + 2.0)) / 10.0, 0.0, 1.0), atol=1e-12
    )
    assert not d.tripped[0]
    assert d.update(np.array([70.5]))[0] == 0.0
    assert d.tripped[0]
    assert d.update(np.array([40.0]))[0] == 0.0  # latched: cooling does not re-enable
    assert not d.reset()[0]
    assert d.update(np.array([40.0]))[0] == 1.0


def test_derating_reset_refuses_while_still_hot() -> None:
    d = Derating(start=60.0, shutdown=70.0, hysteresis=2.0, n=2)
    d.update(np.array([75.0, 20.0]))
    d.update(np.array([65.0, 20.0]))
    assert d.reset().tolist() == [True, False]
    d.update(np.array([55.0, 20.0]))
    assert d.reset().tolist() == [False, False]


def test_voltage_derating_on_a_falling_value() -> None:
    under = Derating(start=4.5, shutdown=3.7, hysteresis=0.1, n=1)
    assert under.update(np.array([5.0]))[0] == 1.0
    assert under.update(np.array([4.1]))[0] == pytest.approx(0.5)
    assert under.update(np.array([4.15]))[0] == pytest.approx(0.5)  # inside the play band
    assert under.update(np.array([4.3]))[0] == pytest.approx((4.2 - 3.7) / 0.8)
    assert under.update(np.array([3.6]))[0] == 0.0
    assert under.tripped[0]
    with pytest.raises(MotionError, match="hysteresis"):
        Derating(start=4.5, shutdown=3.7, hysteresis=1.0, n=1)


def test_torque_limiter() -> None:
    tl = TorqueLimiter([0.5, 0.2], 2)
    out = tl.apply(np.array([0.7, -0.1]), np.array([1.0, 0.25]))
    np.testing.assert_allclose(out, [0.5, -0.05])
    assert tl.saturated.tolist() == [True, True]
    out = tl.apply(np.array([0.1, -0.1]))
    np.testing.assert_allclose(out, [0.1, -0.1])
    assert not tl.saturated.any()
