"""Named parameters of a behaviour (``params:``) and the assumptions over them (``assume:``).

A parameter is a named constant: a duration (``green: 20 s``, held in seconds), a count
(``laps: 3``), a threshold (``near: 20``) or a flag (``verbose: false``).  Guards, assignments,
messages, properties, ``after(…)`` timers and ``int LO..HI`` ranges may name it; the loader puts
its value in place before type-checking, so a parameter costs nothing at run time and the
checker explores the network with the values it will run with.

A rig may override parameters where it instantiates the behaviour (the daemon's
``behaviour: {file: …, params: {…}}``, or :func:`~.loader.load_network`'s ``params=``).  An
override must name a declared parameter and keep its kind (a duration stays a duration).

Assumptions are conditions over the parameters only (``assume: ["yellow < green"]``), checked
once the overrides are in: one that does not hold refuses the behaviour with its file:line and
every value it read, with where each came from.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..config_source import ConfigDocument, KeyPath, SourceSpan, parse_quantity
from .expr import ExprProblem, Ref, check_expression, did_you_mean, require_type
from .syntax import (
    Assign,
    Binary,
    Call,
    Expr,
    InSet,
    Lit,
    Name,
    Op,
    Receive,
    Send,
    SyntaxProblem,
    TransitionSyntax,
    Unary,
    excerpt,
    parse_expression,
)
from .types import BOOL

__all__ = [
    "MAX_PARAMS",
    "Param",
    "ParamValue",
    "check_assumptions",
    "constant",
    "names_in",
    "read_params",
    "substitute",
    "substitute_transition",
    "substitute_type",
    "time_power",
]

MAX_PARAMS = 1000
"""The most parameters of one behaviour."""

ParamValue = bool | int | float
"""A parameter's value (a duration in seconds)."""

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_WORD = re.compile(r"(?<![A-Za-z0-9_])[A-Za-z_][A-Za-z0-9_]*")


@dataclass(frozen=True)
class Param:
    """One parameter.

    Attributes:
        name: its name.
        value: its value (a duration in seconds).
        duration: whether it was declared with a time unit (``20 s``, ``500 ms``).
        span: where it is declared.
        overridden: where an override set its value (None: the declared value).
    """

    name: str
    value: ParamValue
    duration: bool
    span: SourceSpan
    overridden: SourceSpan | None = None

    def show(self) -> str:
        """``green = 20 s (rig.yaml:9, overriding crossing.yaml:14)``."""
        if isinstance(self.value, bool):
            value = "true" if self.value else "false"
        elif self.duration:
            value = f"{self.value:g} s"
        else:
            value = f"{self.value:g}" if isinstance(self.value, float) else str(self.value)

        def at(span: SourceSpan) -> str:
            return str(span) if span.line else span.file

        where = (
            f"{at(self.overridden)}, overriding {at(self.span)}"
            if self.overridden
            else at(self.span)
        )
        return f"{self.name} = {value} ({where})"


def _value(doc: ConfigDocument, path: KeyPath, raw: Any, what: str) -> tuple[ParamValue, bool]:
    """A parameter's value and whether it is a duration."""
    if isinstance(raw, bool):
        return raw, False
    if isinstance(raw, int):
        return raw, False
    if isinstance(raw, float):
        if not math.isfinite(raw):
            raise doc.error(path, f"{what}: {raw!r} is not a finite number")
        return raw, False
    if isinstance(raw, str):
        try:
            seconds = parse_quantity(raw, "time", where=what)
        except ValueError:
            seconds = None
        if seconds is not None and re.search(r"[A-Za-zµ]", raw):
            if not math.isfinite(seconds):
                raise doc.error(path, f"{what}: {raw!r} is not a finite duration")
            return seconds, True
    raise doc.error(
        path,
        f"{what}: expected a number, true/false, or a duration such as '20 s' or '500 ms' "
        f"(got {raw!r})",
    )


