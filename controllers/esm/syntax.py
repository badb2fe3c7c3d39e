"""The ESM text syntax: a tokenizer and recursive-descent parser (never ``eval``).

Two things are written as text in a behaviour config:

- **expressions** (guards, assigned values, messages, invariants)::

      y_left == S and not busy        n + 1        mode in {walk, trot}

- **transition lines**, the one-line form of a transition::

      SOURCE -> TARGET [on TRIGGER] [when GUARD] [after DURATION] [priority N] [: OPS]
      L2 -> L3 when y_left == S : c_right!lift
      S -> T : c_left?lift, motion.play(step_left)
      T -> S on finished(step_left)

  where each of OPS (comma-separated) is ``c!expr`` (send), ``c?var`` / ``c?CONST`` (receive),
  ``var := expr`` (assignment; all assignments of a transition are simultaneous) or
  ``ns.verb(args)`` (a command to the environment, e.g. ``torque.off()``).

The parser builds the syntax tree of :mod:`.tree`; :mod:`.expr` type-checks it.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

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

__all__ = [
    "MAX_EXPR_NESTING",
    "MAX_NUMBER_DIGITS",
    "PEER_FACTS",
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
    "SyntaxProblem",
    "Token",
    "TransitionSyntax",
    "Trigger",
    "Unary",
    "excerpt",
    "parse_expression",
    "parse_ops",
    "parse_transition_line",
    "parse_trigger",
    "tokenize",
]

MAX_EXPR_NESTING = 50
"""The deepest nesting of parentheses, ``not`` and unary ``-`` in one expression (the parser
recurses per level; a guard nests a handful)."""

MAX_NUMBER_DIGITS = 40
"""The most characters in a number literal (an int below 10^40, or a float's digits)."""

KEYWORDS = frozenset({"and", "or", "not", "in", "true", "false", "on", "when", "after", "priority"})
FACT_KINDS = ("finished", "failed", "fault", "lost", "joined")
PEER_FACTS = ("lost", "joined")
"""Facts about a peer rig of a network (docs/networks.md): ``lost(arm)``, ``joined(arm)``."""


class SyntaxProblem(ValueError):
    """A text does not parse; ``column`` is 1-based within the text."""

    def __init__(self, message: str, column: int) -> None:
        super().__init__(message)
        self.message = message
        self.column = column


@dataclass(frozen=True, slots=True)
class Token:
    """One token: ``kind`` is NAME, NUM, OP or END; ``col`` is 1-based."""

    kind: str
    text: str
    col: int


_OPERATORS: tuple[str, ...] = ("->", ":=", "==", "!=", "<=", ">=", "<", ">", "+", "-", "*", "/")
_OPERATORS += ("(", ")", ",", "{", "}", "!", "?", ":", ".", ";")
_UNICODE = {"→": "->", "≠": "!=", "≤": "<=", "≥": ">=", "×": "*", "÷": "/", "¬": "not"}
_UNICODE |= {"∧": "and", "∨": "or", "∈": "in"}


_TOKEN = re.compile(
    r"(?P<space>\s+)"
    r"|(?P<name>[^\W\d]\w*)"
    r"|(?P<num>(?:[0-9]+(?:\.[0-9]+)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?)"
    r"|(?P<op>" + "|".join(re.escape(op) for op in _OPERATORS) + ")"
    r"|(?P<uni>[" + "".join(_UNICODE) + "])"
)


def tokenize(text: str) -> list[Token]:
    """Split ``text`` into tokens; raise :class:`SyntaxProblem` on a stray character."""
    tokens: list[Token] = []
    append = tokens.append
    match = _TOKEN.match
    i, n = 0, len(text)
    while i < n:
        m = match(text, i)
        if m is None:
            raise SyntaxProblem(f"unexpected character {text[i]!r}", i + 1)
        kind = m.lastgroup
        j = m.end()
        if kind == "name":
            append(Token("NAME", m.group(), i + 1))
        elif kind == "num":
            if j - i > MAX_NUMBER_DIGITS:
                raise SyntaxProblem(
                    f"a number of {j - i} characters; number literals may have at most "
                    f"{MAX_NUMBER_DIGITS}",
                    i + 1,
                )
            append(Token("NUM", m.group(), i + 1))
        elif kind == "op":
            append(Token("OP", m.group(), i + 1))
        elif kind == "uni":
            word = _UNICODE[m.group()]
            append(Token("NAME" if word.isalpha() else "OP", word, i + 1))
        i = j
    tokens.append(Token("END", "", n + 1))
    return tokens


# ---------------------------------------------------------------- parser


class _Parser:
    def __init__(self, text: str) -> None:
        self.tokens = tokenize(text)
        self.pos = 0
        self.depth = 0  # open parentheses, ``not`` and unary ``-`` around the current token

    def nest(self, tok: Token) -> None:
        """Enter one level of nesting at ``tok``; refuse beyond :data:`MAX_EXPR_NESTING`."""
        self.depth += 1
        if self.depth > MAX_EXPR_NESTING:
            raise SyntaxProblem(
                f"nested more than {MAX_EXPR_NESTING} deep (parentheses, 'not' and '-' "
                "together); simplify the expression or split it into variables",
                tok.col,
            )

    @property
    def tok(self) -> Token:
        return self.tokens[self.pos]

    def advance(self) -> Token:
        tok = self.tokens[self.pos]
        self.pos += 1
        return tok

    def at(self, kind: str, text: str | None = None) -> bool:
        tok = self.tok
        return tok.kind == kind and (text is None or tok.text == text)

    def accept(self, kind: str, text: str | None = None) -> Token | None:
        if self.at(kind, text):
            return self.advance()
        return None

    def expect(self, kind: str, text: str | None, what: str) -> Token:
        tok = self.accept(kind, text)
        if tok is None:
            raise SyntaxProblem(f"expected {what}, found {self.found()}", self.tok.col)
        return tok

    def found(self) -> str:
        tok = self.tok
        return "the end of the text" if tok.kind == "END" else repr(tok.text)

    def name(self, what: str) -> Token:
        tok = self.tok
        if tok.kind != "NAME" or tok.text in KEYWORDS:
            raise SyntaxProblem(f"expected {what}, found {self.found()}", tok.col)
        return self.advance()

    def end(self) -> None:
        if not self.at("END"):
            raise SyntaxProblem(f"unexpected {self.found()}", self.tok.col)

    # expressions
    def expr(self) -> Expr:
        left = self.conj()
        while (tok := self.accept("NAME", "or")) is not None:
            left = Binary("or", left, self.conj(), tok.col)
        return left

    def conj(self) -> Expr:
        left = self.neg()
        while (tok := self.accept("NAME", "and")) is not None:
            left = Binary("and", left, self.neg(), tok.col)
        return left

    def neg(self) -> Expr:
        tok = self.accept("NAME", "not")
        if tok is not None:
            self.nest(tok)
            inner = Unary("not", self.neg(), tok.col)
            self.depth -= 1
            return inner
        return self.comparison()

    def comparison(self) -> Expr:
        left = self.sum()
        tok = self.tok
        if tok.kind == "OP" and tok.text in ("==", "!=", "<", "<=", ">", ">="):
            self.advance()
            return Binary(tok.text, left, self.sum(), tok.col)
        negated = False
        if self.at("NAME", "not") and self.tokens[self.pos + 1].text == "in":
            self.advance()
            negated = True
        tok = self.tok
        if self.accept("NAME", "in"):
            self.expect("OP", "{", "'{' to start a set, e.g. mode in {walk, trot}")
            items = [self.sum()]
            while self.accept("OP", ","):
                items.append(self.sum())
            self.expect("OP", "}", "'}' to close the set")
            return InSet(left, tuple(items), negated, tok.col)
        return left

    def sum(self) -> Expr:
        left = self.term()
        while self.tok.kind == "OP" and self.tok.text in ("+", "-"):
            tok = self.advance()
            left = Binary(tok.text, left, self.term(), tok.col)
        return left

    def term(self) -> Expr:
        left = self.unary()
        while self.tok.kind == "OP" and self.tok.text in ("*", "/"):
            tok = self.advance()
            left = Binary(tok.text, left, self.unary(), tok.col)
        return left

    def unary(self) -> Expr:
        tok = self.accept("OP", "-")
        if tok is not None:
            self.nest(tok)
            inner = Unary("-", self.unary(), tok.col)
            self.depth -= 1
            return inner
        return self.atom()

    def atom(self) -> Expr:
        tok = self.tok
        if tok.kind == "NUM":
            self.advance()
            text = tok.text
            value: int | float = float(text) if any(c in text for c in ".eE") else int(text)
            if isinstance(value, float) and not math.isfinite(value):
                raise SyntaxProblem(f"{text} is not a finite number", tok.col)
            return Lit(value, tok.col)
        if tok.kind == "NAME" and tok.text in ("true", "false"):
            self.advance()
            return Lit(tok.text == "true", tok.col)
        if self.accept("OP", "("):
            self.nest(tok)
            inner = self.expr()
            self.expect("OP", ")", "')'")
            self.depth -= 1
            return inner
        if tok.kind == "NAME" and tok.text not in KEYWORDS:
            self.advance()
            parts = [tok.text]
            while self.at("OP", ".") and self.tokens[self.pos + 1].kind == "NAME":
                self.advance()
                parts.append(self.advance().text)
            return Name(tuple(parts), tok.col)
        raise SyntaxProblem(f"expected a value or a name, found {self.found()}", tok.col)

    # triggers and operations
    def trigger(self) -> Trigger:
        tok = self.name("an event after 'on'")
        if tok.text in FACT_KINDS:
            args: list[str] = []
            if self.accept("OP", "("):
                args.append(self.name(f"a name inside {tok.text}(...)").text)
                while self.accept("OP", ","):
                    args.append(self.name(f"a name inside {tok.text}(...)").text)
                self.expect("OP", ")", "')'")
            if tok.text in PEER_FACTS and len(args) != 1:
                raise SyntaxProblem(
                    f"{tok.text}(...) takes the peer rig's name, e.g. {tok.text}(arm)", tok.col
                )
            if tok.text != "fault" and len(args) != 1:
                raise SyntaxProblem(
                    f"{tok.text}(...) takes the motion's name, e.g. {tok.text}(hop)", tok.col
                )
            if tok.text == "fault" and len(args) > 2:
                raise SyntaxProblem("fault(...) takes a joint and optionally a kind", tok.col)
            return FactTrigger(tok.text, tuple(args), tok.col)
        return LabelTrigger(tok.text, tok.col)

    def op(self) -> Op:
        first = self.name("an operation (c!m, c?r, var := expr, or ns.verb(...))")
        if self.accept("OP", "!"):
            return Send(first.text, self.expr(), first.col)
        if self.accept("OP", "?"):
            return Receive(first.text, self.unary(), first.col)
        if self.accept("OP", ":="):
            return Assign(first.text, self.expr(), first.col)
        if self.at("OP", "."):
            parts = [first.text]
            while self.accept("OP", "."):
                tok = self.tok  # a keyword is a verb here, between '.' and '(': torque.on()
                if tok.kind != "NAME":
                    raise SyntaxProblem(
                        f"expected a command name after '.', found {self.found()}", tok.col
                    )
                parts.append(self.advance().text)
            self.expect("OP", "(", "'(' after the command name")
            args: list[Expr] = []
            if not self.at("OP", ")"):
                args.append(self.expr())
                while self.accept("OP", ","):
                    args.append(self.expr())
            self.expect("OP", ")", "')' to close the command")
            return Call(".".join(parts), tuple(args), first.col)
        raise SyntaxProblem(
            f"expected '!', '?', ':=' or '.verb(...)' after {first.text!r}, found {self.found()}",
            self.tok.col,
        )

    def ops(self) -> list[Op]:
        out = [self.op()]
        while self.accept("OP", ",") or self.accept("OP", ";"):
            out.append(self.op())
        return out

    def state_name(self, what: str) -> str:
        """A state's name: ``S``, or a state inside a composite state, ``On.Blink``."""
        parts = [self.name(what).text]
        while self.at("OP", ".") and self.tokens[self.pos + 1].kind == "NAME":
            self.advance()
            parts.append(self.name(f"a state inside {'.'.join(parts)}").text)
        return ".".join(parts)

    def transition(self) -> TransitionSyntax:
        source = self.state_name("the source state")
        self.expect("OP", "->", "'->' between the source and the target state")
        target = self.state_name("the target state")
        trigger: Trigger | None = None
        guard: Expr | None = None
        after: str | None = None
        after_expr: Expr | None = None
        priority = 0
        seen: set[str] = set()
        while self.tok.kind == "NAME" and self.tok.text in ("on", "when", "after", "priority"):
            word = self.advance()
            if word.text in seen:
                raise SyntaxProblem(f"{word.text!r} is given twice", word.col)
            seen.add(word.text)
            if word.text == "on":
                trigger = self.trigger()
            elif word.text == "when":
                guard = self.expr()
            elif word.text == "after":
                if self.at("NUM"):
                    num = self.advance()
                    unit = self.accept("NAME")
                    after = num.text + (unit.text if unit else "")
                elif self.at("OP", "(") or (
                    self.tok.kind == "NAME" and self.tok.text not in KEYWORDS
                ):
                    after_expr = self.atom()  # a parameter, or (an expression over them)
                else:
                    raise SyntaxProblem(
                        "expected a duration after 'after', e.g. 0.5s, a parameter (after "
                        f"green) or after(green + yellow), found {self.found()}",
                        self.tok.col,
                    )
            else:
                neg = self.accept("OP", "-")
                num = self.expect("NUM", None, "an integer after 'priority'")
                if not num.text.isdigit():
                    raise SyntaxProblem("a priority is an integer", num.col)
                priority = -int(num.text) if neg else int(num.text)
        ops: list[Op] = []
        if self.accept("OP", ":"):
            ops = self.ops()
        self.end()
        return TransitionSyntax(
            source, target, trigger, guard, after, priority, tuple(ops), after_expr
        )


def excerpt(text: str, limit: int = 100) -> str:
    """``text`` as an error message quotes it: at most ``limit`` characters (the message's
    column says where the problem is)."""
    return text if len(text) <= limit else text[:limit] + f"… ({len(text)} characters)"


def parse_expression(text: str) -> Expr:
    """Parse a whole expression."""
    parser = _Parser(text)
    expr = parser.expr()
    parser.end()
    return expr


def parse_ops(text: str) -> list[Op]:
    """Parse a comma-separated list of operations."""
    parser = _Parser(text)
    ops = parser.ops()
    parser.end()
    return ops


def parse_trigger(text: str) -> Trigger:
    """Parse what follows ``on``."""
    parser = _Parser(text)
    trig = parser.trigger()
    parser.end()
    return trig


def parse_transition_line(text: str) -> TransitionSyntax:
    """Parse the one-line form ``SOURCE -> TARGET [on …] [when …] [after …] [: ops]``."""
    return _Parser(text).transition()
