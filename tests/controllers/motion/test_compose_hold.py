"""Blending in from the present state, and stopping within the acceleration limit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from motiond.controllers.motion import (
    BlendIn,
    HoldMotion,
    JointLimits,
    KeyframeClip,
    Motion,
    MotionError,
    minimum_jerk_goto,
)


def _fd(m: Motion, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    q = np.array([m.sample(float(x))[0] for x in t])
    qd = np.array([m.sample(float(x))[1] for x in t])
    qdd = np.array([m.sample(float(x))[2] for x in t])
    dt = t[1] - t[0]
    return (q[2:] - q[:-2]) / (2 * dt), qd[1:-1], (qd[2:] - qd[:-2]) / (2 * dt), qdd[1:-1]


def test_blend_in_starts_at_the_present_state_and_joins_the_motion() -> None:
    clip = KeyframeClip(["a", "b"], [0.0, 1.0, 2.0], [[0, 1], [1, 0], [0, 1]], ["pchip"] * 2)
    q_now, qd_now = np.array([0.3, 0.7]), np.array([-0.5, 0.2])
    m = BlendIn(clip, q_now, qd_now, blend_time=0.6)
    assert isinstance(m, Motion)
    q, qd, qdd = m.sample(0.0)
    np.testing.assert_allclose(q, q_now, atol=1e-12)
    np.testing.assert_allclose(qd, qd_now, atol=1e-12)
    np.testing.assert_allclose(qdd, clip.sample(0.0)[2], atol=1e-12)
    for at in (0.6, 0.9, 1.7):  # from the blend's end on it *is* the motion
        for a, b in zip(m.sample(at), clip.sample(at), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-12)
    t = np.linspace(0.0, 1.0, 4001)
    fd_v, qd_s, fd_a, qdd_s = _fd(m, t)
    np.testing.assert_allclose(fd_v, qd_s, atol=1e-5)  # smooth through the blend's end
    # The jerk steps where the blend ends, so the acceleration's FD is skipped right there.
    away = np.abs(t[1:-1] - 0.6) > 2 * (t[1] - t[0])
    np.testing.assert_allclose(fd_a[away], qdd_s[away], atol=2e-3)
    np.testing.assert_allclose(m.sample(0.6 - 1e-9)[2], m.sample(0.6)[2], atol=1e-6)
    assert m.duration == clip.duration
    assert not m.done(1.9)
    assert m.done(2.0)


@settings(max_examples=40)
@given(
    st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2),
    st.lists(st.floats(-2.0, 2.0), min_size=2, max_size=2),
)
def test_automatic_blend_time_keeps_the_offset_within_half_the_limits(
    offset: list[float], dv: list[float]
) -> None:
    lim = JointLimits.build(["a", "b"], -3.0, 3.0, [4.0, 6.0], [40.0, 60.0])
    base = minimum_jerk_goto([0.0, 0.0], [0.5, -0.5], lim, duration=3.0)
    m = BlendIn(base, np.array(offset), np.array(dv), limits=lim)
    t = np.linspace(0.0, m.blend_time, 301)
    e_v = np.array([m.sample(float(x))[1] - base.sample(float(x))[1] for x in t])
    e_a = np.array([m.sample(float(x))[2] - base.sample(float(x))[2] for x in t])
    # The offset's speed stays below |Δv| + half the speed limit, and its acceleration
    # within half the acceleration limit.
    assert np.all(np.abs(e_v) <= (np.abs(dv) + 0.5 * lim.velocity) * (1 + 1e-6))
    assert np.all(np.abs(e_a) <= 0.5 * lim.acceleration * (1 + 1e-6) + 1e-9)


def test_blend_in_needs_a_time_or_limits() -> None:
    lim = JointLimits.build(["a"], -3.0, 3.0, 4.0, 40.0)
    base = minimum_jerk_goto([0.0], [0.5], lim)
    with pytest.raises(MotionError, match="blend_time or the joints' limits"):
        BlendIn(base, [0.1])
    with pytest.raises(MotionError, match="blend time"):
        BlendIn(base, [0.1], blend_time=-1.0)


@settings(max_examples=50)
@given(
    st.lists(
        st.tuples(st.floats(-2.0, 2.0), st.floats(-6.0, 6.0), st.floats(1.0, 100.0)),
        min_size=1,
        max_size=6,
    )
)
@example([(0.0, 2.98e-12, 1.0), (0.5, -1.0, 10.0)])  # a velocity so small the hold takes it as rest
def test_hold_stops_within_the_acceleration_limit(rows: list[tuple[float, float, float]]) -> None:
    q0, v0, a = (np.array(c) for c in zip(*rows, strict=True))
    names = tuple(f"j{i}" for i in range(len(rows)))
    m = HoldMotion(names, q0, v0, a)
    assert isinstance(m, Motion)
    q, qd, qdd = m.sample(0.0)
    np.testing.assert_array_equal(q, q0)
    # A joint that would stop within a nanosecond (|v₀| < 1e-9·a/1.5) is taken as at rest.
    at_rest = 1.5 * np.abs(v0) / a < 1e-9
    np.testing.assert_array_equal(qd[at_rest], 0.0)
    np.testing.assert_allclose(qd[~at_rest], v0[~at_rest], atol=1e-12)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-12)
    T = m.duration
    t = np.linspace(0.0, max(T, 1e-3), 301)
    acc = np.array([m.sample(float(x))[2] for x in t])
    assert np.all(np.abs(acc) <= a * (1 + 1e-9))
    q_end, qd_end, qdd_end = m.sample(T + 1.0)
    np.testing.assert_allclose(qd_end, 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd_end, 0.0, atol=1e-12)
    # Stopping distance of the smoothstep velocity profile: v₀·T/2 with T = 1.5·|v₀|/a.
    np.testing.assert_allclose(q_end, q0 + 0.75 * v0 * np.abs(v0) / a, atol=1e-12)
    np.testing.assert_allclose(m.hold_position, q_end, atol=1e-12)
    assert m.done(T)


def test_hold_derivatives_match_finite_differences() -> None:
    m = HoldMotion(("a", "b", "c"), [0.0, 1.0, 2.0], [3.0, -1.0, 0.0], [20.0, 5.0, 10.0])
    t = np.linspace(0.0, m.duration, 3001)
    fd_v, qd, fd_a, qdd = _fd(m, t)
    np.testing.assert_allclose(fd_v, qd, atol=1e-5)
    # Each joint's jerk steps where it comes to rest: skip the FD of q̈ right there.
    away = np.all(np.abs(t[1:-1, None] - m.stop_times[None, :]) > 2 * (t[1] - t[0]), axis=1)
    np.testing.assert_allclose(fd_a[away], qdd[away], atol=1e-3)
