"""Benchmark of IK under joint limits (issue 15 point 3): success, ms and iterations per solve.

Run: ``python tests/bench/bench_ik.py [--targets N] [--quick]``; prints JSON.

Per case: random reachable targets (forward kinematics of configurations drawn uniformly within
the limits, seeded), solved with no warm start (``q0=None``), from a fixed start and from
random starts within the limits, with restarts; every claimed success is re-checked by
forward kinematics (position, rotation angle, limits) and a wrong claim is counted
(``wrong_claims``, must be 0).  Figures: success %,
median / p95 wall-clock ms and median CPU ms per solve (restarts included), median / mean / p95
iterations (the load-independent figure), mean attempts.  The machine is shared: compare CPU
times and iterations, and look at ``calibration`` (per-call costs now) first.

Targets (issue 15, this machine kind): Panda-like arm (7R, Franka's asymmetric limits), full
pose, 2000 targets: ≥ 99.5 % within a median ≤ 1 ms; no regression on the L-3, Luxo, the hand
and the 7-DOF arm of ``bench_local.py``.

Runs against an older tree too (``PYTHONPATH=<old checkout> python tests/bench/bench_ik.py``
for the "before" figures): without ``examples.panda_like_arm`` the same arm is built here.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from motiond.controllers.local import (
    FrameTask,
    IKOptions,
    Joint,
    JointLimits,
    KinematicModel,
    Placement,
    forward_kinematics,
    frame_pose,
    solve_ik,
)
from motiond.controllers.local import examples as ex
from motiond.controllers.local.frames import log_so3, translation
from motiond.controllers.local.joint import Frame

PANDA_LIMITS = (
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
)


def panda() -> KinematicModel:
    """``examples.panda_like_arm`` where it exists; else the same geometry and limits."""
    make = getattr(ex, "panda_like_arm", None)
    if callable(make):
        model: KinematicModel = make()
        return model
    rows = [
        (0.0, 0.0, 0.333),
        (0.0, -math.pi / 2, 0.0),
        (0.0, math.pi / 2, 0.316),
        (0.0825, math.pi / 2, 0.0),
        (-0.0825, -math.pi / 2, 0.384),
        (0.0, math.pi / 2, 0.0),
        (0.088, math.pi / 2, 0.0),
    ]
    joints = [
        Joint(
            f"j{i + 1}",
            placement=Placement.modified_dh(a, alpha, d, 0.0),
            parent=f"j{i}" if i else None,
            limits=JointLimits(lo, hi),
        )
        for i, ((a, alpha, d), (lo, hi)) in enumerate(zip(rows, PANDA_LIMITS, strict=True))
    ]
    return KinematicModel(joints, [Frame("flange", "j7", translation(0.0, 0.0, 0.107))])


def calibration(repeat: int) -> dict[str, float]:
    """This machine's per-call costs now (as in ``bench_local.py``): a Python float
    multiply-add, one numpy ufunc on 3-vectors."""
    a = np.ones(3)

    def float_ops() -> float:
        y = 1.5
        for _ in range(100):
            y = y * 0.5 + 1.5
        return y

    def median_ns(fn: Callable[[], object]) -> float:
        samples = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            samples.append(time.perf_counter() - t0)
        return statistics.median(samples) * 1e9

    return {
        "python_float_multiply_add_ns": median_ns(float_ops) / 100,
        "numpy_add_3_ns": median_ns(lambda: np.add(a, a)),
    }


def _box(model: KinematicModel) -> tuple[Any, Any]:
    lo = np.where(np.isfinite(model.lower), model.lower, -math.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, math.pi)
    return lo, hi


def run_case(
    model: KinematicModel,
    frames: list[str],
    pose: bool,
    start: Callable[[np.random.Generator], Any],
    options: IKOptions,
    targets: int,
    seed: int,
) -> dict[str, float]:
    """Solve ``targets`` random reachable targets; figures per solve."""
    rng = np.random.default_rng(seed)
    lo, hi = _box(model)
    ok = wrong = 0
    wall: list[float] = []
    cpu: list[float] = []
    iters: list[int] = []
    attempts: list[int] = []
    locked = [model.dof_index(name) for name in options.locked]
    for _ in range(targets):
        q_true = rng.uniform(lo, hi)
        q0 = start(rng)
        if q0 is not None:
            q_true[locked] = q0[locked]  # reachable with the locked joints where they start
        kin = forward_kinematics(model, q_true)
        goals = [frame_pose(model, kin, f) for f in frames]
        if pose:
            tasks = [FrameTask.pose(f, T) for f, T in zip(frames, goals, strict=True)]
        else:
            tasks = [FrameTask.position(f, T[:3, 3]) for f, T in zip(frames, goals, strict=True)]
        c0, t0 = time.thread_time(), time.perf_counter()
        res = solve_ik(model, tasks, q0, options)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        iters.append(res.iterations)
        attempts.append(res.attempts)
        if res.success:
            ok += 1
            got = forward_kinematics(model, res.q)
            good = model.within_limits(res.q)
            for f, T in zip(frames, goals, strict=True):
                P = frame_pose(model, got, f)
                good &= bool(
                    np.linalg.norm(P[:3, 3] - T[:3, 3]) <= options.position_tolerance * 1.0001
                )
                if pose:
                    angle = float(np.linalg.norm(log_so3(T[:3, :3] @ P[:3, :3].T)))
                    good &= angle <= options.orientation_tolerance * 1.0001
            wrong += not good
    return {
        "targets": targets,
        "success_percent": 100.0 * ok / targets,
        "wrong_claims": wrong,
        "median_ms": statistics.median(wall) * 1e3,
        "p95_ms": float(np.percentile(wall, 95)) * 1e3,
        "median_cpu_ms": statistics.median(cpu) * 1e3,
        "p95_cpu_ms": float(np.percentile(cpu, 95)) * 1e3,
        "median_iterations": float(statistics.median(iters)),
        "mean_iterations": float(np.mean(iters)),
        "p95_iterations": float(np.percentile(iters, 95)),
        "mean_attempts": float(np.mean(attempts)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--targets", type=int, default=2000, help="Panda-like arm targets")
    parser.add_argument("--others", type=int, default=500, help="targets of the other models")
    parser.add_argument("--quick", action="store_true", help="200 and 50 targets")
    args = parser.parse_args()
    n_panda, n_other = (200, 50) if args.quick else (args.targets, args.others)

    arm, l3, lamp, hd, seven = panda(), ex.motoman_l3(), ex.luxo(), ex.hand(), ex.seven_dof_arm()

    def middle(model: KinematicModel) -> Callable[[np.random.Generator], Any]:
        lo, hi = _box(model)
        return lambda rng: 0.5 * (lo + hi)

    def zero(model: KinematicModel) -> Callable[[np.random.Generator], Any]:
        return lambda rng: np.zeros(model.n)

    def cold(model: KinematicModel) -> Callable[[np.random.Generator], Any]:
        return lambda rng: None  # no warm start: the solver picks (before: zeros, clamped)

    def random(model: KinematicModel) -> Callable[[np.random.Generator], Any]:
        lo, hi = _box(model)
        return lambda rng: rng.uniform(lo, hi)

    luxo_locked = IKOptions(restarts=10, locked=("base_x", "base_y", "base_z"))
    tips = [f"{f}_tip" for f in ex.HAND_FINGERS]
    cases: dict[str, tuple[KinematicModel, list[str], bool, IKOptions, int]] = {
        "panda_like_full_pose": (arm, ["flange"], True, IKOptions(restarts=25), n_panda),
        "seven_dof_full_pose": (seven, ["tool"], True, IKOptions(restarts=25), n_other),
        "motoman_l3_full_pose": (l3, ["tool"], True, IKOptions(restarts=25), n_other),
        "luxo_head_position_base_locked": (lamp, ["head"], False, luxo_locked, n_other),
        "hand_five_tips": (hd, tips, False, IKOptions(restarts=10), n_other),
    }
    starts = {
        "panda_like_full_pose": {"cold": cold, "from_middle": middle, "from_random": random},
        "seven_dof_full_pose": {"cold": cold, "from_zero": zero, "from_random": random},
        "motoman_l3_full_pose": {"cold": cold, "from_zero": zero, "from_random": random},
        "luxo_head_position_base_locked": {"from_zero": zero},
        "hand_five_tips": {"cold": cold, "from_zero": zero, "from_random": random},
    }
    out: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]},
        "calibration": calibration(200 if args.quick else 1000),
        "ik": {},
    }
    for name, (model, frames, pose, options, count) in cases.items():
        out["ik"][name] = {
            label: run_case(model, frames, pose, make(model), options, count, seed=2)
            for label, make in starts[name].items()
        }
    out["machine"]["load_avg_1min_after"] = os.getloadavg()[0]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
