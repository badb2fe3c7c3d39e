"""The JSON Schema for editors agrees with the loader; the expression language against an
independent evaluator (Python's own operators on the syntax tree's meaning)."""

from __future__ import annotations

import json
import operator
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from motiond.controllers.esm.expr import check_expression
from motiond.controllers.esm.model import Machine
from motiond.controllers.esm.scopes import MachineScope
from motiond.controllers.esm.syntax import (
    Call,
    SyntaxProblem,
    parse_expression,
    parse_ops,
    tokenize,
)
from motiond.controllers.esm.types import IntType, Value

PACKAGE = resources.files("motiond.controllers.esm")
SCHEMA = json.loads((PACKAGE / "behaviour.schema.json").read_text(encoding="utf-8"))
EXAMPLES = sorted(Path(str(PACKAGE / "examples")).glob("*.yaml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_shipped_example_validates_against_the_schema(path: Path) -> None:
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    jsonschema.validate(data, SCHEMA)


def test_the_schema_rejects_what_the_loader_rejects() -> None:
    bad = {"behaviour": {"machines": {"m": {"states": ["A"], "transitons": []}}}}
    with pytest.raises(jsonschema.ValidationError, match="'transitons' was unexpected"):
        jsonschema.validate(bad, SCHEMA)
    with pytest.raises(jsonschema.ValidationError, match=r"'nevr': 'x'\} is not valid"):
        jsonschema.validate({"machines": {"m": {"states": ["A"]}}, "nevr": "x"}, SCHEMA)


# ------------------------------------------------------------------ expressions

NAMES = ("a", "b", "c")
_ARITH = {"+": operator.add, "-": operator.sub, "*": operator.mul}
_CMP = {"==": operator.eq, "!=": operator.ne, "<": operator.lt, "<=": operator.le,
        ">": operator.gt, ">=": operator.ge}  # fmt: skip


def int_terms() -> st.SearchStrategy[tuple[str, Any]]:
    """(text, meaning) pairs; meaning maps variable values to the term's value."""
    leaf = st.one_of(
        st.integers(-20, 20).map(lambda n: (f"({n})", lambda env, n=n: n)),
        st.sampled_from(NAMES).map(lambda v: (v, lambda env, v=v: env[v])),
    )

    def grow(inner: st.SearchStrategy[tuple[str, Any]]) -> st.SearchStrategy[tuple[str, Any]]:
        return st.tuples(inner, st.sampled_from(sorted(_ARITH)), inner).map(
            lambda t: (
                f"({t[0][0]} {t[1]} {t[2][0]})",
                lambda env, t=t: _ARITH[t[1]](t[0][1](env), t[2][1](env)),
            )
        )

    return st.recursive(leaf, grow, max_leaves=8)


def bool_terms() -> st.SearchStrategy[tuple[str, Any]]:
    cmp = st.tuples(int_terms(), st.sampled_from(sorted(_CMP)), int_terms()).map(
        lambda t: (
            f"{t[0][0]} {t[1]} {t[2][0]}",
            lambda env, t=t: _CMP[t[1]](t[0][1](env), t[2][1](env)),
        )
    )

    def grow(inner: st.SearchStrategy[tuple[str, Any]]) -> st.SearchStrategy[tuple[str, Any]]:
        return st.one_of(
            st.tuples(inner, inner).map(
                lambda t: (
                    f"({t[0][0]} and {t[1][0]})",
                    lambda env, t=t: t[0][1](env) and t[1][1](env),
                )
            ),
            st.tuples(inner, inner).map(
                lambda t: (
                    f"({t[0][0]} or {t[1][0]})",
                    lambda env, t=t: t[0][1](env) or t[1][1](env),
                )
            ),
            inner.map(lambda t: (f"not ({t[0]})", lambda env, t=t: not t[1](env))),
        )

    return st.recursive(cmp, grow, max_leaves=6)


def scope() -> MachineScope:
    from motiond.controllers.config_source import SourceSpan
    from motiond.controllers.esm.model import Variable

    span = SourceSpan("t.yaml", 1, 1)
    variables = tuple(
        Variable(n, "m", IntType(-100, 100), 0, i + 1, span) for i, n in enumerate(NAMES)
    )
    machine = Machine("m", 0, ("A",), "A", frozenset(), variables, span)
    return MachineScope(machine, {}, ["m"], ["A"])


@given(bool_terms(), st.tuples(*(st.integers(-100, 100) for _ in NAMES)))
def test_guards_evaluate_like_the_arithmetic_they_denote(
    term: tuple[str, Any], values: tuple[int, ...]
) -> None:
    text, meaning = term
    typed = check_expression(parse_expression(text), scope())
    env = dict(zip(NAMES, values, strict=True))
    mem: list[Value] = ["A", *values]
    assert typed.fn(mem) == meaning(env)


def test_precedence_and_sets() -> None:
    s = scope()
    mem: list[Value] = ["A", 2, 3, 4]
    for text, expected in [
        ("a + b * c == 14", True),
        ("not a == 2 or b == 3", True),
        ("a in {1, 2}", True),
        ("c not in {4, 5}", False),
        ("-a + c == 2", True),
        ("a < b and b < c", True),
    ]:
        assert check_expression(parse_expression(text), s).fn(mem) is expected, text


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a +", "expected a value or a name, found the end of the text"),
        ("(a", "expected '\\)', found the end of the text"),
        ("a == == b", "expected a value or a name, found '=='"),
        ("a $ b", "unexpected character '\\$'"),
        ("1.2.3 == a", "unexpected '\\.3'"),
    ],
)
def test_malformed_expressions_raise_with_a_column(text: str, message: str) -> None:
    with pytest.raises(SyntaxProblem, match=message) as err:
        parse_expression(text)
    assert 1 <= err.value.column <= len(text) + 1


def test_unicode_operators_are_the_ascii_ones() -> None:
    assert [t.text for t in tokenize("a ≠ b ∧ ¬c → d ≤ e × f")] == [
        "a",
        "!=",
        "b",
        "and",
        "not",
        "c",
        "->",
        "d",
        "<=",
        "e",
        "*",
        "f",
        "",
    ]


@pytest.mark.parametrize("verb", ["on", "off", "when", "not"])
def test_a_keyword_is_a_command_verb_between_the_dot_and_the_parenthesis(verb: str) -> None:
    """``torque.on()`` (docs/global-control.md §6): between ``.`` and ``(`` a name is a verb,
    keywords included — whether the command exists is the loader's question, not the
    parser's."""
    (call,) = parse_ops(f"torque.{verb}()")
    assert call == Call(f"torque.{verb}", (), 1)


@pytest.mark.parametrize(("text", "column"), [("torque.()", 8), ("torque.+()", 8)])
def test_a_command_name_after_the_dot_must_be_a_name(text: str, column: int) -> None:
    with pytest.raises(SyntaxProblem, match=r"^expected a command name after '\.', found ") as err:
        parse_ops(text)
    assert err.value.column == column
