"""Benchmark: the thesis' clips on the bundled rigs (issue 14).

* **planning** — each clip as the daemon loads it (``load_clip_text`` with the rig's limits,
  kinematics and home pose: for a Cartesian clip the IK at every sample, the dense spline and
  its exact limit check), in milliseconds of planning per second of motion, median and best
  of 5 after a warm-up, with the IK solves and iterations of one run (deterministic: the
  figure to compare on a loaded host).  Targets: ≤ 50 ms/s for Luxo's jump, ≤ 200 ms/s for a
  hand gesture.
* **the arm's tool path error** — the line and the circle played by the arm's network on the
  simulated arm (real drivers, rig physics, virtual time: ``tests/daemon/
  test_thesis_clips_play.py``), the forward kinematics of the simulated shafts against the
  plan's, RMS and max [mm], with the feedforward on (as configs/arm.yaml ships) and off.
* **okay by minimum effort** — the hand's okay gesture is a minimum-jerk joint interpolation
  (the clip format has no minimum-effort interpolation); what the minimum-effort planner
  (``controllers/planning/effort.py``) would make of the same initial and final configurations
  in the same 1.6 s: its effort against the min-jerk move's, and its planning time.

Prints JSON.  Run: ``python tests/bench/bench_thesis_clips.py`` (``--no-play`` skips the
simulated runs, ~1 min).
"""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from motiond.controllers.motion import cartesian
from motiond.controllers.motion.clip import KeyframeClip
from motiond.controllers.motion.clip_format import builtin_clip_text, load_clip_text
from motiond.controllers.planning.effort import plan_min_effort
from motiond.daemon.behaviour import home_pose, joint_limits, load_behaviour
from motiond.daemon.rig_loader import load_rig_file
from tests.bench.bench_cartesian import timed
from tests.daemon.test_thesis_clips_play import CASES, run_case, tool_path_error

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

CLIPS = {
    "luxo": ("jump", "walking", "shy"),
    "luxo-feetech": ("jump", "walking", "shy"),
    "hand": ("okay", "h_loose"),
    "arm": ("line", "circle", "pick"),
}
TARGETS = {"jump": 0.050, "okay": 0.200, "h_loose": 0.200}
"""[s of planning per s of motion] the issue's targets."""


def bench_planning() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for rig_name, names in CLIPS.items():
        rig = load_rig_file(CONFIGS / f"{rig_name}.yaml")
        model = load_behaviour(rig).model
        assert model is not None
        limits, base = joint_limits(rig), home_pose(rig, model)
        for name in names:
            text, file = builtin_clip_text(name)

            def plan(text: str = text, file: str = file) -> KeyframeClip:
                return load_clip_text(text, file, limits, model=model, base=base)  # noqa: B023

            clip = plan()
            duration = float(clip.duration)
            median, best, solves, iterations = timed(plan)
            row: dict[str, Any] = {
                "duration_s": round(duration, 3),
                "cartesian": isinstance(clip, cartesian.PlannedClip),
                "ik_solves": solves,
                "ik_iterations": iterations,
                "plan_ms": round(median * 1e3, 2),
                "plan_ms_per_s_of_motion": round(median / duration * 1e3, 2),
                "plan_ms_per_s_best": round(best / duration * 1e3, 2),
            }
            if name in TARGETS:
                row["target_ms_per_s"] = TARGETS[name] * 1e3
                row["meets_target"] = median / duration <= TARGETS[name]
            out[f"{rig_name}/{name}"] = row
    return out


def bench_path_error() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in ("line", "circle"):
        case = next(c for c in CASES if c.rig == "arm" and c.event == name)
        row = {}
        for feedforward in (True, False):
            p, clip, rec = run_case(case, feedforward)
            error = tool_path_error(p, clip, rec)
            row["feedforward_on" if feedforward else "feedforward_off"] = {
                "rms_mm": round(float(np.sqrt(np.mean(error**2))) * 1e3, 3),
                "max_mm": round(float(error.max()) * 1e3, 3),
                "joint_tracking_max_deg": round(float(np.degrees(rec.tracking().max())), 3),
            }
        out[name] = row
    return out


def bench_okay_min_effort() -> dict[str, Any]:
    rig = load_rig_file(CONFIGS / "hand.yaml")
    b = load_behaviour(rig)
    assert b.model is not None
    clip = b.clips["okay"]
    names = clip.joint_names
    q0, q1 = clip.sample(0.0)[0], clip.sample(clip.duration)[0]
    limits = joint_limits(rig)
    t0 = time.perf_counter()
    plan = plan_min_effort(
        b.model, names, q0, q1, limits, duration=clip.duration, base=home_pose(rig, b.model)
    )
    elapsed = time.perf_counter() - t0
    return {
        "duration_s": clip.duration,
        "plan_ms": round(elapsed * 1e3, 1),
        "method": plan.method,
        "iterations": plan.iterations,
        "converged": plan.converged,
        "effort_min_jerk": plan.min_jerk.cost,
        "effort_min_effort": plan.figures.cost,
        "saving": round(plan.saving, 4),
        "peak_torque_min_jerk_Nm": round(float(np.max(plan.min_jerk.peak)), 5),
        "peak_torque_min_effort_Nm": round(float(np.max(plan.figures.peak)), 5),
    }


def main() -> None:
    result: dict[str, Any] = {
        "benchmark": "the thesis' clips: planning, the arm's tool path error, okay by min effort",
        "machine": platform.machine(),
        "python": platform.python_version(),
        "planning": bench_planning(),
        "okay_min_effort": bench_okay_min_effort(),
    }
    if "--no-play" not in sys.argv:
        result["arm_tool_path_error"] = bench_path_error()
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
