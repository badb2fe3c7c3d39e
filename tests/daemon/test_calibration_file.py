"""The calibration file: its format read back exactly, bad files refused at their line, the
config naming it, and ``motiond calibration show|export|import`` (the file system is the
oracle: what is on disk, byte for byte, and what the previous version was)."""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import os
import re
from pathlib import Path

import pytest

from motiond.controllers.config_source import ConfigError
from motiond.daemon.calibrate_flow import CalibrationAborted
from motiond.daemon.calibration_file import (
    CalibratedJoint,
    CalibratedServo,
    Calibration,
    default_calibration_path,
    dump_calibration,
    parse_calibration,
    previous_path,
    read_calibration,
    state_directory,
    write_atomically,
)
from motiond.daemon.commands import calibration as calibration_cli
from motiond.daemon.commands.calibrate import StreamOperator
from motiond.daemon.rig_calibration import calibration_path, with_calibration
from motiond.daemon.rig_loader import load_rig
from tests.daemon.rig_support import CONFIGS, load


@pytest.fixture(autouse=True)
def _state_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    monkeypatch.delenv("STATE_DIRECTORY", raising=False)


def _luxo_calibration(**changes: object) -> Calibration:
    rig = load("luxo")
    joints = {}
    for k, j in enumerate(rig.actuated()):
        assert j.servo is not None
        s = rig.servos[j.servo]
        joints[j.name] = CalibratedJoint(
            j.name, 0.1 * (k + 1) - 0.2, -1 if k % 2 else 1, 1.0,
            j.limits.lower + 0.05, j.limits.upper - 0.05,
            CalibratedServo(s.bus, s.id, s.model, "/dev/ttyUSB0",
                            "/dev/serial/by-id/usb-FTDI_USB__-__Serial_Converter_FT1-if00-port0"),
            -41 if k == 1 else None,
        )  # fmt: skip
    cal = Calibration("luxo", "2026-12-21T09:00:00+00:00", "hand", joints)
    return dataclasses.replace(cal, **changes)  # type: ignore[arg-type]


def test_the_file_reads_back_exactly_what_was_written() -> None:
    cal = _luxo_calibration()
    text = dump_calibration(cal)
    assert parse_calibration(text, "x.yaml") == cal  # floats through repr: bit for bit
    assert text.startswith("# motiond calibration of rig 'luxo'")


def test_the_state_folder_follows_systemd_then_xdg(tmp_path: Path) -> None:
    assert state_directory({"STATE_DIRECTORY": "/var/lib/motiond:/var/lib/other"}) == Path(
        "/var/lib/motiond"
    )
    assert state_directory({"XDG_STATE_HOME": "/x"}) == Path("/x/motiond")
    assert default_calibration_path("luxo", {"XDG_STATE_HOME": "/x"}) == Path(
        "/x/motiond/luxo.calibration.yaml"
    )
    assert (
        calibration_path(load("luxo")) == tmp_path / "state" / "motiond" / "luxo.calibration.yaml"
    )


@pytest.mark.parametrize(
    ("old", "new", "line", "message"),
    [
        ("    direction: -1\n", "    direction: 2\n", "shoulder.direction", "must be 1 or -1"),
        ("    gear_ratio: 1.0\n", "    gear_ratio: 0\n", "base_yaw.gear_ratio", "must be > 0"),
        ("version: 1\n", "version: 3\n", "version", "must be 1"),
        ("method: hand\n", "method: guess\n", "method", "must be one of"),
        ("    homing_offset: -41\n", "    homing_offset: -41\n    colour: red\n",
         "shoulder.colour", "unknown key"),
        ("    offset: -0.1\n", "    offset: .nan\n", "base_yaw.offset", "finite number"),
    ],
)  # fmt: skip
def test_a_bad_file_is_refused_at_its_line(old: str, new: str, line: str, message: str) -> None:
    text = dump_calibration(_luxo_calibration())
    assert old in text, old
    bad = text.replace(old, new, 1)
    at = bad.splitlines().index(new.splitlines()[-1]) + 1
    with pytest.raises(ConfigError, match=re.escape(message)) as refused:
        parse_calibration(bad, "cal.yaml")
    assert refused.value.line == at
    assert refused.value.key.endswith(line)
    assert message in refused.value.problem


def test_a_range_without_the_joints_zero_is_refused() -> None:
    text = dump_calibration(_luxo_calibration())
    first = next(line for line in text.splitlines() if line.startswith("    range:"))
    bad = text.replace(first, "    range: [0.2, 1.0]", 1)
    with pytest.raises(ConfigError, match="does not hold the joint's zero"):
        parse_calibration(bad, "cal.yaml")


def test_with_the_file_the_joints_take_its_offset_direction_range_and_homing_offset() -> None:
    rig = load("luxo")
    cal = _luxo_calibration()
    calibrated = with_calibration(rig, cal)
    for name, c in cal.joints.items():
        j = calibrated.joints[name]
        assert (j.offset, j.direction, j.homing_offset) == (c.offset, c.direction,
                                                            c.homing_offset)  # fmt: skip
        assert (j.limits.lower, j.limits.upper) == (c.lower, c.upper)  # narrowed to the stops
        assert j.joint_from_servo(c.offset) == 0.0  # the drivers' one convention


def test_a_file_for_another_wiring_is_refused_at_its_joint() -> None:
    cal = _luxo_calibration()
    text = dump_calibration(cal).replace("id: 3,", "id: 7,")
    path = Path(os.environ["XDG_STATE_HOME"]) / "x.yaml"
    path.parent.mkdir(parents=True)
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"servo ID 7 \(XL330-M288\) on bus main") as refused:
        with_calibration(load("luxo"), read_calibration(path))
    assert refused.value.key == "joints.elbow"
    assert refused.value.line == text.splitlines().index('  "elbow":') + 1
    assert "servo ID 7 (XL330-M288) on bus main; the config has servo ID 3" in str(refused.value)