def read_params(
    doc: ConfigDocument, raw: Any, overrides: ConfigDocument | None = None
) -> dict[str, Param]:
    """The ``params:`` of a behaviour with ``overrides`` applied.

    Args:
        doc: the behaviour; ``raw`` its ``params:`` value (None if absent).
        overrides: a mapping name → value (a ConfigDocument, for file:line in errors).

    Raises:
        ConfigError: a bad name or value, an override of an undeclared parameter or of
            another kind.
    """
    params: dict[str, Param] = {}
    if raw is not None:
        if not isinstance(raw, dict):
            raise doc.error(("params",), "params: maps each parameter's name to its value")
        if len(raw) > MAX_PARAMS:
            raise doc.error(("params",), f"{len(raw)} params; a behaviour may have {MAX_PARAMS}")
        for key, value in raw.items():
            path: KeyPath = ("params", key)
            if not isinstance(key, str) or not _NAME.match(key):
                raise doc.error(path, f"a parameter's name is a plain name, got {key!r}")
            number, duration = _value(doc, path, value, f"param {key!r}")
            params[key] = Param(key, number, duration, doc.where(path))
    if overrides is None:
        return params
    data = overrides.data
    if data is None:
        return params
    if not isinstance(data, dict):
        raise overrides.error((), "params: maps parameter names to their values for this rig")
    for key, value in data.items():
        path = (key,)
        declared = params.get(key) if isinstance(key, str) else None
        if declared is None:
            hint = did_you_mean(str(key), list(params))
            known = ", ".join(params) or "none"
            raise overrides.error(
                path,
                f"no parameter {key!r} in the behaviour ({doc.file}){hint}; its params: {known}",
            )
        number, duration = _value(overrides, path, value, f"param {key!r}")
        kind_ok = (
            duration == declared.duration
            and isinstance(number, bool) == isinstance(declared.value, bool)
            and (not isinstance(declared.value, int) or isinstance(number, int) or duration)
        )
        if not kind_ok:
            raise overrides.error(
                path,
                f"param {key!r} is declared as {_kind(declared)} at {declared.span}; the "
                f"override {value!r} is {_kind_of(number, duration)}",
            )
        params[key] = Param(key, number, duration, declared.span, overrides.where(path))
    return params


def _kind_of(value: ParamValue, duration: bool) -> str:
    if duration:
        return "a duration"
    if isinstance(value, bool):
        return "a flag (true/false)"
    return "an integer" if isinstance(value, int) else "a number"


def _kind(p: Param) -> str:
    return _kind_of(p.value, p.duration)


# ------------------------------------------------------------------ substitution


def substitute(node: Expr, values: Mapping[str, ParamValue]) -> Expr:
    """``node`` with every bare name of a parameter replaced by its value.

    Chains of binary operators (``a and b and …``) are walked along their left spine, so a long
    chain costs a loop; other nesting is bounded by the parser (50 levels).
    """
    if not values:
        return node
    if isinstance(node, Lit):
        return node
    if isinstance(node, Name):
        if len(node.parts) == 1 and node.parts[0] in values:
            return Lit(values[node.parts[0]], node.col)
        return node
    if isinstance(node, Unary):
        return Unary(node.op, substitute(node.operand, values), node.col)
    if isinstance(node, InSet):
        return InSet(
            substitute(node.operand, values),
            tuple(substitute(i, values) for i in node.items),
            node.negated,
            node.col,
        )
    spine: list[Binary] = []
    cur: Expr = node
    while isinstance(cur, Binary):
        spine.append(cur)
        cur = cur.left
    out = substitute(cur, values)
    for b in reversed(spine):
        out = Binary(b.op, out, substitute(b.right, values), b.col)
    return out


def _substitute_op(op: Op, values: Mapping[str, ParamValue]) -> Op:
    if isinstance(op, Send):
        return Send(op.channel, substitute(op.message, values), op.col)
    if isinstance(op, Receive):
        return Receive(op.channel, substitute(op.target, values), op.col)
    if isinstance(op, Assign):
        return Assign(op.var, substitute(op.value, values), op.col)
    assert isinstance(op, Call)
    return Call(op.name, tuple(substitute(a, values) for a in op.args), op.col)


def substitute_transition(
    syn: TransitionSyntax, values: Mapping[str, ParamValue]
) -> TransitionSyntax:
    """A transition with the parameters put in its guard and operations (not its timer, which
    :func:`constant` evaluates)."""
    if not values:
        return syn
    return TransitionSyntax(
        syn.source,
        syn.target,
        syn.trigger,
        None if syn.guard is None else substitute(syn.guard, values),
        syn.after,
        syn.priority,
        tuple(_substitute_op(op, values) for op in syn.ops),
        syn.after_expr,
    )


def substitute_type(text: str, params: Mapping[str, Param], what: str) -> str:
    """A type's text (``int 0..max_count``) with integer parameters put in its range.

    Raises:
        ValueError: a parameter in the range that is not an integer.
    """
    if not params or not text.lstrip().startswith("int"):
        return text

    def put(m: re.Match[str]) -> str:
        word = m.group()
        p = params.get(word)
        if p is None:
            return word
        if p.duration or isinstance(p.value, bool) or not isinstance(p.value, int):
            raise ValueError(
                f"{what}: param {word!r} is {_kind(p)} ({p.show()}); a range's bounds are integers"
            )
        return str(p.value)

    return _WORD.sub(put, text)


def names_in(node: Expr) -> list[Name]:
    """Every name read by ``node``, left to right (without recursion on operator chains)."""
    out: list[Name] = []
    stack: list[Expr] = [node]
    while stack:
        item = stack.pop()
        if isinstance(item, Name):
            out.append(item)
        elif isinstance(item, Unary):
            stack.append(item.operand)
        elif isinstance(item, Binary):
            stack += [item.right, item.left]
        elif isinstance(item, InSet):
            stack += [*reversed(item.items), item.operand]
    return out


