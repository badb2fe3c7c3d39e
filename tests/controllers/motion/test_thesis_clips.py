"""The thesis' behaviours as clips (issue 14, points 3–6): Luxo's JUMP, WALKING and SHY, the
hand's OKAY and H_LOOSE, the L-3's line, circle and pick-and-place — as the bundled rigs load
them.

Oracles:

* the clip files read again here with a plain YAML parser and their keys turned into the path
  they state (absolute ``position``, ``shift`` from the previous key, held otherwise; between
  keys the closed-form minimum-jerk line ``p0 + (p1 − p0)·(10τ³ − 15τ⁴ + 6τ⁵)``, or, for a run
  of ``cubic`` keys, scipy's clamped cubic spline through them at rest at the run's ends);
* the forward kinematics of the planned joints by the thesis' chains written out as products
  of transforms (:mod:`tests.controllers.motion.thesis_chains`), checked first against the
  rigs' own kinematic models;
* the load-time feasibility check (:func:`motiond.daemon.feasibility.findings`, the one
  ``motiond check-config`` runs: joint limits and rates, the servos' speed, torque and
  temperature) for every bundled rig, and :func:`check_clip` clip by clip;
* the arm's desk and block from ``configs/arm.yaml``'s ``obstacles:``, and the path planner's
  link capsules (:mod:`motiond.controllers.planning.body`), for where its links go.
"""

from __future__ import annotations

import math
import re
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from scipy.interpolate import CubicSpline

from motiond.controllers.local import forward_kinematics, frame_pose
from motiond.controllers.motion.cartesian import PlannedClip
from motiond.controllers.motion.clip import KeyframeClip
from motiond.controllers.motion.clip_format import builtin_clip_text
from motiond.controllers.motion.feasibility import check_clip
from motiond.controllers.planning.body import body_capsules, worst_clash
from motiond.daemon.behaviour import RigBehaviour, home_pose, load_behaviour
from motiond.daemon.feasibility import findings, joint_drives
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_loader import load_rig_file
from tests.controllers.motion.thesis_chains import FINGERS, PARTS, frames_of, hand_tips

CONFIGS = Path(__file__).resolve().parents[3] / "configs"

RIG_CLIPS = {
    "luxo": ("jump", "walking", "shy"),
    "luxo-feetech": ("jump", "walking", "shy"),
    "hand": ("okay", "h_loose"),
    "arm": ("line", "circle", "pick"),
}
"""The new clips of each bundled rig (as its config's ``clips:`` names them, ``builtin``)."""

CARTESIAN = [(rig, c) for rig, clips in RIG_CLIPS.items() for c in clips if c != "okay"]
"""Every clip keyed in space (okay is keyed in joints: see okay.yaml)."""

VIRTUAL = ("base_x", "base_y", "base_z")
"""Luxo's virtual base translations (prismatic: bare numbers are metres)."""

PATH_TOLERANCE = 1e-6
"""[m] a planned sample's frame from the stated path (the plan's IK solves to 0.1 µm)."""


@cache
def rig_of(name: str) -> tuple[RigConfig, RigBehaviour]:
    rig = load_rig_file(CONFIGS / f"{name}.yaml")
    return rig, load_behaviour(rig)


def model_frames(behaviour: RigBehaviour, q: dict[str, float], frames: list[str]) -> dict[str, Any]:
    model = behaviour.model
    assert model is not None
    full = np.zeros(model.n)
    for name, x in q.items():
        full[model.dof_index(name)] = x
    kin = forward_kinematics(model, full)
    return {f: frame_pose(model, kin, f)[:3, 3] for f in frames}


# ------------------------------------------------------------------ the files read again

_UNITS = {"mm": 1e-3, "m": 1.0, "s": 1.0, "ms": 1e-3}


def quantity(value: object, bare: float = 1.0) -> float:
    """``20 mm`` → 0.02, ``0.5 s`` → 0.5; a bare number × ``bare`` (the file's degrees → rad)."""
    if isinstance(value, (int, float)):
        return float(value) * bare
    m = re.fullmatch(r"\s*(-?[0-9.eE+-]+)\s*(mm|m|s|ms)\s*", str(value))
    assert m, value
    return float(m.group(1)) * _UNITS[m.group(2)]


