"""The load-time feasibility check against closed forms: a planar chain's gravity torque
``m·g·l·cos q`` summed by hand, a joint spring's ``k·(q − q_rest)``, a pendulum's ``m·l²·q̈``,
the DC motor's torque–speed line, the I²R thermal balance, and for tracked targets the planar
chain's forward kinematics and the distance from a point to its reachable annulus."""

from __future__ import annotations

import math

import numpy as np
import pytest

from motiond.controllers.config_source import load_yaml_text
from motiond.controllers.local import KinematicModel, load_kinematics
from motiond.controllers.motion.clip import KeyframeClip
from motiond.controllers.motion.clip_format import parse_clip
from motiond.controllers.motion.feasibility import (
    DEFAULT_STEP,
    JointDrive,
    ServoRating,
    TrackedTarget,
    check_clip,
    check_goto_limits,
    check_hold,
    check_target,
    solve_target,
)

G = 9.81
M1, L1, C1 = 0.20, 0.15, 0.06  # link 1: mass [kg], length [m], centre of mass [m]
M2, C2 = 0.10, 0.05
K1, REST1 = 0.3, -2.0  # shoulder spring [N·m/rad], its rest [rad]

CHAIN = f"""
kinematics:
  joints:
    j1:
      modified_dh: {{alpha: -1.5707963267948966}}
      inertia: {{mass: {M1}, com: [{C1}, 0, 0]}}
      spring: {{stiffness: {K1}, rest: {REST1}}}
    j2:
      parent: j1
      modified_dh: {{a: {L1}}}
      inertia: {{mass: {M2}, com: [{C2}, 0, 0]}}
"""


def chain() -> KinematicModel:
    """Two point masses on a planar chain whose joints turn about the horizontal (+q lowers)."""
    return load_kinematics(load_yaml_text(CHAIN, "chain.yaml"), name="chain")


def hand_torques(q1: float, q2: float) -> tuple[float, float]:
    """What the servos must give to hold (q1, q2) [N·m], by hand: gravity pulls each point
    mass down with m·g at horizontal distance l·cos(angle) from the joint; the spring helps."""
    g1 = M1 * G * C1 * math.cos(q1) + M2 * G * (L1 * math.cos(q1) + C2 * math.cos(q1 + q2))
    g2 = M2 * G * C2 * math.cos(q1 + q2)
    return -g1 + K1 * (q1 - REST1), -g2


def rating(
    continuous: float, peak: float = 10.0, stall: float = 12.0, speed: float = 50.0
) -> ServoRating:
    return ServoRating(
        model="TEST-1",
        stall_torque=stall,
        peak_torque=peak,
        continuous_torque=continuous,
        no_load_speed=speed,
        torque_constant=0.5,
        resistance=4.0,
        thermal_resistance=10.0,
        ambient=25.0,
        source="test",
    )


def drive(name: str, r: ServoRating, **kw: float) -> JointDrive:
    # rate limits out of the way by default: the clip tests are about the servo's ratings
    args = {"torque_limit": 0.5 * r.peak_torque, "velocity_limit": 50.0,
            "acceleration_limit": 1e3, "lower": -1.5, "upper": 1.5, "gear_ratio": 1.0}  # fmt: skip
    args.update(kw)
    return JointDrive(
        name,
        r,
        args["gear_ratio"],
        args["torque_limit"],
        args["velocity_limit"],
        args["acceleration_limit"],
        args["lower"],
        args["upper"],
    )


@pytest.mark.parametrize("q", [(0.0, 0.0), (0.4, -0.7), (-0.9, 1.2)])
def test_a_pose_is_refused_exactly_when_its_hand_computed_torque_exceeds_the_rating(
    q: tuple[float, float],
) -> None:
    model = chain()
    tau1, tau2 = hand_torques(*q)
    pose = np.array(q)
    for scale, refused in ((1.001, False), (0.999, True)):
        drives = [drive("j1", rating(abs(tau1) * scale)), drive("j2", rating(1.0))]
        found = check_hold(model, drives, pose, ("poses", "p"), "", 1000.0, 0.0)
        assert bool(found) is refused, (scale, found)
        if refused:
            (f,) = found
            assert f.joint == "j1"
            assert f.path == ("poses", "p")
            assert f"j1 needs {abs(tau1):.2f} N·m to hold, TEST-1 gives" in f.problem
    drives = [drive("j1", rating(10.0)), drive("j2", rating(abs(tau2) * 0.999))]
    (f,) = check_hold(model, drives, pose, ("poses", "p"), "", 1000.0, 0.0)
    assert f.joint == "j2"
    assert f"{abs(tau2):.3f} N·m" in f.problem


