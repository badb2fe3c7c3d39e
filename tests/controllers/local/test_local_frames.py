"""Frame utilities (thesis ch. 3) against their defining identities."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from motiond.controllers.local import frames as fr

angle = st.floats(-math.pi, math.pi)
vec = st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-2, 2))


@given(angle, angle, angle, vec)
def test_inverse_transform_composes_to_identity(
    a: float, b: float, c: float, p: tuple[float, float, float]
) -> None:
    T = fr.transform(fr.rotation_from_euler_xyz(a, b, c), p)
    assert np.allclose(fr.inverse_transform(T) @ T, np.eye(4), atol=1e-12)
    assert np.allclose(T @ fr.inverse_transform(T), np.eye(4), atol=1e-12)


def test_elementary_rotations_turn_axes() -> None:
    assert np.allclose(fr.rotation_z(math.pi / 2) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(fr.rotation_x(math.pi / 2) @ [0, 1, 0], [0, 0, 1])
    assert np.allclose(fr.rotation_y(math.pi / 2) @ [0, 0, 1], [1, 0, 0])


@given(angle, st.floats(-1.5, 1.5), angle)
def test_euler_xyz_round_trip(a: float, b: float, c: float) -> None:
    R = fr.rotation_from_euler_xyz(a, b, c)
    assert np.allclose(R, fr.rotation_x(a) @ fr.rotation_y(b) @ fr.rotation_z(c))
    assert np.allclose(fr.rotation_from_euler_xyz(*fr.euler_xyz_from_rotation(R)), R, atol=1e-9)


@given(angle, st.floats(-1.5, 1.5), angle)
def test_rpy_round_trip(r: float, p: float, y: float) -> None:
    R = fr.rotation_from_rpy(r, p, y)
    assert np.allclose(fr.rotation_from_rpy(*fr.rpy_from_rotation(R)), R, atol=1e-9)


@given(vec, st.floats(-3.1, 3.1))
def test_quaternion_matches_axis_angle(axis: tuple[float, float, float], theta: float) -> None:
    u = np.array(axis)
    if np.linalg.norm(u) < 1e-3:
        u = np.array([0.0, 0.0, 1.0])
    q = fr.quaternion_from_axis_angle(u, theta)
    R = fr.rotation_from_quaternion(q)
    assert np.allclose(R, fr.exp_so3(u / np.linalg.norm(u) * theta), atol=1e-9)
    back = fr.quaternion_from_rotation(R)
    assert np.allclose(back, q if q[0] >= 0 else -q, atol=1e-9)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)


@given(vec, vec)
def test_skew_is_the_cross_product(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> None:
    assert np.allclose(fr.skew(a) @ np.array(b), np.cross(a, b))
    assert np.allclose(fr.vee(fr.skew(a)), a)


@given(vec)
def test_log_inverts_exp(w: tuple[float, float, float]) -> None:
    v = np.array(w)
    if np.linalg.norm(v) >= math.pi - 1e-3:
        v = v / np.linalg.norm(v) * (math.pi - 1e-3)
    assert np.allclose(fr.log_so3(fr.exp_so3(v)), v, atol=1e-7)


def test_log_near_a_half_turn() -> None:
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    R = fr.exp_so3(axis * (math.pi - 1e-6))
    w = fr.log_so3(R)
    assert np.allclose(fr.exp_so3(w), R, atol=1e-6)
    assert np.isclose(np.linalg.norm(w), math.pi - 1e-6, atol=1e-5)


def test_point_velocity_matches_finite_difference() -> None:
    # A frame translating at v_B and spinning at ω, carrying a point that moves in it.
    vB = np.array([0.1, -0.2, 0.3])
    omega = np.array([0.4, 0.5, -0.6])
    p0 = np.array([0.2, 0.1, -0.3])
    pd = np.array([0.05, 0.0, 0.02])

    def world(t: float) -> np.ndarray:
        R = fr.exp_so3(omega * t)
        p: np.ndarray = vB * t + R @ (p0 + pd * t)
        return p

    h = 1e-6
    fd = (world(h) - world(-h)) / (2 * h)
    assert np.allclose(fr.point_velocity(vB, omega, np.eye(3), p0, pd), fd, atol=1e-8)
    # and dR/dt = [ω]× R (3.16–3.17)
    dR = (fr.exp_so3(omega * h) - fr.exp_so3(-omega * h)) / (2 * h)
    assert np.allclose(dR, fr.skew(omega), atol=1e-8)
