"""A rig's calibration file: per joint the zero (offset), direction and range that ``motiond
calibrate`` measured, and the identity of the servo it measured them on.

Where it lives (one file per rig, not in a cache folder): ``calibration: FILE`` in the rig config
(relative to the config's folder), else :func:`default_calibration_path` —
``$STATE_DIRECTORY/<rig>.calibration.yaml`` under systemd (``StateDirectory=motiond``), else
``$XDG_STATE_HOME/motiond/<rig>.calibration.yaml`` (default ``~/.local/state/motiond``).

The values are the drivers' one convention (:class:`motiond.drivers.JointCalibration`): ``offset``
is the servo's shaft angle at joint zero [rad] from the model's centre position, whatever
Homing Offset the servo counts in; ``direction`` ±1; ``gear_ratio`` the config's (recorded: a
range in joint units is only valid for it); ``range`` the joint positions the joint reached
[rad or m] (its hard stops). ``homing_offset`` is the raw Homing Offset motiond wrote to the
servo (``motiond calibrate --write-servo``) or null: the daemon refuses a servo that carries
another one. Writes are atomic (:func:`write_atomically`: a temporary file in the same folder,
fsync, rename, fsync of the folder), the previous version kept as ``<file>.prev``.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from motiond.controllers.config_source import ConfigDocument, ConfigError, load_yaml_text
from motiond.daemon.config_file import read_config_file

__all__ = [
    "FORMAT_VERSION",
    "CalibratedJoint",
    "CalibratedServo",
    "Calibration",
    "default_calibration_path",
    "dump_calibration",
    "parse_calibration",
    "previous_path",
    "read_calibration",
    "state_directory",
    "write_atomically",
]

FORMAT_VERSION = 1
METHODS = ("hand", "guided", "imported")


@dataclass(frozen=True)
class CalibratedServo:
    """The servo a joint was calibrated on.

    Attributes:
        bus: The config's bus name.
        id: Its bus ID.
        model: Its model as found (``XL330-M288``).
        port: The bus's port as configured (``/dev/ttyUSB0``).
        by_id: The adapter's stable ``/dev/serial/by-id/`` path, or ``None`` when the port has
            none (a pty, a simulated bus).
    """

    bus: str
    id: int
    model: str
    port: str
    by_id: str | None = None


@dataclass(frozen=True)
class CalibratedJoint:
    """One joint's calibration.

    Attributes:
        joint: Its name in the config.
        offset: Servo shaft angle at joint zero [rad], from the model's centre position.
        direction: +1 or −1.
        gear_ratio: Servo turns per joint turn (the config's when measured).
        lower: Lowest joint position reached [rad or m] (a hard stop).
        upper: Highest joint position reached [rad or m].
        servo: The servo it was measured on.
        homing_offset: The raw Homing Offset motiond wrote to the servo (``--write-servo``),
            or ``None``: motiond left it at 0.
    """

    joint: str
    offset: float
    direction: int
    gear_ratio: float
    lower: float
    upper: float
    servo: CalibratedServo
    homing_offset: int | None = None


@dataclass(frozen=True)
class Calibration:
    """A rig's calibration file.

    Attributes:
        rig: The rig's name (the config's ``name:``).
        written: When it was written (ISO 8601, UTC).
        method: ``hand``, ``guided`` or ``imported``.
        joints: By joint name, in the config's order.
        file: Where it was read from (for messages; ``""`` when not from a file).
    """

    rig: str
    written: str
    method: str
    joints: Mapping[str, CalibratedJoint]
    file: str = field(default="", compare=False)


def state_directory(environ: Mapping[str, str] | None = None) -> Path:
    """motiond's state folder: ``$STATE_DIRECTORY`` (systemd's ``StateDirectory=``, the first
    of a colon-separated list), else ``$XDG_STATE_HOME/motiond``, else
    ``~/.local/state/motiond``."""
    env = os.environ if environ is None else environ
    service = env.get("STATE_DIRECTORY", "")
    if service:
        return Path(service.split(":")[0])
    base = env.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "motiond"


def default_calibration_path(rig: str, environ: Mapping[str, str] | None = None) -> Path:
    """Where a rig's calibration lives when its config names none."""
    return state_directory(environ) / f"{rig}.calibration.yaml"


