"""Type-checking ESM expressions and compiling them to closures over the network's memory.

A network keeps every machine's state, data variable and sensor sample in one flat list (its
*memory*); a compiled expression is a plain Python closure ``mem -> value`` built from the syntax
tree, so a guard costs a few attribute-free calls per tick and nothing is ever ``eval``-ed.

Names resolve through a :class:`Scope`: a machine's own variables, ``state`` (its own state),
the sensors, or — in invariants — ``machine`` (its state) and ``machine.var``.  A bare name that
resolves to nothing is a *symbol* (an enumeration value such as ``S`` or a command label such as
``lift``); a symbol is only accepted where the other side of a comparison, the assigned variable
or the channel's message type says which enumeration it belongs to.
"""

from __future__ import annotations

import difflib
import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

from .syntax import Binary, Expr, InSet, Lit, Name, Unary
from .types import BOOL, FLOAT, INT, BoolType, EnumType, FloatType, IntType, Type, Value
from .types import describe_type as _describe

__all__ = [
    "Compiled",
    "ExprProblem",
    "Ref",
    "Scope",
    "SlotUses",
    "SymbolType",
    "Typed",
    "check_expression",
    "did_you_mean",
    "require_type",
]

Compiled = Callable[[Sequence[Value]], Value]
"""A compiled expression: the network's memory → the value."""

Code = tuple[Any, ...]
"""What a compiled expression computes, for code generation (:func:`code_of`):
``("const", value)``, ``("slot", i)``, ``("not", f)``, ``("neg", f)``,
``("op", symbol, f, g)`` (``==``, ``!=``, ``<``, ``<=``, ``>``, ``>=``, ``+``, ``-``, ``*``,
``/``), ``("and", fs)``, ``("or", fs)``, ``("fold", f, ((symbol, g), ...))`` (a left-to-right
arithmetic chain) and ``("in", f, members, negated)``; each ``f``/``g`` a compiled expression."""


def described(fn: Compiled, code: Code) -> Compiled:
    """``fn``, recording what it computes (:data:`Code`) for :func:`code_of`."""
    cast(Any, fn).esm_code = code
    return fn


def code_of(fn: Compiled) -> Code | None:
    """What a compiled expression computes (:data:`Code`), or None if it was not described
    (the code generator then calls it)."""
    code: Code | None = getattr(fn, "esm_code", None)
    return code


class ExprProblem(ValueError):
    """An expression is ill-typed or names something unknown; ``column`` is 1-based."""

    def __init__(self, message: str, column: int, name: str = "") -> None:
        super().__init__(message)
        self.message = message
        self.column = column
        self.name = name


def did_you_mean(name: str, candidates: Sequence[str]) -> str:
    """``"; did you mean 'x'?"`` when a candidate is close to ``name``, else ``""``."""
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


@dataclass(frozen=True)
class Ref:
    """A resolved name: its memory slot and type (``kind``: state, var or sensor)."""

    slot: int
    type: Type
    kind: str
    label: str


class Scope(Protocol):
    """Where names in an expression resolve."""

    def resolve(self, name: Name) -> Ref | None:
        """The slot a name refers to, or None when it is no variable (maybe a symbol)."""
        ...

    def known_names(self) -> Sequence[str]:
        """Names that can be read here (for "did you mean")."""
        ...

    def known_symbols(self) -> Sequence[str]:
        """Enumeration values that exist anywhere (for "did you mean")."""
        ...


@dataclass
class SlotUses:
    """How compiled expressions read each memory slot (for the checker's abstraction).

    A slot every read of which compares it with a constant (``d < 20``, ``n == 3``,
    ``n in {1, 2}``) only matters through which side of those constants it is on: the checker
    then explores one value per interval instead of the whole range.

    Attributes:
        reads: slot → how many times an expression reads it.
        compared: slot → how many of those reads are comparisons with a number constant.
        constants: slot → the constants it is compared with.
    """

    reads: dict[int, int] = field(default_factory=dict)
    compared: dict[int, int] = field(default_factory=dict)
    constants: dict[int, set[int | float]] = field(default_factory=dict)

    def read(self, slot: int) -> None:
        """One read of ``slot``."""
        self.reads[slot] = self.reads.get(slot, 0) + 1

    def compare(self, slot: int, values: Sequence[Value]) -> None:
        """One read of ``slot`` that compares it with the number constants ``values``."""
        self.compared[slot] = self.compared.get(slot, 0) + 1
        out = self.constants.setdefault(slot, set())
        for v in values:
            if not isinstance(v, bool) and isinstance(v, (int, float)):
                out.add(v)

    def only_compared(self, slot: int) -> bool:
        """Whether every read of ``slot`` compares it with constants (or it is never read)."""
        return self.reads.get(slot, 0) == self.compared.get(slot, 0)


