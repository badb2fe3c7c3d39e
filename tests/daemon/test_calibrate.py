"""``motiond calibrate`` end to end on the simulator: Luxo's servos mounted at offsets (and one
direction) the config does not know, calibrated by hand through the simulator's hand, then the
daemon brought up with the file: a goto to 0 puts every servo's shaft at the file's offset.
Oracles: the simulator's shaft angles and joint positions (the mounting), its control table."""

from __future__ import annotations

import math
import os
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import pytest

from motiond.daemon.calibrate_flow import CalibrationAborted
from motiond.daemon.calibration_file import Calibration, previous_path, read_calibration
from motiond.daemon.commands.calibrate import calibrate_rig
from motiond.daemon.control_loop import ControlLoop
from motiond.daemon.loop_service import LoopService
from motiond.daemon.rig_calibration import with_calibration
from motiond.daemon.runner import StopFlag, run
from motiond.daemon.service import CommandOutcome, Goto
from motiond.daemon.startup import StartupError, bring_up
from tests.daemon.calibrate_support import MOUNTED, HandOperator, Lamp

HAND_ERROR = 0.02  # [rad] where the hand leaves a joint it holds against gravity and springs


@pytest.fixture(autouse=True)
def _state_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    monkeypatch.delenv("STATE_DIRECTORY", raising=False)


def _calibrate(lamp: Lamp, **kwargs: Any) -> tuple[Calibration, Path, Path | None]:
    lamp.hold_all()
    operator = HandOperator(lamp)
    return calibrate_rig(lamp.rig, lamp.make_bus(lamp.rig), operator, **kwargs)


def test_calibrated_by_hand_a_goto_to_zero_puts_every_shaft_at_the_files_offset(
    tmp_path: Path,
) -> None:
    lamp = Lamp()
    cal, where, previous = _calibrate(lamp)
    assert where == tmp_path / "state" / "motiond" / "luxo.calibration.yaml"
    assert previous is None
    written = read_calibration(where)
    assert written == cal
    for name, (offset, direction) in MOUNTED.items():
        j = written.joints[name]
        assert j.offset == pytest.approx(offset, abs=HAND_ERROR), name
        assert j.direction == direction, name
        lower, upper = lamp.limits[name]
        assert j.lower == pytest.approx(lower, abs=HAND_ERROR), name  # the hard stops
        assert j.upper == pytest.approx(upper, abs=HAND_ERROR), name
        servo = (j.servo.bus, j.servo.id, j.servo.model)
        assert servo == ("main", lamp.rig.servos[name].id, "XL330-M288"), name
        assert j.homing_offset is None

    rig = with_calibration(lamp.rig).with_sim()  # the daemon's load: the default path's file
    assert rig.joints["shoulder"].direction == -1
    names = list(MOUNTED)
    services: list[LoopService] = []
    answers: list[Future[CommandOutcome]] = []
    at_zero: dict[str, tuple[float, float]] = {}
    stop = StopFlag()

    def on_tick(loop: ControlLoop) -> None:
        count = loop.state.tick_count
        if count == 1:
            lamp.release_all()  # the servos hold the lamp now
        if count == 20:
            answers.append(services[0].submit(Goto(dict.fromkeys(names, 0.0), duration=1.0)))
        if count == 500:  # 2.4 s after the goto began: there and settled
            at_zero.update({n: (lamp.shaft(n), lamp.q(n)) for n in names})
            stop.request("test done")

    result = run(
        rig, lamp.make_bus(rig), lamp.clock.now, lamp.clock.advance_to, stop,
        on_ready=lambda service, loop: services.append(service), on_tick=on_tick,
        announce=lambda text: None,
    )  # fmt: skip
    assert result.code == 0
    assert answers[0].result(timeout=0).accepted
    for name in names:
        shaft, q = at_zero[name]
        # the servo's shaft at the file's offset (its position loop's residual under gravity,
        # with the feedforward on: well under a degree) ...
        assert shaft == pytest.approx(cal.joints[name].offset, abs=0.01), name
        # ... and so the joint at its real zero, within what the hand left in the calibration
        assert q == pytest.approx(0.0, abs=HAND_ERROR + 0.01), name


