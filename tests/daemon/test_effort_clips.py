"""Clips with minimum-effort in-betweens (``effort: min``), loaded from a rig config.

Luxo's shoulder and elbow nodding through three keys: the same clip with and without
``effort: min``.  Oracles: the keys themselves (the planned clip passes each one), the joints'
limits on a dense grid, and the effort ∫τᵀτ dt recomputed here by inverse dynamics along both
clips (the minimum-effort one is not above the interpolated one).
"""

from __future__ import annotations

import numpy as np
import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.local import inverse_dynamics
from motiond.controllers.motion.trajectory_io import TrajectoryClip
from motiond.daemon.behaviour import home_pose, load_behaviour
from motiond.daemon.rig_loader import load_rig
from motiond.daemon.service import ClipPlay
from tests.daemon.rig_support import CONFIGS, start

CLIP = """
  sway:
    clip: sway
    joints: [shoulder, elbow]
    angle_unit: deg
    interpolation: min_jerk
    EFFORT
    keys:
      - pose: {shoulder: 20, elbow: 50}
      - after: 1.0 s
        pose: {shoulder: -10, elbow: 20}
      - after: 1.2 s
        pose: {shoulder: 20, elbow: 50}
"""


def _rig_text(effort: str) -> str:
    text = (CONFIGS / "luxo.yaml").read_text()
    clips = CLIP.replace("EFFORT", effort)
    marker = "clips:\n"
    assert text.count(marker) == 1
    return text.replace(marker, marker + clips.lstrip("\n"), 1)


def _effort(rig_text: str) -> tuple[float, object]:
    rig = load_rig(rig_text, "luxo.yaml")
    behaviour = load_behaviour(rig)
    clip = behaviour.clips["sway"]
    model = behaviour.model
    assert model is not None
    base = home_pose(rig, model)
    t = np.linspace(0.0, clip.duration, 2001)
    q, qd, qdd = clip.sample_grid(t)
    Q = np.tile(base, (t.size, 1))
    QD = np.zeros_like(Q)
    QDD = np.zeros_like(Q)
    dof = [model.dof_index(n) for n in clip.joint_names]
    Q[:, dof], QD[:, dof], QDD[:, dof] = q, qd, qdd
    tau = inverse_dynamics(model, Q, QD, QDD)[:, dof]
    return float(np.trapezoid(np.sum(tau**2, axis=1), t)), clip


def test_minimum_effort_in_betweens_pass_the_keys_and_spend_less() -> None:
    e_min, clip = _effort(_rig_text("effort: min"))
    e_jerk, plain = _effort(_rig_text(""))
    assert isinstance(clip, TrajectoryClip)
    times = np.array([0.0, 1.0, 2.2])
    keys = np.radians([[20.0, 50.0], [-10.0, 20.0], [20.0, 50.0]])
    np.testing.assert_allclose(clip.sample_grid(times)[0], keys, atol=1e-9)
    assert clip.duration == pytest.approx(2.2)
    assert e_min <= e_jerk * (1 + 1e-3)
    assert e_min < e_jerk  # it is a different motion, and a cheaper one
    # within the joints' limits on a dense grid
    rig = load_rig(_rig_text("effort: min"), "luxo.yaml")
    t = np.linspace(0.0, clip.duration, 4001)
    q, qd, qdd = clip.sample_grid(t)
    for k, n in enumerate(clip.joint_names):
        j = rig.joints[n]
        assert np.all(q[:, k] >= j.soft_lower - 1e-9)
        assert np.all(q[:, k] <= j.soft_upper + 1e-9)
        assert np.max(np.abs(qd[:, k])) <= j.limits.velocity * (1 + 1e-6)
        assert np.max(np.abs(qdd[:, k])) <= j.limits.acceleration * (1 + 1e-6)
    del plain


def test_a_minimum_effort_clip_plays_through_the_loop() -> None:
    run = start(load_rig(_rig_text("effort: min"), "luxo.yaml"))
    run.loop.attach_behaviour(load_behaviour(run.rig))
    assert run.send(ClipPlay("sway")).accepted
    clip = run.loop.behaviour.clips["sway"]
    run.run_for(clip.duration + 1.0)
    s = run.loop.state
    assert not s.active
    end = clip.sample(clip.duration)[0]
    for n, q in zip(clip.joint_names, end, strict=True):
        assert s.ref[s.index[n]] == pytest.approx(q, abs=1e-9)


def test_effort_takes_only_min_and_only_joint_keys() -> None:
    with pytest.raises(ConfigError, match=r"luxo.yaml:\d+: clips.sway.effort: must be min"):
        load_behaviour(load_rig(_rig_text("effort: max"), "luxo.yaml"))
    cartesian = _rig_text("effort: min").replace(
        "        pose: {shoulder: -10, elbow: 20}", "        frames: {head: {shift: [0, 0, 10 mm]}}"
    )
    with pytest.raises(ConfigError, match=r"effort: min plans the in-betweens of joint keys"):
        load_behaviour(load_rig(cartesian, "luxo.yaml"))
