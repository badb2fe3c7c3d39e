"""Loading a behaviour: YAML (a file of its own, or a rig's ``behaviour:`` section) → Network.

Every error is a :class:`~motiond.controllers.config_source.ConfigError` naming the file, the
line, the offending name and, where one fits, "did you mean …".  Nothing is half-loaded: the
network is built only when every part checked.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any

from ..config_source import ConfigDocument, ConfigError, KeyPath, load_yaml_text, parse_quantity
from .compose import ParsedTransition, compose
from .expr import (
    Compiled,
    ExprProblem,
    SlotUses,
    check_expression,
    did_you_mean,
    require_type,
)
from .hierarchy import read_hierarchy
from .model import Machine, Network, Property, Variable
from .params import (
    Param,
    ParamValue,
    check_assumptions,
    read_params,
    substitute,
    substitute_type,
)
from .properties import read_ends_within, read_responses
from .scopes import MachineScope, NetworkScope
from .syntax import (
    KEYWORDS,
    SyntaxProblem,
    excerpt,
    parse_expression,
)
from .transitions import MachineSpec, TransitionReader, check_keys
from .types import (
    BOOL,
    EnumType,
    FloatType,
    IntType,
    Type,
    Value,
    default_value,
    fits,
    parse_type,
)

__all__ = [
    "MAX_MACHINES",
    "MAX_SLOTS",
    "MAX_STATES",
    "MAX_TEXT",
    "load_network",
    "load_network_text",
]

_TOP_KEYS = ("rate", "inputs", "outputs", "machines", "never", "always_can_reach", "check",
             "description", "params", "assume", "whenever", "possibly", "ends_within")  # fmt: skip
_MACHINE_KEYS = ("states", "initial", "final", "vars", "transitions", "like", "rename",
                 "description", "composite")  # fmt: skip
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

MAX_MACHINES = 256
"""The most machines in one behaviour (a ten-finger hand has a dozen)."""

MAX_STATES = 1000
"""The most states of one machine."""

MAX_SLOTS = 2000
"""The most data variables and sensors in one behaviour, all machines together."""

MAX_TEXT = 200_000
"""The most characters of text (transitions, guards, properties, names) in one behaviour:
parsing and type-checking cost about 6 µs a character, so this bounds a load to about 1 s."""
_RESERVED = KEYWORDS | {"state", "finished", "failed", "fault", "lost", "joined"}


def load_network_text(
    text: str,
    file: str = "<behaviour>",
    rate_hz: float | None = None,
    params: ConfigDocument | Mapping[str, Any] | None = None,
) -> Network:
    """Parse YAML text and load its behaviour (see :func:`load_network`)."""
    return load_network(load_yaml_text(text, file), rate_hz=rate_hz, params=params)


def load_network(
    doc: ConfigDocument,
    rate_hz: float | None = None,
    params: ConfigDocument | Mapping[str, Any] | None = None,
) -> Network:
    """Load, type-check and compose a behaviour.

    Args:
        doc: a whole rig config with a ``behaviour:`` section, that section itself
            (``doc.sub(("behaviour",))``), or a behaviour file (top-level ``machines:``).
        rate_hz: the control rate [Hz] that converts ``after:`` durations to ticks; when None,
            the behaviour's own ``rate:`` is used.
        params: overrides of the behaviour's ``params:`` (name → value, e.g. ``{"green":
            "25 s"}``); a ConfigDocument (the rig's ``params:`` mapping) names its file:line in
            errors.  The ``assume:`` conditions are checked with the overridden values.

    Returns:
        The composed :class:`~.model.Network`.

    Raises:
        ConfigError: on any bad input, naming file:line and the offending name.
    """
    data = doc.data
    if isinstance(data, dict) and "behaviour" in data and "machines" not in data:
        doc = doc.sub(("behaviour",))
        data = doc.data
    if isinstance(data, dict) and "file" in data and "machines" not in data:
        raise doc.error(
            ("file",),
            "a behaviour given by file: is read where the rig is loaded (motiond check-config "
            "RIG, or the daemon); check the behaviour file itself, with its params overridden "
            "by params=",
        )
    if not isinstance(data, dict) or "machines" not in data:
        raise doc.error(
            (),
            "no behaviour here: expected a 'machines:' mapping (in a "
            "'behaviour:' section of a rig, or at the top of a behaviour file)",
        )
    if params is not None and not isinstance(params, ConfigDocument):
        params = ConfigDocument("<params>", dict(params), {})
    return _Loader(doc, rate_hz, params).load()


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


def _text_size(data: Any) -> int:
    """Characters in every string (keys included) of ``data``, walked without recursion."""
    total = 0
    stack = [data]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            total += len(item)
        elif isinstance(item, dict):
            stack.extend(item.keys())
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
    return total


def _abstract_values(
    variables: tuple[Variable, ...], uses: SlotUses
) -> dict[int, tuple[Value, ...]]:
    """The values the checker explores for each int slot only ever compared with constants.

    For constants ``c`` the truth of every ``x OP c`` is constant on each interval between
    them, so one value per interval decides every guard alike: the bounds, the initial value,
    and ``⌊c⌋ − 1, ⌊c⌋, ⌈c⌉, ⌈c⌉ + 1`` clipped to the range (every interval's left end is one
    of them).  ``int 0..100000`` read as ``d < 20`` is explored as {0, 19, 20, 21, 100000}.
    """
    out: dict[int, tuple[Value, ...]] = {}
    for v in variables:
        t = v.type
        if not isinstance(t, IntType) or t.lo is None or t.hi is None:
            continue
        if not uses.only_compared(v.slot):
            continue
        points: set[int] = {t.lo, t.hi}
        if isinstance(v.initial, int):
            points.add(v.initial)
        for c in uses.constants.get(v.slot, ()):
            low, high = math.floor(c), math.ceil(c)
            points.update((low - 1, low, high, high + 1))
        out[v.slot] = tuple(sorted(p for p in points if t.lo <= p <= t.hi))
    return out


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


class _Loader(TransitionReader):
    def __init__(
        self, doc: ConfigDocument, rate_hz: float | None, overrides: ConfigDocument | None = None
    ) -> None:
        self.doc = doc
        self.rate_hz = rate_hz
        self.overrides = overrides
        self.params: dict[str, Param] = {}
        self.param_values: dict[str, ParamValue] = {}
        self.slot_names: list[str] = []
        self.symbols: set[str] = set()
        self.motions_played: set[str] = set()
        self.frames_tracked: set[str] = set()
        self.peers: tuple[str, ...] = ()

    def err(self, path: KeyPath, problem: str) -> ConfigError:
        return self.doc.error(path, problem)

    # ------------------------------------------------------------------ top level
    def load(self) -> Network:
        doc = self.doc
        top = check_keys(doc, (), doc.data, _TOP_KEYS, "a behaviour")
        size = _text_size(top)
        if size > MAX_TEXT:
            raise self.err(
                (),
                f"the behaviour holds {size} characters of text; at most {MAX_TEXT} (no rig's "
                "behaviour needs that much, and it could not be verified): split it",
            )
        self.rate = self._rate(top)
        self.params = read_params(doc, top.get("params"), self.overrides)
        self.param_values = {k: p.value for k, p in self.params.items()}
        assumptions = check_assumptions(doc, top.get("assume"), self.params)
        self.client, self.sensor_specs, self.outputs = self._inputs(top)
        specs = self._machine_specs(top)
        machines = self._machines(specs)
        sensors = self._sensors(len(self.slot_names))
        sensor_map = {s.name: s for s in sensors}
        names = [m.name for m in machines]
        self.uses = SlotUses()
        for m in machines:
            self.symbols.update(m.states)
            self.symbols.update(c.name for c in m.composites)  # in {Working}: its states
        parsed: list[ParsedTransition] = []
        for spec, machine in zip(specs, machines, strict=True):
            scope = MachineScope(machine, sensor_map, names, sorted(self.symbols), self.uses)
            parsed += self._transitions(spec, machine, scope, len(parsed))
        network_scope = NetworkScope(machines, sensor_map, sorted(self.symbols), self.uses)
        invariants = self._properties(top, "never", network_scope)
        reach = self._properties(top, "always_can_reach", network_scope)
        possibly = self._properties(top, "possibly", network_scope)
        responses = read_responses(
            doc,
            top.get("whenever"),
            lambda path, key, text: self._condition(path, key, text, network_scope),
            self.rate,
            self.params,
        )
        budget, seconds, memory = self._budget(top)
        initial: list[Value] = [m.initial for m in machines]
        for m in machines:
            initial += [v.initial for v in m.variables]
        initial += [s.initial for s in sensors]
        variables = tuple(v for m in machines for v in m.variables) + tuple(sensors)
        started = self.motions_played | self.frames_tracked  # each raises finished/failed
        ends_within = read_ends_within(doc, top.get("ends_within"), self.rate, self.params, started)
        self._param_clashes(machines, sensors)
        result = compose(doc, parsed, machines, self.client, self.outputs, started)
        return Network(
            file=doc.file,
            rate_hz=self.rate,
            machines=tuple(machines),
            variables=variables,
            sensors=tuple(sensors),
            transitions=result.transitions,
            steps=result.steps,
            client_events=dict(self.client),
            motions=frozenset(self.motions_played),
            fact_keys=result.fact_keys,
            outputs=frozenset(self.outputs),
            invariants=invariants,
            reach=reach,
            possibly=possibly,
            responses=responses,
            initial_memory=tuple(initial),
            timed=result.timed,
            budget_states=budget,
            budget_seconds=seconds,
            budget_memory=memory,
            abstract_values=_abstract_values(variables, self.uses),
            warnings=result.warnings,
            frames_tracked=frozenset(self.frames_tracked),
            peers=self.peers,
            ends_within=ends_within,
            slot_names=tuple(self.slot_names),
            params=dict(self.params),
            assumptions=tuple((a.text, a.span) for a in assumptions),
        )

    def _param_clashes(self, machines: list[Machine], sensors: list[Variable]) -> None:
        """A parameter may not share its name with anything an expression could also mean."""
        for name, p in self.params.items():
            path: KeyPath = ("params", name)
            if name in _RESERVED:
                raise self.err(path, f"{name!r} is a reserved word and cannot name a parameter")
            clash = ""
            if name in self.client:
                clash = "a client event"
            elif any(s.name == name for s in sensors):
                clash = "a sensor"
            for m in machines:
                if clash:
                    break
                if m.name == name:
                    clash = "a machine"
                elif name in m.states:
                    clash = f"a state of {m.name}"
                elif any(v.name == name for v in m.variables):
                    clash = f"a variable of {m.name}"
            if not clash and name in self.symbols:
                clash = "a symbol (an enumeration value or a command label)"
            if clash:
                raise self.err(
                    path, f"param {name!r} ({p.span}) is also {clash}: rename one of them"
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

    def _budget(self, top: dict[str, Any]) -> tuple[int | None, float | None, float | None]:
        """``check: {max_states, max_seconds, max_memory}``: states, seconds [s], bytes."""
        if "check" not in top:
            return None, None, None
        keys = ("max_states", "max_seconds", "max_memory")
        check = check_keys(self.doc, ("check",), top["check"], keys, "check")
        states = check.get("max_states")
        if states is not None and (
            isinstance(states, bool) or not isinstance(states, int) or not 1 <= states <= 10**9
        ):
            raise self.err(
                ("check", "max_states"), f"must be an integer in 1..10^9 (got {states!r})"
            )
        seconds: float | None = None
        if check.get("max_seconds") is not None:
            try:
                seconds = parse_quantity(check["max_seconds"], "time", where="max_seconds")
            except ValueError as exc:
                raise self.err(("check", "max_seconds"), str(exc)) from None
            if not 0 < seconds <= 3600:
                raise self.err(
                    ("check", "max_seconds"), f"must be in (0, 3600] s (got {seconds:g} s)"
                )
        memory = None
        if check.get("max_memory") is not None:
            memory = self._memory(check["max_memory"])
        return states, seconds, memory

    def _memory(self, value: Any) -> float:
        """``max_memory``: a number [MB] or ``"<n> MB"`` / ``"<n> GB"`` → bytes."""
        path = ("check", "max_memory")
        scale = {"B": 1.0, "kB": 1e3, "MB": 1e6, "GB": 1e9}
        number: Any = value
        unit = "MB"
        if isinstance(value, str):
            text, _, unit = value.strip().partition(" ")
            unit = unit.strip() or "MB"
            try:
                number = float(text)
            except ValueError:
                number = None
        if (
            isinstance(number, bool)
            or not isinstance(number, (int, float))
            or unit not in scale
            or not math.isfinite(number)
        ):
            raise self.err(path, f"must be a size in MB, e.g. 500 or '2 GB' (got {value!r})")
        size = float(number) * scale[unit]
        if not 1e6 <= size <= 1e12:
            raise self.err(path, f"must be between 1 MB and 1000 GB (got {value!r})")
        return size

    def _inputs(
        self, top: dict[str, Any]
    ) -> tuple[dict[str, Type | None], dict[str, tuple[Type, Any, KeyPath]], list[str]]:
        client: dict[str, Type | None] = {}
        sensors: dict[str, tuple[Type, Any, KeyPath]] = {}
        inputs = check_keys(
            self.doc,
            ("inputs",),
            top.get("inputs", {}) or {},
            ("client", "sensors", "peers"),
            "inputs",
        )
        self.peers = self._peers(inputs.get("peers"))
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
        if len(raw_sensors) > MAX_SLOTS // 2:
            raise self.err(("inputs", "sensors"), f"more than {MAX_SLOTS // 2} sensors")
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

    def _peers(self, raw: Any) -> tuple[str, ...]:
        """``inputs: {peers: [arm, hand]}``: the rigs whose ``lost(peer)`` / ``joined(peer)``
        facts the behaviour may wait for (a network file binds them, docs/networks.md)."""
        if raw is None:
            return ()
        path: KeyPath = ("inputs", "peers")
        if not isinstance(raw, list):
            raise self.err(path, "must be a list of peer rig names, e.g. peers: [arm]")
        out: list[str] = []
        for i, item in enumerate(raw):
            name = _name(self.doc, (*path, i), item, "a peer rig's name")
            if name in out:
                raise self.err((*path, i), f"peer {name!r} is listed twice")
            out.append(name)
        return tuple(out)

    def _typed_initial(self, path: KeyPath, value: Any, what: str) -> tuple[Type, Any, KeyPath]:
        initial: Any = None
        init_path = path
        if isinstance(value, dict) and "type" in value:
            check_keys(self.doc, path, value, ("type", "initial"), what)
            initial = value.get("initial")
            init_path = (*path, "initial")
            value = value["type"]
        try:
            if isinstance(value, str):
                value = substitute_type(value, self.params, what)
            t = parse_type(value)
        except ValueError as exc:
            raise self.err(path, f"{what}: {exc}") from None
        if isinstance(initial, str) and initial in self.params:
            initial = self.params[initial].value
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
    def _machine_specs(self, top: dict[str, Any]) -> list[MachineSpec]:
        raw = top["machines"]
        if not isinstance(raw, dict) or not raw:
            raise self.err(("machines",), "must map each machine's name to its description")
        if len(raw) > MAX_MACHINES:
            raise self.err(
                ("machines",),
                f"{len(raw)} machines; a behaviour may have at most {MAX_MACHINES} (and "
                "independent machines multiply the states to verify): merge or split them",
            )
        specs: list[MachineSpec] = []
        for name, body in raw.items():
            path: KeyPath = ("machines", name)
            _name(self.doc, path, name, "a machine name")
            if name in self.client or name in self.sensor_specs:
                raise self.err(path, f"{name!r} is already a client event or sensor name")
            body = check_keys(self.doc, path, body, _MACHINE_KEYS, f"machine {name!r}")
            if "like" in body:
                specs.append(self._copy(name, path, body, raw))
            else:
                if "rename" in body:
                    raise self.err((*path, "rename"), "rename: only goes with like:")
                specs.append(MachineSpec(name, path, path, body, None))
        return specs

    def _copy(
        self, name: str, path: KeyPath, body: dict[str, Any], raw: dict[str, Any]
    ) -> MachineSpec:
        template = _name(self.doc, (*path, "like"), body["like"], "the machine to copy (like:)")
        if template not in raw:
            hint = did_you_mean(str(template), [str(k) for k in raw])
            raise self.err((*path, "like"), f"no machine {template!r} to copy{hint}")
        source = raw[template]
        if not isinstance(source, dict) or "like" in source:
            raise self.err((*path, "like"), f"{template!r} is itself a copy; copy the original")
        for key in ("states", "vars", "transitions", "composite"):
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
        words = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", repr(source)))
        for old in rename:
            if old not in words:
                hint = did_you_mean(old, sorted(words))
                raise self.err(
                    (*path, "rename", old), f"rename: {old!r} appears nowhere in {template!r}{hint}"
                )
        data = _rename_data(dict(source), rename)
        for key in ("initial", "final"):
            if key in body:
                data[key] = body[key]
        return MachineSpec(name, path, ("machines", template), data, template, dict(rename))

    def _machines(self, specs: list[MachineSpec]) -> list[Machine]:
        # states first (slots 0..n-1), then every machine's variables
        headers: list[tuple[MachineSpec, tuple[str, ...], str, frozenset[str]]] = []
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
                    tuple(spec.hierarchy.composites.values()) if spec.hierarchy else (),
                )
            )
        return machines

    def _states(self, spec: MachineSpec, index: int) -> tuple[tuple[str, ...], str, frozenset[str]]:
        data = spec.data
        if "states" not in data:
            raise self.err(
                spec.path,
                f"machine {spec.name!r} has no states: list them, e.g. "
                "states: [S, T] (the first is the initial state)",
            )
        if data.get("composite"):
            return self._composite_states(spec)
        raw = data["states"]
        path = (*spec.body_path, "states")
        if not isinstance(raw, list) or not raw:
            raise self.err(path, f"{spec.name}: states must be a non-empty list of names")
        if len(raw) > MAX_STATES:
            raise self.err(
                path, f"{spec.name}: {len(raw)} states; a machine may have at most {MAX_STATES}"
            )
        states: list[str] = []
        seen: set[str] = set()
        for i, s in enumerate(raw):
            name = _name(self.doc, (*path, i), s, "a state")
            if name in seen:
                raise self.err((*path, i), f"{spec.name}: state {name!r} is listed twice")
            seen.add(name)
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

    def _composite_states(self, spec: MachineSpec) -> tuple[tuple[str, ...], str, frozenset[str]]:
        """A machine with composite states, flattened (:mod:`.hierarchy`): its leaves, the leaf
        its initial state enters, and its final leaves."""
        h = read_hierarchy(self.doc, spec.name, spec.data, spec.body_path, _name, MAX_STATES)
        spec.hierarchy = h
        first = spec.data["states"][0]
        initial = spec.data.get("initial", first)
        if not isinstance(initial, str) or not h.known(initial):
            raise self.err(
                (*spec.where("initial"), "initial"),
                f"{spec.name}: initial state {initial!r} is not one of its states "
                f"({h.describe()}){did_you_mean(str(initial), [*h.leaves, *h.composites])}",
            )
        raw_final = spec.data.get("final", []) or []
        if isinstance(raw_final, str):
            raw_final = [raw_final]
        if not isinstance(raw_final, list):
            raise self.err((*spec.where("final"), "final"), "final: a list of states")
        final = set(h.final)
        for f in raw_final:
            if not isinstance(f, str) or not h.known(f):
                raise self.err(
                    (*spec.where("final"), "final"),
                    f"{spec.name}: final state {f!r} is not one of its states ({h.describe()})",
                )
            final.update(h.leaves_of(f))
        return tuple(h.leaves), h.entry(initial), frozenset(final)

    def _variables(self, spec: MachineSpec, states: tuple[str, ...]) -> list[Variable]:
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
            if slot >= MAX_SLOTS:
                raise self.err(
                    vpath, f"more than {MAX_SLOTS} variables and states in the behaviour"
                )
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
            out.append(
                Property(key, text, self.doc.where(path), self._condition(path, key, text, scope))
            )
        return tuple(out)

    def _condition(self, path: KeyPath, key: str, text: str, scope: NetworkScope) -> Compiled:
        """A property's condition over the whole network, compiled (ConfigError at ``path``)."""
        try:
            tree = substitute(parse_expression(text), self.param_values)
            typed = require_type(check_expression(tree, scope), BOOL, "a condition", 1, scope)
            if typed.reads_float:
                raise ExprProblem("reads a float, which the checker cannot explore", 1)
        except (SyntaxProblem, ExprProblem) as exc:
            col = exc.column
            msg = exc.message
            raise self.err(path, f"{key}: in {excerpt(text)!r}: {msg} (column {col})") from None
        return typed.fn
