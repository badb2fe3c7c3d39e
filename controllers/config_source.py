"""YAML configuration text with source positions, and quantities with units.

Every layer that reads part of a rig config (the kinematics, the behaviour network, the buses)
reports errors as ``file:line: key.path: what is wrong — what to do``.  This module parses YAML
text once into plain Python data *and* a map from key paths to their line and column, so
validators can work on ordinary dicts and lists and still say where a value came from.

It does no I/O: callers read the file and pass its text and name.

Quantities: a plain number is in SI units (m, rad, s, kg, …); a string may carry a unit
(``"90 deg"``, ``"90°"``, ``"25 mm"``, ``"0.5s"``, ``"500 ms"``, ``"300 g"``), converted once here.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml

__all__ = [
    "ConfigDocument",
    "ConfigError",
    "KeyPath",
    "SourceSpan",
    "format_key_path",
    "load_yaml_text",
    "parse_quantity",
]

KeyPath = tuple[str | int, ...]
"""A path into a config: mapping keys and sequence indices, e.g. ``("joints", "elbow")``."""


@dataclass(frozen=True)
class SourceSpan:
    """Where a value starts in its source text (1-based line and column)."""

    file: str
    line: int
    column: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}"


def format_key_path(path: KeyPath) -> str:
    """``("joints", "elbow", "limits", 0)`` → ``"joints.elbow.limits[0]"``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + part
    return out or "(top level)"


class ConfigError(ValueError):
    """A config is wrong: says what, where (file:line and key path) and what to do.

    Attributes:
        file: the config's file name.
        line: 1-based line of the offending value (0 when unknown).
        key: the key path as text (``joints.elbow.limits``).
        problem: what is wrong, and what to do about it.
    """

    def __init__(self, file: str, line: int, key: str, problem: str) -> None:
        self.file = file
        self.line = line
        self.key = key
        self.problem = problem
        where = f"{file}:{line}" if line else file
        super().__init__(f"{where}: {key}: {problem}")


@dataclass(frozen=True)
class ConfigDocument:
    """Parsed YAML (plain dicts, lists and scalars) with the position of every key path.

    Attributes:
        file: the name errors are reported under.
        data: the document as plain Python data.
        positions: the source span of each key path's value.
        root: the key path of ``data`` within the whole document (for sub-documents).
    """

    file: str
    data: Any
    positions: Mapping[KeyPath, SourceSpan] = field(repr=False)
    root: KeyPath = ()

    def where(self, path: KeyPath = ()) -> SourceSpan:
        """The span of ``path`` (relative to this document), or of its nearest known ancestor."""
        full = self.root + tuple(path)
        while True:
            span = self.positions.get(full)
            if span is not None:
                return span
            if not full:
                return SourceSpan(self.file, 0, 0)
            full = full[:-1]

    def error(self, path: KeyPath, problem: str) -> ConfigError:
        """A :class:`ConfigError` for ``path`` (relative to this document)."""
        span = self.where(path)
        return ConfigError(self.file, span.line, format_key_path(self.root + tuple(path)), problem)

    def get(self, path: KeyPath) -> Any:
        """The value at ``path`` (relative), or raise a :class:`ConfigError` naming the gap."""
        value: Any = self.data
        for i, part in enumerate(path):
            if (
                isinstance(part, int)
                and isinstance(value, list)
                and -len(value) <= part < len(value)
            ):
                value = value[part]
            elif isinstance(part, str) and isinstance(value, dict) and part in value:
                value = value[part]
            else:
                raise self.error(tuple(path[:i]), f"has no {part!r}")
        return value

    def sub(self, path: KeyPath) -> ConfigDocument:
        """The document rooted at ``path`` (relative); positions stay those of the whole file."""
        return ConfigDocument(self.file, self.get(path), self.positions, self.root + tuple(path))


def _span(file: str, node: yaml.Node) -> SourceSpan:
    mark = node.start_mark
    return SourceSpan(file, mark.line + 1, mark.column + 1)