def test_the_spring_is_part_of_the_holding_torque() -> None:
    model = chain()
    # At q1 = 0 gravity needs −g1; a spring of K1 wound to REST1 gives K1·(0 − REST1) back.
    tau1, _ = hand_torques(0.0, 0.0)
    gravity_only = -(M1 * G * C1 + M2 * G * (L1 + C2))
    assert tau1 == pytest.approx(gravity_only - K1 * REST1)
    drives = [drive("j1", rating(abs(tau1) * 1.01)), drive("j2", rating(1.0))]
    assert abs(gravity_only) > abs(tau1) * 1.01  # without the spring it would not hold
    assert not check_hold(model, drives, np.zeros(2), ("poses", "p"), "", 1000.0, 0.0)


def test_a_hold_within_torque_but_too_warm_is_refused_with_the_i2r_temperature() -> None:
    model = chain()
    tau1, _ = hand_torques(0.3, 0.2)
    r = rating(10.0)
    expected = 25.0 + 10.0 * 4.0 * (abs(tau1) / 0.5) ** 2  # T_amb + R_th·R·(τ/k_t)²
    drives = [drive("j1", r), drive("j2", rating(10.0))]
    derate = expected + 5.0
    (f,) = check_hold(model, drives, np.array([0.3, 0.2]), ("poses", "p"), "", derate, 10.0)
    assert f"warms j1's TEST-1 to {expected:.0f} °C" in f.problem
    assert not check_hold(model, drives, np.array([0.3, 0.2]), ("poses", "p"), "", derate, 4.9)


PENDULUM_M, PENDULUM_L = 0.3, 0.2


def pendulum() -> KinematicModel:
    text = f"""
kinematics:
  joints:
    j1:
      modified_dh: {{alpha: -1.5707963267948966}}
      inertia: {{mass: {PENDULUM_M}, com: [{PENDULUM_L}, 0, 0]}}
"""
    return load_kinematics(load_yaml_text(text, "pendulum.yaml"), name="pendulum")


def swing(duration: float, start: float = 0.0, end: float = 1.2) -> KeyframeClip:
    """``start`` → ``end`` → ``start`` [rad], ``duration`` [s] each way, minimum jerk."""
    text = f"""
clip: swing
joints: [j1]
interpolation: min_jerk
keys:
  - pose: {{j1: {start}}}
  - after: {duration}
    pose: {{j1: {end}}}
  - after: {duration}
    pose: {{j1: {start}}}
"""
    return parse_clip(load_yaml_text(text, "swing.yaml"))


def test_a_clip_beyond_the_servo_is_refused_naming_joint_time_and_figures() -> None:
    model = pendulum()
    clip = swing(0.25)
    t = np.linspace(0.0, clip.duration, math.ceil(clip.duration / DEFAULT_STEP) + 1)
    q, qd, qdd = (a[:, 0] for a in clip.sample_grid(t))
    m, length = PENDULUM_M, PENDULUM_L
    need = np.abs(m * length**2 * qdd - m * G * length * np.cos(q))  # I·q̈ − m·g·l·cos q
    stall, omega0, peak = 1.0, 20.0, 0.8
    avail = np.clip(stall * (1.0 - np.abs(qd) / omega0), 0.0, peak)
    worst = int(np.argmax(need - avail))
    assert need[worst] > avail[worst]  # the oracle says this clip is too much
    r = rating(10.0, peak=peak, stall=stall, speed=omega0)
    found = check_clip(model, [drive("j1", r)], clip, np.zeros(1), ("clips", "swing"), 1e3)
    (f,) = found
    assert f.joint == "j1"
    assert f.path == ("clips", "swing")
    assert f.time == pytest.approx(t[worst])
    assert f"at t = {t[worst]:.2f} s j1 needs {need[worst]:.2f} N·m" in f.problem
    assert f"TEST-1 gives {avail[worst]:.2f} N·m there" in f.problem
    # Twice as slow, the same clip fits (quarter of the acceleration, half the speed).
    slow = swing(0.5)
    assert not check_clip(model, [drive("j1", r)], slow, np.zeros(1), ("clips", "s"), 1e3)


