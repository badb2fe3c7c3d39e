"""Cartesian target smoothing: bounds hold every step, convergence; quaternion maths vs scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from motiond.controllers.motion import MotionError, PointSmoother, PoseSmoother
from motiond.controllers.motion.quaternion import (
    quaternion_exp,
    quaternion_from_matrix,
    quaternion_log,
    quaternion_multiply,
    quaternion_to_matrix,
)

unit = st.floats(-1.0, 1.0)
vec3 = st.tuples(unit, unit, unit)


def _wxyz(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


@settings(max_examples=60)
@given(st.lists(vec3, min_size=1, max_size=5), st.floats(0.05, 1.0), st.floats(0.2, 5.0))
def test_point_bounds_hold_every_step_and_it_converges(
    goals: list[tuple[float, float, float]], vmax: float, amax: float
) -> None:
    dt = 0.005
    s = PointSmoother([0.0, 0.0, 0.0], vmax, amax)
    v_prev = np.zeros(3)
    p_prev = s.position.copy()
    for g in goals:
        goal = np.array(g) * 0.3
        for _ in range(40):  # goals change before they are reached: a moving target
            p = s.step(goal, dt)
            v = s.velocity
            assert np.linalg.norm(v) <= vmax * (1 + 1e-12)
            assert np.linalg.norm(v - v_prev) <= amax * dt * (1 + 1e-9)
            assert np.linalg.norm(p - p_prev) <= vmax * dt * (1 + 1e-12)
            v_prev, p_prev = v.copy(), p.copy()
    # Held still, the last goal is reached in about the time-optimal time.
    d = float(np.linalg.norm(goal - s.position))
    # (sideways braking shares the bound, hence the generous factors)
    t_needed = d / vmax + 5 * vmax / amax + 3 * math.sqrt(d / amax) + 0.5
    for _ in range(math.ceil(t_needed / dt)):
        s.step(goal, dt)
    assert np.linalg.norm(s.position - goal) < 1e-6
    assert np.linalg.norm(s.velocity) < 1e-5


def test_point_follows_a_straight_line_to_a_still_goal() -> None:
    s = PointSmoother([0.0, 0.0, 0.0], 0.5, 2.0)
    goal = np.array([0.3, -0.1, 0.2])
    direction = goal / np.linalg.norm(goal)
    for _ in range(400):
        p = s.step(goal, 0.01)
        np.testing.assert_allclose(np.cross(p, direction), 0.0, atol=1e-12)  # on the line
        # No real overshoot: below one tick's worth of acceleration (a·dt²).
        assert float(p @ direction) <= float(np.linalg.norm(goal)) + 2.0 * 0.01**2


@settings(max_examples=20)
@given(vec3, vec3, st.floats(0.5, 4.0), st.floats(2.0, 20.0))
def test_orientation_bounds_hold_and_it_converges(
    start: tuple[float, float, float], goal: tuple[float, float, float], wmax: float, amax: float
) -> None:
    dt = 0.01
    q0 = _wxyz(Rotation.from_rotvec(np.array(start) * 1.5))
    qg = _wxyz(Rotation.from_rotvec(np.array(goal) * 1.5))
    s = PoseSmoother([0, 0, 0], q0, 1.0, 1.0, wmax, amax)
    w_prev = np.zeros(3)
    q_prev = s.orientation.copy()
    for _ in range(int((math.pi / wmax + 5 * wmax / amax + 3 * math.sqrt(math.pi / amax)) / dt)):
        _, q = s.step(np.zeros(3), qg, dt)
        w = s.angular_velocity
        assert np.linalg.norm(w) <= wmax * (1 + 1e-12)
        assert np.linalg.norm(w - w_prev) <= amax * dt * (1 + 1e-9)
        # The rotation per step (scipy's own angle) is within the speed bound.
        turned = Rotation.from_quat(np.roll(q, -1)) * Rotation.from_quat(np.roll(q_prev, -1)).inv()
        assert turned.magnitude() <= wmax * dt * (1 + 1e-9)
        w_prev, q_prev = w.copy(), q.copy()
    err = Rotation.from_quat(np.roll(s.orientation, -1)) * Rotation.from_quat(np.roll(qg, -1)).inv()
    assert err.magnitude() < 1e-5
    assert abs(np.linalg.norm(s.orientation) - 1.0) < 1e-12


@given(vec3, vec3)
def test_quaternion_maths_matches_scipy(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> None:
    ra, rb = Rotation.from_rotvec(np.array(a) * 3.0), Rotation.from_rotvec(np.array(b) * 3.0)
    qa, qb = _wxyz(ra), _wxyz(rb)
    prod = quaternion_multiply(qa, qb)
    np.testing.assert_allclose(quaternion_to_matrix(prod), (ra * rb).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(quaternion_to_matrix(qa), ra.as_matrix(), atol=1e-12)
    back = quaternion_from_matrix(ra.as_matrix())
    assert abs(abs(float(back @ qa)) - 1.0) < 1e-12  # same rotation (up to sign)
    np.testing.assert_allclose(quaternion_log(qa), ra.as_rotvec(), atol=1e-9)
    rv = np.array(a) * 3.0
    np.testing.assert_allclose(
        quaternion_to_matrix(quaternion_exp(rv)), Rotation.from_rotvec(rv).as_matrix(), atol=1e-12
    )


def test_bad_parameters() -> None:
    with pytest.raises(MotionError, match="max_speed must be a finite number > 0"):
        PointSmoother([0, 0, 0], 0.0, 1.0)
    with pytest.raises(MotionError, match="unit quaternion"):
        PoseSmoother([0, 0, 0], [1, 1, 0, 0], 1.0, 1.0, 1.0, 1.0)
    with pytest.raises(MotionError, match="3 values"):
        PointSmoother([0, 0], 1.0, 1.0)