class StatedPath:
    """What a clip file states: key times, per key the frames' positions and the joints' values.

    Attributes:
        times: key times [s].
        kinds: per segment its interpolation (given on the key it arrives at).
        positions: frame → (keys, 3) the stated position at each key [m].
        joints: per key, joint → value [rad | m] (the first key's pose, carried forward).
        keyed: the joints a later key gives.
    """

    def __init__(self, clip: str, start: dict[str, dict[str, Any]] | None = None) -> None:
        text, _ = builtin_clip_text(clip)
        doc = yaml.safe_load(text)
        deg = math.pi / 180.0 if doc.get("angle_unit") == "deg" else 1.0
        default = doc.get("interpolation", "min_jerk")
        self.times: list[float] = []
        self.kinds: list[str] = []
        self.joints: list[dict[str, float]] = []
        self.keyed: set[str] = set()
        stated: list[dict[str, Any]] = []
        for k, key in enumerate(doc["keys"]):
            t = 0.0 if k == 0 else (
                quantity(key["at"]) if "at" in key else self.times[-1] + quantity(key["after"])
            )  # fmt: skip
            self.times.append(t)
            pose = dict(self.joints[-1]) if k else {}
            for j, v in (key.get("pose") or {}).items():
                pose[j] = quantity(v, 1.0 if j in VIRTUAL else deg)
                if k:
                    self.keyed.add(j)
            self.joints.append(pose)
            if k:
                self.kinds.append(key.get("interpolation", default))
            stated.append(key.get("frames") or {})
        names = sorted({f for s in stated for f in s})
        self.positions: dict[str, Any] = {}
        self.doc = doc
        self._stated = stated
        self._names = names

    def resolve(self, first: dict[str, Any]) -> None:
        """The frames' positions at every key, the first key's being ``first`` (its FK)."""
        for f in self._names:
            P = np.empty((len(self.times), 3))
            P[0] = first[f]
            for k in range(1, len(self.times)):
                s = self._stated[k].get(f) or {}
                if "position" in s:
                    P[k] = [quantity(v) for v in s["position"]]
                elif "shift" in s:
                    P[k] = P[k - 1] + [quantity(v) for v in s["shift"]]
                else:
                    P[k] = P[k - 1]
            self.positions[f] = P

    def sample(self, frame: str, t: np.ndarray) -> np.ndarray:
        """The stated path of ``frame`` at times ``t`` [s]: min-jerk lines, cubic runs."""
        P, T = self.positions[frame], np.array(self.times)
        out = np.empty((t.size, 3))
        seg = np.clip(np.searchsorted(T, t, side="left") - 1, 0, T.size - 2)
        k = 0
        while k < len(self.kinds):
            if self.kinds[k] == "cubic":
                end = k
                while end < len(self.kinds) and self.kinds[end] == "cubic":
                    end += 1
                spline = CubicSpline(T[k : end + 1], P[k : end + 1], bc_type="clamped")
                sel = (seg >= k) & (seg < end)
                out[sel] = spline(t[sel])
                k = end
                continue
            assert self.kinds[k] == "min_jerk", self.kinds[k]
            sel = seg == k
            tau = (t[sel] - T[k]) / (T[k + 1] - T[k])
            s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
            out[sel] = P[k] + (P[k + 1] - P[k]) * s[:, None]
            k += 1
        return out


def full_pose(clip: PlannedClip, model_names: tuple[str, ...], i: int) -> dict[str, float]:
    """Every DOF at sample ``i`` of the plan: the clip's joints (virtual ones too) there, the
    rest at the plan's base."""
    q = {n: float(clip.base[k]) for k, n in enumerate(model_names)}
    tr = clip.trajectory
    for c, n in enumerate(tr.names):
        q[n] = float(tr.positions[i, c])
    return q


# ------------------------------------------------------------------ the tests


@pytest.mark.parametrize("rig", sorted(RIG_CLIPS))
def test_the_oracle_chains_are_the_rigs_kinematics(rig: str) -> None:
    _, b = rig_of(rig)
    assert b.model is not None
    rng = np.random.default_rng(11)
    names = [n for n in b.model.dof_names if n not in VIRTUAL]
    for _ in range(20):
        q = {n: float(rng.uniform(-1.2, 1.2)) for n in names}
        if rig.startswith("luxo"):
            q |= {"base_x": 0.03, "base_y": -0.02, "base_z": 0.05}
        want = frames_of(rig, q)
        got = model_frames(b, q, list(want))
        for f in want:
            np.testing.assert_allclose(want[f], got[f], atol=1e-12, err_msg=f"{rig} {f}")


