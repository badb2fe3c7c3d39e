"""A rig config with its calibration file applied: what the daemon runs with.

:func:`with_calibration` finds the rig's calibration file (:func:`calibration_path`), checks it
against the config — the same rig, every calibrated joint one the config drives, on the servo
(bus, ID, model) it was measured on, with the gear ratio it was measured with — and returns the
rig with each calibrated joint's ``offset`` and ``direction`` from the file (the drivers' one
convention, :class:`motiond.drivers.JointCalibration`), its hard limits narrowed to the measured
range (the hard stops), and the Homing Offset motiond recorded writing to its servo (the drivers
then refuse a servo that carries another: :func:`motiond.drivers.startup.decide_found_state`).
A joint the file does not name keeps the config's values.

No file at the default path: the config's values, as before any calibration. A file the config
names (``calibration: FILE``) that is missing is an error.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from motiond.controllers.config_source import ConfigError
from motiond.daemon.calibration_file import (
    Calibration,
    default_calibration_path,
    read_calibration,
)
from motiond.daemon.rig_config import JointConfig, RigConfig

__all__ = [
    "calibration_path",
    "check_calibration",
    "with_calibration",
]


def calibration_path(rig: RigConfig) -> Path:
    """The rig's calibration file: the config's ``calibration:``, else the default path."""
    if rig.calibration is not None:
        return Path(rig.calibration)
    return default_calibration_path(rig.name)


def _error(cal: Calibration, joint: str | None, problem: str) -> ConfigError:
    """An error about the calibration file, at the joint's line where there is one."""
    from motiond.controllers.config_source import load_yaml_text

    key = f"joints.{joint}" if joint is not None else "rig"
    line = 0
    if cal.file:
        try:
            doc = load_yaml_text(Path(cal.file).read_text(encoding="utf-8"), cal.file)
            line = doc.where(("joints", joint) if joint is not None else ("rig",)).line
        except (OSError, ConfigError, UnicodeDecodeError):
            line = 0
    return ConfigError(cal.file or "<calibration>", line, key, problem)


def check_calibration(cal: Calibration, rig: RigConfig) -> None:
    """Check a calibration against the rig config it is for.

    Raises:
        ConfigError: another rig's file; a joint the config does not have or does not drive; a
            servo other than the one it was measured on (bus, ID or model); another gear ratio;
            a range that leaves the joint's soft limits no room — each naming the joint, both
            values and the command that fixes it.
    """
    fix = f"run `motiond calibrate {rig.file}`"
    if cal.rig != rig.name:
        raise _error(cal, None, f"is the calibration of rig {cal.rig!r}, not of {rig.name!r} "
                                f"({rig.file}); {fix}, or name the right file in "
                                "calibration:")  # fmt: skip
    for name, c in cal.joints.items():
        joint = rig.joints.get(name)
        if joint is None or joint.servo is None:
            what = "has no joint" if joint is None else "has only a virtual joint (no servo)"
            raise _error(cal, name, f"the config {rig.file} {what} {name!r}; the file is for "
                                    f"another version of the rig: {fix}")  # fmt: skip
        servo = rig.servos[joint.servo]
        was = f"servo ID {c.servo.id} ({c.servo.model}) on bus {c.servo.bus}"
        now = f"servo ID {servo.id} ({servo.model}) on bus {servo.bus}"
        if (c.servo.bus, c.servo.id, _model_key(c.servo.model)) != (
            servo.bus,
            servo.id,
            _model_key(servo.model),
        ):
            raise _error(cal, name, f"joint {name} was calibrated on {was}; the config has "
                                    f"{now}: the servo was changed or rewired since. "
                                    f"{fix} --joint {name}")  # fmt: skip
        if abs(c.gear_ratio - joint.gear_ratio) > 1e-12 * max(1.0, joint.gear_ratio):
            raise _error(cal, name, f"joint {name} was calibrated with gear_ratio "
                                    f"{c.gear_ratio:g}, the config has {joint.gear_ratio:g}: "
                                    f"its range is in the old joint units. {fix} --joint "
                                    f"{name}")  # fmt: skip


def _model_key(model: str) -> str:
    return model.replace("-", "").replace("_", "").lower()


def with_calibration(rig: RigConfig, cal: Calibration | None = None) -> RigConfig:
    """``rig`` with its calibration file applied (see the module docstring).

    Args:
        cal: The calibration to apply; None: read the rig's file (:func:`calibration_path`).

    Raises:
        ConfigError: a missing named file, a bad file (at its line), or one that does not fit
            the config (:func:`check_calibration`).
    """
    if cal is None:
        path = calibration_path(rig)
        if not path.exists():
            if rig.calibration is None:
                return rig
            raise rig.document.error(
                ("calibration",),
                f"no calibration file at {path}; run `motiond calibrate {rig.file}` to make "
                "it, or leave calibration: out to run on the config's offsets",
            )
        cal = read_calibration(path)
    check_calibration(cal, rig)
    joints = dict(rig.joints)
    for name in cal.joints:
        joints[name] = _calibrated_joint(rig, joints[name], cal, name)
    return dataclasses.replace(rig, joints=joints)


def _calibrated_joint(rig: RigConfig, j: JointConfig, cal: Calibration, name: str) -> JointConfig:
    c = cal.joints[name]
    lower = max(j.limits.lower, c.lower)
    upper = min(j.limits.upper, c.upper)
    if upper - lower <= 2.0 * j.margin:
        raise _error(cal, name, f"joint {name}'s measured range [{c.lower:.4f}, {c.upper:.4f}] "
                                f"and the config's limits [{j.limits.lower:.4f}, "
                                f"{j.limits.upper:.4f}] leave no room inside the margin "
                                f"{j.margin:.4f}; calibrate the range again (`motiond "
                                f"calibrate {rig.file} --joint {name}`) or fix the "
                                "limits")  # fmt: skip
    soft = (lower + j.margin, upper - j.margin)
    if not soft[0] <= j.home <= soft[1]:
        raise _error(cal, name, f"joint {name}'s home {j.home:.4f} lies outside the soft "
                                f"limits [{soft[0]:.4f}, {soft[1]:.4f}] of its measured range; "
                                f"move joints.{name}.home in the config, or calibrate the range "
                                "again")  # fmt: skip
    park = rig.shutdown.park.get(name)
    if park is not None and not soft[0] <= park <= soft[1]:
        raise _error(cal, name, f"joint {name}'s park position {park:.4f} lies outside the soft "
                                f"limits [{soft[0]:.4f}, {soft[1]:.4f}] of its measured range; "
                                "change shutdown.park in the config, or calibrate the range "
                                "again")  # fmt: skip
    limits = dataclasses.replace(j.limits, lower=lower, upper=upper)
    return dataclasses.replace(
        j, offset=c.offset, direction=c.direction, limits=limits, homing_offset=c.homing_offset
    )
