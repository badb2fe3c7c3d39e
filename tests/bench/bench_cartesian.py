"""Benchmark: planning a Cartesian clip (AUTO_GEN: IK at every sample, the dense spline and its
exact limit check), in milliseconds of planning per second of motion.

Two clips on the bundled rigs' kinematics and limits:

* **luxo_jump_like** — Luxo crouches, springs up with its virtual base rising 50 mm and the
  head rising 60 mm, lands and settles (the head's path keyed in space, the head joint and
  base_z in joints; 2.6 s).  Target ≤ 50 ms per second of motion;
* **hand_gesture** — the hand's five fingertips from a relaxed curl to a grip and back, on a
  cubic spline in space through keys every 0.25 s from the forward kinematics of the
  fingers curled 15° → 45° → 15°, the distal joints keyed in joint space (2 s, 20 joints,
  5 tasks solved together).  Target ≤ 200 ms per second of motion.

Prints JSON: per clip the samples, the IK solves and iterations (deterministic), the planning
time (median and best of 5), the time per second of motion and whether it meets its target
(on the median).  Run: ``python tests/bench/bench_cartesian.py``.
"""

from __future__ import annotations

import json
import math
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from motiond.controllers.local import IKResult, forward_kinematics, frame_pose
from motiond.controllers.motion import cartesian
from motiond.controllers.motion.clip_format import load_clip_text
from motiond.daemon.behaviour import home_pose, joint_limits, load_behaviour
from motiond.daemon.rig_loader import load_rig_file

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

LUXO_JUMP = """
clip: jump_like
joints: [base_z, base_yaw, shoulder, elbow, head]
angle_unit: deg
keys:
  - pose: {base_z: 0, base_yaw: 0, shoulder: 20, elbow: 50, head: -30}
  - after: 0.6 s                                   # crouch
    frames: {head: {shift: [0, 0, -30 mm]}}
    pose: {head: -50}
  - after: 0.4 s                                   # spring: the base leaves the desk
    frames: {head: {shift: [10 mm, 0, 90 mm]}}
    pose: {base_z: 50 mm, head: 0}
  - after: 0.5 s                                   # land
    frames: {head: {shift: [-10 mm, 0, -80 mm]}}
    pose: {base_z: 0, head: -45}
  - after: 1.1 s                                   # settle
    frames: {head: {position: [0.192257, 0, 0.222257]}}
    pose: {head: -30}
"""

FINGERS = ("thumb", "index", "middle", "ring", "little")
PARTS = ("abduction", "proximal", "middle", "distal")


def _tips(tips: dict[str, list[float]]) -> str:
    return ", ".join(
        f"{f}_tip: {{position: [{x:.6f}, {y:.6f}, {z:.6f}]}}" for f, (x, y, z) in tips.items()
    )


def hand_clip(start: dict[str, float], keys: list[tuple[dict[str, list[float]], float]]) -> str:
    """From the ``start`` joint pose [rad] through fingertip keys [m] 0.25 s apart, on a cubic
    spline in space; each key also gives the distal joints (``flex`` [deg]), which take the
    finger's one redundant degree of freedom, so the IK solves abduction, proximal and middle
    for the tip."""
    joints = [f"{f}_{p}" for f in FINGERS for p in PARTS]
    pose = ", ".join(f"{j}: {math.degrees(start[j]):.4f}" for j in joints)
    lines = []
    for tips, flex in keys:
        distal = ", ".join(f"{f}_distal: {flex:.4f}" for f in FINGERS)
        lines.append(f"  - after: 0.25 s\n    frames: {{{_tips(tips)}}}\n    pose: {{{distal}}}\n")
    return f"""
clip: grip
joints: [{", ".join(joints)}]
angle_unit: deg
interpolation: cubic
keys:
  - pose: {{{pose}}}
{"".join(lines)}"""


def timed(fn: Callable[[], object], repeats: int = 5) -> tuple[float, float, int, int]:
    """Median and best wall time [s] of ``fn()`` over ``repeats`` runs (after one warm-up),
    and the IK solves and iterations of one run (deterministic: the figure to compare on a
    loaded host)."""
    count = [0, 0]
    space = vars(cartesian)  # the planner's own name for the solver, counted for one run
    solve: Callable[..., IKResult] = space["solve_ik"]

    def counted(*args: Any, **kwargs: Any) -> IKResult:
        r = solve(*args, **kwargs)
        count[0] += 1
        count[1] += r.iterations
        return r

    space["solve_ik"] = counted
    try:
        fn()
    finally:
        space["solve_ik"] = solve
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(np.min(times)), count[0], count[1]


def bench_luxo() -> dict[str, object]:
    rig = load_rig_file(CONFIGS / "luxo.yaml")
    model = load_behaviour(rig).model
    assert model is not None
    limits, base = joint_limits(rig), home_pose(rig, model)
    clip = load_clip_text(LUXO_JUMP, "jump_like.yaml", limits, model=model, base=base)
    timing = timed(
        lambda: load_clip_text(LUXO_JUMP, "jump_like.yaml", limits, model=model, base=base)
    )
    return _row(clip.duration, clip.times.size, timing, 0.050)


def bench_hand() -> dict[str, object]:
    rig = load_rig_file(CONFIGS / "hand.yaml")
    model = load_behaviour(rig).model
    assert model is not None
    limits, base = joint_limits(rig), home_pose(rig, model)
    names = [(f, p) for f in FINGERS for p in PARTS]

    def curl(flex: float) -> dict[str, float]:  # [deg] each flexion; abduction a tenth
        return {f"{f}_{p}": math.radians(flex / 10 if p == "abduction" else flex) for f, p in names}

    relaxed = curl(15.0)

    def tips_at(pose: dict[str, float]) -> dict[str, list[float]]:
        q = base.copy()
        for name, x in pose.items():
            q[model.dof_index(name)] = x
        kin = forward_kinematics(model, q)
        return {f: frame_pose(model, kin, f"{f}_tip")[:3, 3].tolist() for f in FINGERS}

    curls = (22.5, 30.0, 37.5, 45.0, 37.5, 30.0, 22.5, 15.0)  # a key every 0.25 s
    text = hand_clip(relaxed, [(tips_at(curl(c)), c) for c in curls])
    clip = load_clip_text(text, "grip.yaml", limits, model=model, base=base)
    timing = timed(lambda: load_clip_text(text, "grip.yaml", limits, model=model, base=base))
    return _row(clip.duration, clip.times.size, timing, 0.200)


def _row(
    duration: float, samples: int, timing: tuple[float, float, int, int], target: float
) -> dict[str, object]:
    median, best, solves, iterations = timing
    per_second = median / duration
    return {
        "duration_s": round(duration, 3),
        "samples": samples,
        "ik_solves": solves,
        "ik_iterations": iterations,
        "plan_ms": round(median * 1e3, 2),
        "plan_ms_best": round(best * 1e3, 2),
        "plan_ms_per_s_of_motion": round(per_second * 1e3, 2),
        "plan_ms_per_s_best": round(best / duration * 1e3, 2),
        "target_ms_per_s": target * 1e3,
        "meets_target": per_second <= target,
    }


def main() -> None:
    result = {
        "benchmark": "cartesian planning (IK per sample, dense spline, limit check)",
        "machine": platform.machine(),
        "python": platform.python_version(),
        "luxo_jump_like": bench_luxo(),
        "hand_gesture": bench_hand(),
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
