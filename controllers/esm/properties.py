"""Timed properties of a behaviour: ``whenever:`` (bounded response, leads-to) and ``possibly:``.

``whenever: ["A then B within D"]`` — each time A *becomes* true (A holds after a tick and did
not before it; A holding at the start is no trigger), B holds within D: D is a duration
(``2 s``), a number of ticks (``40 ticks``) or an expression over duration parameters
(``green + yellow``).
``exactly D`` asks that B first holds exactly D after (not sooner, not later); with no bound
(``"A then B"``) B must hold eventually (leads-to).  Durations become ticks with the
behaviour's rate: ``within`` rounds down (within 0.12 s at 20 Hz is within 2 ticks), ``exactly``
must be a whole number of ticks.

``possibly: ["B"]`` — some reachable state satisfies B (the dual of ``never:``).

The conditions read the whole network like ``never:``; they are compiled by the loader.  The
checker decides them in engine mode (:mod:`.timed`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ..config_source import ConfigDocument, KeyPath, SourceSpan, parse_quantity
from .expr import Compiled, ExprProblem
from .params import Param, constant, time_power
from .syntax import SyntaxProblem, excerpt, parse_expression

__all__ = [
    "BOUNDS",
    "Response",
    "bound_ticks",
    "read_ends_within",
    "read_responses",
    "split_response",
]

BOUNDS = ("within", "exactly")
"""The bounded forms; a response with no bound is a leads-to."""

_FORM = re.compile(
    r"^\s*(?:whenever\s+)?(?P<a>\S.*?)\s+then\s+(?P<b>\S.*?)"
    r"(?:\s+(?P<kind>within|exactly)\s+(?P<d>\S.*?))?\s*$",
    re.S,
)
_TICKS = re.compile(r"^\s*(?P<n>\d{1,9})\s*ticks?\s*$")


@dataclass(frozen=True, eq=False)
class Response:
    """``whenever A then B [within|exactly D]``.

    Attributes:
        text: as written; ``span`` its file:line.
        trigger, response: A and B compiled over the network's memory.
        trigger_text, response_text: A and B as written.
        bound: ``"within"``, ``"exactly"``, or ``""`` (leads-to: eventually).
        ticks: D in control ticks (None for a leads-to).
        bound_text: D as written (``green + yellow``, ``2 s``, ``40 ticks``).
    """

    text: str
    span: SourceSpan
    trigger: Compiled
    response: Compiled
    trigger_text: str
    response_text: str
    bound: str
    ticks: int | None
    bound_text: str

    def describe(self) -> str:
        """``within 4 s (80 ticks)``, ``exactly 3 ticks``, ``eventually``."""
        if not self.bound:
            return "eventually"
        if self.bound_text.strip().endswith(("tick", "ticks")):
            return f"{self.bound} {self.ticks} ticks"
        return f"{self.bound} {self.bound_text} ({self.ticks} ticks)"


def split_response(text: str) -> tuple[str, str, str, str] | None:
    """``(A, B, bound, D)`` of ``"[whenever] A then B [within|exactly D]"`` (bound and D are
    empty for a leads-to), or None when ``text`` has no ``then``."""
    m = _FORM.match(text)
    if m is None:
        return None
    return m["a"], m["b"], m["kind"] or "", m["d"] or ""


def _seconds(d: str, params: Mapping[str, Param]) -> float:
    """A bound in seconds: a duration as written, or an expression over duration parameters."""
    try:
        return parse_quantity(d, "time", where="the bound")
    except ValueError:
        pass
    try:
        node = parse_expression(d)
    except SyntaxProblem as exc:
        raise ExprProblem(
            f"the bound {excerpt(d)!r} is neither a duration (2 s, 500 ms), a number of ticks "
            f"(40 ticks) nor an expression over duration parameters: {exc.message}",
            exc.column,
        ) from None
    value = constant(node, params, "a bound (within/exactly)")
    if time_power(node, params) != 1:
        raise ExprProblem(
            f"the bound {excerpt(d)!r} is not a duration: give seconds (2 s), ticks (40 ticks) "
            "or duration parameters (green + yellow)",
            1,
        )
    return float(value)


def bound_ticks(bound: str, d: str, rate: float | None, params: Mapping[str, Param]) -> int:
    """D in ticks (see the module docstring for the rounding).

    Raises:
        ExprProblem: not a duration, negative, no rate to convert seconds with, or an
            ``exactly`` that is no whole number of ticks.
    """
    m = _TICKS.match(d)
    if m is not None:
        return int(m["n"])
    seconds = _seconds(d, params)
    if not (seconds >= 0 and math.isfinite(seconds)):
        raise ExprProblem(f"the bound must be a duration >= 0 (got {seconds:g} s)", 1)
    if rate is None:
        raise ExprProblem(
            f"the bound {excerpt(d)!r} is a duration but the behaviour has no rate: set rate: "
            "(or give the bound in ticks: 40 ticks)",
            1,
        )
    ticks = seconds * rate
    near = round(ticks)
    if abs(ticks - near) <= 1e-9 * max(1.0, ticks):
        return int(near)
    if bound == "exactly":
        raise ExprProblem(
            f"exactly {seconds:g} s is {ticks:g} ticks at {rate:g} Hz, not a whole number: "
            "give it in ticks, or a multiple of the tick",
            1,
        )
    return math.floor(ticks)


def read_responses(
    doc: ConfigDocument,
    raw: Any,
    condition: Callable[[KeyPath, str, str], Compiled],
    rate: float | None,
    params: Mapping[str, Param],
) -> tuple[Response, ...]:
    """The ``whenever:`` list (a string or a list of strings).

    Args:
        doc: the behaviour, for file:line.
        raw: the value of ``whenever:`` (None when absent).
        condition: compiles one condition ``(path, part name, text)``; raises ConfigError.
        rate: the control rate [Hz] that converts durations to ticks.
        params: the behaviour's parameters (for bounds such as ``green + yellow``).

    Raises:
        ConfigError: at the entry, naming what is wrong and an example.
    """
    if raw is None:
        return ()
    items = [raw] if isinstance(raw, str) else raw
    if not isinstance(items, list):
        raise doc.error(
            ("whenever",), 'whenever: a property, or a list of them: "A then B within 2 s"'
        )
    out: list[Response] = []
    for i, text in enumerate(items):
        path: KeyPath = ("whenever",) if isinstance(raw, str) else ("whenever", i)
        parts = split_response(text) if isinstance(text, str) else None
        if parts is None:
            raise doc.error(
                path,
                "whenever: each property is text 'A then B [within|exactly D]', e.g. "
                '"light1 == R then light1 == G within green + yellow"',
            )
        a, b, bound, d = parts
        trigger = condition(path, "whenever", a)
        response = condition(path, "then", b)
        ticks: int | None = None
        if bound:
            try:
                ticks = bound_ticks(bound, d, rate, params)
            except ExprProblem as exc:
                raise doc.error(path, f"whenever: {bound} {excerpt(d)!r}: {exc.message}") from None
        out.append(Response(str(text), doc.where(path), trigger, response, a, b, bound, ticks, d))
    return tuple(out)


def read_ends_within(
    doc: ConfigDocument,
    raw: Any,
    rate: float | None,
    params: Mapping[str, Param],
    started: set[str],
) -> dict[str, int]:
    """``ends_within: {motion: D}`` — an assumption about the local controllers: a motion (or
    pose, or tracked frame) the behaviour starts raises its ``finished``/``failed`` at most D
    after it started (D as in ``within``; at least one tick).  Engine mode only.

    Raises:
        ConfigError: not a mapping, a name the behaviour never starts, or a bad duration.
    """
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise doc.error(
            ("ends_within",), "ends_within: a mapping motion -> duration, e.g. {step_left: 1 s}"
        )
    out: dict[str, int] = {}
    for name, d in raw.items():
        path: KeyPath = ("ends_within", str(name))
        if str(name) not in started:
            known = ", ".join(sorted(started)) or "none"
            raise doc.error(
                path,
                f"ends_within: {name!r} is no motion, pose or frame the behaviour starts "
                f"(it starts: {known})",
            )
        try:
            ticks = bound_ticks("within", str(d), rate, params)
        except ExprProblem as exc:
            raise doc.error(path, f"ends_within: {excerpt(str(d))!r}: {exc.message}") from None
        if ticks < 1:
            raise doc.error(path, f"ends_within: {d!r} is less than one tick: a motion takes one")
        out[str(name)] = ticks
    return out
