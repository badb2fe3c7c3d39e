"""Rig configs: every bundled one loads; each kind of mistake is rejected with file:line:key."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import yaml

from motiond.controllers.config_source import ConfigError
from motiond.controllers.motion.feasibility import solve_target
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.cli import main
from motiond.daemon.feasibility import (
    findings,
    joint_drives,
    tracked_targets,
    validate_rig,
)
from motiond.daemon.rig_loader import load_rig
from tests.daemon.rig_support import CONFIGS, RIGS, load

LUXO = (CONFIGS / "luxo.yaml").read_text()


@pytest.mark.parametrize("rig", RIGS)
def test_every_bundled_rig_loads(rig: str) -> None:
    r = load(rig)
    assert r.name == rig
    assert r.actuated()
    for j in r.actuated():
        assert j.soft_lower < j.home <= j.soft_upper or j.soft_lower <= j.home < j.soft_upper
        assert r.servos[j.servo or ""].bus in r.buses
    for name, q in r.shutdown.park.items():
        assert r.joints[name].soft_lower <= q <= r.joints[name].soft_upper


@pytest.mark.parametrize("rig", RIGS)
def test_every_bundled_rig_matches_the_json_schema(rig: str) -> None:
    schema = json.loads((CONFIGS / "rig.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(yaml.safe_load((CONFIGS / f"{rig}.yaml").read_text()), schema)


def test_units_are_converted_once_to_si() -> None:
    r = load("luxo")
    elbow = r.joints["elbow"]
    assert elbow.limits.lower == pytest.approx(math.radians(-120))
    assert elbow.margin == pytest.approx(math.radians(5))
    assert elbow.limits.velocity == pytest.approx(math.radians(300))
    assert r.loop.rate == 200.0
    assert r.buses["main"].latency == pytest.approx(0.001)
    assert r.safety.stale_after == pytest.approx(0.025)
    assert r.joints["base_z"].servo is None
    assert r.joints["base_z"].kind == "prismatic"


def test_joint_servo_mapping_round_trips() -> None:
    j = load("luxo").joints["elbow"]
    for q in (-1.0, 0.0, 0.7):
        assert j.joint_from_servo(j.servo_from_joint(q)) == pytest.approx(q)
    assert j.servo_from_joint(0.1) == pytest.approx(-0.1)  # direction -1


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


BAD = [
    # (replace this, with this, message fragment, key, line marker)
    (
        "{min: -120 deg, max: 120 deg, velocity: 300 deg/s",
        "{min: 120 deg, max: 90 deg, velocity: 300 deg/s",
        "min 120° > max 90°",
        "joints.elbow.limits",
        "min: 120 deg, max: 90 deg",
    ),
    ("servo: elbow", "servo: elbw", "no servo 'elbw'", "joints.elbow.servo", "servo: elbw"),
    ("head: {id: 4,", "head: {id: 3,", "ID 3 is already used", "servos.head.id", "head: {id: 3"),
    ("rate: 200 Hz", "rate: 200 parsecs", "unknown frequency unit", "loop.rate", "200 parsecs"),
    ("rate: 200 Hz", "rate: 5000 Hz", "beyond any servo bus", "loop.rate", "5000 Hz"),
    ("rate: 200 Hz", "rate: 200 Hz\n  spin: 3 ms", "more than half", "loop.spin", "spin: 3 ms"),
    ("rate: 200 Hz", "rate: 200 Hz\n  priority: 120", "within [0, 99]", "loop.priority", "120"),
    (
        "rate: 200 Hz",
        "rate: 200 Hz\n  lock_memory: yes please",
        "true or false",
        "loop.lock_memory",
        "yes please",
    ),
    ("backend: dynamixel", "backend: canbus", "must be one of", "buses.main.backend", "canbus"),
    ("baud: 1000000", "baud: 1234567", "take one of", "buses.main.baud", "1234567"),
    ("protocol: 2.0", "protocol: 3", "1.0 or 2.0", "buses.main.protocol", "protocol: 3"),
    (
        "latency: 1 ms",
        "latency: 16 ms",  # an un-tuned FTDI latency timer behind the bundled 4 ms timeout
        "does not exceed the adapter's latency 16 ms",
        "buses.main.timeout",
        "timeout: 4 ms",
    ),
    ("direction: -1", "direction: 0", "+1 or -1", "joints.elbow.direction", "direction: 0"),
    (
        "margin: 5 deg\n  head",
        "margin: 200 deg\n  head",
        "leaves no range",
        "joints.elbow.margin",
        "200 deg",
    ),
    (
        "shoulder: -30 deg,",
        "shoulder: -89 deg,",
        "outside the joint's soft limits",
        "shutdown.park.shoulder",
        "park:",
    ),
    ("then: torque_off", "then: relax", "must be one of", "shutdown.then", "then: relax"),
    (
        "timeout: 4 s",
        "timeout: 1 s",
        "must exceed park_duration",
        "shutdown.timeout",
        "timeout: 1 s",
    ),
    (
        "derate: 60 C, shutdown: 70 C",
        "derate: 80 C, shutdown: 70 C",
        "must be below shutdown",
        "safety.temperature",
        "derate: 80 C",
    ),
    (
        "bus_watchdog: 100 ms",
        "bus_watchdog: 10 s",
        "exceeds the servos' maximum",
        "watchdog.bus_watchdog",
        "bus_watchdog: 10 s",
    ),
    (
        "stale_after: 25 ms",
        "stale_afer: 25 ms",
        "did you mean 'stale_after'",
        "safety.stale_afer",
        "stale_afer",
    ),
    ("  host: null", "  host: 127.0.0.1", "give both 'host' and 'port'", "api", "api:"),
    (
        "force: 50}\n  base_y",
        "torque: 50}\n  base_y",
        "takes 'force'",
        "joints.base_x.limits.torque",
        "torque: 50}",
    ),
]


@pytest.mark.parametrize(("old", "new", "message", "key", "marker"), BAD)
def test_a_bad_config_is_rejected_with_file_line_and_key(
    old: str, new: str, message: str, key: str, marker: str
) -> None:
    assert old in LUXO, old
    text = LUXO.replace(old, new, 1)
    with pytest.raises(ConfigError, match=rf"^luxo\.yaml:\d+: {re.escape(key)}: ") as err:
        load_rig(text, "luxo.yaml")
    e = err.value
    assert e.file == "luxo.yaml"
    assert e.key == key
    assert message in e.problem
    assert e.line == _line_of(text, marker)
    assert str(e).startswith(f"luxo.yaml:{e.line}: {key}: ")


@pytest.mark.parametrize(
    ("line", "want"),
    [("", None), ("priority: auto", None), ("priority: 0", 0), ("priority: 70", 70)],
)
def test_loop_priority_defaults_to_auto(line: str, want: int | None) -> None:
    text = LUXO.replace("rate: 200 Hz", f"rate: 200 Hz\n  {line}" if line else "rate: 200 Hz", 1)
    assert load_rig(text, "luxo.yaml").loop.priority == want


def test_a_servo_that_drives_no_joint_is_an_error() -> None:
    text = LUXO.replace(
        "  head: {id: 4, model: XL330-M288}\n",
        "  head: {id: 4, model: XL330-M288}\n  spare: {id: 9, model: XL330-M288}\n",
    )
    with pytest.raises(ConfigError, match=r"servos.spare: drives no joint"):
        load_rig(text, "luxo.yaml")


def test_an_empty_file_and_a_syntax_error_are_reported() -> None:
    with pytest.raises(ConfigError, match="empty"):
        load_rig("", "x.yaml")
    with pytest.raises(ConfigError, match=r"x.yaml:3: \(syntax\)"):
        load_rig("name: a\nloop: [\n", "x.yaml")


def test_check_config_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check-config", str(CONFIGS / "hand.yaml")]) == 0
    assert "20 servo joints" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text(LUXO.replace("servo: elbow", "servo: elbw"))
    assert main(["check-config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:{_line_of(bad.read_text(), 'servo: elbw')}: joints.elbow.servo: no servo" in err


# --- servo models and the load-time feasibility check --------------------------------------


def test_an_unknown_servo_model_is_a_config_error_with_a_suggestion(tmp_path: Path) -> None:
    bad = tmp_path / "typo.yaml"
    bad.write_text(
        LUXO.replace(
            "shoulder: {id: 2, model: XL330-M288}", "shoulder: {id: 2, model: XL330-M2888}"
        )
    )
    with pytest.raises(ConfigError, match="unknown servo model 'XL330-M2888'") as err:
        load_rig(bad.read_text(), str(bad))
    line = _line_of(bad.read_text(), "XL330-M2888")
    assert str(err.value) == (
        f"{bad}:{line}: servos.shoulder.model: unknown servo model 'XL330-M2888'; "
        "did you mean 'XL330-M288'?"
    )


def test_a_servo_on_a_bus_of_the_other_family_is_a_config_error() -> None:
    text = LUXO.replace("head: {id: 4, model: XL330-M288}", "head: {id: 4, model: STS3215}")
    with pytest.raises(ConfigError, match=r"servos.head.model: STS3215 is a Feetech servo"):
        load_rig(text, "luxo.yaml")


def test_a_model_without_ratings_is_refused_by_the_check() -> None:
    text = LUXO.replace("head: {id: 4, model: XL330-M288}", "head: {id: 4, model: XL330-M077}")
    with pytest.raises(ConfigError, match="no ratings for 'XL330-M077' in the motor table") as err:
        load_rig(text, "luxo.yaml", check_sections=validate_rig)
    line = _line_of(text, "XL330-M077")
    assert str(err.value).startswith(
        f"luxo.yaml:{line}: servos.head.model: no ratings for 'XL330-M077' in the motor table"
    )


@pytest.mark.parametrize("rig", RIGS)
def test_every_bundled_rig_passes_the_feasibility_check(rig: str) -> None:
    r = load(rig)
    assert findings(r) == []
    validate_rig(r)  # what check-config and the daemon run


def test_a_pose_the_servos_cannot_hold_is_refused_with_the_torques() -> None:
    # A 150 g head instead of the LED shade: the rest pose is beyond the shoulder's XL330.
    text = LUXO.replace(
        "inertia: {mass: 35 g, com: [0.03, 0, 0], box: [0.06, 0.05, 0.05]}",
        "inertia: {mass: 150 g, com: [0.03, 0, 0], box: [0.06, 0.05, 0.05]}",
    )
    rig = load_rig(text, "heavy.yaml")
    found = {(f.path, f.joint): f for f in findings(rig)}
    f = found[(("poses", "rest"), "shoulder")]
    # The independent figure: RNEA of the same model is what the check uses, so compare with
    # the hand sum of m·g·x over the links (x: horizontal distance from the shoulder axis;
    # the lower arm upright at 0, leaning forward by s, the forearm by s + e from upright, the
    # shade by s + e − h: + head tilts it up) plus the spring, at rest (shoulder 20°, elbow
    # 50°, head −30°).  Gravity leans the arm on forward, the spring pulls it back.
    s, e, h = math.radians(20), math.radians(50), math.radians(-30)
    g = 9.81
    x_upper = 0.105 * math.sin(s)
    x_fore = 0.15 * math.sin(s) + 0.105 * math.sin(s + e)
    x_head = 0.15 * math.sin(s) + 0.15 * math.sin(s + e) + 0.03 * math.sin(s + e - h)
    gravity = g * (0.040 * x_upper + 0.038 * x_fore + 0.150 * x_head)
    spring = 0.18 * (s - math.radians(-22))
    need = abs(-gravity + spring)
    assert f"shoulder needs {need:.2f} N·m to hold, XL330-M288 gives 0.17 N·m continuous" in (
        f.problem
    )
    with pytest.raises(ConfigError, match=r"heavy\.yaml:\d+: poses\.rest: shoulder needs") as err:
        load_rig(text, "heavy.yaml", check_sections=validate_rig)
    assert str(err.value).startswith("heavy.yaml:")
    assert f"heavy.yaml:{_line_of(text, '  rest: {base_yaw')}: poses.rest: shoulder needs" in (
        str(err.value)
    )
    assert "add a spring, lighten the load or lower the pose" in str(err.value)


WHIP = """  whip:
    clip: whip
    joints: [shoulder]
    angle_unit: deg
    interpolation: min_jerk
    keys:
      - pose: {shoulder: 20}
      - after: 0.2 s
        pose: {shoulder: -20}
      - after: 0.5 s
        pose: {shoulder: 20}