def test_a_config_names_its_calibration_and_a_missing_one_is_an_error(tmp_path: Path) -> None:
    text = (CONFIGS / "luxo.yaml").read_text() + "calibration: lamp.calibration.yaml\n"
    config = tmp_path / "luxo.yaml"
    config.write_text(text)
    rig = load_rig(text, str(config))
    assert rig.calibration == str(tmp_path / "lamp.calibration.yaml")
    with pytest.raises(ConfigError, match="run `motiond calibrate") as missing:
        with_calibration(rig)
    assert missing.value.line == len(text.splitlines())
    assert "run `motiond calibrate" in str(missing.value)
    write_atomically(tmp_path / "lamp.calibration.yaml", dump_calibration(_luxo_calibration()))
    assert with_calibration(rig).joints["shoulder"].homing_offset == -41
    assert with_calibration(load("luxo")) == load("luxo")  # no file at the default path


def test_an_atomic_write_keeps_the_previous_version(tmp_path: Path) -> None:
    path = tmp_path / "a" / "cal.yaml"
    assert write_atomically(path, "one\n") is None
    assert write_atomically(path, "two\n") == previous_path(path)
    assert path.read_text() == "two\n"
    assert previous_path(path).read_text() == "one\n"
    assert sorted(p.name for p in path.parent.iterdir()) == ["cal.yaml", "cal.yaml.prev"]


def test_show_export_import(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert calibration_cli.main(["show", "luxo"]) == calibration_cli.EXIT_NONE
    assert "motiond calibrate luxo" in capsys.readouterr().err
    source = tmp_path / "from-another-host.yaml"
    source.write_text(dump_calibration(_luxo_calibration()))
    assert calibration_cli.main(["import", "luxo", str(source)]) == calibration_cli.EXIT_OK
    target = tmp_path / "state" / "motiond" / "luxo.calibration.yaml"
    assert read_calibration(target) == parse_calibration(source.read_text())
    capsys.readouterr()
    assert calibration_cli.main(["show", "luxo", "--json"]) == calibration_cli.EXIT_OK
    shown = json.loads(capsys.readouterr().out)
    assert shown["file"] == str(target)
    assert shown["joints"]["shoulder"]["homing_offset"] == -41
    assert 0.0 <= shown["age_s"] < 600.0
    assert shown["previous"] is None
    assert calibration_cli.main(["export", "luxo"]) == calibration_cli.EXIT_OK
    assert capsys.readouterr().out == target.read_text()
    # a bad file is refused at its line, and the present one stays
    bad = tmp_path / "bad.yaml"
    bad.write_text(source.read_text().replace("direction: -1", "direction: 0", 1))
    before = target.read_bytes()
    assert calibration_cli.main(["import", "luxo", str(bad)]) == calibration_cli.EXIT_BAD
    err = capsys.readouterr().err
    line = bad.read_text().splitlines().index("    direction: 0") + 1
    assert f"{bad}:{line}: joints.shoulder.direction: must be 1 or -1" in err
    assert target.read_bytes() == before
    # a file whose range leaves the home outside is refused too (ranges against the config)
    far = tmp_path / "far.yaml"
    text = source.read_text()
    first = next(ln for ln in text.splitlines() if ln.startswith("    range:"))
    far.write_text(text.replace(first, "    range: [-0.5, 0.0]", 1))
    assert calibration_cli.main(["import", "luxo", str(far)]) == calibration_cli.EXIT_BAD
    err = capsys.readouterr().err
    assert "joint base_yaw's home 0.0000 lies outside the soft limits" in err
    assert target.read_bytes() == before


def test_the_daemon_runs_with_its_calibration(capsys: pytest.CaptureFixture[str]) -> None:
    from motiond.daemon.commands import run as run_cli

    path = default_calibration_path("luxo")
    write_atomically(path, dump_calibration(_luxo_calibration()))
    rig = run_cli._load("luxo")  # what motiond --config luxo and check-config load
    assert rig.joints["shoulder"].homing_offset == -41
    assert rig.joints["elbow"].direction == _luxo_calibration().joints["elbow"].direction
    path.write_text(path.read_text().replace("direction: -1", "direction: 5", 1))
    assert run_cli.check_config(argparse.Namespace(file="luxo")) == 2
    line = path.read_text().splitlines().index("    direction: 5") + 1
    assert f"{path}:{line}: joints.shoulder.direction: must be 1 or -1" in capsys.readouterr().err


def test_the_stream_operator_samples_until_the_line_comes() -> None:
    read_fd, write_fd = os.pipe()
    with os.fdopen(read_fd) as inp, os.fdopen(write_fd, "w") as feed:
        out = io.StringIO()
        operator = StreamOperator(inp, out)
        samples: list[int] = []

        def sample() -> None:
            samples.append(len(samples))
            if len(samples) == 3:  # the person presses Enter after the third sample
                feed.write("\n")
                feed.flush()

        operator.wait("Move shoulder to its zero pose, then press Enter", sample)
        assert len(samples) >= 4  # sampled while waiting, and once more after the answer
        assert out.getvalue().startswith("Move shoulder to its zero pose, then press Enter")
        feed.write("y\nno\n")
        feed.flush()
        assert operator.confirm("Replace it?")
        assert not operator.confirm("Replace it?")
        assert StreamOperator(inp, out, yes=True).confirm("Replace it?")
        feed.close()
        with pytest.raises(CalibrationAborted, match="no answer on standard input"):
            operator.wait("Move shoulder through its whole range", lambda: None)
