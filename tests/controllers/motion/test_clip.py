"""Keyframe clips: keys hit, continuity per kind, PCHIP never overshoots, exact limit checks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from motiond.controllers.motion import (
    Interpolation,
    JointLimits,
    KeyframeClip,
    Looped,
    Motion,
    MotionError,
)

KINDS = [k.value for k in Interpolation]


def _clip(kinds: list[str], limits: JointLimits | None = None) -> KeyframeClip:
    times = [0.0, 0.4, 1.0, 1.3, 2.0][: len(kinds) + 1]
    Q = np.array([[0.0, 1.0], [0.5, 0.8], [0.2, -0.3], [0.9, -0.2], [0.0, 1.0]])[: len(times)]
    return KeyframeClip(["a", "b"], times, Q, kinds, limits=limits)


@pytest.mark.parametrize("kind", KINDS)
def test_keys_are_hit_and_derivatives_match_finite_differences(kind: str) -> None:
    clip = _clip([kind] * 4)
    assert isinstance(clip, Motion)
    for t, row in zip(clip.times, clip.positions, strict=True):
        np.testing.assert_allclose(clip.sample(float(t))[0], row, atol=1e-12)
    t = np.linspace(0.0, clip.duration, 20001)
    q, qd, qdd = clip.sample_grid(t)
    dt = t[1] - t[0]
    # Away from the keys (where linear segments have corners) the derivatives are FDs of q.
    inner = np.ones(t.size - 2, dtype=bool)
    for tk in clip.times:
        inner &= np.abs(t[1:-1] - tk) > 2 * dt
    np.testing.assert_allclose(((q[2:] - q[:-2]) / (2 * dt))[inner], qd[1:-1][inner], atol=1e-5)
    if kind != "linear":
        np.testing.assert_allclose(
            ((qd[2:] - qd[:-2]) / (2 * dt))[inner], qdd[1:-1][inner], atol=1e-3
        )
    # The scalar sampler agrees with the grid sampler.
    for i in (0, 777, 12345, 20000):
        for a, b in zip(clip.sample(float(t[i])), (q[i], qd[i], qdd[i]), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def _one_sided(clip: KeyframeClip, tk: float, eps: float = 1e-7) -> tuple[np.ndarray, ...]:
    left = clip.sample(tk - eps)
    right = clip.sample(tk + eps)
    return tuple(np.abs(r - lft) for lft, r in zip(left, right, strict=True))


def test_cubic_spline_is_c2_inside_a_run_and_at_rest_at_its_ends() -> None:
    clip = _clip(["cubic"] * 4)
    for tk in clip.times[1:-1]:
        dq, dqd, dqdd = _one_sided(clip, float(tk))
        assert np.all(dq < 1e-5)
        assert np.all(dqd < 1e-5)
        assert np.all(dqdd < 1e-4)  # continuous acceleration: C²
    np.testing.assert_allclose(clip.sample(0.0)[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(clip.sample(clip.duration)[1], 0.0, atol=1e-12)


def test_min_jerk_and_pchip_are_at_rest_at_keys_and_c1() -> None:
    clip = _clip(["min_jerk", "pchip", "pchip", "min_jerk"])
    for tk in clip.times[1:-1]:
        dq, dqd, _ = _one_sided(clip, float(tk))
        assert np.all(dq < 1e-5)
        assert np.all(dqd < 1e-5)
    for tk in (0.0, 0.4, 1.3, 2.0):  # min_jerk segments and pchip run ends are at rest
        np.testing.assert_allclose(clip.sample(tk)[1], 0.0, atol=1e-9)
    # min_jerk segments also end at zero acceleration (from their own side).
    np.testing.assert_allclose(clip.sample(0.0)[2], 0.0, atol=1e-9)
    np.testing.assert_allclose(clip.sample(0.4 - 1e-12)[2], 0.0, atol=1e-6)


def test_linear_has_constant_speed() -> None:
    clip = _clip(["linear"] * 4)
    _, qd, qdd = clip.sample(0.2)
    np.testing.assert_allclose(qd, [0.5 / 0.4, -0.2 / 0.4], rtol=1e-12)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-12)


@given(
    st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=10),
    st.lists(st.floats(0.05, 2.0), min_size=9, max_size=9),
)
def test_pchip_never_leaves_the_range_of_its_keys(values: list[float], gaps: list[float]) -> None:
    times = np.concatenate([[0.0], np.cumsum(gaps[: len(values) - 1])])
    Q = np.array(values)[:, None]
    clip = KeyframeClip(["a"], times, Q, ["pchip"] * (len(values) - 1))
    t = np.linspace(0.0, clip.duration, 5000)
    q = clip.sample_grid(t)[0][:, 0]
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(values) - 2)
    lo = np.minimum(Q[k, 0], Q[k + 1, 0])
    hi = np.maximum(Q[k, 0], Q[k + 1, 0])
    assert np.all(q >= lo - 1e-12)
    assert np.all(q <= hi + 1e-12)


def test_cubic_overshoot_past_a_limit_is_a_load_error_and_pchip_is_the_fix() -> None:
    lim = JointLimits.build(["a"], -1.0, 1.0, 50.0, 1000.0)
    # A slow plateau between two fast rises: the spline bulges to ≈ 2.09 between the 1.0 keys.
    times, Q = [0.0, 0.3, 1.3, 1.6], np.array([[0.0], [1.0], [1.0], [0.0]])
    with pytest.raises(MotionError, match=r"outside its limits.*use pchip") as info:
        KeyframeClip(["a"], times, Q, ["cubic"] * 3, limits=lim)
    assert info.value.joint == "a"
    assert info.value.key is not None
    KeyframeClip(["a"], times, Q, ["pchip"] * 3, limits=lim)  # loads


@given(
    st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=6),
    st.lists(st.floats(0.1, 1.0), min_size=5, max_size=5),
    st.lists(st.sampled_from(KINDS), min_size=5, max_size=5),
)
def test_exact_limit_check_agrees_with_dense_sampling(
    values: list[float], gaps: list[float], kinds: list[str]
) -> None:
    n = len(values)
    times = np.concatenate([[0.0], np.cumsum(gaps[: n - 1])])
    Q = np.array(values)[:, None]
    lim = JointLimits.build(["a"], -1.2, 1.2, 4.0, 40.0)
    free = KeyframeClip(["a"], times, Q, kinds[: n - 1])
    t = np.linspace(0.0, free.duration, 20001)
    # Sample away from the keys so linear corners do not count as accelerations.
    q, qd, qdd = free.sample_grid(t)
    smooth = np.array([free.interpolations[k] is not Interpolation.LINEAR for k in range(n - 1)])
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, n - 2)
    ratio = max(
        float(np.max(np.maximum(q - 1.2, -1.2 - q))) + 1.0,
        float(np.max(np.abs(qd))) / 4.0,
        float(np.max(np.abs(qdd[smooth[seg]]), initial=0.0)) / 40.0,
    )
    try:
        checked = KeyframeClip(["a"], times, Q, kinds[: n - 1], limits=lim)
    except MotionError:
        assert ratio > 1.0 - 1e-3  # the check rejects only what really exceeds (to sampling)
    else:
        assert ratio <= 1.0 + 1e-9  # what loads stays within the limits everywhere
        assert checked.duration == free.duration


def test_time_scaling_scales_derivatives() -> None:
    clip = _clip(["min_jerk", "cubic", "cubic", "pchip"])
    slow = clip.time_scaled(2.0)
    assert slow.duration == pytest.approx(2 * clip.duration)
    for t in (0.1, 0.55, 1.2, 1.9):
        q, qd, qdd = clip.sample(t)
        sq, sqd, sqdd = slow.sample(2 * t)
        np.testing.assert_allclose(sq, q, atol=1e-12)
        np.testing.assert_allclose(sqd, qd / 2, atol=1e-12)
        np.testing.assert_allclose(sqdd, qdd / 4, atol=1e-12)
    lim = JointLimits.build(["a", "b"], -3.0, 3.0, 6.0, 60.0)
    fine = _clip(["min_jerk"] * 4, lim)
    with pytest.raises(MotionError, match="above its"):
        fine.time_scaled(0.1)  # ten times faster exceeds the limits: re-checked


def test_bad_clips_are_rejected() -> None:
    with pytest.raises(MotionError, match="first key must be at 0"):
        KeyframeClip(["a"], [0.5, 1.0], [[0.0], [1.0]], ["linear"])
    with pytest.raises(MotionError, match=r"key 2 .* is not after key 1") as info:
        KeyframeClip(["a"], [0.0, 1.0, 1.0], [[0.0], [1.0], [0.5]], ["linear"] * 2)
    assert info.value.key == 2
    with pytest.raises(MotionError, match="one interpolation per segment"):
        KeyframeClip(["a"], [0.0, 1.0], [[0.0], [1.0]], [])
    with pytest.raises(MotionError, match="must end where it starts") as info:
        KeyframeClip(["a"], [0.0, 1.0], [[0.0], [1.0]], ["pchip"], loop=True)
    assert info.value.joint == "a"
    with pytest.raises(ValueError, match="'bezier' is not a valid Interpolation"):
        KeyframeClip(["a"], [0.0, 1.0], [[0.0], [1.0]], ["bezier"])


def test_looped_clip_repeats_and_refuses_a_jump() -> None:
    clip = KeyframeClip(
        ["a"], [0.0, 0.5, 1.0], [[0.0], [1.0], [0.0]], ["pchip", "pchip"], loop=True
    )
    forever = Looped(clip)
    assert isinstance(forever, Motion)
    assert forever.duration == np.inf
    assert not forever.done(1e6)
    for t in (0.1, 0.37, 0.8):
        for a, b in zip(forever.sample(t + 3.0), clip.sample(t), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-9)
    twice = Looped(clip, 2)
    assert twice.duration == 2.0
    assert twice.done(2.0)
    np.testing.assert_allclose(twice.sample(5.0)[0], [0.0], atol=1e-12)
    with pytest.raises(MotionError, match="looping it would jump"):
        Looped(KeyframeClip(["a"], [0.0, 1.0], [[0.0], [1.0]], ["pchip"]))
