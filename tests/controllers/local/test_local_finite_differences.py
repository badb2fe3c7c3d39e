"""Finite-difference velocity and acceleration of sampled trajectories (5.1–5.2)."""

from __future__ import annotations

import numpy as np
import pytest

from motiond.controllers.local import (
    inverse_dynamics,
    mass_matrix,
    sampled_acceleration,
    sampled_velocity,
)
from motiond.controllers.local.examples import motoman_l3


def _traj(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w = np.array([1.0, 2.0, 0.5])
    q = np.sin(np.outer(t, w))
    return q, np.cos(np.outer(t, w)) * w, -np.sin(np.outer(t, w)) * w * w


def test_second_order_everywhere() -> None:
    errors = []
    for dt in (1e-2, 5e-3):
        t = np.arange(0.0, 1.0 + dt / 2, dt)
        q, v, a = _traj(t)
        ev = np.abs(sampled_velocity(q, dt) - v).max()
        ea = np.abs(sampled_acceleration(q, dt) - a).max()
        errors.append((ev, ea))
    (v1, a1), (v2, a2) = errors
    assert v1 < 1e-3
    assert a1 < 1e-2
    # halving dt quarters the error (the end points included)
    assert 3.5 < v1 / v2 < 4.5
    assert 3.5 < a1 / a2 < 4.5


def test_exact_on_quadratics() -> None:
    t = np.linspace(0.0, 2.0, 21)
    q = 3.0 * t**2 - t + 0.5
    assert np.allclose(sampled_velocity(q, 0.1), 6.0 * t - 1.0)
    assert np.allclose(sampled_acceleration(q, 0.1), 6.0)


def test_feedforward_of_a_sampled_trajectory_in_one_batch() -> None:
    # joint trajectory → q̇, q̈ by differences → torques for all samples in one call
    model = motoman_l3()
    dt = 1e-3
    t = np.arange(0.0, 0.5, dt)
    q = 0.3 * np.sin(np.outer(t, [1.0, 2.0, 3.0, 1.5, 0.5]))
    qd, qdd = sampled_velocity(q, dt), sampled_acceleration(q, dt)
    tau = inverse_dynamics(model, q, qd, qdd)
    assert tau.shape == q.shape
    M = mass_matrix(model, q)
    h = inverse_dynamics(model, q, qd, np.zeros_like(q))
    assert np.allclose(tau, np.einsum("kij,kj->ki", M, qdd) + h)


def test_rejects_too_few_samples_and_bad_steps() -> None:
    with pytest.raises(ValueError, match="at least 3"):
        sampled_velocity(np.zeros((2, 3)), 0.01)
    with pytest.raises(ValueError, match="dt must be > 0"):
        sampled_acceleration(np.zeros((5, 3)), 0.0)