def _convert(
    node: yaml.Node, path: KeyPath, file: str, positions: dict[KeyPath, SourceSpan]
) -> Any:
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = _convert(key_node, (*path, "<key>"), file, {})
            if isinstance(key, (dict, list)):
                raise ConfigError(
                    file,
                    key_node.start_mark.line + 1,
                    format_key_path(path),
                    "a mapping key must be a plain value (got a mapping or list)",
                )
            child: KeyPath = (*path, key)
            if key in out:
                raise ConfigError(
                    file,
                    key_node.start_mark.line + 1,
                    format_key_path((*path, str(key))),
                    f"duplicate key (first given at line {positions[child].line}); "
                    "remove one of them",
                )
            positions[child] = _span(file, key_node)  # a key's line reads best
            out[key] = _convert(value_node, child, file, positions)
        return out
    if isinstance(node, yaml.SequenceNode):
        items = []
        for i, item in enumerate(node.value):
            index: KeyPath = (*path, i)
            positions[index] = _span(file, item)
            items.append(_convert(item, index, file, positions))
        return items
    assert isinstance(node, yaml.ScalarNode)
    return yaml.safe_load(yaml.serialize(node))


def load_yaml_text(text: str, file: str = "<config>") -> ConfigDocument:
    """Parse one YAML document, keeping the position of every key path.

    Args:
        text: the YAML source.
        file: the name to report errors under (usually the file's path).

    Raises:
        ConfigError: on a YAML syntax error (with its line), a duplicate key, or an alias
            cycle; an empty document gives ``data = None``.
    """
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 0
        raise ConfigError(file, line, "(syntax)", f"invalid YAML: {exc.problem}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(file, 0, "(syntax)", f"invalid YAML: {exc}") from exc
    positions: dict[KeyPath, SourceSpan] = {}
    if node is None:
        return ConfigDocument(file, None, positions)
    positions[()] = _span(file, node)
    data = _convert(node, (), file, positions)
    return ConfigDocument(file, data, positions)


_UNITS: dict[str, dict[str, float]] = {
    "angle": {"rad": 1.0, "deg": math.pi / 180.0, "°": math.pi / 180.0, "rev": 2.0 * math.pi},
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "min": 60.0},
    "mass": {"kg": 1.0, "g": 1e-3},
    "angular_velocity": {
        "rad/s": 1.0,
        "deg/s": math.pi / 180.0,
        "°/s": math.pi / 180.0,
        "rpm": 2.0 * math.pi / 60.0,
    },
    "angular_acceleration": {"rad/s^2": 1.0, "rad/s2": 1.0, "deg/s^2": math.pi / 180.0},
    "velocity": {"m/s": 1.0, "mm/s": 1e-3},
    "torque": {"N·m": 1.0, "Nm": 1.0, "N*m": 1.0, "mNm": 1e-3},
    "current": {"A": 1.0, "mA": 1e-3},
    "voltage": {"V": 1.0, "mV": 1e-3},
    "frequency": {"Hz": 1.0, "kHz": 1e3},
    "temperature": {"C": 1.0, "°C": 1.0, "degC": 1.0},
    "inertia": {"kg·m^2": 1.0, "kg*m^2": 1.0, "kgm2": 1.0, "g·cm^2": 1e-7, "g*cm^2": 1e-7},
}
_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S.*?)?\s*$")


def parse_quantity(
    value: object, kind: str, *, where: str = "value", default_unit: str | None = None
) -> float:
    """Convert a config value to SI units.

    Args:
        value: a number (in ``default_unit``, or SI when None) or a string ``"<number> <unit>"``.
        kind: ``"angle"``, ``"length"``, ``"time"``, ``"mass"``, ``"angular_velocity"``, … .
        where: how to name the value in an error message.
        default_unit: the unit of a bare number (e.g. ``"deg"`` for a section declared in degrees).

    Returns:
        The value in SI units [rad, m, s, kg, rad/s, N·m, A, V, Hz, °C, kg·m²].

    Raises:
        ValueError: naming ``where``, the value, and the units accepted for ``kind``.
    """
    units = _UNITS[kind]
    accepted = ", ".join(units)
    if isinstance(value, bool):
        raise ValueError(
            f"{where} must be a number or a string with a unit ({accepted}); got {value!r}"
        )
    if isinstance(value, (int, float)):
        number, unit = float(value), default_unit
    elif isinstance(value, str):
        match = _QUANTITY.match(value)
        if match is None:
            raise ValueError(
                f"{where} must be a number with an optional unit ({accepted}); got {value!r}"
            )
        number, unit = float(match.group(1)), match.group(2) or default_unit
    else:
        raise ValueError(
            f"{where} must be a number or a string with a unit ({accepted}); got {value!r}"
        )
    if not math.isfinite(number):
        raise ValueError(f"{where} must be finite; got {value!r}")
    if unit is None:
        return number
    if unit not in units:
        raise ValueError(
            f"{where}: unknown {kind} unit {unit!r} in {value!r}; use one of {accepted}"
        )
    return number * units[unit]
