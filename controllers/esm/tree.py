"""The syntax tree of ESM expressions, operations, triggers and transitions.

Built by :mod:`.syntax`, type-checked and compiled by :mod:`.expr` and :mod:`.transitions`.
Columns are 1-based within the text the node was parsed from.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "Assign",
    "Binary",
    "Call",
    "Expr",
    "FactTrigger",
    "InSet",
    "LabelTrigger",
    "Lit",
    "Name",
    "Op",
    "Receive",
    "Send",
    "TransitionSyntax",
    "Trigger",
    "Unary",
]


@dataclass(frozen=True, slots=True)
class Lit:
    """A literal: a number or ``true``/``false``."""

    value: bool | int | float
    col: int


@dataclass(frozen=True, slots=True)
class Name:
    """A name (``y_left``, ``S``) or a dotted name (``controller.y_left``)."""

    parts: tuple[str, ...]
    col: int

    @property
    def text(self) -> str:
        """The name as written."""
        return ".".join(self.parts)


@dataclass(frozen=True, slots=True)
class Unary:
    """``not e`` or ``-e``."""

    op: str
    operand: Expr
    col: int


@dataclass(frozen=True, slots=True)
class Binary:
    """``l op r`` for and/or, comparisons and arithmetic."""

    op: str
    left: Expr
    right: Expr
    col: int


@dataclass(frozen=True, slots=True)
class InSet:
    """``e in {a, b}`` (or ``not in``)."""

    operand: Expr
    items: tuple[Expr, ...]
    negated: bool
    col: int


Expr = Lit | Name | Unary | Binary | InSet


@dataclass(frozen=True, slots=True)
class Send:
    """``channel!message``."""

    channel: str
    message: Expr
    col: int


@dataclass(frozen=True, slots=True)
class Receive:
    """``channel?target``: a variable (distributed assignment) or a constant (match)."""

    channel: str
    target: Expr
    col: int


@dataclass(frozen=True, slots=True)
class Assign:
    """``var := expr``."""

    var: str
    value: Expr
    col: int


@dataclass(frozen=True, slots=True)
class Call:
    """``ns.verb(args)``: a command to the environment."""

    name: str
    args: tuple[Expr, ...]
    col: int


Op = Send | Receive | Assign | Call


@dataclass(frozen=True, slots=True)
class LabelTrigger:
    """``on label``: a local event, an event shared between machines, or a client event."""

    label: str
    col: int


@dataclass(frozen=True, slots=True)
class FactTrigger:
    """``on finished(m)``, ``on failed(m)``, ``on fault``, ``on fault(joint[, kind])``,
    ``on lost(peer)``, ``on joined(peer)``."""

    kind: str
    args: tuple[str, ...]
    col: int


Trigger = LabelTrigger | FactTrigger


@dataclass(frozen=True, slots=True)
class TransitionSyntax:
    """One transition as written (the one-line and the long form parse to this)."""

    source: str
    target: str
    trigger: Trigger | None
    guard: Expr | None
    after: str | None
    priority: int
    ops: tuple[Op, ...]
    after_expr: Expr | None = None
    """A timer written as an expression over parameters (``after(green + yellow)``); then
    ``after`` is None."""
