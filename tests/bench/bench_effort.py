"""Benchmark: minimum-effort trajectories (thesis ch. 7) on the rigs' own models.

Prints JSON: for each case and method, the planning time (median of 3, wall and this
process's CPU — they differ on a loaded host) [s], iterations, inverse-dynamics passes,
whether it converged, the effort ∫τᵀτ dt [N²·m²·s] and the RMS and peak torques per joint
[N·m], the microseconds of one ``sample(t)`` (a tick) — and the same figures for the min-jerk
move of the same keys (the goto's profile), with the saving.  Targets (issue 15): the L-3
rest to rest over 2 s planned in ≤ 0.5 s, a hand gesture in ≤ 1 s.

Cases: ``configs/arm.yaml``'s kinematics (the L-3 with its Coulomb friction), ``home`` →
``ready`` over 2 s, the joints' velocity and acceleration limits of that file, within the
default 0.3 rad corridor around the min-jerk path and without one; ``configs/hand.yaml``'s 20
joints, open → half-closed → fist over 1.2 s through a via key, without a corridor (the keys'
default) and with one.

Run: ``python tests/bench/bench_effort.py`` (about a minute).  OpenBLAS is held to one thread:
the planner's matrices are small, and on a loaded 2-core host its worker threads cost ~10×.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json
import math
import platform
import statistics
import time
from collections.abc import Callable
from functools import partial
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from motiond.controllers.config_source import load_yaml_text
from motiond.controllers.local import KinematicModel, load_kinematics
from motiond.controllers.motion.base import JointLimits
from motiond.controllers.planning.effort import (
    DEFAULT_CORRIDOR,
    METHODS,
    EffortPlan,
    min_effort_through_keys,
    plan_min_effort,
)

DEG = math.pi / 180.0


def config_model(name: str) -> KinematicModel:
    path = Path(str(resources.files("motiond.configs"))) / f"{name}.yaml"
    return load_kinematics(load_yaml_text(path.read_text(), path.name), name=name)


def timed(fn: Callable[[], EffortPlan]) -> tuple[tuple[float, float], EffortPlan]:
    """Median wall and CPU (this process) time of 3 runs [s], and the last plan."""
    wall, cpu = [], []
    plan = fn()
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        plan = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return (statistics.median(wall), statistics.median(cpu)), plan


def row(seconds: tuple[float, float], plan: EffortPlan) -> dict[str, Any]:
    s = plan.summary()
    return {
        "seconds": round(seconds[0], 4),
        "cpu_seconds": round(seconds[1], 4),
        "iterations": s["iterations"],
        "evaluations": s["evaluations"],
        "converged": s["converged"],
        "cost": plan.figures.cost,
        "min_jerk_cost": plan.min_jerk.cost,
        "saving": round(plan.saving, 4),
        "rms_torque": {k: round(v, 5) for k, v in s["min_effort"]["rms_torque"].items()},
        "min_jerk_rms_torque": {k: round(v, 5) for k, v in s["min_jerk"]["rms_torque"].items()},
        "peak_torque": {k: round(v, 5) for k, v in s["min_effort"]["peak_torque"].items()},
        "sample_us": round(sample_us(plan), 2),
    }


def arm_cases() -> dict[str, Any]:
    model = config_model("arm")
    names = ("waist", "shoulder", "elbow", "wrist_pitch", "wrist_roll")
    limits = JointLimits.build(
        names,
        np.array([-160, -100, -100, -100, -170]) * DEG,
        np.array([160, 100, 100, 100, 170]) * DEG,
        np.array([180, 150, 150, 240, 260]) * DEG,
        np.array([720, 600, 600, 1200, 1500]) * DEG,
    )
    home = np.array([0, -80, 80, 40, 0]) * DEG
    ready = np.array([0, -20, 60, -30, 0]) * DEG
    out: dict[str, Any] = {}
    for corridor in (DEFAULT_CORRIDOR, None):
        key = "arm_home_to_ready_2s" + ("" if corridor is not None else "_no_corridor")
        out[key] = {}
        for method in METHODS:
            if method == "steepest_projection":
                continue  # the thesis' plain steepest descent: hundreds of iterations here
            sec, plan = timed(
                partial(
                    plan_min_effort,
                    model,
                    names,
                    home,
                    ready,
                    limits,
                    duration=2.0,
                    method=method,
                    corridor=corridor,
                )
            )
            out[key][method] = row(sec, plan)
    return out


def hand_case() -> dict[str, Any]:
    model = config_model("hand")
    names = model.dof_names
    idx = np.arange(model.n)
    limits = JointLimits.build(
        names, model.lower[idx], model.upper[idx], model.velocity_limit[idx], 60.0
    )
    open_hand = np.clip(np.zeros(model.n), model.lower, model.upper)
    fist = np.array([0.0 if n.endswith("abduction") else 80 * DEG for n in names], dtype=np.float64)
    half = 0.5 * (open_hand + fist)
    out: dict[str, Any] = {}
    for corridor in (None, DEFAULT_CORRIDOR):  # None: the keys' default
        key = "hand_open_half_fist_1.2s" + ("" if corridor is None else "_corridor_0.3rad")
        out[key] = {}
        for method in METHODS:
            if method == "steepest_projection":
                continue
            sec, plan = timed(
                partial(
                    min_effort_through_keys,
                    model,
                    names,
                    [0.0, 0.5, 1.2],
                    [open_hand, half, fist],
                    limits,
                    method=method,
                    corridor=corridor,
                )
            )
            out[key][method] = row(sec, plan)
    return out


def sample_us(plan: EffortPlan) -> float:
    """Median over 5 batches of one ``sample(t)`` [µs] (the control tick's cost)."""
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for i in range(2000):
            plan.sample(plan.duration * i / 2000)
        times.append((time.perf_counter() - t0) / 2000 * 1e6)
    return statistics.median(times)


def main() -> None:
    report: dict[str, Any] = {
        "host": platform.node(),
        "python": platform.python_version(),
        "targets": {"arm_2s_seconds": 0.5, "hand_gesture_seconds": 1.0},
    }
    report.update(arm_cases())
    report.update(hand_case())
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
