"""Benchmark: keys of a taught motion (controllers/motion/keyframes.simplify), as the planner's
worker computes them after ``POST /v1/teach/stop``.

Records of three Luxo-like joints (sums of ``1 − cos`` harmonics, at rest at both ends) of 10 s
and 60 s at 50 Hz, simplified at 0.2°, 1° and 3° with the default cubic interpolation and with
pchip: seconds of CPU per simplification (best of 3), keys, and the largest deviation measured.
The planner's time limit per job is 10 s (daemon/planner.py).

Prints JSON.  Run: ``python tests/bench/bench_keyframes.py`` (about a minute).
"""

from __future__ import annotations

import json
import math
import platform
import time

import numpy as np

from motiond.controllers.motion import JointLimits
from motiond.controllers.motion.keyframes import simplify

NAMES = ("base_yaw", "shoulder", "elbow")
LIMITS = JointLimits.build(NAMES, [-2.5, -1.0, -0.2], [2.5, 1.6, 2.4], 6.0, 60.0)


def _record(seconds: float, rate: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(round(seconds * rate) + 1) / rate
    w = 2.0 * math.pi / seconds
    q = np.stack(
        [
            0.25 * (1 - np.cos(3 * w * t)),
            0.25 * (1 - np.cos(2 * w * t)) + 0.25 * (1 - np.cos(3 * w * t)) + 0.2,
            0.2 * (1 - np.cos(2 * w * t)) + 0.8,
        ],
        axis=1,
    )
    return t, q


def main() -> None:
    rows = []
    for seconds in (10.0, 60.0):
        t, q = _record(seconds, 50.0)
        for kind in ("cubic", "pchip"):
            for tol_deg in (0.2, 1.0, 3.0):
                best = math.inf
                for _ in range(3):
                    start = time.process_time()
                    keys = simplify(NAMES, t, q, math.radians(tol_deg), limits=LIMITS,
                                    interpolation=kind)  # fmt: skip
                    best = min(best, time.process_time() - start)
                worst = float(keys.max_deviation.max())
                rows.append(
                    {
                        "seconds": seconds,
                        "rate_hz": 50.0,
                        "samples": keys.samples,
                        "interpolation": kind,
                        "tolerance_deg": tol_deg,
                        "keys": keys.keys,
                        "max_deviation_deg": round(math.degrees(worst), 4),
                        "cpu_s": round(best, 4),
                    }
                )
    print(json.dumps({"python": platform.python_version(), "simplify": rows}, indent=1))


if __name__ == "__main__":
    main()
