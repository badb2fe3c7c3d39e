"""Box inertia (§5.3) and the parallel-axis theorem (5.11) against direct integration."""

from __future__ import annotations

import numpy as np
import pytest

from motiond.controllers.local import Inertia, box_inertia, parallel_axis


def _point_cloud_tensor(points: np.ndarray, masses: np.ndarray, about: np.ndarray) -> np.ndarray:
    d = points - about
    return sum(
        (m * (float(r @ r) * np.eye(3) - np.outer(r, r)) for m, r in zip(masses, d, strict=True)),
        np.zeros((3, 3)),
    )


def _box_cloud(size: tuple[float, float, float], k: int = 40) -> np.ndarray:
    axes = [(np.arange(k) + 0.5) / k * s - s / 2 for s in size]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def test_box_tensor_matches_integration() -> None:
    size = (0.3, 0.2, 0.1)
    pts = _box_cloud(size)
    masses = np.full(len(pts), 2.0 / len(pts))
    numeric = _point_cloud_tensor(pts, masses, np.zeros(3))
    assert np.allclose(box_inertia(2.0, size), numeric, rtol=2e-3)
    # Izz carries its /12 (the thesis' text drops it)
    assert np.isclose(box_inertia(12.0, (1.0, 2.0, 3.0))[2, 2], 1.0 + 4.0)


def test_parallel_axis_about_a_corner() -> None:
    size = (0.3, 0.2, 0.1)
    corner = -np.array(size) / 2
    pts = _box_cloud(size)
    masses = np.full(len(pts), 2.0 / len(pts))
    numeric = _point_cloud_tensor(pts, masses, corner)
    Ic = box_inertia(2.0, size)
    assert np.allclose(parallel_axis(2.0, Ic, -corner), numeric, rtol=2e-3)
    # Corner tensor of §5.3: Ixx = m(w² + h²)/3, Ixy = −m l w / 4.
    m, (length, w, h) = 2.0, size
    assert np.isclose(parallel_axis(m, Ic, -corner)[0, 0], m * (w * w + h * h) / 3)
    assert np.isclose(parallel_axis(m, Ic, -corner)[0, 1], -m * length * w / 4)


def test_about_point_inverts_tensor_about() -> None:
    body = Inertia.box(0.5, (0.1, 0.04, 0.02), (0.05, 0.01, 0.0))
    I0 = body.tensor_about(np.zeros(3))
    again = Inertia.about_point(0.5, body.com, I0, np.zeros(3))
    assert np.allclose(again.tensor, body.tensor)


def test_combined_equals_one_cloud() -> None:
    a = Inertia.box(1.0, (0.2, 0.1, 0.1), (0.1, 0, 0))
    b = Inertia.box(3.0, (0.1, 0.1, 0.3), (-0.05, 0.02, 0.1))
    both = Inertia.combined([a, b])
    assert np.isclose(both.mass, 4.0)
    assert np.allclose(both.com, (1.0 * a.com + 3.0 * b.com) / 4.0)
    assert np.allclose(
        both.tensor_about(np.zeros(3)), a.tensor_about(np.zeros(3)) + b.tensor_about(np.zeros(3))
    )


def test_rejects_impossible_tensors() -> None:
    with pytest.raises(ValueError, match="semi-definite"):
        Inertia(1.0, np.zeros(3), np.diag([1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="triangle"):
        Inertia(1.0, np.zeros(3), np.diag([1.0, 1.0, 3.0]))
    with pytest.raises(ValueError, match="mass"):
        Inertia(-1.0)