def previous_path(path: Path) -> Path:
    """Where the previous version of a calibration file is kept."""
    return path.with_name(path.name + ".prev")


# -- reading ------------------------------------------------------------------------------------
def read_calibration(path: Path) -> Calibration:
    """Read and validate the calibration file at ``path``.

    Raises:
        ConfigError: unreadable, or a value that is wrong, at its line.
    """
    return parse_calibration(read_config_file(path), str(path))


def _number(doc: ConfigDocument, path: tuple[str | int, ...], what: str) -> float:
    value = doc.get(path)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise doc.error(path, f"must be a finite number {what} (got {value!r})")
    return float(value)


def _text(doc: ConfigDocument, path: tuple[str | int, ...]) -> str:
    value = doc.get(path)
    if not isinstance(value, str) or not value:
        raise doc.error(path, f"must be a non-empty string (got {value!r})")
    return value


def _keys(doc: ConfigDocument, path: tuple[str | int, ...], allowed: tuple[str, ...]) -> None:
    value = doc.get(path) if path else doc.data
    if not isinstance(value, dict):
        raise doc.error(path, "must be a mapping")
    for key in value:
        if key not in allowed:
            raise doc.error((*path, key), f"unknown key; the keys here are {', '.join(allowed)}")
    for key in allowed:
        if key not in value and key not in ("by_id", "homing_offset"):
            raise doc.error(path, f"missing {key!r}")


def parse_calibration(text: str, file: str = "<calibration>") -> Calibration:
    """A calibration from its YAML text (see the module docstring for the format).

    Raises:
        ConfigError: the first problem, at its line: an unknown or missing key, a value of the
            wrong type, a direction other than ±1, a gear ratio ≤ 0, a range whose low end is
            not below its high end or that excludes the joint's zero.
    """
    doc = load_yaml_text(text, file)
    if doc.data is None:
        raise ConfigError(file, 0, "(top level)", "the file is empty; run motiond calibrate")
    _keys(doc, (), ("version", "rig", "written", "method", "joints"))
    version = doc.get(("version",))
    if version != FORMAT_VERSION:
        raise doc.error(("version",), f"must be {FORMAT_VERSION} (got {version!r})")
    method = _text(doc, ("method",))
    if method not in METHODS:
        raise doc.error(("method",), f"must be one of {', '.join(METHODS)} (got {method!r})")
    joints_data = doc.get(("joints",))
    if not isinstance(joints_data, dict) or not joints_data:
        raise doc.error(("joints",), "must be a non-empty mapping of joint name to calibration")
    joints = {}
    for name in joints_data:
        at: tuple[str | int, ...] = ("joints", name)
        _keys(doc, at, ("offset", "direction", "gear_ratio", "range", "servo", "homing_offset"))
        offset = _number(doc, (*at, "offset"), "[rad]")
        direction = doc.get((*at, "direction"))
        if direction not in (1, -1) or isinstance(direction, bool):
            raise doc.error((*at, "direction"), f"must be 1 or -1 (got {direction!r})")
        gear = _number(doc, (*at, "gear_ratio"), "(servo turns per joint turn)")
        if gear <= 0.0:
            raise doc.error((*at, "gear_ratio"), f"must be > 0 (got {gear})")
        span = doc.get((*at, "range"))
        if not isinstance(span, list) or len(span) != 2:
            raise doc.error((*at, "range"), f"must be [low, high] [rad or m] (got {span!r})")
        lower = _number(doc, (*at, "range", 0), "[rad or m]")
        upper = _number(doc, (*at, "range", 1), "[rad or m]")
        if not lower < upper:
            raise doc.error((*at, "range"), f"low end {lower} must be below high end {upper}")
        if not lower <= 0.0 <= upper:
            raise doc.error(
                (*at, "range"),
                f"[{lower}, {upper}] does not hold the joint's zero: the offset and the range "
                "were not measured together; calibrate the joint again",
            )
        homing = doc.get((*at, "homing_offset")) if "homing_offset" in joints_data[name] else None
        if homing is not None and (isinstance(homing, bool) or not isinstance(homing, int)):
            raise doc.error((*at, "homing_offset"), f"must be raw ticks or null (got {homing!r})")
        sat: tuple[str | int, ...] = (*at, "servo")
        _keys(doc, sat, ("bus", "id", "model", "port", "by_id"))
        servo_id = doc.get((*sat, "id"))
        if isinstance(servo_id, bool) or not isinstance(servo_id, int) or not 0 <= servo_id <= 253:
            raise doc.error((*sat, "id"), f"must be a servo ID 0..253 (got {servo_id!r})")
        by_id = doc.get((*sat, "by_id")) if "by_id" in doc.get(sat) else None
        if by_id is not None and not isinstance(by_id, str):
            raise doc.error((*sat, "by_id"), f"must be a path or null (got {by_id!r})")
        servo = CalibratedServo(
            _text(doc, (*sat, "bus")),
            servo_id,
            _text(doc, (*sat, "model")),
            _text(doc, (*sat, "port")),
            by_id,
        )
        joints[str(name)] = CalibratedJoint(
            str(name), offset, int(direction), gear, lower, upper, servo, homing
        )
    return Calibration(_text(doc, ("rig",)), _text(doc, ("written",)), method, joints, file)


