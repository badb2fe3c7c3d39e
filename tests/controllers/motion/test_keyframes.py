"""Keyframes from a recorded motion (controllers/motion/keyframes.py).

Oracle: the clip as the daemon will replay it — the clip file :func:`clip_yaml` writes, loaded by
the clip format's own loader against the joints' limits — sampled at every recorded time, against
the recorded samples: the largest deviation of each joint is within its tolerance.  The records
are closed-form smooth paths (sums of ``1 − cos`` harmonics: at rest at both ends), random in
hypothesis' examples.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motiond.controllers.motion import JointLimits, KeyframeClip, MotionError, load_clip_text
from motiond.controllers.motion.keyframes import Keyframes, clip_yaml, simplify

FloatArray = npt.NDArray[np.float64]
NAMES = ("base_yaw", "shoulder", "elbow")
LIMITS = JointLimits.build(NAMES, [-2.5, -1.0, -0.2], [2.5, 1.6, 2.4], 6.0, 60.0)


def _path(
    t: FloatArray, duration: float, amplitudes: list[list[float]], offsets: list[float]
) -> FloatArray:
    """Per joint, ``offset + Σ_k a_k (1 − cos(2π k t / T))``: smooth, at rest at 0 and T."""
    q = np.zeros((t.size, len(offsets)))
    for j, (amps, offset) in enumerate(zip(amplitudes, offsets, strict=True)):
        q[:, j] = offset
        for k, a in enumerate(amps, start=1):
            q[:, j] += a * (1.0 - np.cos(2.0 * math.pi * k * t / duration))
    return q


def _replayed(keys: Keyframes) -> KeyframeClip:
    """The clip the daemon replays: the written file, loaded against the limits."""
    return load_clip_text(clip_yaml(keys, "taught by hand"), "taught.yaml", LIMITS)


def _deviation(clip: KeyframeClip, t: FloatArray, q: FloatArray) -> FloatArray:
    deviation: FloatArray = np.max(np.abs(clip.sample_grid(t)[0] - q), axis=0)
    return deviation


@settings(max_examples=12, deadline=None)
@given(
    duration=st.floats(2.0, 8.0),
    rate=st.sampled_from([20.0, 50.0, 100.0]),
    amplitudes=st.lists(
        st.lists(st.floats(-0.25, 0.25), min_size=1, max_size=3), min_size=3, max_size=3
    ),
    tolerance=st.floats(math.radians(0.2), math.radians(3.0)),
)
def test_the_replayed_clip_stays_within_the_tolerance_of_every_sample(
    duration: float, rate: float, amplitudes: list[list[float]], tolerance: float
) -> None:
    t = np.arange(round(duration * rate) + 1) / rate
    q = _path(t, t[-1], amplitudes, [0.1, 0.3, 0.9])
    keys = simplify(NAMES, t, q, tolerance, limits=LIMITS)
    clip = _replayed(keys)
    deviation = _deviation(clip, t, q)
    assert np.all(deviation <= tolerance * (1 + 1e-9)), (deviation, tolerance)
    np.testing.assert_array_equal(deviation, keys.max_deviation)
    # the keys are recorded samples, the first and the last among them
    idx = np.array(keys.indices)
    assert idx[0] == 0
    assert idx[-1] == t.size - 1
    assert np.all(np.diff(idx) > 0)
    np.testing.assert_array_equal(clip.positions, q[idx])
    np.testing.assert_array_equal(clip.times, t[idx])
    assert keys.samples == t.size
    assert keys.keys == idx.size


def test_a_smooth_record_needs_few_keys_and_each_key_is_needed() -> None:
    rate, duration = 50.0, 10.0
    t = np.arange(round(duration * rate) + 1) / rate
    q = _path(t, duration, [[0.4, 0.1], [0.3], [0.2, 0.0, 0.05]], [0.0, 0.2, 0.8])
    tol = math.radians(1.0)
    keys = simplify(NAMES, t, q, tol, limits=LIMITS)
    assert keys.keys <= t.size // 10, keys.keys
    assert np.all(keys.max_deviation <= tol)
    # No key can go: without any one of them the clip strays beyond the tolerance (or a limit).
    for i in range(1, keys.keys - 1):
        rest = np.delete(np.array(keys.indices), i)
        try:
            clip = KeyframeClip(NAMES, t[rest], q[rest], ["cubic"] * (rest.size - 1), limits=LIMITS)
        except MotionError:
            continue
        assert np.max(_deviation(clip, t, q)) > tol, f"key {i} is not needed"


@pytest.mark.parametrize("kind", ["pchip", "linear"])  # min_jerk stops at every key
def test_other_interpolations_are_fitted_as_they_replay(kind: str) -> None:
    t = np.arange(201) / 50.0
    q = _path(t, t[-1], [[0.3, 0.05], [0.2], [0.1, 0.1]], [0.0, 0.2, 0.5])
    tol = math.radians(0.5)
    keys = simplify(NAMES, t, q, tol, limits=LIMITS, interpolation=kind)
    clip = _replayed(keys)
    assert {k.value for k in clip.interpolations} == {kind}
    assert np.all(_deviation(clip, t, q) <= tol)


def test_the_tolerance_is_per_joint() -> None:
    t = np.arange(251) / 50.0
    q = _path(t, t[-1], [[0.3, 0.1], [0.2, 0.1], [0.3]], [0.0, 0.0, 0.5])
    tight, loose = math.radians(0.2), math.radians(5.0)
    mixed = simplify(NAMES, t, q, [loose, loose, tight], limits=LIMITS)
    deviation = _deviation(_replayed(mixed), t, q)
    assert deviation[2] <= tight
    assert tight < max(deviation[0], deviation[1]) <= loose  # the loose joints used their room
    np.testing.assert_array_equal(mixed.tolerance, [loose, loose, tight])
    all_tight = simplify(NAMES, t, q, tight, limits=LIMITS)
    all_loose = simplify(NAMES, t, q, loose, limits=LIMITS)
    assert all_loose.keys < all_tight.keys
    assert np.all(all_tight.max_deviation <= tight)


def test_times_start_at_zero_whatever_the_record_started_at() -> None:
    t = 12.5 + np.arange(101) / 50.0
    q = _path(t - t[0], 2.0, [[0.2], [0.1], [0.1]], [0.0, 0.0, 0.5])
    keys = simplify(NAMES, t, q, 0.01, limits=LIMITS)
    assert keys.clip.times[0] == 0.0
    assert keys.clip.duration == pytest.approx(2.0)


def test_a_record_at_rest_is_two_keys() -> None:
    t = np.arange(50) / 50.0
    q = np.tile([0.1, 0.2, 0.3], (50, 1))
    keys = simplify(NAMES, t, q, 0.001, limits=LIMITS)
    assert keys.indices == (0, 49)
    assert np.all(keys.max_deviation == 0.0)


def test_a_motion_faster_than_the_limits_is_refused_with_the_joint_and_time() -> None:
    t = np.arange(301) / 100.0
    q = _path(t, 3.0, [[0.0], [0.0], [0.0]], [0.0, 0.0, 0.5])
    bump = (t >= 1.0) & (t <= 1.5)  # at rest, then 0.8 (1 − cos 4πt): 126 rad/s², above 60
    q[bump, 1] += 0.8 * (1.0 - np.cos(4.0 * math.pi * (t[bump] - 1.0)))
    with pytest.raises(MotionError, match="too fast between") as err:
        simplify(NAMES, t, q, 0.01, limits=LIMITS)
    assert err.value.joint == "shoulder"
    message = str(err.value)
    assert "too fast between" in message
    assert "teach it more slowly" in message
    assert "limit" in message


def test_a_motion_that_starts_moving_is_refused_saying_so() -> None:
    t = np.arange(101) / 100.0
    q = np.zeros((t.size, 3))
    q[:, 2] = 0.5 + 1.5 * t  # 1.5 rad/s from the first sample: a clip starts at rest
    with pytest.raises(MotionError, match="at the start of the record") as err:
        simplify(NAMES, t, q, 1e-4, limits=LIMITS)
    assert "at the start of the record" in str(err.value)
    assert "hold the rig still" in str(err.value)
    assert err.value.joint == "elbow"


@pytest.mark.parametrize(
    ("times", "samples", "tolerance", "message"),
    [
        ([0.0], [[0.0, 0.0, 0.0]], 0.01, "at least two samples"),
        ([0.0, 0.1], [[0.0, 0.0]] * 2, 0.01, "samples must be (samples, joints)"),
        ([0.0, 0.1], [[0.0, 0.0, math.nan]] * 2, 0.01, "must be finite"),
        ([0.0, 0.0], [[0.0, 0.0, 0.0]] * 2, 0.01, "must increase"),
        ([0.0, 0.1], [[0.0, 0.0, 0.0]] * 2, 0.0, "tolerance must be finite and > 0"),
        ([0.0, 0.1], [[0.0, 0.0, 0.0]] * 2, [0.1, -1.0, 0.1], "tolerance must be finite and > 0"),
        ([0.0, 0.1], [[0.0, 0.0, 0.0]] * 2, math.inf, "tolerance must be finite and > 0"),
        ([0.0, 0.1], [[0.0, 0.0, 0.0]] * 2, [0.1, 0.1], "one per joint"),
    ],
)
def test_bad_records_are_refused(
    times: list[float], samples: list[list[float]], tolerance: object, message: str
) -> None:
    with pytest.raises(MotionError, match=message.replace("(", r"\(").replace(")", r"\)")):
        simplify(NAMES, times, samples, tolerance, limits=LIMITS)  # type: ignore[arg-type]


def test_the_file_names_the_clip_and_loads_without_the_limits_too() -> None:
    t = np.arange(101) / 50.0
    q = _path(t, t[-1], [[0.2], [0.1], [0.1]], [0.0, 0.0, 0.5])
    keys = simplify(NAMES, t, q, 0.005, limits=LIMITS, name="wave")
    text = clip_yaml(keys, 'a "wave"\nby hand')
    assert text.startswith("clip: wave\n")
    assert 'description: "a \\"wave\\" by hand"' in text
    clip = load_clip_text(text, "wave.yaml")
    assert clip.name == "wave"
    assert clip.joint_names == NAMES
    np.testing.assert_array_equal(clip.positions, keys.clip.positions)


def test_samples_a_little_past_a_limit_are_fitted_at_it_and_far_past_refused() -> None:
    t = np.arange(101) / 50.0
    q = _path(t, t[-1], [[0.0], [0.1], [0.1]], [-2.5 - 0.002, 0.0, 0.5])
    # base_yaw rests on its stop, just past its lower limit (-2.5 rad); the others move
    tol = 0.01
    keys = simplify(NAMES, t, q, tol, limits=LIMITS)
    clip = _replayed(keys)  # loads against the limits: within them
    assert np.min(clip.sample_grid(np.linspace(0.0, clip.duration, 2001))[0][:, 0]) >= -2.5
    assert np.all(_deviation(clip, t, q) <= tol)  # against the samples as recorded
    q[:, 0] = -2.5 - 0.02  # past it by more than a quarter of the tolerance
    with pytest.raises(MotionError, match="outside its limits") as err:
        simplify(NAMES, t, q, tol, limits=LIMITS)
    assert err.value.joint == "base_yaw"
    assert "outside its limits" in str(err.value)
    assert "teach it again inside the limits" in str(err.value)
