"""Planner stand-ins for the planned-motion tests: module-level (the worker process imports
them by name), importing little (a job's import counts against the planner's time limit)."""

from __future__ import annotations

import time

import numpy as np

from motiond.controllers.motion.base import JointLimits, Motion, MotionError
from motiond.controllers.motion.goto import minimum_jerk_goto

__all__ = ["mj_goto", "no_plan", "slow_plan"]


def mj_goto(names: tuple[str, ...], start: np.ndarray, goal: np.ndarray, T: float) -> Motion:
    """A planner stand-in: a minimum-jerk goto of ``names`` over ``T`` [s]."""
    limits = JointLimits.build(names, -3.0, 3.0, 10.0, 100.0)
    return minimum_jerk_goto(start, goal, limits, T)


def no_plan(reason: str) -> Motion:
    """A planner stand-in that finds no plan."""
    raise MotionError(reason)


def slow_plan(seconds: float) -> Motion:
    """A planner stand-in that computes for ``seconds`` [s] (the worker's time limit test)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass
    raise MotionError("unreachable")