# -- writing ------------------------------------------------------------------------------------
def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def dump_calibration(cal: Calibration) -> str:
    """The calibration as the YAML :func:`parse_calibration` reads (floats exact: ``repr``)."""
    lines = [
        f"# motiond calibration of rig {cal.rig!r}: written by motiond calibrate; the daemon",
        "# checks it against the servos at start. offset [rad]: the servo's shaft angle at the",
        "# joint's zero, from the model's centre; range [rad or m]: the joint's hard stops.",
        f"version: {FORMAT_VERSION}",
        f"rig: {_quote(cal.rig)}",
        f"written: {_quote(cal.written)}",
        f"method: {cal.method}",
        "joints:",
    ]
    for j in cal.joints.values():
        s = j.servo
        by_id = "null" if s.by_id is None else _quote(s.by_id)
        homing = "null" if j.homing_offset is None else str(j.homing_offset)
        lines += [
            f"  {_quote(j.joint)}:",
            f"    offset: {j.offset!r}",
            f"    direction: {j.direction}",
            f"    gear_ratio: {j.gear_ratio!r}",
            f"    range: [{j.lower!r}, {j.upper!r}]",
            f"    homing_offset: {homing}",
            f"    servo: {{bus: {_quote(s.bus)}, id: {s.id}, model: {_quote(s.model)}, "
            f"port: {_quote(s.port)}, by_id: {by_id}}}",
        ]
    return "\n".join(lines) + "\n"


def write_atomically(path: Path, text: str) -> Path | None:
    """Write ``text`` to ``path`` so that a crash at any moment leaves either the old file or
    the new one whole: a temporary file in the same folder, fsync, rename over ``path``, fsync
    of the folder. The version it replaces is kept as :func:`previous_path` (a hard link to
    it, or a copy where the file system has none, made before the rename).

    Returns:
        Where the previous version was kept, or ``None`` when there was none.

    Raises:
        OSError: the folder cannot be made or written (nothing at ``path`` changed).
    """
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    kept: Path | None = None
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        if path.exists():
            kept = previous_path(path)
            _keep_previous(path, kept)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_folder(folder)
    return kept


def _keep_previous(path: Path, prev: Path) -> None:
    """``prev`` := the file at ``path`` now, itself replaced atomically."""
    fd, staged = tempfile.mkstemp(prefix=f".{prev.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.unlink(staged)
    try:
        try:
            os.link(path, staged)
        except OSError:  # no hard links here (some FUSE/network file systems): a copy
            data = path.read_bytes()
            with open(staged, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        os.replace(staged, prev)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(staged)
        raise


def _fsync_folder(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