def test_a_crash_between_write_and_rename_leaves_the_previous_file_intact(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lamp = Lamp()
    _, where, _ = _calibrate(lamp, joints=["head"])
    before = where.read_bytes()

    def crash(src: object, dst: object) -> None:
        raise OSError("power lost between write and rename (injected)")

    with monkeypatch.context() as patch:
        patch.setattr(os, "replace", crash)
        with pytest.raises(OSError, match="injected"):
            _calibrate(lamp, joints=["elbow"])
    assert where.read_bytes() == before  # the previous version, whole
    assert list(read_calibration(where).joints) == ["head"]  # and readable
    leftovers = [p.name for p in where.parent.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []
    # the next write goes through, keeping this one as .prev
    _, _, previous = _calibrate(lamp, joints=["elbow"])
    assert previous == previous_path(where)
    assert previous.read_bytes() == before
    assert list(read_calibration(where).joints) == ["elbow", "head"]


def test_a_servo_whose_homing_offset_disagrees_with_the_file_is_refused_at_start(
    tmp_path: Path,
) -> None:
    lamp = Lamp()
    cal, _, _ = _calibrate(lamp, joints=["elbow"], write_servo=True)
    recorded = cal.joints["elbow"].homing_offset
    assert recorded is not None
    # Dynamixel: Present = actual + Homing Offset, so −(the zero's shaft angle) in ticks (as
    # mounted, within what the hand left: 0.02 rad = 13 ticks)
    assert abs(recorded + MOUNTED["elbow"][0] * 4096 / (2 * math.pi)) < 14
    assert recorded == -round(cal.joints["elbow"].offset * 4096 / (2 * math.pi))
    servo = lamp.line.servo(3)
    assert servo.table.get("Homing Offset") == recorded  # on the servo (the control table)
    # Recorded and present: ours; the daemon comes up counting in it
    rig = with_calibration(lamp.rig).with_sim()
    loop, _ = bring_up(rig, lamp.make_bus(rig), lamp.clock.now)
    shaft = lamp.shaft("elbow")
    index = loop.state.names.index("elbow")
    assert loop.state.q[index] == pytest.approx(
        rig.joints["elbow"].joint_from_servo(shaft), abs=2e-3
    )
    # Another tool changes it: refused, naming the joint, the servo, both values, the fixes
    servo.table.set("Homing Offset", 100)
    servo.persist_eeprom()
    with pytest.raises(StartupError, match="Homing Offset on the servo is 100") as refused:
        bring_up(rig, lamp.make_bus(rig), lamp.clock.now)
    text = str(refused.value)
    for part in ("joint elbow", "servo ID 3", "Homing Offset on the servo is 100",
                 f"calibration file says {recorded}", "motiond calibrate",
                 f"homing_offset {recorded}"):  # fmt: skip
        assert part in text, (part, text)


def test_declining_to_replace_another_tools_offset_writes_nothing(tmp_path: Path) -> None:
    lamp = Lamp()
    lamp.line.servo(4).table.set("Homing Offset", 300)
    lamp.hold_all()
    operator = HandOperator(lamp, agree=False)
    with pytest.raises(CalibrationAborted, match="another tool"):
        calibrate_rig(lamp.rig, lamp.make_bus(lamp.rig), operator, joints=["head"])
    assert "Homing Offset 300 → 0" in operator.asked[0]
    assert lamp.line.servo(4).table.get("Homing Offset") == 300
    assert not (tmp_path / "state" / "motiond" / "luxo.calibration.yaml").exists()


def test_a_move_too_small_for_a_direction_is_refused(tmp_path: Path) -> None:
    lamp = Lamp()
    lamp.hold_all()
    operator = HandOperator(lamp, positive=0.02)
    with pytest.raises(CalibrationAborted, match="too little to tell a direction"):
        calibrate_rig(lamp.rig, lamp.make_bus(lamp.rig), operator, joints=["shoulder"])
    assert not (tmp_path / "state" / "motiond").exists()


def test_a_guided_range_finds_the_hard_stops_under_a_low_torque(tmp_path: Path) -> None:
    """Zero and direction by hand, the range with torque on under 30 % PWM: the head's goal
    stepped each way until the servo stalls against the simulator's hard stops."""
    lamp = Lamp()
    lamp.hold_all()
    operator = HandOperator(lamp)
    cal, _, _ = calibrate_rig(
        lamp.rig, lamp.make_bus(lamp.rig), operator, joints=["head"], guided=lamp.sleep
    )
    head = cal.joints["head"]
    lower, upper = lamp.limits["head"]
    assert cal.method == "guided"
    assert head.direction == MOUNTED["head"][1]
    assert head.lower == pytest.approx(lower, abs=HAND_ERROR)
    assert head.upper == pytest.approx(upper, abs=HAND_ERROR)
    assert any(p.startswith("Let go of head") for p in operator.prompts)
    assert not lamp.line.servo(4).torque_on  # torque off again
    assert lamp.line.servo(4).table.get("Goal PWM") == lamp.line.servo(4).table.get("PWM Limit")