@pytest.mark.parametrize("rig", sorted(RIG_CLIPS))
def test_every_bundled_rig_passes_the_feasibility_check_with_its_new_clips(rig: str) -> None:
    config, b = rig_of(rig)
    assert set(RIG_CLIPS[rig]) <= set(b.clips)
    assert findings(config, b) == []
    model = b.model
    assert model is not None
    base, drives = home_pose(config, model), joint_drives(config)
    derate = config.safety.temperature_derate
    for name in RIG_CLIPS[rig]:
        clip = b.clips[name]
        assert check_clip(model, drives, clip, base, ("clips", name), derate) == [], name
        # at rest at both ends, as the network's states assume
        for at in (0.0, clip.duration):
            np.testing.assert_allclose(clip.sample(at)[1], 0.0, atol=1e-9)


@pytest.mark.parametrize(("rig", "name"), CARTESIAN)
def test_the_planned_frames_follow_the_stated_path(rig: str, name: str) -> None:
    """At every sample of the plan (the keys among them) the frames, by the oracle chains from
    the planned joints, are on the path the file states; each joint a key gives is there."""
    _, b = rig_of(rig)
    assert b.model is not None
    clip = b.clips[name]
    assert isinstance(clip, PlannedClip)
    stated = StatedPath(name)
    tr = clip.trajectory
    q0 = full_pose(clip, b.model.dof_names, 0)
    stated.resolve(frames_of(rig, q0))
    np.testing.assert_allclose(tr.times[-1], stated.times[-1], atol=1e-12)
    for f in stated.positions:
        want = stated.sample(f, tr.times)
        got = np.array([frames_of(rig, full_pose(clip, b.model.dof_names, i))[f]
                        for i in range(tr.times.size)])  # fmt: skip
        err = np.linalg.norm(got - want, axis=1)
        assert float(err.max()) < PATH_TOLERANCE, (f, float(err.max()), tr.times[err.argmax()])
    for k, t in enumerate(stated.times):
        i = int(np.argmin(np.abs(tr.times - t)))
        assert abs(tr.times[i] - t) < 1e-12  # the keys are samples
        for j in stated.keyed:
            assert tr.positions[i, tr.names.index(j)] == pytest.approx(
                stated.joints[k][j], abs=1e-9
            ), (j, k)


def test_luxo_plans_its_base_but_plays_only_its_servos() -> None:
    """The virtual base translations are in the plan (for the exported poses) and not among
    the joints played; they move as the files say."""
    for rig in ("luxo", "luxo-feetech"):
        _, b = rig_of(rig)
        servos = ("base_yaw", "shoulder", "elbow", "head")
        moves = {"jump": {"base_z": (0.0, 0.05)}, "walking": {"base_x": (0.0, 0.12),
                 "base_z": (0.0, 0.025)}, "shy": {"base_x": (-0.03, 0.0),
                 "base_y": (-0.02, 0.0)}}  # fmt: skip
        for name, ranges in moves.items():
            clip = b.clips[name]
            assert isinstance(clip, PlannedClip)
            assert clip.joint_names == servos
            tr = clip.trajectory
            for j, (lo, hi) in ranges.items():
                col = tr.positions[:, tr.names.index(j)]
                assert float(col.min()) == pytest.approx(lo, abs=1e-9), (name, j)
                assert float(col.max()) == pytest.approx(hi, abs=1e-9), (name, j)
        # walking ends 120 mm along, standing as it started: the same joints as at rest
        walking = b.clips["walking"]
        # (to the IK's tolerance: 0.1 µm at the head, a few µrad in the joints)
        np.testing.assert_allclose(walking.positions[-1], walking.positions[0], atol=1e-5)


def test_okay_ends_with_the_thumb_and_index_pads_touching() -> None:
    """okay.yaml's claim, by the hand's chain: the tip points 14.1 mm apart (the fingers'
    thickness), every joint at least 6° inside its limits; the other fingers not moved."""
    config, b = rig_of("hand")
    clip = b.clips["okay"]
    assert isinstance(clip, KeyframeClip)
    end = dict(zip(clip.joint_names, clip.sample(clip.duration)[0].tolist(), strict=True))
    tips = hand_tips(end)
    gap = float(np.linalg.norm(tips["thumb_tip"] - tips["index_tip"]))
    assert gap == pytest.approx(0.0141, abs=0.0002)
    for name, x in end.items():
        lim = config.joints[name].limits
        assert lim.lower + math.radians(6.0) <= x <= lim.upper - math.radians(6.0), name
    assert set(clip.joint_names) == {f"{f}_{p}" for f in ("thumb", "index") for p in PARTS}