def time_power(node: Expr, params: Mapping[str, Param]) -> int:
    """The power of seconds of an expression over parameters: 1 for a duration (``green``,
    ``green + yellow``, ``2 * yellow``), 0 for a plain number, -1 for a rate.

    Raises:
        ExprProblem: adding or comparing a duration with a plain number (``green + 1``: is
            that 1 s?) — write the number as a parameter with its unit.
    """
    if isinstance(node, Lit):
        return 0
    if isinstance(node, Name):
        p = params.get(node.text)
        return 1 if p is not None and p.duration else 0
    if isinstance(node, Unary):
        return time_power(node.operand, params)
    if isinstance(node, InSet):
        raise ExprProblem("a set is not a duration", node.col)
    spine: list[Binary] = []
    cur: Expr = node
    while isinstance(cur, Binary):
        spine.append(cur)
        cur = cur.left
    power = time_power(cur, params)
    for b in reversed(spine):
        right = time_power(b.right, params)
        if b.op == "*":
            power += right
        elif b.op == "/":
            power -= right
        elif b.op in ("+", "-"):
            if power != right:
                raise ExprProblem(
                    f"'{b.op}' adds a duration and a plain number (is that number seconds?); "
                    "declare it as a parameter with its unit",
                    b.col,
                )
        else:
            raise ExprProblem(f"'{b.op}' gives no duration", b.col)
    return power


class _NoNames:
    """A scope where no name resolves (an expression over parameters only)."""

    uses = None

    def __init__(self, params: Sequence[str]) -> None:
        self.params = params

    def resolve(self, name: Name) -> Ref | None:
        return None

    def known_names(self) -> Sequence[str]:
        return self.params

    def known_symbols(self) -> Sequence[str]:
        return ()


def _unknown_params(node: Expr, params: Mapping[str, Param], what: str) -> None:
    for name in names_in(node):
        if name.text not in params:
            hint = did_you_mean(name.text, list(params))
            known = ", ".join(params) or "none are declared"
            raise ExprProblem(
                f"{what} reads only parameters; {name.text!r} is none{hint} (params: {known})",
                name.col,
                name.text,
            )


def constant(node: Expr, params: Mapping[str, Param], what: str) -> ParamValue:
    """The value of an expression over parameters only (a timer's ``after(green + yellow)``).

    Raises:
        ExprProblem: a name that is no parameter, a type error, a division by zero.
    """
    _unknown_params(node, params, what)
    values = {k: p.value for k, p in params.items()}
    typed = check_expression(substitute(node, values), _NoNames(list(params)))
    try:
        value = typed.fn(())
    except ZeroDivisionError:
        raise ExprProblem(f"{what} divides by zero", 1) from None
    assert isinstance(value, (bool, int, float))
    return value


@dataclass(frozen=True)
class Assumption:
    """A checked ``assume:`` condition."""

    text: str
    span: SourceSpan


def check_assumptions(
    doc: ConfigDocument, raw: Any, params: Mapping[str, Param]
) -> tuple[Assumption, ...]:
    """Check every ``assume:`` condition with the parameters' final values.

    Raises:
        ConfigError: at the assumption's line: a condition that does not parse, reads
            something other than parameters, or does not hold — with every value it read and
            where each was set.
    """
    if raw is None:
        return ()
    items = [raw] if isinstance(raw, str) else raw
    if not isinstance(items, list):
        raise doc.error(("assume",), "assume: a condition over params, or a list of them")
    out: list[Assumption] = []
    for i, text in enumerate(items):
        path: KeyPath = ("assume",) if isinstance(raw, str) else ("assume", i)
        if not isinstance(text, str):
            raise doc.error(path, 'assume: each condition is text, e.g. "yellow < green"')
        try:
            tree = parse_expression(text)
            _unknown_params(tree, params, "an assumption")
            values = {k: p.value for k, p in params.items()}
            typed = require_type(
                check_expression(substitute(tree, values), _NoNames(list(params))),
                BOOL,
                "an assumption",
                1,
                _NoNames(list(params)),
            )
            try:
                holds = typed.fn(())
            except ZeroDivisionError:
                raise ExprProblem("divides by zero", 1) from None
        except (SyntaxProblem, ExprProblem) as exc:
            raise doc.error(
                path, f"assume: in {excerpt(text)!r}: {exc.message} (column {exc.column})"
            ) from None
        if not holds:
            read = dict.fromkeys(n.text for n in names_in(tree))
            shown = "; ".join(params[n].show() for n in read)
            raise doc.error(
                path,
                f"assumption {text!r} does not hold: {shown}. Change the parameters (or the "
                "override) so that it holds: the behaviour is designed and verified under it",
            )
        out.append(Assumption(text, doc.where(path)))
    return tuple(out)
