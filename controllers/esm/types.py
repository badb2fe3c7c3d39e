"""Value types of ESM data variables, sensors and channel messages.

The checker explores every value a guard can read, so the types that may appear in guards are
finite: ``bool``, bounded ``int lo..hi`` and enumerations (a list of symbols, e.g. a machine's
states).  ``float`` variables exist for values handed to local controllers (targets, speeds) and
may be assigned and sent, but never read by a guard.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = [
    "BOOL",
    "FLOAT",
    "INT",
    "MAX_BOUND_DIGITS",
    "MAX_ENUM_VALUES",
    "BoolType",
    "EnumType",
    "FloatType",
    "IntType",
    "Type",
    "Value",
    "default_value",
    "describe_type",
    "domain",
    "fits",
    "is_finite",
    "parse_type",
]

Value = bool | int | float | str
"""A run-time value: bools, ints, floats, and enumeration symbols as ``str``."""


@dataclass(frozen=True)
class BoolType:
    """``bool``."""


@dataclass(frozen=True)
class IntType:
    """An integer, bounded to ``lo..hi`` for declared variables (both None for expressions)."""

    lo: int | None = None
    hi: int | None = None


@dataclass(frozen=True)
class FloatType:
    """A real number [SI units of whatever it measures]."""


@dataclass(frozen=True)
class EnumType:
    """A finite set of symbols, in declaration order (the first is the default)."""

    values: tuple[str, ...]


Type = BoolType | IntType | FloatType | EnumType

BOOL = BoolType()
INT = IntType()
FLOAT = FloatType()

MAX_BOUND_DIGITS = 40
"""The most digits in a bound of ``int LO..HI`` (the range itself is never built)."""

MAX_ENUM_VALUES = 1000
"""The most symbols in one enumeration."""

_INT_RANGE = re.compile(r"^int\s+(-?\d+)\s*\.\.\s*(-?\d+)$")
_ENUM_TEXT = re.compile(r"^\[(.*)\]$")
_SYMBOL = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def describe_type(t: Type) -> str:
    """The type as written in a config: ``bool``, ``int 0..3``, ``float``, ``[S, T]``."""
    if isinstance(t, BoolType):
        return "bool"
    if isinstance(t, IntType):
        return "int" if t.lo is None or t.hi is None else f"int {t.lo}..{t.hi}"
    if isinstance(t, FloatType):
        return "float"
    return "[" + ", ".join(t.values) + "]"


def parse_type(spec: object) -> Type:
    """A type from its config form.

    Args:
        spec: ``"bool"``, ``"int 0..3"``, ``"float"``, a list of symbols ``[S, T]`` or its text
            ``"[S, T]"``.

    Raises:
        ValueError: saying which forms are accepted.
    """
    accepted = "use bool, int LO..HI, float, or a list of symbols such as [S, T]"
    if isinstance(spec, list):
        symbols = spec
    elif isinstance(spec, str):
        text = spec.strip()
        if text == "bool":
            return BOOL
        if text == "float":
            return FLOAT
        if text == "int":
            raise ValueError(f"an int needs a range, e.g. 'int 0..10' (got {spec!r})")
        match = _INT_RANGE.match(text)
        if match:
            for bound in match.groups():
                if len(bound.lstrip("-")) > MAX_BOUND_DIGITS:
                    raise ValueError(
                        f"an int bound of {len(bound.lstrip('-'))} digits; bounds may have at "
                        f"most {MAX_BOUND_DIGITS}"
                    )
            lo, hi = int(match.group(1)), int(match.group(2))
            if lo > hi:
                raise ValueError(f"empty int range {lo}..{hi}: write the lower bound first")
            return IntType(lo, hi)
        enum = _ENUM_TEXT.match(text)
        if not enum:
            raise ValueError(f"unknown type {spec!r}: {accepted}")
        symbols = [s.strip() for s in enum.group(1).split(",") if s.strip()]
    else:
        raise ValueError(f"unknown type {spec!r}: {accepted}")
    if len(symbols) > MAX_ENUM_VALUES:
        raise ValueError(
            f"an enumeration of {len(symbols)} values; at most {MAX_ENUM_VALUES} (a sensor or "
            "variable with that many cases is an int range)"
        )
    names: list[str] = []
    seen: set[str] = set()
    for s in symbols:
        if not isinstance(s, str) or not _SYMBOL.match(s):
            raise ValueError(f"enumeration values must be plain names (got {s!r})")
        if s in seen:
            raise ValueError(f"enumeration value {s!r} is listed twice")
        seen.add(s)
        if s in ("true", "false", "and", "or", "not", "in", "state"):
            raise ValueError(f"{s!r} is a reserved word and cannot be an enumeration value")
        names.append(s)
    if not names:
        raise ValueError("an enumeration needs at least one value")
    return EnumType(tuple(names))


def is_finite(t: Type) -> bool:
    """Whether the checker can enumerate ``t``."""
    if isinstance(t, IntType):
        return t.lo is not None and t.hi is not None
    return not isinstance(t, FloatType)


def domain(t: Type) -> Sequence[Value]:
    """Every value of a finite type, lazily (an int range is a :class:`range`, never a list);
    a float has one representative (guards never read it)."""
    if isinstance(t, BoolType):
        return (False, True)
    if isinstance(t, IntType):
        assert t.lo is not None
        assert t.hi is not None
        return range(t.lo, t.hi + 1)
    if isinstance(t, FloatType):
        return (0.0,)
    return t.values


def default_value(t: Type) -> Value:
    """The initial value when a config gives none: false, the lower bound, 0.0, the first symbol."""
    if isinstance(t, BoolType):
        return False
    if isinstance(t, IntType):
        return 0 if t.lo is None else t.lo
    if isinstance(t, FloatType):
        return 0.0
    return t.values[0]


def fits(t: Type, value: object) -> bool:
    """Whether ``value`` belongs to ``t`` (bools are not ints here)."""
    if isinstance(t, BoolType):
        return isinstance(value, bool)
    if isinstance(t, IntType):
        if isinstance(value, bool) or not isinstance(value, int):
            return False
        return (t.lo is None or value >= t.lo) and (t.hi is None or value <= t.hi)
    if isinstance(t, FloatType):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, str) and value in t.values