def _uses(scope: Scope) -> SlotUses | None:
    uses = getattr(scope, "uses", None)
    return uses if isinstance(uses, SlotUses) else None


def _note_comparison(scope: Scope, left: Typed, right: Typed) -> None:
    """Record ``slot OP constant`` (either way round) when the constant is a number."""
    uses = _uses(scope)
    if uses is None:
        return
    for a, b in ((left, right), (right, left)):
        if (
            a.slot is not None
            and b.const is not None
            and not isinstance(b.const, (bool, str))
            and isinstance(a.type, IntType)
        ):
            uses.compare(a.slot, (b.const,))
            return


@dataclass(frozen=True)
class SymbolType:
    """The type of a bare symbol whose enumeration is decided by its context."""

    name: str


@dataclass(frozen=True)
class Typed:
    """A checked expression: its type, its closure, the slots it reads, and its constant value.

    Attributes:
        type: the expression's type (a :class:`SymbolType` for a bare symbol).
        fn: the compiled closure ``mem -> value``.
        reads: the memory slots it reads.
        reads_float: whether it reads a float variable or sensor.
        const: the value when the expression is a constant (literal or symbol), else None.
    """

    type: Type | SymbolType
    fn: Compiled
    reads: frozenset[int] = field(default_factory=frozenset)
    reads_float: bool = False
    const: Value | None = None
    slot: int | None = None


def _describe_t(t: Type | SymbolType) -> str:
    return f"the symbol {t.name}" if isinstance(t, SymbolType) else _describe(t)


def _is_number(t: Type | SymbolType) -> bool:
    return isinstance(t, (IntType, FloatType))


def _const(value: Value) -> Compiled:
    return described(lambda mem: value, ("const", value))


def _slot(i: int) -> Compiled:
    return described(lambda mem: mem[i], ("slot", i))


def _unknown(name: Name, scope: Scope) -> ExprProblem:
    hint = did_you_mean(name.text, [*scope.known_names(), *scope.known_symbols()])
    return ExprProblem(f"unknown name {name.text!r}{hint}", name.col, name.text)


def require_type(typed: Typed, expected: Type, what: str, col: int, scope: Scope) -> Typed:
    """``typed`` fixed to ``expected`` (a symbol becomes an enum value) or an ExprProblem."""
    t = typed.type
    if isinstance(t, SymbolType):
        if isinstance(expected, EnumType) and t.name in expected.values:
            return Typed(expected, typed.fn, typed.reads, False, t.name)
        if isinstance(expected, EnumType):
            hint = did_you_mean(t.name, expected.values)
            raise ExprProblem(
                f"{t.name!r} is not a value of {what} {_describe(expected)}{hint}", col, t.name
            )
        raise ExprProblem(
            f"unknown name {t.name!r}"
            + did_you_mean(t.name, [*scope.known_names(), *scope.known_symbols()]),
            col,
            t.name,
        )
    ok = (
        (isinstance(expected, BoolType) and isinstance(t, BoolType))
        or (isinstance(expected, IntType) and isinstance(t, IntType))
        or (isinstance(expected, FloatType) and _is_number(t))
        or (
            isinstance(expected, EnumType)
            and isinstance(t, EnumType)
            and set(t.values) <= set(expected.values)
        )
    )
    if not ok:
        raise ExprProblem(f"{what} is {_describe(expected)} but the value is {_describe_t(t)}", col)
    return typed


_ARITH: dict[str, Callable[[Value, Value], Value]] = {
    "+": operator.add,
    "-": operator.sub,
    "*": operator.mul,
    "/": operator.truediv,
}
_ORDER: dict[str, Callable[[Value, Value], bool]] = {
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
}


def _compare_eq(node: Binary, left: Typed, right: Typed, scope: Scope) -> Typed:
    lt, rt = left.type, right.type
    if isinstance(lt, SymbolType) and isinstance(rt, SymbolType):
        hint = did_you_mean(lt.name, [*scope.known_names()])
        raise ExprProblem(
            f"unknown name {lt.name!r}: {lt.name!r} {node.op} {rt.name!r} compares two "
            f"constants{hint}",
            node.col,
            lt.name,
        )
    if isinstance(rt, SymbolType):
        if not isinstance(lt, EnumType):
            raise _bad_symbol(rt, lt, node, scope)
        right = require_type(right, lt, _side_name(node.left), node.col, scope)
    elif isinstance(lt, SymbolType):
        if not isinstance(rt, EnumType):
            raise _bad_symbol(lt, rt, node, scope)
        left = require_type(left, rt, _side_name(node.right), node.col, scope)
    else:
        comparable = (
            (_is_number(lt) and _is_number(rt))
            or (isinstance(lt, BoolType) and isinstance(rt, BoolType))
            or (
                isinstance(lt, EnumType)
                and isinstance(rt, EnumType)
                and bool(set(lt.values) & set(rt.values))
            )
        )
        if not comparable:
            raise ExprProblem(
                f"cannot compare {_describe_t(lt)} with {_describe_t(rt)} (they are never equal)",
                node.col,
            )
    _note_comparison(scope, left, right)
    fn = _binop(operator.eq if node.op == "==" else operator.ne, left, right)
    return Typed(BOOL, fn, left.reads | right.reads, left.reads_float or right.reads_float)


