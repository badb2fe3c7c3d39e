"""Loading a behaviour: YAML (a file of its own, or a rig's ``behaviour:`` section) → Network.

Every error is a :class:`~motiond.controllers.config_source.ConfigError` naming the file, the
line, the offending name and, where one fits, "did you mean …".  Nothing is half-loaded: the
network is built only when every part checked.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..config_source import ConfigDocument, ConfigError, KeyPath, load_yaml_text, parse_quantity
from .commands import COMMANDS
from .compose import ParsedTransition, compose
from .expr import ExprProblem, SymbolType, Typed, check_expression, did_you_mean, require_type
from .model import CommandOp, Machine, Network, Property, Transition, Variable, Write
from .scopes import MachineScope, NetworkScope
from .syntax import (
    KEYWORDS,
    Call,
    FactTrigger,
    LabelTrigger,
    Lit,
    Name,
    Receive,
    Send,
    SyntaxProblem,
    TransitionSyntax,
    parse_expression,
    parse_ops,
    parse_transition_line,
    parse_trigger,
)
from .types import BOOL, EnumType, FloatType, Type, Value, default_value, fits, parse_type

__all__ = ["load_network", "load_network_text"]

_TOP_KEYS = ("rate", "inputs", "outputs", "machines", "never", "always_can_reach", "check",
             "description")  # fmt: skip
_MACHINE_KEYS = ("states", "initial", "final", "vars", "transitions", "like", "rename",
                 "description")  # fmt: skip
_LONG_KEYS = ("from", "to", "on", "when", "after", "priority", "do")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_RESERVED = KEYWORDS | {"state", "finished", "failed", "fault"}


def load_network_text(
    text: str, file: str = "<behaviour>", rate_hz: float | None = None
) -> Network:
    """Parse YAML text and load its behaviour (see :func:`load_network`)."""
    return load_network(load_yaml_text(text, file), rate_hz=rate_hz)


def load_network(doc: ConfigDocument, rate_hz: float | None = None) -> Network:
    """Load, type-check and compose a behaviour.

    Args:
        doc: a whole rig config with a ``behaviour:`` section, that section itself
            (``doc.sub(("behaviour",))``), or a behaviour file (top-level ``machines:``).
        rate_hz: the control rate [Hz] that converts ``after:`` durations to ticks; when None,
            the behaviour's own ``rate:`` is used.

    Returns:
        The composed :class:`~.model.Network`.

    Raises:
        ConfigError: on any bad input, naming file:line and the offending name.
    """
    data = doc.data
    if isinstance(data, dict) and "behaviour" in data and "machines" not in data:
        doc = doc.sub(("behaviour",))
        data = doc.data
    if not isinstance(data, dict) or "machines" not in data:
        raise doc.error(
            (),
            "no behaviour here: expected a 'machines:' mapping (in a "
            "'behaviour:' section of a rig, or at the top of a behaviour file)",
        )
    return _Loader(doc, rate_hz).load()


def _check_keys(
    doc: ConfigDocument, path: KeyPath, data: Any, allowed: tuple[str, ...], what: str
) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise doc.error(path, f"{what} must be a mapping (got {type(data).__name__})")
    for key in data:
        if key not in allowed:
            hint = did_you_mean(str(key), allowed)
            raise doc.error(
                (*path, key), f"unknown key {key!r} in {what}{hint} (allowed: {', '.join(allowed)})"
            )
    return data


def _name(doc: ConfigDocument, path: KeyPath, value: Any, what: str) -> str:
    if isinstance(value, bool):
        raise doc.error(
            path,
            f"{what} must be a plain name, got {value!r}: YAML reads On, Off, "
            'yes, no, true and false as booleans; quote the name ("On") or pick '
            "another",
        )
    if not isinstance(value, str) or not _NAME.match(value):
        raise doc.error(path, f"{what} must be a plain name (letters, digits, _), got {value!r}")
    if value in _RESERVED:
        raise doc.error(path, f"{value!r} is a reserved word and cannot be {what}")
    return value


def _rename(text: str, mapping: Mapping[str, str]) -> str:
    if not mapping:
        return text
    pattern = re.compile(
        r"(?<![A-Za-z0-9_])(" + "|".join(map(re.escape, mapping)) + r")(?![A-Za-z0-9_])"
    )
    return pattern.sub(lambda m: mapping[m.group(1)], text)


def _rename_data(data: Any, mapping: Mapping[str, str]) -> Any:
    if isinstance(data, str):
        return _rename(data, mapping)
    if isinstance(data, list):
        return [_rename_data(x, mapping) for x in data]
    if isinstance(data, dict):
        return {
            (_rename(k, mapping) if isinstance(k, str) else k): _rename_data(v, mapping)
            for k, v in data.items()
        }
    return data


@dataclass
class _MachineSpec:
    name: str
    path: KeyPath  # where the machine is declared
    body_path: KeyPath  # where its states/vars/transitions were written (a template's)
    data: dict[str, Any]
    template: str | None
    rename: dict[str, str] = field(default_factory=dict)

    def where(self, key: str) -> KeyPath:
        return (
            self.path
            if (self.template and key not in ("initial", "final")) or (key in ("like", "rename"))
            else self.body_path
        )

    def note(self) -> str:
        return f" (in {self.name}, copied from {self.template})" if self.template else ""


class _Loader:
    def __init__(self, doc: ConfigDocument, rate_hz: float | None) -> None:
        self.doc = doc
        self.rate_hz = rate_hz
        self.slot_names: list[str] = []
        self.symbols: set[str] = set()
        self.motions_played: set[str] = set()

    def err(self, path: KeyPath, problem: str) -> ConfigError:
        return self.doc.error(path, problem)

    # ------------------------------------------------------------------ top level
    def load(self) -> Network:
        doc = self.doc
        top = _check_keys(doc, (), doc.data, _TOP_KEYS, "a behaviour")
        self.rate = self._rate(top)
        self.client, self.sensor_specs, self.outputs = self._inputs(top)
        specs = self._machine_specs(top)
        machines = self._machines(specs)
        sensors = self._sensors(len(self.slot_names))
        sensor_map = {s.name: s for s in sensors}
        names = [m.name for m in machines]
        for m in machines:
            self.symbols.update(m.states)
        parsed: list[ParsedTransition] = []
        for spec, machine in zip(specs, machines, strict=True):
            scope = MachineScope(machine, sensor_map, names, sorted(self.symbols))
            parsed += self._transitions(spec, machine, scope, len(parsed))
        network_scope = NetworkScope(machines, sensor_map, sorted(self.symbols))
        invariants = self._properties(top, "never", network_scope)
        reach = self._properties(top, "always_can_reach", network_scope)
        budget = self._budget(top)
        initial: list[Value] = [m.initial for m in machines]
        for m in machines:
            initial += [v.initial for v in m.variables]
        initial += [s.initial for s in sensors]
        result = compose(doc, parsed, machines, self.client, self.outputs, self.motions_played)
        return Network(
            file=doc.file,
            rate_hz=self.rate,
            machines=tuple(machines),
            variables=tuple(v for m in machines for v in m.variables) + tuple(sensors),
            sensors=tuple(sensors),
            transitions=result.transitions,
            steps=result.steps,
            client_events=dict(self.client),
            motions=result.motions,
            fact_keys=result.fact_keys,
            outputs=frozenset(self.outputs),
            invariants=invariants,
            reach=reach,
            initial_memory=tuple(initial),
            timed=result.timed,
            budget_states=budget,
            warnings=result.warnings,
            slot_names=tuple(self.slot_names),
        )

    def _rate(self, top: dict[str, Any]) -> float | None:
        if self.rate_hz is not None:
            if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
                raise self.err((), f"rate_hz must be a positive number (got {self.rate_hz!r})")
            return float(self.rate_hz)
        if "rate" not in top:
            return None
        try:
            rate = parse_quantity(top["rate"], "frequency", where="rate")
        except ValueError as exc:
            raise self.err(("rate",), str(exc)) from None
        if rate <= 0:
            raise self.err(("rate",), f"the control rate must be positive (got {top['rate']!r})")
        return rate

    def _budget(self, top: dict[str, Any]) -> int | None:
        if "check" not in top:
            return None
        check = _check_keys(self.doc, ("check",), top["check"], ("max_states",), "check")
        value = check.get("max_states")
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise self.err(("check", "max_states"), f"must be a positive integer (got {value!r})")
        return value

    def _inputs(
        self, top: dict[str, Any]
    ) -> tuple[dict[str, Type | None], dict[str, tuple[Type, Any, KeyPath]], list[str]]:
        client: dict[str, Type | None] = {}
        sensors: dict[str, tuple[Type, Any, KeyPath]] = {}
        inputs = _check_keys(
            self.doc, ("inputs",), top.get("inputs", {}) or {}, ("client", "sensors"), "inputs"
        )
        raw_client = inputs.get("client", []) or []
        items: list[tuple[KeyPath, str, Any]] = []
        if isinstance(raw_client, list):
            for i, item in enumerate(raw_client):
                if isinstance(item, dict) and len(item) == 1:
                    ((k, v),) = item.items()
                    items.append((("inputs", "client", i, k), k, v))
                else:
                    items.append((("inputs", "client", i), item, None))
        elif isinstance(raw_client, dict):
            items = [(("inputs", "client", k), k, v) for k, v in raw_client.items()]
        else:
            raise self.err(("inputs", "client"), "must be a list of event names (or name: type)")
        for path, key, value in items:
            label = _name(self.doc, path, key, "a client event")
            if value is None or value == "event":
                client[label] = None
            else:
                try:
                    client[label] = parse_type(value)
                except ValueError as exc:
                    raise self.err(path, f"client event {label!r}: {exc}") from None
        raw_sensors = inputs.get("sensors", {}) or {}
        if not isinstance(raw_sensors, dict):
            raise self.err(("inputs", "sensors"), "must be a mapping name: type")
        for key, value in raw_sensors.items():
            path = ("inputs", "sensors", key)
            name = _name(self.doc, path, key, "a sensor")
            if name in client:
                raise self.err(path, f"{name!r} is both a client event and a sensor")
            sensors[name] = self._typed_initial(path, value, f"sensor {name!r}")
        raw_out = top.get("outputs", []) or []
        if not isinstance(raw_out, list):
            raise self.err(("outputs",), "must be a list of channel names bound to the environment")
        outputs = [
            _name(self.doc, ("outputs", i), c, "an output channel") for i, c in enumerate(raw_out)
        ]
        return client, sensors, outputs

    def _typed_initial(self, path: KeyPath, value: Any, what: str) -> tuple[Type, Any, KeyPath]:
        initial: Any = None
        init_path = path
        if isinstance(value, dict) and "type" in value:
            _check_keys(self.doc, path, value, ("type", "initial"), what)
            initial = value.get("initial")
            init_path = (*path, "initial")
            value = value["type"]
        try:
            t = parse_type(value)
        except ValueError as exc:
            raise self.err(path, f"{what}: {exc}") from None
        if initial is None:
            initial = default_value(t)
        elif (
            isinstance(t, FloatType) and isinstance(initial, int) and not isinstance(initial, bool)
        ):
            initial = float(initial)
        if not fits(t, initial):
            raise self.err(
                init_path, f"{what}: initial value {initial!r} is not of its type {value}"
            )
        if isinstance(t, EnumType):
            self.symbols.update(t.values)
        return t, initial, init_path

    # ------------------------------------------------------------------ machines
    def _machine_specs(self, top: dict[str, Any]) -> list[_MachineSpec]:
        raw = top["machines"]
        if not isinstance(raw, dict) or not raw:
            raise self.err(("machines",), "must map each machine's name to its description")
        specs: list[_MachineSpec] = []
        for name, body in raw.items():
            path: KeyPath = ("machines", name)
            _name(self.doc, path, name, "a machine name")
            if name in self.client or name in self.sensor_specs:
                raise self.err(path, f"{name!r} is already a client event or sensor name")
            body = _check_keys(self.doc, path, body, _MACHINE_KEYS, f"machine {name!r}")
            if "like" in body:
                specs.append(self._copy(name, path, body, raw))
            else:
                if "rename" in body:
                    raise self.err((*path, "rename"), "rename: only goes with like:")
                specs.append(_MachineSpec(name, path, path, body, None))
        return specs

    def _copy(
        self, name: str, path: KeyPath, body: dict[str, Any], raw: dict[str, Any]
    ) -> _MachineSpec:
        template = body["like"]
        if template not in raw:
            hint = did_you_mean(str(template), [str(k) for k in raw])
            raise self.err((*path, "like"), f"no machine {template!r} to copy{hint}")
        source = raw[template]
        if not isinstance(source, dict) or "like" in source:
            raise self.err((*path, "like"), f"{template!r} is itself a copy; copy the original")
        for key in ("states", "vars", "transitions"):
            if key in body:
                raise self.err(
                    (*path, key),
                    f"a copy (like: {template}) takes its {key} from "
                    "the template; use rename: to change names",
                )
        rename = body.get("rename", {}) or {}
        if not isinstance(rename, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in rename.items()
        ):
            raise self.err((*path, "rename"), "rename: maps old names to new names")
        data = _rename_data(dict(source), rename)
        for key in ("initial", "final"):
            if key in body:
                data[key] = body[key]
        return _MachineSpec(name, path, ("machines", template), data, template, dict(rename))

    def _machines(self, specs: list[_MachineSpec]) -> list[Machine]:
        # states first (slots 0..n-1), then every machine's variables
        headers: list[tuple[_MachineSpec, tuple[str, ...], str, frozenset[str]]] = []
        for index, spec in enumerate(specs):
            self.slot_names.append(spec.name)
            headers.append((spec, *self._states(spec, index)))
        machines: list[Machine] = []
        for index, (spec, states, initial, final) in enumerate(headers):
            variables = self._variables(spec, states)
            machines.append(
                Machine(
                    spec.name,
                    index,
                    states,
                    initial,
                    final,
                    tuple(variables),
                    self.doc.where(spec.path),
                    spec.template,
                )
            )
        return machines

    def _states(
        self, spec: _MachineSpec, index: int
    ) -> tuple[tuple[str, ...], str, frozenset[str]]:
        data = spec.data
        if "states" not in data:
            raise self.err(
                spec.path,
                f"machine {spec.name!r} has no states: list them, e.g. "
                "states: [S, T] (the first is the initial state)",
            )
        raw = data["states"]
        path = (*spec.body_path, "states")
        if not isinstance(raw, list) or not raw:
            raise self.err(path, f"{spec.name}: states must be a non-empty list of names")
        states: list[str] = []
        for i, s in enumerate(raw):
            name = _name(self.doc, (*path, i), s, "a state")
            if name in states:
                raise self.err((*path, i), f"{spec.name}: state {name!r} is listed twice")
            states.append(name)
        initial = data.get("initial", states[0])
        if initial not in states:
            raise self.err(
                (*spec.where("initial"), "initial"),
                f"{spec.name}: initial state {initial!r} is not one of its states"
                f"{did_you_mean(str(initial), states)}",
            )
        raw_final = data.get("final", []) or []
        if isinstance(raw_final, str):
            raw_final = [raw_final]
        if not isinstance(raw_final, list):
            raise self.err((*spec.where("final"), "final"), "final: a list of states")
        for f in raw_final:
            if f not in states:
                raise self.err(
                    (*spec.where("final"), "final"),
                    f"{spec.name}: final state {f!r} is not one of its states"
                    f"{did_you_mean(str(f), states)}",
                )
        return tuple(states), initial, frozenset(raw_final)

    def _variables(self, spec: _MachineSpec, states: tuple[str, ...]) -> list[Variable]:
        raw = spec.data.get("vars", {}) or {}
        path = (*spec.body_path, "vars")
        if not isinstance(raw, dict):
            raise self.err(path, f"{spec.name}: vars must map names to types")
        out: list[Variable] = []
        for key, value in raw.items():
            vpath = (*path, key)
            name = _name(self.doc, vpath, key, "a variable name")
            if name in states:
                raise self.err(vpath, f"{spec.name}: {name!r} is both a state and a variable")
            if name in self.sensor_specs:
                raise self.err(vpath, f"{spec.name}: {name!r} is already a sensor's name")
            t, initial, _ = self._typed_initial(vpath, value, f"{spec.name}.{name}")
            slot = len(self.slot_names)
            self.slot_names.append(f"{spec.name}.{name}")
            out.append(Variable(name, spec.name, t, initial, slot, self.doc.where(vpath)))
        return out

    def _sensors(self, first_slot: int) -> list[Variable]:
        out: list[Variable] = []
        for i, (name, (t, initial, path)) in enumerate(self.sensor_specs.items()):
            self.slot_names.append(name)
            out.append(Variable(name, None, t, initial, first_slot + i, self.doc.where(path)))
        return out

    # ------------------------------------------------------------------ transitions
    def _transitions(
        self, spec: _MachineSpec, machine: Machine, scope: MachineScope, first_id: int
    ) -> list[ParsedTransition]:
        raw = spec.data.get("transitions", []) or []
        path = (*spec.body_path, "transitions")
        if not isinstance(raw, list):
            raise self.err(path, f"{spec.name}: transitions must be a list")
        out: list[ParsedTransition] = []
        for i, item in enumerate(raw):
            tpath = (*path, i)
            syntax, text = self._syntax(spec, tpath, item)
            out.append(
                self._transition(spec, machine, scope, tpath, syntax, text, first_id + len(out))
            )
        return out

    def _syntax(self, spec: _MachineSpec, path: KeyPath, item: Any) -> tuple[TransitionSyntax, str]:
        where = f"{spec.name}{spec.note()}"
        if isinstance(item, str):
            try:
                return parse_transition_line(item), item
            except SyntaxProblem as exc:
                raise self.err(
                    path, f"{where}: in {item!r}: {exc.message} (column {exc.column})"
                ) from None
        if isinstance(item, dict) and True in item:  # YAML 1.1 reads a bare `on:` as true
            item = {("on" if k is True else k): v for k, v in item.items()}
        body = _check_keys(self.doc, path, item, _LONG_KEYS, "a transition")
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
            None if after is None else str(after),
            priority,
            tuple(ops),
        )
        return syntax, text

    def _transition(
        self,
        spec: _MachineSpec,
        machine: Machine,
        scope: MachineScope,
        path: KeyPath,
        syn: TransitionSyntax,
        text: str,
        tid: int,
    ) -> ParsedTransition:
        where = f"{spec.name}{spec.note()}: in {text!r}"

        def problem(msg: str) -> ConfigError:
            return self.err(path, f"{where}: {msg}")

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
        if syn.after is not None:
            try:
                after_s = parse_quantity(syn.after, "time", where="after")
            except ValueError as exc:
                raise problem(str(exc)) from None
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
        for arg in op.args:
            typed = check_expression(arg, scope)
            if op.name == "motion.play":
                if typed.const is not None:
                    self.motions_played.add(str(typed.const))
                elif isinstance(typed.type, EnumType):
                    self.motions_played.update(typed.type.values)
                else:
                    raise ExprProblem(
                        "motion.play takes a motion's name (or an enumeration variable of names)",
                        op.col,
                        op.name,
                    )
            fns.append(typed.fn)
        return CommandOp(op.name, tuple(fns))

    def _properties(
        self, top: dict[str, Any], key: str, scope: NetworkScope
    ) -> tuple[Property, ...]:
        raw = top.get(key)
        if raw is None:
            return ()
        items = [raw] if isinstance(raw, str) else raw
        if not isinstance(items, list):
            raise self.err((key,), f"{key}: a condition, or a list of conditions")
        out: list[Property] = []
        for i, text in enumerate(items):
            path: KeyPath = (key,) if isinstance(raw, str) else (key, i)
            if not isinstance(text, str):
                raise self.err(
                    path, f'{key}: each condition is text, e.g. "leg_left == T and leg_right == T"'
                )
            try:
                typed = require_type(
                    check_expression(parse_expression(text), scope), BOOL, "a condition", 1, scope
                )
                if typed.reads_float:
                    raise ExprProblem("reads a float, which the checker cannot explore", 1)
            except (SyntaxProblem, ExprProblem) as exc:
                col = exc.column
                msg = exc.message
                raise self.err(path, f"{key}: in {text!r}: {msg} (column {col})") from None
            out.append(Property(key, text, self.doc.where(path), typed.fn))
        return tuple(out)


def _guard_text(text: str) -> str:
    match = re.search(r"\bwhen\s+(.*?)(?:\s+(?:after|priority|on)\b|:|$)", text)
    return match.group(1).strip() if match else ""
