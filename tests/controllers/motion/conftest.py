"""Shared fixtures for the motion tests: a plausible Luxo lamp on Dynamixel XL330s."""

from __future__ import annotations

import numpy as np
import pytest

from motiond.controllers.motion import JointLimits

LUXO_JOINTS = ("base_yaw", "shoulder", "elbow", "head")


@pytest.fixture
def luxo_limits() -> JointLimits:
    """Joint ranges of a desk lamp; XL330 speed ≈ 6 rad/s, 60 rad/s² for the arm's inertia."""
    return JointLimits.build(
        LUXO_JOINTS,
        np.radians([-150.0, -60.0, -10.0, -100.0]),
        np.radians([150.0, 90.0, 140.0, 80.0]),
        6.0,
        60.0,
    )