def _binop(op: Callable[[Any, Any], Any], left: Typed, right: Typed) -> Compiled:
    """``op(left, right)`` as a closure, reading slots and constants directly when it can
    (the common guards ``y == S`` and ``n + 1`` then cost one call)."""
    lf, rf = left.fn, right.fn
    i, j = left.slot, right.slot
    a, b = left.const, right.const
    code = ("op", _SYMBOLS[op], lf, rf)
    if i is not None and b is not None:
        return described(lambda m: op(m[i], b), code)
    if i is not None and j is not None:
        return described(lambda m: op(m[i], m[j]), code)
    if a is not None and j is not None:
        return described(lambda m: op(a, m[j]), code)
    return described(lambda m: op(lf(m), rf(m)), code)


_SYMBOLS: dict[Callable[[Any, Any], Any], str] = {
    operator.eq: "==",
    operator.ne: "!=",
    operator.lt: "<",
    operator.le: "<=",
    operator.gt: ">",
    operator.ge: ">=",
    operator.add: "+",
    operator.sub: "-",
    operator.mul: "*",
    operator.truediv: "/",
}


def _side_name(node: Expr) -> str:
    return f"{node.text!r}" if isinstance(node, Name) else "the other side"


def _bad_symbol(
    sym: SymbolType, other: Type | SymbolType, node: Binary, scope: Scope
) -> ExprProblem:
    hint = did_you_mean(sym.name, [*scope.known_names(), *scope.known_symbols()])
    return ExprProblem(
        f"unknown name {sym.name!r} (compared with {_describe_t(other)}){hint}",
        node.col,
        sym.name,
    )


def check_expression(node: Expr, scope: Scope) -> Typed:
    """Type-check ``node`` in ``scope`` and compile it.

    Raises:
        ExprProblem: naming the offending name and its column.
    """
    if isinstance(node, Lit):
        t: Type = (
            BOOL
            if isinstance(node.value, bool)
            else (INT if isinstance(node.value, int) else FLOAT)
        )
        return Typed(t, _const(node.value), const=node.value)
    if isinstance(node, Name):
        ref = scope.resolve(node)
        if ref is None:
            if len(node.parts) > 1 and node.text not in scope.known_symbols():
                raise _unknown(node, scope)  # (a state inside a composite state is On.Dim)
            return Typed(SymbolType(node.text), _const(node.text), const=node.text)
        is_float = isinstance(ref.type, FloatType)
        uses = _uses(scope)
        if uses is not None:
            uses.read(ref.slot)
        return Typed(ref.type, _slot(ref.slot), frozenset({ref.slot}), is_float, slot=ref.slot)
    if isinstance(node, Unary):
        inner = check_expression(node.operand, scope)
        f = inner.fn
        if node.op == "not":
            inner = require_type(inner, BOOL, "the operand of 'not'", node.col, scope)
            fn = described(lambda m: not f(m), ("not", f))
            return Typed(BOOL, fn, inner.reads, inner.reads_float)
        if isinstance(inner.type, SymbolType):
            raise _unknown(Name((inner.type.name,), node.col), scope)
        if not _is_number(inner.type):
            raise ExprProblem(f"'-' needs a number, not {_describe_t(inner.type)}", node.col)
        neg = described(lambda m: -f(m), ("neg", f))  # type: ignore[operator]
        return Typed(inner.type, neg, inner.reads, inner.reads_float)
    if isinstance(node, InSet):
        return _check_in(node, scope)
    if node.op in _CHAIN:
        return _check_chain(node, scope)
    left = check_expression(node.left, scope)
    right = check_expression(node.right, scope)
    if node.op in ("==", "!="):
        return _compare_eq(node, left, right, scope)
    reads = left.reads | right.reads
    rfloat = left.reads_float or right.reads_float
    for side in (left, right):
        _require_number(side, node, scope)
    _note_comparison(scope, left, right)
    return Typed(BOOL, _binop(_ORDER[node.op], left, right), reads, rfloat)