def test_a_clip_faster_than_the_no_load_speed_is_refused() -> None:
    model = pendulum()
    clip = swing(0.25)
    top = float(np.max(np.abs(clip.sample_grid(np.linspace(0, clip.duration, 501))[1])))
    r = rating(10.0, speed=0.9 * top)
    (f,) = check_clip(model, [drive("j1", r)], clip, np.zeros(1), ("clips", "swing"), 1e3)
    assert "faster than TEST-1's no-load speed" in f.problem
    assert f.time is not None


def test_a_cycled_clip_is_held_to_its_rms_torque() -> None:
    model = pendulum()
    clip = swing(1.0, start=1.2, end=0.0)  # from hanging low up to horizontal and back
    t = np.linspace(0.0, clip.duration, math.ceil(clip.duration / DEFAULT_STEP) + 1)
    q, _qd, qdd = (a[:, 0] for a in clip.sample_grid(t))
    m, length = PENDULUM_M, PENDULUM_L
    rms = float(np.sqrt(np.mean((m * length**2 * qdd - m * G * length * np.cos(q)) ** 2)))
    hold_end = m * G * length * math.cos(1.2)  # where the clip ends
    r = rating(rms * 0.99)
    assert hold_end < rms * 0.99  # so only the RMS can fail
    (f,) = check_clip(model, [drive("j1", r)], clip, np.zeros(1), ("clips", "swing"), 1e3, margin=0)
    assert f"needs {rms:.2f} N·m RMS" in f.problem
    assert not check_clip(
        model, [drive("j1", rating(rms * 1.01))], clip, np.zeros(1), ("c",), 1e3, margin=0
    )


def test_goto_limits_against_peak_torque_speed_and_the_worst_gravity_pose() -> None:
    model = pendulum()
    m, length = PENDULUM_M, PENDULUM_L
    inertia = m * length**2  # worst gravity pose: horizontal (q = 0 is sampled as the base)
    accel = 10.0
    need = m * G * length + inertia * accel
    r = rating(10.0, peak=need * 1.001)
    ok = drive("j1", r, torque_limit=need, velocity_limit=40.0, acceleration_limit=accel)
    assert not check_goto_limits(model, [ok], np.zeros(1))
    tight = rating(10.0, peak=need * 0.999, speed=30.0)
    bad = drive("j1", tight, torque_limit=need, velocity_limit=40.0, acceleration_limit=accel)
    found = {f.path[-1]: f for f in check_goto_limits(model, [bad], np.zeros(1))}
    assert set(found) == {"torque", "velocity", "acceleration"}
    assert f"needs {need:.2f} N·m" in found["acceleration"].problem
    assert "lower it to at most" in found["torque"].problem
    assert f"{math.degrees(30.0):.0f}°/s" in found["velocity"].problem


L2 = 0.12  # [m] the chain's tip beyond its second joint
TIP_CHAIN = (
    CHAIN
    + f"""  frames:
    tip: {{parent: j2, xyz: [{L2}, 0, 0]}}
"""
)
SOFT = 1.5  # [rad] the test drives' soft limits (both joints)


def tip_chain() -> KinematicModel:
    """The planar chain with a tip frame ``L2`` beyond its second joint."""
    return load_kinematics(load_yaml_text(TIP_CHAIN, "chain.yaml"), name="chain")


def tip(q1: float, q2: float) -> tuple[float, float, float]:
    """The tip's world position [m], by hand: the chain turns in the x–z plane, +q lowering."""
    return (
        L1 * math.cos(q1) + L2 * math.cos(q1 + q2),
        0.0,
        -(L1 * math.sin(q1) + L2 * math.sin(q1 + q2)),
    )


def target(point: tuple[float, float, float]) -> TrackedTarget:
    return TrackedTarget("tip", "t", point, ("targets", "t"), "ik.track(tip, t) (rig.yaml:9)")


def strong() -> list[JointDrive]:
    return [drive("j1", rating(10.0)), drive("j2", rating(10.0))]


STARTS = {"the start-up pose": np.zeros(2), "poses.up": np.array([-1.0, 0.5])}