def test_h_loose_ends_at_the_stated_fingertips_with_every_finger_curled() -> None:
    _, b = rig_of("hand")
    clip = b.clips["h_loose"]
    assert isinstance(clip, PlannedClip)
    assert set(clip.joint_names) == {f"{f}_{p}" for f in FINGERS for p in PARTS}
    end = dict(zip(clip.joint_names, clip.sample(clip.duration)[0].tolist(), strict=True))
    flex = {f: sum(end[f"{f}_{p}"] for p in PARTS[1:]) for f in FINGERS}
    # a loose hand: every finger curled, more from the index to the little finger
    assert all(flex[f] > math.radians(30.0) for f in FINGERS)
    assert flex["index"] < flex["middle"] < flex["ring"] < flex["little"]


def test_the_arm_line_is_straight_and_the_circle_round() -> None:
    """The line's drawing segment, by the L-3's chain, is on the straight segment between its
    ends; the circle's run of cubic keys is on the circle to 2 µm over its middle half, 0.04 mm
    from 30° after it starts to 30° before it stops, 0.12 mm everywhere (the clamped spline's
    rest at both ends pulls the first and last 30° in: 0.098 and 0.087 mm, as scipy's)."""
    _, b = rig_of("arm")
    assert b.model is not None
    names = b.model.dof_names
    line = b.clips["line"]
    assert isinstance(line, PlannedClip)
    a, z = np.array([0.16, -0.05, 0.09]), np.array([0.16, 0.05, 0.09])
    tr = line.trajectory
    on = (tr.times >= 1.0) & (tr.times <= 3.0)
    for i in np.flatnonzero(on):
        p = frames_of("arm", full_pose(line, names, int(i)))["tool"]
        u = (p - a) @ (z - a) / float((z - a) @ (z - a))
        assert -1e-5 <= u <= 1 + 1e-5  # 1 µm of the 100 mm line
        assert float(np.linalg.norm(a + u * (z - a) - p)) < PATH_TOLERANCE
    circle = b.clips["circle"]
    assert isinstance(circle, PlannedClip)
    tr = circle.trajectory
    centre, radius = np.array([0.16, 0.0, 0.105]), 0.02
    lean = math.radians(30.0)  # the board's plane: spanned by y and (-sin, 0, cos)
    normal = np.array([math.cos(lean), 0.0, math.sin(lean)])
    t0, step = 0.8, 4.0 / 24  # the run of 24 cubic keys, 15° apart
    worst = np.zeros(24)  # per key interval, the farthest off the circle [m]
    for i in np.flatnonzero((tr.times >= t0) & (tr.times <= t0 + 24 * step)):
        p = frames_of("arm", full_pose(circle, names, int(i)))["tool"]
        d = p - centre
        k = min(int((tr.times[i] - t0) / step), 23)
        out_of_plane = float(d @ normal)
        in_plane = float(np.linalg.norm(d - out_of_plane * normal))
        worst[k] = max(worst[k], math.hypot(in_plane - radius, out_of_plane))
    print("\ncircle, off it per 15° [mm]:", " ".join(f"{w * 1e3:.4f}" for w in worst))
    assert float(worst[6:18].max()) < 2e-6  # the middle half: a clamped spline's interior
    assert float(worst[2:22].max()) < 4e-5  # 30° and more from where it starts and stops
    assert float(worst.max()) < 1.2e-4  # starting from rest and coming to rest


@pytest.mark.parametrize("name", RIG_CLIPS["arm"])
def test_the_arm_programs_keep_clear_of_the_desk_and_the_block(name: str) -> None:
    """Every link the program moves, as the path planner sees it (a 15 mm capsule), keeps
    configs/arm.yaml's obstacles' clearances (the desk's and the block's 10 mm) at every
    sample of the plan."""
    _, b = rig_of("arm")
    model = b.model
    assert model is not None
    assert {o.name for o in b.obstacles} == {"desk", "block"}
    clip = b.clips[name]
    assert isinstance(clip, PlannedClip)
    q = np.array([[full_pose(clip, model.dof_names, i)[n] for n in model.dof_names]
                  for i in range(clip.trajectory.times.size)])  # fmt: skip
    capsules = body_capsules(model, list(clip.joint_names), 0.015)
    clash = worst_clash(model, capsules, b.obstacles, q)
    assert clash is not None
    print(f"\n{name}: least margin {clash.margin * 1e3:.1f} mm ({clash.capsule}, {clash.obstacle})")
    assert clash.margin >= 0.0, clash