"""


def test_a_clip_beyond_the_servos_is_refused_naming_joint_time_and_figures() -> None:
    # A 40° lift of the whole lamp in 0.2 s (6.5 rad/s, 100 rad/s²), with joint limits loose
    # enough for the clip loader to take it: the check finds what the XL330 cannot give.
    text = LUXO.replace("  nod: builtin\n", "  nod: builtin\n" + WHIP).replace(
        "velocity: 300 deg/s, acceleration: 1450 deg/s^2, torque: 0.4 Nm",
        "velocity: 600 deg/s, acceleration: 8000 deg/s^2, torque: 0.4 Nm",
    )
    rig = load_rig(text, "whip.yaml")
    clip = [f for f in findings(rig) if f.path == ("clips", "whip")]
    assert clip, findings(rig)
    f = clip[0]
    assert f.joint == "shoulder"
    assert f.time is not None
    assert 0.0 < f.time < 0.2
    assert f"at t = {f.time:.2f} s shoulder needs " in f.problem
    assert "XL330-M288 gives" in f.problem
    with pytest.raises(ConfigError, match=r"whip\.yaml:\d+: clips\.whip: at t = ") as err:
        load_rig(text, "whip.yaml", check_sections=validate_rig)
    assert f"whip.yaml:{_line_of(text, '  whip:')}: clips.whip: at t = " in str(err.value)


def test_check_config_refuses_an_infeasible_rig(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "heavy.yaml"
    bad.write_text(LUXO.replace("mass: 35 g, com: [0.03, 0, 0]", "mass: 150 g, com: [0.03, 0, 0]"))
    assert main(["check-config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:" in err
    assert "shoulder needs" in err
    assert "XL330-M288 gives" in err


def test_a_payload_the_xl330_lamp_cannot_carry_is_refused() -> None:
    # Standing upright at home (every joint 0) the lamp carries 40 g at the shade; leaning
    # into the hop's landing squash (shoulder 32°, elbow 72°) its shoulder cannot.
    text = LUXO + "payload: {frame: shade, mass: 40 g, com: [10 mm, 0, 0]}\n"
    with pytest.raises(ConfigError, match=r"clips\.hop: at t = [\d.]+ s shoulder needs") as err:
        load_rig(text, "luxo.yaml", check_sections=validate_rig)
    assert f"luxo.yaml:{_line_of(text, '  hop: builtin')}: clips.hop: at t = " in str(err.value)
    assert "XL330-M288 gives" in str(err.value)


DESK = "desk: [0.216, 0.043, 0.187]"
SHOULDER = (0.0, 0.0, 0.03)  # [m] Luxo's shoulder axis above the base (base_yaw's d)
LINK = 0.15  # [m] upper arm and forearm: the head frame is at the forearm's end


def _head(yaw: float, s: float, e: float) -> tuple[float, float, float]:
    """Luxo's head frame by hand: the arm turns in the vertical plane at ``yaw``; the lower
    arm is upright at shoulder 0, + leans it forward, + elbow folds the forearm on forward."""
    r = LINK * math.sin(s) + LINK * math.sin(s + e)
    return (
        r * math.cos(yaw),
        r * math.sin(yaw),
        SHOULDER[2] + LINK * (math.cos(s) + math.cos(s + e)),
    )


def test_luxo_tracks_the_desk_to_a_pose_whose_forward_kinematics_is_the_desk() -> None:
    rig = load("luxo")
    behaviour = load_behaviour(rig)
    tracked = {t.name: t for t in tracked_targets(rig, behaviour)}
    assert set(tracked) == {"desk", "arm_tool"}  # arm_tool: the arm's tool in lamp_follows_arm
    desk = tracked["desk"]
    assert (desk.frame, desk.name, desk.path) == ("head", "desk", ("targets", "desk"))
    assert desk.use.startswith("ik.track(head, desk) (")
    assert desk.use.endswith(f":{_line_of(LUXO, 'Idle -> Looking on look')})")
    model = behaviour.model
    assert model is not None
    start = np.array([rig.joints[n].home if n in rig.joints else 0.0 for n in model.dof_names])
    (r,) = solve_target(model, joint_drives(rig), desk, {"start": start}).values()
    assert r.success
    q = {n: float(r.q[model.dof_index(n)]) for n in model.dof_names}
    for n in ("base_x", "base_y", "base_z"):  # the virtual base stays where it is
        assert q[n] == 0.0
    for n in ("base_yaw", "shoulder", "elbow", "head"):
        assert rig.joints[n].soft_lower <= q[n] <= rig.joints[n].soft_upper
    assert _head(q["base_yaw"], q["shoulder"], q["elbow"]) == pytest.approx(
        (0.216, 0.043, 0.187), abs=2e-5
    )


def _out_of_reach(text: str) -> float:
    with pytest.raises(ConfigError, match=r"targets\.desk: ik\.track\(head, desk\)") as err:
        load_rig(text, "luxo.yaml", check_sections=validate_rig)
    message = str(err.value)
    assert message.startswith(
        f"luxo.yaml:{_line_of(text, '  desk: [')}: targets.desk: ik.track(head, desk) "
        f"(luxo.yaml:{_line_of(text, 'Idle -> Looking on look')}): head cannot reach desk ["
    )
    assert "move the target nearer or widen the joint limits" in message
    found = re.search(r"out of reach by ([0-9.]+) mm", message)
    assert found, message
    return float(found.group(1)) / 1000.0


def test_a_target_beyond_luxos_arm_is_refused_by_its_closed_form_distance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 0.5 m from the shoulder (0.3 m out, 0.4 m up: 37° from upright, inside the shoulder's
    # range): the stretched arm's head is 0.3 m from the shoulder.
    text = LUXO.replace(DESK, "desk: [0.3, 0, 0.43]")
    assert _out_of_reach(text) == pytest.approx(0.5 - 2 * LINK, abs=1e-4)
    bad = tmp_path / "far.yaml"
    bad.write_text(text)
    assert main(["check-config", str(bad)]) == 2
    assert "targets.desk: ik.track(head, desk)" in capsys.readouterr().err


def test_a_target_inside_luxos_folded_arm_is_refused_by_the_elbows_soft_limit() -> None:
    # The elbow folds 115° at most (120° less its 5° margin): the head stays at least
    # 2·0.15·cos(57.5°) from the shoulder; the point is 3.4 mm nearer than that.
    point = (0.1, 0.1, 0.1)
    inner = 2 * LINK * math.cos(math.radians(115) / 2)
    distance = math.dist(point, SHOULDER)
    assert _out_of_reach(LUXO.replace(DESK, "desk: [0.1, 0.1, 0.1]")) == pytest.approx(
        inner - distance, abs=1e-4
    )


def test_an_ik_track_of_a_target_that_targets_lacks_is_refused_at_its_transition() -> None:
    text = LUXO.replace("ik.track(head, desk)", "ik.track(head, dsk)")
    with pytest.raises(ConfigError, match="no target 'dsk' in targets") as err:
        load_rig(text, "luxo.yaml", check_sections=validate_rig)
    assert str(err.value) == (
        f"luxo.yaml:{_line_of(text, 'Idle -> Looking on look')}: behaviour: Idle -> Looking on "
        "look: ik.track(head, dsk): no target 'dsk' in targets: (desk, arm_tool) — did you mean "
        "desk? add "
        "it to targets: as [x, y, z] in the world frame"
    )


def test_a_frame_held_in_a_variable_is_checked_with_every_frame_it_may_take() -> None:
    text = LUXO.replace(
        "        busy: bool                        # a motion of the lamp's own is running\n",
        "        busy: bool                        # a motion of the lamp's own is running\n"
        "        part: [head, shade]\n",
    ).replace("ik.track(head, desk)", "ik.track(part, desk)")
    rig = load_rig(text, "luxo.yaml")
    behaviour = load_behaviour(rig)
    pairs = {(t.frame, t.name) for t in tracked_targets(rig, behaviour)}
    # the variable may hold either frame: each is paired with every target (desk, arm_tool)
    assert set(behaviour.targets) == {"desk", "arm_tool"}
    assert pairs == {(f, n) for f in ("head", "shade") for n in ("desk", "arm_tool")}
    assert findings(rig) == []