@pytest.mark.parametrize("q", [(0.4, -0.7), (-0.9, 1.2), (1.2, 0.3)])
def test_a_reachable_target_is_solved_and_the_forward_kinematics_of_the_pose_is_the_target(
    q: tuple[float, float],
) -> None:
    model = tip_chain()
    point = tip(*q)
    results = solve_target(model, strong(), target(point), STARTS)
    assert any(r.success for r in results.values()), results
    for r in results.values():
        if r.success:
            assert np.all(np.abs(r.q) <= SOFT)
            assert tip(*r.q) == pytest.approx(point, abs=2e-5)  # the IK's 10 µm tolerance
    assert check_target(model, strong(), target(point), STARTS, 1000.0, 0.0) == []


def _reach(model: KinematicModel, point: tuple[float, float, float]) -> str:
    (f,) = check_target(model, strong(), target(point), STARTS, 1000.0, 0.0)
    assert f.path == ("targets", "t")
    assert f.joint == "tip"
    assert f.problem.startswith("ik.track(tip, t) (rig.yaml:9): tip cannot reach t [")
    assert "move the target nearer or widen the joint limits" in f.problem
    return f.problem


@pytest.mark.parametrize("beyond", [0.005, 0.05])
def test_a_target_beyond_the_chain_is_refused_by_its_closed_form_distance(beyond: float) -> None:
    # Straight out along a direction the soft limits allow: L1 + L2 + beyond from the base.
    a = 0.3
    r = L1 + L2 + beyond
    problem = _reach(tip_chain(), (r * math.cos(a), 0.0, -r * math.sin(a)))
    assert f"out of reach by {beyond * 1000:.1f} mm" in problem


def test_a_target_off_the_chains_plane_is_out_of_reach_by_its_distance_to_the_plane() -> None:
    x, _, z = tip(0.4, -0.7)
    problem = _reach(tip_chain(), (x, 0.02, z))
    assert "out of reach by 20.0 mm" in problem


def test_a_target_inside_the_folded_chain_is_out_of_reach_by_the_soft_limit() -> None:
    # The elbow folds at most SOFT: the tip stays at least |L1 + L2·e^(i·SOFT)| from the base.
    inner = math.sqrt(L1**2 + L2**2 + 2 * L1 * L2 * math.cos(SOFT))
    r = inner - 0.01
    problem = _reach(tip_chain(), (r * math.cos(0.2), 0.0, -r * math.sin(0.2)))
    assert "out of reach by 10.0 mm" in problem


def test_a_target_the_daemons_ik_misses_from_every_start_is_refused_as_such() -> None:
    # Reachable (at q = (−1.1, −0.3)), but one damped least-squares attempt from the chain
    # folded against both soft limits stalls there: the daemon's ik.track would fail.
    model = tip_chain()
    point = tip(-1.1, -0.3)
    folded = {"poses.folded": np.array([SOFT, SOFT])}
    (f,) = check_target(model, strong(), target(point), folded, 1000.0, 0.0)
    assert "the daemon's IK (one attempt from where the rig is" in f.problem
    assert "from poses.folded" in f.problem
    assert "though it is reachable" in f.problem
    assert check_target(model, strong(), target(point), {**folded, **STARTS}, 1e3, 0.0) == []


def test_a_reached_target_the_servos_cannot_hold_is_refused_with_the_hand_torque() -> None:
    model = tip_chain()
    point = tip(0.2, 0.4)
    start = {"the start-up pose": np.zeros(2)}
    (r,) = solve_target(model, strong(), target(point), start).values()
    assert r.success
    # The chain's point masses sit at C1 and L1 + C2 (the tip frame carries none): the
    # holding torque of the pose the IK found, by hand.
    tau1, _ = hand_torques(float(r.q[0]), float(r.q[1]))
    for scale, refused in ((1.001, False), (0.999, True)):
        drives = [drive("j1", rating(abs(tau1) * scale)), drive("j2", rating(10.0))]
        found = check_target(model, drives, target(point), start, 1000.0, 0.0)
        assert bool(found) is refused, (scale, found)
        if refused:
            (f,) = found
            assert f.joint == "j1"
            assert f.problem.startswith(
                "ik.track(tip, t) (rig.yaml:9): tracking tip to t from the start-up pose ("
            )
            assert f"j1 needs {abs(tau1):.2f} N·m to hold, TEST-1 gives" in f.problem
            assert f.problem.endswith("move the target, add a spring or lighten the load")
