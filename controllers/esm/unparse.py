"""Syntax trees back to text: the inverse of :mod:`.syntax` (``parse(unparse(t))`` is ``t``
up to columns).

Used to rewrite a behaviour's names by role (:mod:`.rig_rename`) without touching the text of
anything else.  Parentheses are written only where the grammar needs them, so a long chain of
``and`` stays within :data:`~.syntax.MAX_EXPR_NESTING`.
"""

from __future__ import annotations

from .tree import (
    Assign,
    Binary,
    Call,
    Expr,
    FactTrigger,
    InSet,
    LabelTrigger,
    Lit,
    Name,
    Op,
    Receive,
    Send,
    TransitionSyntax,
    Trigger,
    Unary,
)

__all__ = ["unparse_expression", "unparse_op", "unparse_transition", "unparse_trigger"]

# binding strength as the parser's levels: or < and < not < comparison/in < sum < term < -x
_LEVEL = {"or": 1, "and": 2, "==": 4, "!=": 4, "<": 4, "<=": 4, ">": 4, ">=": 4}
_LEVEL |= {"+": 5, "-": 5, "*": 6, "/": 6}
_ATOM = 8


def _level(e: Expr) -> int:
    if isinstance(e, Binary):
        return _LEVEL[e.op]
    if isinstance(e, InSet):
        return 4
    if isinstance(e, Unary):
        return 3 if e.op == "not" else 7
    return _ATOM


def _wrap(e: Expr, at_least: int) -> str:
    text = unparse_expression(e)
    return text if _level(e) >= at_least else f"({text})"


def unparse_expression(e: Expr) -> str:
    """An expression as text the parser reads back to the same tree."""
    if isinstance(e, Lit):
        if isinstance(e.value, bool):
            return "true" if e.value else "false"
        return repr(e.value)
    if isinstance(e, Name):
        return e.text
    if isinstance(e, Unary):
        if e.op == "not":
            return "not " + _wrap(e.operand, 3)
        return "-" + _wrap(e.operand, 7)
    if isinstance(e, InSet):
        items = ", ".join(_wrap(i, 5) for i in e.items)
        return f"{_wrap(e.operand, 5)} {'not in' if e.negated else 'in'} {{{items}}}"
    level = _LEVEL[e.op]
    if level == 4:  # comparisons do not chain: both sides are sums
        return f"{_wrap(e.left, 5)} {e.op} {_wrap(e.right, 5)}"
    # left-associative: the same level on the left needs no parentheses, on the right it does
    return f"{_wrap(e.left, level)} {e.op} {_wrap(e.right, level + 1)}"


def unparse_op(op: Op) -> str:
    """An operation: ``c!m``, ``c?r``, ``v := e`` or ``ns.verb(args)``."""
    if isinstance(op, Send):
        return f"{op.channel}!{unparse_expression(op.message)}"
    if isinstance(op, Receive):
        return f"{op.channel}?{_wrap(op.target, 7)}"
    if isinstance(op, Assign):
        return f"{op.var} := {unparse_expression(op.value)}"
    assert isinstance(op, Call)
    return f"{op.name}({', '.join(unparse_expression(a) for a in op.args)})"


def unparse_trigger(t: Trigger) -> str:
    """What follows ``on``: a label, or a fact ``finished(m)``, ``fault``, ``lost(arm)``."""
    if isinstance(t, LabelTrigger):
        return t.label
    assert isinstance(t, FactTrigger)
    return f"{t.kind}({','.join(t.args)})" if t.args else t.kind


def unparse_transition(t: TransitionSyntax) -> str:
    """The one-line form ``S -> T [on …] [when …] [after …] [priority N] [: ops]``."""
    text = f"{t.source} -> {t.target}"
    if t.trigger is not None:
        text += f" on {unparse_trigger(t.trigger)}"
    if t.guard is not None:
        text += f" when {unparse_expression(t.guard)}"
    if t.after_expr is not None:
        text += f" after ({unparse_expression(t.after_expr)})"
    elif t.after is not None:
        text += f" after {t.after}"
    if t.priority:
        text += f" priority {t.priority}"
    if t.ops:
        text += ": " + ", ".join(unparse_op(op) for op in t.ops)
    return text
