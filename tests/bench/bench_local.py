"""Benchmark of local control's core: per-call µs, batch µs/state, IK success and ms.

Run: ``python tests/bench/bench_local.py [--ik-targets N] [--quick]``; prints JSON.
IK figures: wall-clock and this thread's CPU time (the machine is shared: CPU time is the
steadier figure); ``calibration`` gives the machine's per-call costs at the time of the run.
Targets (issue 3, this machine kind, 5-DOF unless named): FK ≤ 20 µs, Jacobian ≤ 20 µs,
RNEA ≤ 40 µs, mass matrix ≤ 80 µs, forward dynamics ≤ 100 µs; batch RNEA ≤ 3 µs/state;
IK 5-DOF full pose 100 % ≤ 0.3 ms; 7-DOF with limits ≥ 99.5 % ≤ 2 ms; hand (five tips)
≥ 99.5 % ≤ 1 ms.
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
    KinematicModel,
    Placement,
    forward_dynamics,
    forward_kinematics,
    frame_jacobian,
    frame_pose,
    frame_poses,
    inverse_dynamics,
    mass_matrix,
    solve_ik,
)
from motiond.controllers.local.examples import HAND_FINGERS, hand, luxo, motoman_l3, seven_dof_arm


def finger() -> KinematicModel:
    """The index finger of the hand as a chain of its own (4R, tip ``index_tip``)."""
    h = hand()
    joints = [j for j in h.joints if j.name.startswith("index")]
    palm = h.frame_offset[h.frame_index("palm")]
    first = joints[0]
    joints[0] = Joint(
        first.name,
        first.kind,
        Placement.from_transform(palm @ first.placement.before),
        inertia=first.inertia,
        limits=first.limits,
    )
    return KinematicModel(
        joints, [f for f in h.extra_frames if f.name == "index_tip"], name="finger"
    )


def median_us(fn: Callable[[], object], repeat: int) -> float:
    fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples) * 1e6


def random_q(model: KinematicModel, rng: np.random.Generator, shape: tuple[int, ...] = ()) -> Any:
    lo = np.where(np.isfinite(model.lower), model.lower, -math.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, math.pi)
    return rng.uniform(lo, hi, (*shape, model.n))


def per_call(model: KinematicModel, frame: str, repeat: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    q, qd, qdd = (random_q(model, rng) for _ in range(3))
    tau = inverse_dynamics(model, q, qd, qdd)
    kin = forward_kinematics(model, q)
    return {
        "dof": model.n,
        "fk_all_frames_us": median_us(
            lambda: frame_poses(model, forward_kinematics(model, q)), repeat
        ),
        "fk_bodies_us": median_us(lambda: forward_kinematics(model, q), repeat),
        "jacobian_us": median_us(lambda: frame_jacobian(model, kin, frame), repeat),
        "fk_plus_jacobian_us": median_us(
            lambda: frame_jacobian(model, forward_kinematics(model, q), frame), repeat
        ),
        "rnea_us": median_us(lambda: inverse_dynamics(model, q, qd, qdd), repeat),
        "mass_matrix_us": median_us(lambda: mass_matrix(model, q), repeat),
        "forward_dynamics_us": median_us(lambda: forward_dynamics(model, q, qd, tau), repeat),
    }


def batch(model: KinematicModel, n: int, repeat: int) -> dict[str, float]:
    rng = np.random.default_rng(1)
    Q, QD, QDD = (random_q(model, rng, (n,)) for _ in range(3))
    tau = inverse_dynamics(model, Q, QD, QDD)
    return {
        "fk_all_frames_us_per_state": median_us(
            lambda: frame_poses(model, forward_kinematics(model, Q)), repeat
        )
        / n,
        "rnea_us_per_state": median_us(lambda: inverse_dynamics(model, Q, QD, QDD), repeat) / n,
        "mass_matrix_us_per_state": median_us(lambda: mass_matrix(model, Q), repeat) / n,
        "forward_dynamics_us_per_state": median_us(
            lambda: forward_dynamics(model, Q, QD, tau), repeat
        )
        / n,
    }


def ik(
    model: KinematicModel,
    tasks_for: Callable[[Any], list[FrameTask]],
    targets: int,
    options: IKOptions,
    from_random: bool,
) -> dict[str, float]:
    rng = np.random.default_rng(2)
    ok, times, cpu, iters = 0, [], [], []
    for _ in range(targets):
        kin = forward_kinematics(model, random_q(model, rng))
        tasks = tasks_for(kin)
        q0 = random_q(model, rng) if from_random else np.zeros(model.n)
        c0, t0 = time.thread_time(), time.perf_counter()
        result = solve_ik(model, tasks, q0, options)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        ok += result.success
        iters.append(result.iterations)
    return {
        "success_percent": 100.0 * ok / targets,
        "median_ms": statistics.median(times) * 1e3,
        "median_cpu_ms": statistics.median(cpu) * 1e3,
        "p95_ms": float(np.percentile(times, 95)) * 1e3,
        "median_iterations": float(statistics.median(iters)),
    }


def calibration(repeat: int) -> dict[str, float]:
    """This machine's per-call costs now (a shared machine's figures move with its load):
    one numpy ufunc on 3-vectors, one 4×4 product, a 5×5 LAPACK solve, a Python float op."""
    a, M = np.ones(3), np.eye(4)
    A, b = np.eye(5) * 2.0, np.ones(5)
    x = 1.5

    def float_ops() -> float:
        y = x
        for _ in range(100):
            y = y * 0.5 + x
        return y

    return {
        "numpy_add_3_ns": median_us(lambda: np.add(a, a), repeat) * 1e3,
        "numpy_matmul_4x4_ns": median_us(lambda: M @ M, repeat) * 1e3,
        "numpy_solve_5x5_us": median_us(lambda: np.linalg.solve(A, b), repeat),
        "python_float_multiply_add_ns": median_us(float_ops, repeat) * 1e3 / 100,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ik-targets", type=int, default=500)
    parser.add_argument("--quick", action="store_true", help="fewer repeats and IK targets")
    args = parser.parse_args()
    repeat = 200 if args.quick else 1000
    targets = 50 if args.quick else args.ik_targets

    models = {
        "luxo": (luxo(), "head"),
        "motoman_l3": (motoman_l3(), "tool"),
        "finger": (finger(), "index_tip"),
        "hand": (hand(), "thumb_tip"),
        "seven_dof_arm": (seven_dof_arm(), "tool"),
    }
    out: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]}}
    out["calibration"] = calibration(repeat)
    out["per_call"] = {name: per_call(m, f, repeat) for name, (m, f) in models.items()}
    out["batch_n1000"] = {
        name: batch(m, 1000, 5 if args.quick else 20) for name, (m, f) in models.items()
    }

    def pose(model: KinematicModel, frame: str) -> Callable[[Any], list[FrameTask]]:
        return lambda kin: [FrameTask.pose(frame, frame_pose(model, kin, frame))]

    def position(model: KinematicModel, frames: list[str]) -> Callable[[Any], list[FrameTask]]:
        return lambda kin: [FrameTask.position(f, frame_pose(model, kin, f)[:3, 3]) for f in frames]

    l3, arm, fg, hd = motoman_l3(), seven_dof_arm(), finger(), hand()
    cases = {
        "motoman_l3_full_pose": (l3, pose(l3, "tool"), IKOptions(restarts=25)),
        "finger_position": (fg, position(fg, ["index_tip"]), IKOptions(restarts=10)),
        "hand_five_tips": (
            hd,
            position(hd, [f"{f}_tip" for f in HAND_FINGERS]),
            IKOptions(restarts=10),
        ),
        "seven_dof_full_pose_limits": (arm, pose(arm, "tool"), IKOptions(restarts=25)),
        "motoman_l3_full_pose_thesis_newton": (
            l3,
            pose(l3, "tool"),
            IKOptions(method="newton", restarts=25),
        ),
    }
    out["ik"] = {}
    for name, (model, tasks_for, options) in cases.items():
        out["ik"][name] = {
            "from_zero": ik(model, tasks_for, targets, options, from_random=False),
            "from_random_seed": ik(model, tasks_for, targets, options, from_random=True),
        }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
