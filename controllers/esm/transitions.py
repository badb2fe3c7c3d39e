"""Reading one machine's transitions: the one-line and long forms, typed and compiled.

Used by :mod:`.loader`; every error is a ConfigError naming the transition's line, the text as
written and the offending name.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from typing import Any

from ..config_source import ConfigDocument, ConfigError, KeyPath, parse_quantity
from .commands import COMMANDS
from .compose import ParsedTransition
from .expr import ExprProblem, SymbolType, Typed, check_expression, did_you_mean, require_type
from .hierarchy import Hierarchy, TransitionItem
from .model import CommandOp, Machine, Transition, Write
from .params import Param, ParamValue, constant, substitute_transition, time_power
from .scopes import MachineScope
from .syntax import (
    PEER_FACTS,
    Call,
    FactTrigger,
    LabelTrigger,
    Lit,
    Name,
    Receive,
    Send,
    SyntaxProblem,
    TransitionSyntax,
    excerpt,
    parse_expression,
    parse_ops,
    parse_transition_line,
    parse_trigger,
)
from .types import BOOL, EnumType, Type, Value

__all__ = ["MAX_TRANSITIONS", "MachineSpec", "TransitionReader", "check_keys"]

_LONG_KEYS = ("from", "to", "on", "when", "after", "priority", "do")

MAX_TRANSITIONS = 4000
"""The most transitions in one behaviour (before composition)."""


def check_keys(
    doc: ConfigDocument, path: KeyPath, data: Any, allowed: tuple[str, ...], what: str
) -> dict[str, Any]:
    if not isinstance(data, dict):
        got = "nothing" if data is None else type(data).__name__
        raise doc.error(path, f"{what} must be a mapping (got {got})")
    for key in data:
        if key not in allowed:
            hint = did_you_mean(str(key), allowed)
            raise doc.error(
                (*path, key), f"unknown key {key!r} in {what}{hint} (allowed: {', '.join(allowed)})"
            )
    return data


@dataclass
class MachineSpec:
    """A machine as declared (a copy made with ``like:`` carries its template's body)."""

    name: str
    path: KeyPath  # where the machine is declared
    body_path: KeyPath  # where its states/vars/transitions were written (a template's)
    data: dict[str, Any]
    template: str | None
    rename: dict[str, str] = field(default_factory=dict)
    hierarchy: Hierarchy | None = None  # set when it has composite states (flattened)

    def where(self, key: str) -> KeyPath:
        return (
            self.path
            if (self.template and key not in ("initial", "final")) or (key in ("like", "rename"))
            else self.body_path
        )

    def note(self) -> str:
        return f" (in {self.name}, copied from {self.template})" if self.template else ""


class TransitionReader:
    """Turns a machine's ``transitions:`` into :class:`~.compose.ParsedTransition` values.

    The loader provides the attributes below.
    """

    doc: ConfigDocument
    rate: float | None
    client: dict[str, Type | None]
    peers: tuple[str, ...]
    symbols: set[str]
    motions_played: set[str]
    frames_tracked: set[str]
    params: dict[str, Param]
    param_values: dict[str, ParamValue]

    def err(self, path: KeyPath, problem: str) -> ConfigError:
        """A ConfigError at ``path``."""
        return self.doc.error(path, problem)

    def _transitions(
        self, spec: MachineSpec, machine: Machine, scope: MachineScope, first_id: int
    ) -> list[ParsedTransition]:
        raw = spec.data.get("transitions", []) or []
        path = (*spec.body_path, "transitions")
        if not isinstance(raw, list):
            raise self.err(path, f"{spec.name}: transitions must be a list")
        if first_id + len(raw) > MAX_TRANSITIONS:
            raise self.err(
                path,
                f"{spec.name}: the behaviour has more than {MAX_TRANSITIONS} transitions; "
                "no rig's behaviour needs that many (and no checker could verify it): split "
                "it or generate fewer",
            )
        out: list[ParsedTransition] = []
        if spec.hierarchy is not None:
            for it in spec.hierarchy.items:
                syntax, text = self._syntax(spec, it.path, it.item)
                group = first_id + len(out)  # the copies' shared timer, named by the first
                for flat, states in self._flatten(spec, spec.hierarchy, it, syntax, text):
                    if first_id + len(out) >= MAX_TRANSITIONS:
                        raise self.err(
                            it.path,
                            f"{spec.name}: more than {MAX_TRANSITIONS} transitions once its "
                            "composite states are flattened",
                        )
                    written = (
                        None
                        if (flat.source, flat.target) == (syntax.source, syntax.target)
                        else (
                            spec.hierarchy.qualify(it.scope, syntax.source),
                            spec.hierarchy.qualify(it.scope, syntax.target),
                        )
                    )
                    parsed = self._transition(
                        spec, machine, scope, it.path, flat, text, first_id + len(out)
                    )
                    t = replace(
                        parsed.transition,
                        timer_states=states,
                        timer_group=group if states else -1,
                        written=written,
                    )
                    out.append(replace(parsed, transition=t))
            return out
        for i, item in enumerate(raw):
            tpath = (*path, i)
            syntax, text = self._syntax(spec, tpath, item)
            out.append(
                self._transition(spec, machine, scope, tpath, syntax, text, first_id + len(out))
            )
        return out

    def _flatten(
        self,
        spec: MachineSpec,
        h: Hierarchy,
        it: TransitionItem,
        syntax: TransitionSyntax,
        text: str,
    ) -> list[tuple[TransitionSyntax, frozenset[str]]]:
        """One written transition of a machine with composite states → its flat copies, each
        with the states its timer counts in (empty: its own source).

        Entering a composite state enters its initial leaf; leaving one leaves from each leaf
        inside it, the copies sharing one timer (:mod:`.hierarchy`)."""
        where = f"{spec.name}{spec.note()}: in {excerpt(text)!r}"
        names: dict[str, str] = {}
        for role, name in (("source", syntax.source), ("target", syntax.target)):
            q = h.qualify(it.scope, name)
            if not h.known(q):
                inside = f" inside {it.scope}" if it.scope else ""
                local = [s[len(it.scope) + 1 :] if it.scope else s for s in h.leaves]
                raise self.err(
                    it.path,
                    f"{where}: unknown {role} state {name!r}{inside}"
                    f"{did_you_mean(name, local + list(h.composites))} ({spec.name}'s states: "
                    f"{h.describe()})",
                )
            names[role] = q
        target = h.entry(names["target"])
        sources = h.leaves_of(names["source"])
        leaves_composite = names["source"] in h.composites
        states = frozenset(sources) if leaves_composite else frozenset()
        return [(replace(syntax, source=leaf, target=target), states) for leaf in sources]

    def _syntax(self, spec: MachineSpec, path: KeyPath, item: Any) -> tuple[TransitionSyntax, str]:
        where = f"{spec.name}{spec.note()}"
        if isinstance(item, str):
            try:
                return parse_transition_line(item), item
            except SyntaxProblem as exc:
                raise self.err(
                    path, f"{where}: in {excerpt(item)!r}: {exc.message} (column {exc.column})"
                ) from None
        if isinstance(item, dict) and True in item:  # YAML 1.1 reads a bare `on:` as true
            item = {("on" if k is True else k): v for k, v in item.items()}
        body = check_keys(self.doc, path, item, _LONG_KEYS, "a transition")
        for key in ("from", "to"):
            if key not in body:
                raise self.err(
                    path,
                    f"{where}: a transition needs {key}: (or write it as one line, 'S -> T: ...')",
                )
        field_text = ""
        try:
            field_text = "on"
            trigger = parse_trigger(str(body["on"])) if "on" in body else None
            field_text = "when"
            guard = parse_expression(str(body["when"])) if "when" in body else None
            field_text = "do"
            do = body.get("do", [])
            do_items = [do] if isinstance(do, str) else list(do or [])
            ops = [op for d in do_items for op in parse_ops(str(d))]
        except SyntaxProblem as exc:
            raise self.err(
                (*path, field_text), f"{where}: {exc.message} (column {exc.column})"
            ) from None
        after = body.get("after")
        after_expr = None
        if isinstance(after, str) and not _is_duration(after):
            try:  # a parameter, or an expression over them: after: green + yellow
                after_expr = parse_expression(after)
            except SyntaxProblem as exc:
                raise self.err(
                    (*path, "after"), f"{where}: {exc.message} (column {exc.column})"
                ) from None
        priority = body.get("priority", 0)
        if isinstance(priority, bool) or not isinstance(priority, int):
            raise self.err((*path, "priority"), f"{where}: priority must be an integer")
        text = f"{body['from']} -> {body['to']}"
        for key in ("on", "when", "after", "priority"):
            if key in body:
                text += f" {key} {body[key]}"
        if do_items:
            text += ": " + ", ".join(str(d) for d in do_items)
        syntax = TransitionSyntax(
            str(body["from"]),
            str(body["to"]),
            trigger,
            guard,
            None if after is None or after_expr is not None else str(after),
            priority,
            tuple(ops),
            after_expr,
        )
        return syntax, text

    def _transition(
        self,
        spec: MachineSpec,
        machine: Machine,
        scope: MachineScope,
        path: KeyPath,
        syn: TransitionSyntax,
        text: str,
        tid: int,
    ) -> ParsedTransition:
        where = f"{spec.name}{spec.note()}: in {excerpt(text)!r}"

        def problem(msg: str) -> ConfigError:
            return self.err(path, f"{where}: {msg}")

        syn = substitute_transition(syn, self.param_values)

        for state in (syn.source, syn.target):
            if state not in machine.states:
                raise problem(
                    f"unknown state {state!r}{did_you_mean(state, machine.states)} "
                    f"({spec.name}'s states: {', '.join(machine.states)})"
                )
        event: str | None = None
        fact: str | None = None
        motion_refs: list[str] = []
        if isinstance(syn.trigger, LabelTrigger):
            label = syn.trigger.label
            if label in self.client and self.client[label] is not None:
                raise problem(
                    f"client event {label!r} carries a value: receive it with "
                    f"'{label}?var' among the operations"
                )
            event = label
        elif isinstance(syn.trigger, FactTrigger):
            kind, args = syn.trigger.kind, syn.trigger.args
            event = fact = f"{kind}({','.join(args)})" if args else kind
            if kind in ("finished", "failed"):
                motion_refs.append(args[0])
            elif kind in PEER_FACTS and args[0] not in self.peers:
                known = (
                    f"the peers declared: {', '.join(self.peers)}"
                    if self.peers
                    else "no peer is declared"
                )
                raise problem(
                    f"{kind}({args[0]}) names a peer rig the behaviour does not declare"
                    f"{did_you_mean(args[0], self.peers)} ({known}); declare it under "
                    f"inputs: {{peers: [{args[0]}]}}"
                )
        guard: Typed | None = None
        try:
            if syn.guard is not None:
                guard = require_type(check_expression(syn.guard, scope), BOOL, "a guard", 1, scope)
                if guard.reads_float:
                    raise ExprProblem(
                        "a guard reads a float, an unbounded type the checker "
                        "cannot explore; use a bool, an enumeration or a bounded "
                        "int (e.g. a sensor 'battery_low: bool')",
                        syn.guard.col,
                    )
            writes: list[Write] = []
            sends: list[tuple[str, Any, Type, Value | None]] = []
            receives: list[tuple[str, int | None, Value | None]] = []
            commands: list[CommandOp] = []
            for op in syn.ops:
                if isinstance(op, Send):
                    typed = check_expression(op.message, scope)
                    if isinstance(typed.type, SymbolType):
                        name = typed.type.name
                        mtype: Type = EnumType((name,))
                        self.symbols.add(name)
                    else:
                        mtype = typed.type
                    sends.append((op.channel, typed.fn, mtype, typed.const))
                elif isinstance(op, Receive):
                    receives.append(self._receive(op, scope, problem))
                elif isinstance(op, Call):
                    commands.append(self._command(op, scope, problem, motion_refs))
                else:
                    var = scope.vars.get(op.var)
                    if var is None:
                        raise ExprProblem(
                            f"unknown variable {op.var!r}{did_you_mean(op.var, list(scope.vars))}",
                            op.col,
                            op.var,
                        )
                    if any(w.slot == var.slot for w in writes):
                        raise ExprProblem(f"{op.var!r} is assigned twice", op.col, op.var)
                    typed = require_type(
                        check_expression(op.value, scope),
                        var.type,
                        f"{var.qualified}",
                        op.col,
                        scope,
                    )
                    writes.append(Write(var.slot, typed.fn, var.type, var.qualified))
        except ExprProblem as exc:
            raise problem(f"{exc.message} (column {exc.column})") from None
        ticks = 0
        after_s: float | None = None
        if syn.after_expr is not None:
            after_s = self._after_params(syn.after_expr, problem)
        elif syn.after is not None:
            try:
                after_s = parse_quantity(syn.after, "time", where="after")
            except ValueError as exc:
                raise problem(str(exc)) from None
        if after_s is not None:
            if after_s <= 0:
                raise problem("after: must be a positive duration")
            if self.rate is None:
                raise problem(
                    "after: needs the control rate to count ticks; set 'rate: 100 Hz' "
                    "in the behaviour (or load it with rate_hz)"
                )
            ticks = max(1, math.ceil(after_s * self.rate - 1e-9))
        transition = Transition(
            id=tid,
            machine=machine.index,
            machine_name=machine.name,
            source=syn.source,
            target=syn.target,
            text=text,
            span=self.doc.where(path),
            event=event,
            guard=None if guard is None else guard.fn,
            guard_text="" if syn.guard is None else _guard_text(text),
            timer_ticks=ticks,
            after=after_s,
            priority=syn.priority,
            writes=tuple(writes),
            sends=tuple(sends),
            receives=tuple(receives),
            commands=tuple(commands),
        )
        return ParsedTransition(transition, path, fact, tuple(motion_refs), where)

    def _after_params(self, node: Any, problem: Any) -> float:
        """A timer over parameters (``after(green + yellow)``, ``after(2 * yellow)``) in
        seconds: a duration (checked by its units) and positive."""
        try:
            value = constant(node, self.params, "a timer (after)")
            if time_power(node, self.params) != 1:
                raise ExprProblem(
                    "is not a duration: name a duration parameter (after(green)), add "
                    "durations (after(green + yellow)) or scale one (after(laps * period))",
                    1,
                )
        except ExprProblem as exc:
            raise problem(f"after: {exc.message} (column {exc.column})") from None
        return float(value)

    def _receive(
        self, op: Receive, scope: MachineScope, problem: Any
    ) -> tuple[str, int | None, Value | None]:
        target = op.target
        if isinstance(target, Name) and len(target.parts) == 1:
            word = target.parts[0]
            var = scope.vars.get(word)
            if var is not None:
                return op.channel, var.slot, None
            if word == "state" or word in scope.sensors:
                raise ExprProblem(
                    f"cannot receive into {word!r}: receive into a variable of "
                    "this machine, or match a constant",
                    op.col,
                    word,
                )
            self.symbols.add(word)
            return op.channel, None, word
        if isinstance(target, Lit):
            return op.channel, None, target.value
        raise ExprProblem(
            "a receive takes a variable of this machine or a constant (c?y, c?S, c?3)", op.col
        )

    def _command(
        self, op: Call, scope: MachineScope, problem: Any, motion_refs: list[str]
    ) -> CommandOp:
        sig = COMMANDS.get(op.name)
        if sig is None:
            raise ExprProblem(
                f"unknown command {op.name!r}{did_you_mean(op.name, list(COMMANDS))}"
                f" (commands: {', '.join(COMMANDS)})",
                op.col,
                op.name,
            )
        n = len(op.args)
        if n < sig.min_args or (sig.max_args is not None and n > sig.max_args):
            want = (
                f"{sig.min_args}"
                if sig.max_args == sig.min_args
                else f"{sig.min_args} to {sig.max_args}"
                if sig.max_args is not None
                else f"at least {sig.min_args}"
            )
            raise ExprProblem(f"{op.name} takes {want} argument(s), got {n}", op.col, op.name)
        fns = []
        for k, arg in enumerate(op.args):
            typed = check_expression(arg, scope)
            # Commands that start something the loop reports back as finished(m) / failed(m):
            # a motion or pose by its name, IK tracking or a planned path by its frame (the
            # first argument).
            by_frame = op.name in ("ik.track", "plan.path")
            if op.name in ("motion.play", "pose.goto", "plan.goto") or (by_frame and k == 0):
                started = self.frames_tracked if by_frame else self.motions_played
                if typed.const is not None:
                    started.add(str(typed.const))
                elif isinstance(typed.type, EnumType):
                    started.update(typed.type.values)
                else:
                    raise ExprProblem(
                        f"{op.name} takes a {'frame' if by_frame else 'motion'}'s "
                        "name (or an enumeration variable of names)",
                        op.col,
                        op.name,
                    )
            fns.append(typed.fn)
        return CommandOp(op.name, tuple(fns))


def _is_duration(text: str) -> bool:
    """Whether ``text`` is a duration as written (``0.5s``, ``500 ms``)."""
    try:
        parse_quantity(text, "time", where="after")
    except ValueError:
        return False
    return True


def _guard_text(text: str) -> str:
    match = re.search(r"\bwhen\s+(.*?)(?:\s+(?:after|priority|on)\b|:|$)", text)
    return match.group(1).strip() if match else ""
