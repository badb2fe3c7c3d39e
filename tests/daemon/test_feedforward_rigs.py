"""Feedforward on every bundled rig, and a payload declared in the config: the simulator (the
servos driving the rig's kinematic tree under gravity, stepped time) is the oracle — shaft
angles against the loop's reference, with feedforward on and off.

The figures docs/operations.md quotes are printed (``pytest -s``); the thresholds below sit
well inside the measured gaps, which are deterministic (virtual time, no randomness).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from motiond.daemon.behaviour import load_behaviour, validate_sections
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_loader import load_rig
from tests.daemon.physics_run import FloatArray, rms, round_trip_errors, with_feedforward
from tests.daemon.rig_support import CONFIGS, load

D = math.radians


def _figures(label: str, off: FloatArray, on: FloatArray) -> None:
    print(
        f"\n{label}: RMS {math.degrees(rms(off)):.2f}° off → {math.degrees(rms(on)):.2f}° on; "
        f"peak {math.degrees(float(np.max(np.abs(off)))):.2f}° → "
        f"{math.degrees(float(np.max(np.abs(on)))):.2f}°"
    )


def _with(rig: str, extra: str) -> RigConfig:
    text = (CONFIGS / f"{rig}.yaml").read_text(encoding="utf-8") + extra
    return load_rig(text, f"{rig}.yaml", check_sections=validate_sections)


# A lamp move inside what the XL330 shoulder can lift (≤ 0.35 N·m of gravity on the way; at
# its home pose the bare lamp needs 0.52 N·m, the servo's stall torque).
# (The lower arm 15° → 60° from upright, the forearm folded back over it.)
LUXO_START = {"shoulder": D(15), "elbow": D(-80), "head": 0.0}
LUXO_GOAL = {"shoulder": D(60), "elbow": D(-90), "head": D(-30)}
# On the STS3215s (about 8× the XL330s' stiffness since the STS P/4 scale) a heavier move:
# up to 0.5 N·m at the shoulder.
FEETECH_START = {"shoulder": D(20), "elbow": D(-60), "head": 0.0}
FEETECH_GOAL = {"shoulder": D(80), "elbow": D(30), "head": D(-30)}


def test_feedforward_lowers_luxo_tracking_error() -> None:
    rig = load("luxo")
    assert rig.feedforward.enabled
    off = round_trip_errors(with_feedforward(rig, False), LUXO_START, LUXO_GOAL, 1.5)
    on = round_trip_errors(rig, LUXO_START, LUXO_GOAL, 1.5)
    _figures("luxo (XL330) round trip", off, on)
    assert rms(on) < 0.4 * rms(off)  # measured 8.6° → 2.2°
    assert np.max(np.abs(on)) < 0.4 * np.max(np.abs(off))


def test_feedforward_lowers_luxo_feetech_tracking_and_hold_error() -> None:
    rig = load("luxo-feetech")
    assert rig.feedforward.enabled
    off = round_trip_errors(with_feedforward(rig, False), FEETECH_START, FEETECH_GOAL, 1.5)
    on = round_trip_errors(rig, FEETECH_START, FEETECH_GOAL, 1.5)
    _figures("luxo-feetech (STS3215) round trip", off, on)
    # The stiffer servos lag by their motor's back-EMF while moving (no feedforward term for
    # that): the gain is smaller in motion, large at rest — and smaller still since the
    # counterbalance springs carry most of the arm's weight.
    assert rms(on) < 0.95 * rms(off)  # measured 4.05° → 3.77°
    assert np.max(np.abs(on)) < 0.9 * np.max(np.abs(off))  # 5.8° → 5.0°
    rest = round(0.3 * rig.loop.rate)  # the last 0.3 s, settled at the start pose
    hold_off, hold_on = (float(np.mean(np.abs(e[-rest:]))) for e in (off, on))
    print(f"  at rest: mean |error| {math.degrees(hold_off):.2f}° → {math.degrees(hold_on):.2f}°")
    assert hold_on < 0.4 * hold_off  # measured 0.56° → 0.03°


def _hand_poses(rig: RigConfig) -> dict[str, dict[str, float]]:
    return {k: dict(v) for k, v in load_behaviour(rig).poses.items()}


def test_feedforward_lowers_the_hand_tracking_error() -> None:
    rig = load("hand")
    assert rig.feedforward.enabled
    poses = _hand_poses(rig)
    off = round_trip_errors(with_feedforward(rig, False), poses["open"], poses["close"], 1.0)
    on = round_trip_errors(rig, poses["open"], poses["close"], 1.0)
    _figures("hand open → close → open", off, on)
    # A finger's weight needs < 0.5° of offset on an XC330: the gain is small (the error is
    # mostly the servos' lag), but it is there on every measure.
    assert rms(on) < rms(off)  # measured 19.72° → 19.44°
    assert np.max(np.abs(on)) < np.max(np.abs(off))  # 8.93° → 8.64°


def test_the_hand_holding_a_configured_object_tracks_better_with_feedforward() -> None:
    rig = _with("hand", "payload: {frame: index_tip, mass: 50 g}\n")  # a 50 g object
    poses = _hand_poses(rig)
    index = [n for n in poses["point"] if n.startswith("index_")]
    start = {n: poses["open"][n] for n in index}
    goal = {n: poses["close"][n] for n in index}  # the index finger closes on its load
    off = round_trip_errors(with_feedforward(rig, False), start, goal, 1.0)
    on = round_trip_errors(rig, start, goal, 1.0)
    _figures("hand, 50 g at the index tip, index close → open", off, on)
    assert rms(on) < rms(off)  # in motion the lag dominates: measured 9.06° → 8.80°
    assert np.max(np.abs(on)) < np.max(np.abs(off))  # 9.84° → 8.96°
    rest = round(0.3 * rig.loop.rate)  # settled back open, the object's weight on the finger
    hold_off, hold_on = (float(np.mean(np.abs(e[-rest:]))) for e in (off, on))
    print(f"  at rest: mean |error| {math.degrees(hold_off):.2f}° → {math.degrees(hold_on):.2f}°")
    assert hold_on < 0.3 * hold_off  # measured 0.57° → 0.09°


ARM_PAYLOAD = "payload: {frame: tool, mass: 300 g, com: [0, 0, 10 mm], box: [0.04, 0.04, 0.04]}\n"
ARM_HOME = {"shoulder": 0.0, "elbow": 0.0, "wrist_pitch": 0.0}
ARM_GOAL = {"shoulder": -0.2, "elbow": 1.2, "wrist_pitch": -0.6}


@pytest.fixture(scope="module")
def arm_runs() -> dict[str, FloatArray]:
    """The arm carrying 300 g at the tool (in the simulator every time), with the payload in
    its config and feedforward on / off, and with the payload omitted from the config."""
    loaded = _with("arm", ARM_PAYLOAD)
    plant = load_behaviour(loaded).model  # the simulated rig: the arm and its payload
    bare = _with("arm", "")
    assert loaded.payloads
    assert not bare.payloads
    return {
        name: round_trip_errors(cfg, ARM_HOME, ARM_GOAL, 1.5, plant)
        for name, cfg in (
            ("configured", loaded),
            ("off", with_feedforward(loaded, False)),
            ("omitted", bare),
        )
    }


def test_a_configured_payload_tracks_better_than_no_feedforward(
    arm_runs: dict[str, FloatArray],
) -> None:
    _figures("arm, 300 g at the tool, in the config", arm_runs["off"], arm_runs["configured"])
    assert rms(arm_runs["configured"]) < 0.5 * rms(arm_runs["off"])  # measured 14.8° → 5.9°


def test_a_configured_payload_tracks_better_than_one_left_out_of_the_config(
    arm_runs: dict[str, FloatArray],
) -> None:
    configured, omitted = rms(arm_runs["configured"]), rms(arm_runs["omitted"])
    print(
        f"\narm, 300 g at the tool: RMS {math.degrees(omitted):.2f}° with the payload left out "
        f"of the config → {math.degrees(configured):.2f}° with it declared"
    )
    assert configured < 0.75 * omitted  # measured 9.6° → 5.9°
    assert omitted < rms(arm_runs["off"])  # the arm's own weight is still fed forward