_CHAIN = {"and": "and", "or": "or", "+": "arith", "-": "arith", "*": "arith", "/": "arith"}
"""Left-associative operators whose chains (``a and b and …``, ``1 + 2 - 3 …``) are checked
and compiled as one n-ary node: a 30 000-term chain costs a loop, not 30 000 nested frames."""


def _spine(node: Binary) -> tuple[Expr, list[Binary]]:
    """The chain of same-kind operators down ``node``'s left side: its first operand and the
    operators from the innermost (leftmost) to ``node`` itself."""
    kind = _CHAIN[node.op]
    spine: list[Binary] = []
    cur: Expr = node
    while isinstance(cur, Binary) and _CHAIN.get(cur.op) == kind:
        spine.append(cur)
        cur = cur.left
    spine.reverse()
    return cur, spine


def _require_number(side: Typed, node: Binary, scope: Scope) -> None:
    if isinstance(side.type, SymbolType):
        raise _unknown(Name((side.type.name,), node.col), scope)
    if not _is_number(side.type):
        raise ExprProblem(f"'{node.op}' needs numbers, not {_describe_t(side.type)}", node.col)


def _check_chain(node: Binary, scope: Scope) -> Typed:
    first, spine = _spine(node)
    head = check_expression(first, scope)
    rights = [check_expression(b.right, scope) for b in spine]
    reads = head.reads.union(*(r.reads for r in rights))
    rfloat = head.reads_float or any(r.reads_float for r in rights)
    if node.op in ("and", "or"):
        op = node.op
        parts = [require_type(head, BOOL, f"the left side of '{op}'", spine[0].col, scope)]
        parts += [
            require_type(r, BOOL, f"the right side of '{op}'", b.col, scope)
            for b, r in zip(spine, rights, strict=True)
        ]
        fns = tuple(p.fn for p in parts)
        fn: Compiled
        if len(fns) == 2:
            lf, rf = fns
            fn = (lambda m: lf(m) and rf(m)) if op == "and" else (lambda m: lf(m) or rf(m))
        elif op == "and":
            fn = lambda m: all(f(m) for f in fns)  # noqa: E731
        else:
            fn = lambda m: any(f(m) for f in fns)  # noqa: E731
        return Typed(BOOL, described(fn, (op, fns)), reads, rfloat)
    _require_number(head, spine[0], scope)
    result: Type = head.type  # type: ignore[assignment]
    for b, r in zip(spine, rights, strict=True):
        _require_number(r, b, scope)
        both_int = isinstance(result, IntType) and isinstance(r.type, IntType)
        result = INT if both_int and b.op != "/" else FLOAT
    if len(spine) == 1:
        return Typed(result, _binop(_ARITH[node.op], head, rights[0]), reads, rfloat)
    start = head.fn
    steps = tuple((_ARITH[b.op], r.fn) for b, r in zip(spine, rights, strict=True))

    def fold(m: Sequence[Value]) -> Value:
        value = start(m)
        for apply, f in steps:
            value = apply(value, f(m))
        return value

    code = ("fold", start, tuple((_SYMBOLS[apply], f) for apply, f in steps))
    return Typed(result, described(fold, code), reads, rfloat)


def _inner_states(item: Typed, of: Type | SymbolType) -> list[Value]:
    """The states inside composite state ``item`` (``Working`` → ``Working.Approach``, …) when
    ``of`` is a flattened machine's states and ``item`` names a composite of it; else []."""
    if not isinstance(item.type, SymbolType) or not isinstance(of, EnumType):
        return []
    prefix = item.type.name + "."
    return [v for v in of.values if v.startswith(prefix)]


def _check_in(node: InSet, scope: Scope) -> Typed:
    operand = check_expression(node.operand, scope)
    if isinstance(operand.type, SymbolType):
        raise _unknown(Name((operand.type.name,), node.col), scope)
    values: list[Value] = []
    reads = operand.reads
    for item in node.items:
        typed = check_expression(item, scope)
        if typed.const is None:
            raise ExprProblem("the items of a set must be constants", node.col)
        inside = _inner_states(typed, operand.type)
        if inside:  # a composite state stands for every state inside it: arm in {Working}
            values += inside
            continue
        typed = require_type(typed, operand.type, "the left side of 'in'", node.col, scope)
        assert typed.const is not None
        values.append(typed.const)
    members = frozenset(values)
    uses = _uses(scope)
    if uses is not None and operand.slot is not None and isinstance(operand.type, IntType):
        uses.compare(operand.slot, values)
    f = operand.fn
    fn: Compiled = (lambda m: f(m) not in members) if node.negated else (lambda m: f(m) in members)
    return Typed(BOOL, described(fn, ("in", f, members, node.negated)), reads, operand.reads_float)
