"""Timing along a path: the fastest profile against the trapezoid's and the circle's closed
forms, joint limits along it, and the minimum-jerk law's exact stretch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from motiond.controllers.planning.path_shape import (
    CartesianPath,
    TimedPath,
    fastest_timing,
    min_jerk,
    stretch_duration,
)


def _line(length: float) -> CartesianPath:
    return CartesianPath(np.linspace([0.0, 0.0, 0.0], [length, 0.0, 0.0], 400))


@pytest.mark.parametrize(
    ("length", "v", "a"), [(0.5, 0.2, 0.5), (2.0, 0.25, 0.5), (0.02, 0.2, 0.5), (0.3, 1.0, 2.0)]
)
def test_a_straight_line_gets_the_trapezoid_or_the_triangle(
    length: float, v: float, a: float
) -> None:
    """Rest to rest over L within V and A: T = L/V + V/A when L ≥ V²/A, else 2·√(L/A)."""
    profile = fastest_timing(_line(length), v, a, step=0.0005)
    expected = length / v + v / a if length >= v * v / a else 2.0 * math.sqrt(length / a)
    assert profile.duration == pytest.approx(expected, rel=2e-3)
    t = np.linspace(0.0, profile.duration, 20001)
    s, sd, sdd = profile.arc(t)
    assert float(sd.max()) <= v * (1 + 1e-9)
    assert float(np.abs(sdd).max()) <= a * (1 + 1e-6)
    assert s[0] == 0.0
    assert s[-1] == pytest.approx(length, abs=1e-9)
    assert sd[0] == 0.0
    assert sd[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.gradient(s, t)[1:-1] == pytest.approx(sd[1:-1], abs=1e-3 * v)


def test_a_circle_is_run_at_the_centripetal_limit() -> None:
    """On a circle of radius r the cruise speed is √(A·r) when below V (all of A centripetal)."""
    r, v, a = 0.1, 1.0, 0.4
    phi = np.linspace(0.0, 1.5 * math.pi, 2000)
    path = CartesianPath(np.column_stack([r * np.cos(phi), r * np.sin(phi), 0 * phi]))
    profile = fastest_timing(path, v, a)
    cruise = math.sqrt(a * r)
    assert float(profile.v.max()) == pytest.approx(cruise, rel=5e-3)
    timed = TimedPath(path, profile.duration, profile)
    t = np.linspace(0.0, profile.duration, 20001)
    _, _, acc = timed.sample(t)
    assert float(np.linalg.norm(acc, axis=1).max()) <= a * 1.02  # chord-length parameter


def test_joint_limits_along_the_path_bind() -> None:
    """X = 3·s (a joint turning 3 rad per metre of path): its speed limit W caps ṡ at W/3."""
    path = _line(0.4)
    grid = np.linspace(0.0, 0.4, 801)
    d1 = np.full((grid.size, 1), 3.0)
    d2 = np.zeros((grid.size, 1))
    profile = fastest_timing(
        path, 1.0, 10.0, d1=d1, d2=d2, speed=np.array([0.3]), acceleration=np.array([1.5]),
        grid=grid,
    )  # fmt: skip
    # joint: speed 0.3 rad/s → ṡ ≤ 0.1 m/s; acceleration 1.5 rad/s² → s̈ ≤ 0.5 m/s²
    expected = 0.4 / 0.1 + 0.1 / 0.5
    assert profile.duration == pytest.approx(expected, rel=2e-3)
    assert profile.slowed(2.0).duration == pytest.approx(2.0 * profile.duration)


def test_the_min_jerk_stretch_is_exact_on_a_line() -> None:
    """min jerk on a line: v_peak = 1.875·L/T, a_peak = 5.7735·L/T² (closed forms)."""
    L, v, a = 0.5, 0.2, 0.5
    path = _line(L)
    tau = np.linspace(0.0, 1.0, 20001)
    s = L * min_jerk(tau)[0]
    tv, ta = stretch_duration(path.derivative(s, 1), path.derivative(s, 2), v, a, L, vector=True)
    assert tv == pytest.approx(1.875 * L / v, rel=1e-6)
    assert ta == pytest.approx(math.sqrt(10.0 / math.sqrt(3.0) * L / a), rel=1e-6)


def test_on_the_arm_the_fastest_profile_beats_min_jerk_within_the_same_limits() -> None:
    from pathlib import Path

    from motiond.controllers.config_source import load_yaml_text
    from motiond.controllers.local import load_kinematics
    from motiond.controllers.planning.obstacles import parse_obstacles
    from motiond.controllers.planning.path_plan import PathOptions, plan_path

    doc = load_yaml_text((Path(__file__).resolve().parents[3] / "configs/arm.yaml").read_text())
    model, obstacles = load_kinematics(doc, name="arm"), parse_obstacles(doc)
    home = np.radians([0.0, -80.0, 80.0, 40.0, 0.0, 0.0])
    plans = {
        timing: plan_path(
            model, "tool", home, (0.2, 0.0, 0.1), obstacles, options=PathOptions(timing=timing)
        )
        for timing in ("fastest", "min_jerk")
    }
    assert plans["fastest"].duration < 0.95 * plans["min_jerk"].duration
    for plan in plans.values():
        t = np.linspace(0.0, plan.duration, 4001)
        _, qd, _ = plan.sample_grid(t)
        cols = [model.dof_index(j) for j in plan.joint_names]
        assert np.all(np.abs(qd) <= model.velocity_limit[cols] * (1 + 1e-6))
        p, v, _ = plan.timed.sample(t)
        assert float(np.linalg.norm(v, axis=1).max()) <= PathOptions().max_speed * (1 + 1e-6)
        assert p[-1] == pytest.approx([0.2, 0.0, 0.1], abs=1e-9)
