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

import copy
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml

__all__ = [
    "MAX_ALIAS_NODES",
    "MAX_CONFIG_BYTES",
    "MAX_NESTING",
    "MAX_NODES",
    "MAX_SCALAR_NUMBER_CHARS",
    "ConfigDocument",
    "ConfigError",
    "KeyPath",
    "SourceSpan",
    "decode_config_bytes",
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


MAX_CONFIG_BYTES = 1 << 20
"""The largest config or behaviour file read [bytes] (1 MiB; the bundled rigs are < 20 kB)."""

MAX_NESTING = 64
"""The deepest nesting of mappings and lists, aliases expanded (the bundled rigs use < 10)."""

MAX_NODES = 200_000
"""The most values (mappings, lists and scalars) in one document, aliases expanded."""

MAX_ALIAS_NODES = 10_000
"""The most values that aliases (``*name``) may add to a document by expanding their anchors."""

MAX_SCALAR_NUMBER_CHARS = 100
"""The longest number a YAML value may spell (a 5000-digit integer is no measurement)."""


def decode_config_bytes(raw: bytes, file: str = "<config>", size: int | None = None) -> str:
    """The text of a config file's bytes: at most :data:`MAX_CONFIG_BYTES`, UTF-8.

    Args:
        raw: the file's bytes (callers read at most ``MAX_CONFIG_BYTES + 1`` of them).
        file: the name errors are reported under.
        size: the file's size [bytes] when known (a reader stops at the limit).

    Raises:
        ConfigError: for a file over the size limit (naming its size and the limit) or bytes
            that are not UTF-8 (naming the byte offset, line and column of the first one).
    """
    if len(raw) > MAX_CONFIG_BYTES:
        total = (
            f"{size} bytes"
            if size is not None and size > MAX_CONFIG_BYTES
            else (f"{len(raw)} bytes" if len(raw) > MAX_CONFIG_BYTES + 1 else "over the limit")
        )
        raise ConfigError(
            file,
            0,
            "(file)",
            f"the file is {total} (see `ls -l {file}`); a config or behaviour "
            f"file may be at most {MAX_CONFIG_BYTES} bytes (1 MiB): keep clips and large data "
            "in their own files",
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line_start = raw.rfind(b"\n", 0, exc.start) + 1
        line = raw.count(b"\n", 0, exc.start) + 1
        column = len(raw[line_start : exc.start].decode("utf-8", errors="replace")) + 1
        raise ConfigError(
            file,
            line,
            "(file)",
            f"is not UTF-8 text: byte 0x{raw[exc.start]:02x} at byte offset {exc.start} "
            f"(line {line}, column {column}) cannot be decoded ({exc.reason}); save the file "
            "as UTF-8 (e.g. `iconv -f latin1 -t utf-8`)",
        ) from None
    return text[1:] if text.startswith("\ufeff") else text


class _SpanMap(Mapping[KeyPath, SourceSpan]):
    """Key path → :class:`SourceSpan`, stored as (line, column) pairs (a 1 MB file has a
    quarter of a million values; a span object each would double the load's memory)."""

    def __init__(self, file: str, raw: dict[KeyPath, tuple[int, int]]) -> None:
        self._file = file
        self._raw = raw

    def __getitem__(self, path: KeyPath) -> SourceSpan:
        line, column = self._raw[path]
        return SourceSpan(self._file, line, column)

    def __iter__(self) -> Iterator[KeyPath]:
        return iter(self._raw)

    def __len__(self) -> int:
        return len(self._raw)


_Loader: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_SCALARS: Any = yaml.SafeLoader("")  # resolves plain scalars' tags and constructs their values
_NUMBER_TAGS = frozenset({"tag:yaml.org,2002:int", "tag:yaml.org,2002:float"})
_MERGE_TAG = "tag:yaml.org,2002:merge"
_STR_TAG = "tag:yaml.org,2002:str"


@dataclass
class _Anchor:
    value: Any
    size: int  # values in it, aliases expanded
    depth: int  # nesting of mappings/lists in it (0 for a scalar)
    positions: list[tuple[KeyPath, tuple[int, int]]]  # relative to the anchored value


@dataclass
class _Open:
    """A mapping or list being built."""

    container: Any
    path: KeyPath
    anchor: str | None
    first_position: int  # index into _Builder.order where its children's positions start
    is_list: bool
    size: int = 1
    depth: int = 1
    key: Any = None
    has_key: bool = False


class _Builder:
    """Plain data and positions from a stream of YAML events, iteratively and within limits.

    Nothing is expanded beyond the limits: an alias adds its anchor's size (known when the
    anchor closed) before its value is copied, so a "billion laughs" stops at the alias that
    crosses :data:`MAX_ALIAS_NODES` having built a few thousand values.
    """

    def __init__(self, file: str) -> None:
        self.file = file
        self.positions: dict[KeyPath, tuple[int, int]] = {}
        self.order: list[KeyPath] = []  # positions' paths in order, while an anchor is open
        self.anchoring = 0
        self.anchors: dict[str, _Anchor] = {}
        self.stack: list[_Open] = []
        self.nodes = 0
        self.alias_nodes = 0
        self.root: Any = None
        self.plain: dict[str, Any] = {}  # plain scalar text → value (resolving is slow)

    def fail(self, mark: Any, path: KeyPath, problem: str) -> ConfigError:
        line = mark.line + 1 if mark is not None else 0
        return ConfigError(self.file, line, format_key_path(path), problem)

    def place(self, path: KeyPath, mark: Any) -> None:
        self.positions[path] = (mark.line + 1, mark.column + 1)
        if self.anchoring:
            self.order.append(path)

    def child_path(self, mark: Any) -> KeyPath | None:
        """The key path of the value starting at ``mark`` (None when it is a mapping key)."""
        if not self.stack:
            self.place((), mark)
            return ()
        top = self.stack[-1]
        if top.is_list:
            path: KeyPath = (*top.path, len(top.container))
            self.place(path, mark)
            return path
        if not top.has_key:
            return None
        return (*top.path, top.key)

    def count(self, mark: Any, path: KeyPath, size: int) -> None:
        self.nodes += size
        if self.nodes > MAX_NODES:
            raise self.fail(
                mark,
                path,
                f"the document has more than {MAX_NODES} values (mappings, lists and scalars, "
                "aliases expanded); split it, or keep large data out of the config",
            )

    def add(self, value: Any, mark: Any, size: int, depth: int) -> None:
        """Put a finished value into the open mapping or list (or make it the document)."""
        if not self.stack:
            self.root = value
            return
        top = self.stack[-1]
        top.size += size
        if depth >= top.depth:
            top.depth = depth + 1
        if top.is_list:
            top.container.append(value)
        elif top.has_key:
            top.container[top.key] = value
            top.has_key = False
        else:
            self.add_key(top, value, mark)

    def add_key(self, top: _Open, key: Any, mark: Any) -> None:
        if isinstance(key, (dict, list)):
            raise self.fail(
                mark, top.path, "a mapping key must be a plain value (got a mapping or list)"
            )
        child: KeyPath = (*top.path, key)
        if key in top.container:
            raise self.fail(
                mark,
                (*top.path, str(key)),
                f"duplicate key (first given at line {self.positions[child][0]}); "
                "remove one of them",
            )
        self.place(child, mark)  # a key's line reads best
        top.key, top.has_key = key, True

    def scalar(self, event: Any) -> None:
        mark = event.start_mark
        self.nodes += 1
        if self.nodes > MAX_NODES:
            self.count(mark, self.where(mark), 0)
        if self.stack:
            top = self.stack[-1]
            if top.is_list:
                self.place((*top.path, len(top.container)), mark)
        else:
            self.place((), mark)
        tag = event.tag
        text = event.value
        if (tag is None or tag == "!") and not event.implicit[0]:
            value: Any = text  # quoted or block text: a string
        elif tag is None and text in self.plain:
            value = self.plain[text]
        else:
            value = self.construct(event)
            if tag is None:
                self.plain[text] = value
        if event.anchor is not None:
            self.anchor(event.anchor, mark, _Anchor(value, 1, 0, []))
        self.add(value, mark, 1, 0)

    def where(self, mark: Any) -> KeyPath:
        """The key path of the value at ``mark`` for an error (its parent's for a key)."""
        if not self.stack:
            return ()
        top = self.stack[-1]
        if top.is_list:
            return (*top.path, len(top.container))
        return (*top.path, top.key) if top.has_key else top.path

    def construct(self, event: Any) -> Any:
        """A scalar's value through PyYAML's safe resolver and constructors."""
        mark = event.start_mark
        tag = event.tag
        if tag is None or tag == "!":
            tag = _SCALARS.resolve(yaml.ScalarNode, event.value, event.implicit)
        if tag == _MERGE_TAG:
            raise self.fail(
                mark,
                self.where(mark),
                "merge keys (<<: *anchor) are not supported; write the keys out, or use an "
                "alias for the whole value",
            )
        if tag in _NUMBER_TAGS and len(event.value) > MAX_SCALAR_NUMBER_CHARS:
            raise self.fail(
                mark,
                self.where(mark),
                f"a number of {len(event.value)} characters; numbers may have at most "
                f"{MAX_SCALAR_NUMBER_CHARS}",
            )
        node = yaml.ScalarNode(tag, event.value, mark, event.end_mark, event.style)
        construct = _SCALARS.yaml_constructors.get(tag, _SCALARS.yaml_constructors[None])
        try:
            return construct(_SCALARS, node)
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc)
            raise self.fail(mark, self.where(mark), f"invalid value: {problem}") from None
        except (ValueError, OverflowError, TypeError) as exc:
            raise self.fail(mark, self.where(mark), f"invalid {tag} value: {exc}") from None

    def anchor(self, name: str, mark: Any, anchor: _Anchor) -> None:
        if name in self.anchors or any(o.anchor == name for o in self.stack):
            raise self.fail(mark, self.where(mark), f"the anchor &{name} is defined twice")
        self.anchors[name] = anchor

    def start(self, event: Any, container: dict[Any, Any] | list[Any]) -> None:
        mark = event.start_mark
        path = self.child_path(mark)
        if path is None:
            raise self.fail(
                mark,
                self.stack[-1].path,
                "a mapping key must be a plain value (got a mapping or list)",
            )
        if len(self.stack) >= MAX_NESTING:
            raise self.fail(mark, path, _too_deep(""))
        self.count(mark, path, 1)
        name = event.anchor
        if name is not None:
            if name in self.anchors or any(o.anchor == name for o in self.stack):
                raise self.fail(mark, path, f"the anchor &{name} is defined twice; rename one")
            self.anchoring += 1
        is_list = isinstance(container, list)
        self.stack.append(_Open(container, path, name, len(self.order), is_list))

    def end(self, event: Any) -> None:
        top = self.stack.pop()
        if top.anchor is not None:
            n = len(top.path)
            rel = [(p[n:], self.positions[p]) for p in self.order[top.first_position :]]
            self.anchors[top.anchor] = _Anchor(top.container, top.size, top.depth, rel)
            self.anchoring -= 1
            if not self.anchoring:
                self.order.clear()
        self.add(top.container, event.start_mark, top.size, top.depth)

    def alias(self, event: Any) -> None:
        mark = event.start_mark
        name = event.anchor
        where = self.where(mark)
        anchor = self.anchors.get(name)
        if anchor is None:
            if any(o.anchor == name for o in self.stack):
                raise self.fail(
                    mark,
                    where,
                    f"the alias *{name} refers to itself (it is inside &{name}): a recursive "
                    "structure has no end; remove the alias",
                )
            raise self.fail(mark, where, f"the alias *{name} has no anchor &{name} before it")
        self.alias_nodes += anchor.size
        if self.alias_nodes > MAX_ALIAS_NODES:
            raise self.fail(
                mark,
                where,
                f"aliases expand to more than {MAX_ALIAS_NODES} values (at *{name}, which "
                f"holds {anchor.size}); nested aliases multiply (a 'billion laughs'): write "
                "the data out or use fewer aliases",
            )
        if len(self.stack) + anchor.depth > MAX_NESTING:
            raise self.fail(
                mark,
                where,
                f"with *{name} expanded, mappings and lists are nested more than {MAX_NESTING} "
                "deep; flatten the structure",
            )
        self.count(mark, where, anchor.size)
        path = self.child_path(mark)
        value = copy.deepcopy(anchor.value)
        if path is not None:
            for rel, span in anchor.positions:
                full = path + rel
                self.positions[full] = span
                if self.anchoring:
                    self.order.append(full)
        self.add(value, mark, anchor.size, anchor.depth)


def _too_deep(detail: str) -> str:
    return (
        f"mappings and lists are nested more than {MAX_NESTING} deep"
        + (f" ({detail})" if detail else "")
        + "; flatten the structure"
    )


def _build(text: str, file: str) -> tuple[Any, dict[KeyPath, tuple[int, int]]]:
    builder = _Builder(file)
    documents = 0
    scalar, start, end, alias = builder.scalar, builder.start, builder.end, builder.alias
    for event in yaml.parse(text, Loader=_Loader):
        kind = type(event)
        if kind is yaml.ScalarEvent:
            scalar(event)
        elif kind is yaml.MappingStartEvent:
            start(event, {})
        elif kind is yaml.SequenceStartEvent:
            start(event, [])
        elif kind is yaml.MappingEndEvent or kind is yaml.SequenceEndEvent:
            end(event)
        elif kind is yaml.AliasEvent:
            alias(event)
        elif kind is yaml.DocumentStartEvent:
            documents += 1
            if documents > 1:
                raise builder.fail(
                    event.start_mark,
                    (),
                    "a second YAML document (---): a config is one document; remove the "
                    "second or put it in a file of its own",
                )
    return builder.root, builder.positions


def load_yaml_text(text: str, file: str = "<config>") -> ConfigDocument:
    """Parse one YAML document, keeping the position of every key path.

    The parse is iterative and bounded: at most :data:`MAX_NESTING` levels,
    :data:`MAX_NODES` values, :data:`MAX_ALIAS_NODES` values added by aliases, numbers of
    at most :data:`MAX_SCALAR_NUMBER_CHARS` characters.  (The text's size is bounded by
    :func:`decode_config_bytes`, which the file readers use.)

    Args:
        text: the YAML source.
        file: the name to report errors under (usually the file's path).

    Raises:
        ConfigError: on a YAML syntax error (with its line), a duplicate key, a recursive or
            undefined alias, a value of an unknown tag, or any limit above (naming it); an
            empty document gives ``data = None``.
    """
    try:
        data, positions = _build(text, file)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 0
        if "maximum nesting depth" in str(exc.problem):  # libyaml's own guard, at 1000
            raise ConfigError(file, line, "(syntax)", _too_deep(f"{exc.problem}")) from None
        raise ConfigError(file, line, "(syntax)", f"invalid YAML: {exc.problem}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(file, 0, "(syntax)", f"invalid YAML: {exc}") from None
    if data is None and not positions:
        return ConfigDocument(file, None, {})
    return ConfigDocument(file, data, _SpanMap(file, positions))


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
