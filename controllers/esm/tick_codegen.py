"""A network's tick as generated Python, compiled once per network, for the engine-mode search.

The engine (:mod:`.engine`) interprets a tick: it looks up the candidate steps of the present
combination of machine states, dispatches on each step's kind, calls :meth:`Engine._enabled`
and :func:`~.semantics.apply_step`, and reports every firing through a callback.  In the
engine-mode search (:class:`~.explore.EngineExplorer`) most graphs are small — the thesis'
models have 3–22 states — so nearly every tick is the first run of its round and that
interpretation is most of the search's time.  This module writes the same rules for one
:class:`~.model.Network` as three functions of straight-line code and compiles them once:

- ``tick_round(mem, cnt, ev, val, fk, collect, watch, report, sn, seen)``: step 3 of a tick
  (:meth:`Engine._round`) for at most one input — a client event ``ev`` (its label; None:
  none) with its value ``val``, or a fact whose keys are ``fk`` (empty: none).  It fires the
  first enabled step in the network's order until none is, each at most once, on a copy of
  the memory ``mem`` and of the timer counters ``cnt``; after each firing, while ``watch``,
  calls ``report(m, fired)`` if a ``never:`` or ``possibly:`` condition holds, and with
  ``collect`` gathers the inputs the machine states passed through could take.  It returns
  the round as :class:`~.explore.EngineExplorer` keeps it (the memory after it, the fired
  step ids, their commands, the timers reset, the ``always_can_reach`` goals met within it,
  those inputs), whether a watched condition holds at the end, and the text of each step
  that could not fire.
- ``advance(m, c) -> (skipped, counted)``: the ticks in which nothing can happen with no
  input (:meth:`Engine.idle_ticks`), skipped (:meth:`Engine.skip`), then the next tick's
  count (:meth:`Engine.counted`).
- ``count(m, c) -> counted``: :meth:`Engine.counted`.
- ``ready(c) -> bits``: which of the timers the steps test have run out (the round's memo
  key, :class:`~.explore.EngineExplorer`).

Each step is one ``if`` in firing order: its source states (the machine states are read once
per round into locals ``s<slot>``, which every firing keeps equal to the memory, and every
expression reads them from there), whether its input is there, its timers (``counter >=
ticks``), its guards (the closures compiled at load, :mod:`.expr`), then its input's label
or key — the engine's order of tests.  Firing assigns the values read in the pre-state with
their range checks, the received value, the targets and the commands as
:func:`~.semantics.apply_step` does (a command whose arguments are all constants is built once,
at compile time: commands are immutable); a step that cannot fire is reported with the very
:class:`~.semantics.StepError` text of :func:`~.semantics.apply_step` (run again on a copy of
the memory).  The generated source
holds only slot numbers, tick counts, and ``repr`` of the network's strings, ints and bools;
every other object (closures, types, floats) is a name bound in the function's namespace.

``tests/controllers/esm/test_tick_codegen.py`` holds the compiled search to the interpreted
one (``EngineExplorer(network, compiled=False)``) and both to a plain search of real engine
ticks.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TypeVar, cast

from .commands import Command
from .engine import Input
from .expr import code_of
from .model import Network, Step
from .semantics import StepError, apply_step
from .types import FloatType, Value

__all__ = [
    "MAX_COMPILED_STEPS",
    "CompiledTick",
    "compiled_tick",
    "is_compiled",
    "tick_source",
]

MAX_COMPILED_STEPS = 512
"""The most steps a network may have for its tick to be compiled: beyond it the search
interprets the tick with the engine.  Compiling is not counted against the checker's time
budget and costs about 50 µs per step (0.08 s for 400 steps at load 15 on the 2-core dev
machine): the cap keeps it to about 0.1 s."""

Report = Callable[[list[Value], list[int]], None]
TickRound = Callable[
    [
        tuple[Value, ...],  # mem: the memory after the latch
        tuple[int, ...],  # cnt: the timer counters after the count
        str | None,  # ev: the client event's label, or None
        Value | None,  # val: its value (None without one)
        frozenset[str],  # fk: the fact's keys (empty: no fact)
        bool,  # collect: whether to collect the inputs the round's states could take
        bool,  # watch: whether some never:/possibly: condition is still unreported
        Report,  # report: called with the memory and the fired steps when a watched
        # condition holds within the round (only while ``watch``)
        bytearray,  # sn: per step, whether it has fired in the search (set here)
        set[tuple[int, Value]],  # seen: the (slot, state) entered by the steps fired
    ],
    tuple[
        tuple[  # the round (explore.Round): the memory after it, the ids of the steps fired
            # in order, their commands, the timers they reset, the always_can_reach goals met
            # within it (bit k: goal k), the inputs its states could take (None without collect),
            # and an empty table (what runs after its commands, filled by the search)
            tuple[Value, ...],
            tuple[int, ...],
            tuple[Command, ...],
            tuple[int, ...],
            int,
            frozenset[str] | None,
            dict[frozenset[str], frozenset[str]],
        ],
        bool,  # whether a watched condition holds at its end (False unless ``watch``)
        list[str],  # the text of each step that could not fire
    ],
]
Advance = Callable[[Sequence[Value], Sequence[int]], tuple[int, tuple[int, ...]]]
Count = Callable[[Sequence[Value], Sequence[int]], tuple[int, ...]]


_T = TypeVar("_T")


class _Table(dict[int, _T]):
    """A table by bit mask that fills itself on a miss (``of(bits)``): the generated code
    looks its results up in C (``_RS[rs]``), and pays for a Python call once per mask."""

    def __init__(self, of: Callable[[int], _T]) -> None:
        super().__init__()
        self.of = of

    def __missing__(self, bits: int) -> _T:
        found = self[bits] = self.of(bits)
        return found


def _indices(bits: int) -> tuple[int, ...]:
    """The indices of the bits set in ``bits``, in order."""
    return tuple(i for i in range(bits.bit_length()) if bits >> i & 1)


@dataclass(frozen=True)
class CompiledTick:
    """A network's tick compiled (:func:`compiled_tick`); ``source`` is the generated code."""

    tick_round: TickRound
    advance: Advance
    count: Count
    ready: Callable[[Sequence[int]], int]
    takes_bits: Callable[..., int]
    watched: Callable[[Sequence[Value]], bool]
    input_keys: tuple[str, ...]
    source: str

    def takes(self, combo: Sequence[Value]) -> frozenset[str]:
        """The inputs some step could take in the combination of machine states ``combo``."""
        return self.keys_of(self.takes_bits(*(combo[i] for i in self.taking)))

    def keys_of(self, bits: int) -> frozenset[str]:
        """The input keys of ``bits`` (as ``takes_bits`` sets them; kept per network)."""
        return self.key_sets[bits]

    taking: tuple[int, ...] = ()
    key_sets: dict[int, frozenset[str]] = field(default_factory=dict)
    latched: dict[tuple[Input, type], tuple[str | None, Value | None, frozenset[str]]] = field(
        default_factory=dict
    )  # what the round sees of an input (explore.EngineExplorer._latch_of), kept per network


class _Bad(Exception):
    """A value left its range in generated code (the message is rebuilt by apply_step)."""


def _error_text(step: Step, mem: Sequence[Value], value: Value | None) -> str:
    """The :class:`StepError` text of ``step`` on a copy of ``mem`` (generated code found that
    it cannot fire; :func:`apply_step` says why in its own words)."""
    try:
        apply_step(step, list(mem), value)
    except StepError as exc:
        return str(exc)
    raise AssertionError(f"{step.label}: the compiled tick refused a step apply_step fires")


class _Names:
    """The generated code's constants: literals for strings, ints and bools, names else."""

    def __init__(self) -> None:
        self.namespace: dict[str, object] = {
            "_Bad": _Bad,
            "_Command": Command,
            "_error_text": _error_text,
            "_E": frozenset(),
        }
        self._names: dict[int, str] = {}
        self.mem = "m"  # what the generated code passes a closure as the memory
        self.mem_list = "m"  # ... and as a list of it (reports, step errors)

    def lit(self, value: object) -> str:
        if type(value) in (str, int, bool):
            return repr(value)
        return self.obj(value)

    def obj(self, value: object) -> str:
        name = self._names.get(id(value))
        if name is None:
            name = self._names[id(value)] = f"_k{len(self._names)}"
            self.namespace[name] = value
        return name


MAX_INLINE_NODES = 64
"""The most nodes of one expression written inline; a larger one is called (its closure)."""


def _expr(
    fn: Callable[[Sequence[Value]], Value],
    k: _Names,
    budget: list[int],
    held: frozenset[int] = frozenset(),
) -> str:
    """``fn(m)`` as Python source: the expression itself when it was described at load
    (:func:`~.expr.code_of`), within ``budget[0]`` nodes; else a call of the closure.  A slot
    in ``held`` is read from its local ``s<slot>`` (a machine state the round keeps equal to
    ``m[slot]``)."""
    code = code_of(fn)
    if code is None or budget[0] <= 0:
        return f"{k.obj(fn)}({k.mem})"
    budget[0] -= 1
    kind = code[0]
    if kind == "const":
        text = k.lit(code[1])
        return text if text[0] != "-" else f"({text})"
    if kind == "slot":
        slot = int(code[1])
        return f"s{slot}" if slot in held else f"m[{slot}]"
    if kind == "not":
        return f"(not {_expr(code[1], k, budget, held)})"
    if kind == "neg":
        return f"(-{_expr(code[1], k, budget, held)})"
    if kind == "op":
        left, right = _expr(code[2], k, budget, held), _expr(code[3], k, budget, held)
        return f"({left} {_symbol(code[1])} {right})"
    if kind in ("and", "or"):
        return "(" + f" {kind} ".join(_expr(f, k, budget, held) for f in code[1]) + ")"
    if kind == "fold":
        out = _expr(code[1], k, budget, held)
        for symbol, f in code[2]:
            out = f"({out} {_symbol(symbol)} {_expr(f, k, budget, held)})"
        return out
    if kind == "in":
        inner = _expr(code[1], k, budget, held)
        return f"({inner} {'not in' if code[3] else 'in'} {k.obj(code[2])})"
    return f"{k.obj(fn)}({k.mem})"


_OPS = frozenset(("==", "!=", "<", "<=", ">", ">=", "+", "-", "*", "/"))


def _symbol(symbol: object) -> str:
    if symbol not in _OPS:
        raise ValueError(f"not an operator of ESM expressions: {symbol!r}")
    return str(symbol)


def _call(
    fn: Callable[[Sequence[Value]], Value], k: _Names, held: frozenset[int] = frozenset()
) -> str:
    """``fn(m)`` inline (its first :data:`MAX_INLINE_NODES` nodes; calls beyond them), the
    slots in ``held`` read from their locals."""
    return _expr(fn, k, [MAX_INLINE_NODES], held)


def _enabled_test(
    s: Step, k: _Names, *, with_input: bool, held: frozenset[int] = frozenset()
) -> list[str]:
    """The tests of :meth:`Engine._round` for step ``s``, in the engine's order (source
    states, the input's presence, timers, guards, the input itself); the slots in ``held``
    read from their locals."""
    tests = [f"s{slot} == {k.lit(state)}" for slot, state in s.sources]
    inp = s.input
    if inp is not None and with_input:
        tests.append("fk" if inp.kind == "fact" else "ev is not None")
    tests += [f"c[{idx}] >= {n}" for idx, n in s.timers]
    tests += [_call(g, k, held) for g in s.guards]
    if inp is not None and with_input:
        if inp.kind == "fact":
            tests.append(f"{k.lit(inp.key)} in fk")
        else:
            tests.append(f"ev == {k.lit(inp.key)}")
            if inp.kind == "client_value" and inp.const is not None:
                tests.append(f"val == {k.lit(inp.const)}")
                tests.append(f"type(val) is {k.obj(type(inp.const))}")
    return tests


def _slots_read(fn: Callable[[Sequence[Value]], Value]) -> frozenset[int] | None:
    """The memory slots a compiled expression reads (None: not known, it was not described)."""
    code = code_of(fn)
    if code is None:
        return None
    kind = code[0]
    if kind == "const":
        return frozenset()
    if kind == "slot":
        return frozenset({int(code[1])})
    parts: list[Callable[[Sequence[Value]], Value]]
    if kind in ("not", "neg", "in"):
        parts = [code[1]]
    elif kind == "op":
        parts = [code[2], code[3]]
    elif kind in ("and", "or"):
        parts = list(code[1])
    elif kind == "fold":
        parts = [code[1], *(f for _, f in code[2])]
    else:
        return None
    out: set[int] = set()
    for f in parts:
        found = _slots_read(f)
        if found is None:
            return None
        out |= found
    return frozenset(out)


def _reads(s: Step) -> frozenset[int] | None:
    """What decides whether ``s`` is enabled, of the memory: its source states' slots and the
    slots its guards read (None: not known).  Its timers, its input and whether it fired
    already can only turn it off within a round (reset, consumed, set)."""
    out = {slot for slot, _ in s.sources}
    for g in s.guards:
        found = _slots_read(g)
        if found is None:
            return None
        out |= found
    return frozenset(out)


def _writes(s: Step) -> frozenset[int]:
    """The memory slots firing ``s`` writes."""
    out = {slot for slot, _ in s.targets} | {w.slot for w in s.writes}
    if s.input is not None and s.input.kind == "client_value" and s.input.slot is not None:
        out.add(s.input.slot)
    return frozenset(out)


def _rescan(s: Step, net: Network, reads: Sequence[frozenset[int] | None]) -> bool:
    """Whether firing ``s`` may enable a step before it in the firing order (then the round
    looks again from the first step; else it goes on with the step after ``s``: every step
    before it was off, and stays off)."""
    written = _writes(s)
    return any(r is None or not r.isdisjoint(written) for r in reads[: s.id])


def _fire(
    s: Step, net: Network, k: _Names, pad: str, rescan: bool, locals_: frozenset[int]
) -> list[str]:
    """Firing ``s`` (:func:`apply_step` and :meth:`Engine._fire`) and reporting it."""
    inp = s.input
    value = "val" if inp is not None and inp.kind != "fact" else "None"
    out = [f"f{s.id} = True"]
    if s.writes:  # every value read in the pre-state, each checked against its range
        out.append("try:")
        for j, w in enumerate(s.writes):
            out.append(f"    v{j} = {_call(w.fn, k, locals_)}")
            if w.lo is not None:
                out.append(f"    if not ({w.lo!r} <= v{j} <= {w.hi!r}):")
                out.append("        raise _Bad")
        out.append("except (ZeroDivisionError, _Bad):")
        out.append(f"    errors.append(_error_text({k.obj(s)}, {k.mem_list}, {value}))")
        out.append("    continue")
    listed = k.mem == "m"  # the memory is the list m (else every slot is its local)

    def put(slot: int) -> str:
        return f"m[{slot}]" if listed else f"s{slot}"

    if inp is not None and inp.kind == "client_value" and inp.slot is not None:
        out.append(
            f"{put(inp.slot)} = float(val)"
            if isinstance(inp.type, FloatType)
            else f"{put(inp.slot)} = val"
        )
    for j, w in enumerate(s.writes):
        out.append(f"{put(w.slot)} = float(v{j})" if w.to_float else f"{put(w.slot)} = v{j}")
    for slot, target in s.targets:
        if listed:
            out.append(f"m[{slot}] = {k.lit(target)}")
        if slot in locals_:
            out.append(f"s{slot} = {k.lit(target)}")
    for machine, op in s.commands:
        codes = [code_of(f) for f in op.args]
        if all(c is not None and c[0] == "const" for c in codes):  # built once (immutable)
            made = Command(op.name, tuple(c[1] for c in codes if c is not None), machine, s.id)
            out.append(f"outs.append({k.obj(made)})")
            continue
        args = "".join(f"{_call(f, k, locals_)}, " for f in op.args)
        out.append(f"outs.append(_Command({k.lit(op.name)}, ({args}), {k.lit(machine)}, {s.id}))")
    if inp is not None:
        out.append("fk = _E" if inp.kind == "fact" else "ev = None")
    out += [f"c[{idx}] = 0" for idx in s.reset_timers]
    if s.reset_timers:
        out.append(f"rs |= {sum(1 << idx for idx in set(s.reset_timers))}")
    out.append(f"fired.append({s.id})")
    out.append(f"if not sn[{s.id}]:")
    out.append(f"    sn[{s.id}] = 1")
    out.append(f"    seen.update({k.obj(s.targets)})")
    watch = (*net.invariants, *net.possibly)
    if watch:  # ``watch``: some condition is still unreported (the search says)
        out.append(f"if watch and ({' or '.join(_call(p.fn, k, locals_) for p in watch)}):")
        out.append(f"    report({k.mem_list}, fired)")
    for j, p in enumerate(net.reach):
        out.append(f"if not gm & {1 << j} and {_call(p.fn, k, locals_)}:")
        out.append(f"    gm |= {1 << j}")
    taking = _taking(net)
    moved = {slot for slot, target in s.targets if dict(s.sources).get(slot) != target}
    if moved & set(taking):  # else the states that decide what could be taken are as before
        # only the steps leaving a state of a machine that moved can change what could be
        # taken (the others' bits are in tk since the state they test was reached)
        bits = _input_bits(net)
        near = [t for t in net.steps if t.input is not None and moved & dict(t.sources).keys()]
        if len(near) <= MAX_INLINE_TAKES:
            now = dict(s.targets)  # the states just entered: their tests are known here
            sure, tested = 0, []
            for t in near:
                assert t.input is not None
                if any(slot in now and now[slot] != st for slot, st in t.sources):
                    continue  # leaves a state the firing just left
                tests = [f"s{slot} == {k.lit(st)}" for slot, st in t.sources if slot not in now]
                if not tests:
                    sure |= 1 << bits[t.input.key]
                    continue
                tested.append(f"    if {' and '.join(tests)}:")
                tested.append(f"        tk |= {1 << bits[t.input.key]}")
            if sure:
                tested.append(f"    tk |= {sure}")
            if tested:
                out += ["if collect:", *tested]
        else:
            out.append("if collect:")
            out.append(f"    tk |= takes_bits({', '.join(f's{i}' for i in taking)})")
    if rescan:
        out.append("continue")
    return [pad + line for line in out]


MAX_LOCAL_SLOTS = 64
"""The most memory slots ``tick_round`` keeps as locals ``s<slot>`` (unpacked from the memory
once, packed once at the end); beyond it the memory is a list ``m`` and only the machine
states are locals."""

MAX_INLINE_TAKES = 8
"""The most input-taking steps whose sources are tested inline after a firing (beyond it,
``takes_bits`` is called)."""

MIN_RUN = 3
"""The fewest consecutive steps leaving states of one machine that are dispatched on its
state (``if``/``elif``) rather than each tested in turn."""


def _runs(steps: Sequence[Step]) -> list[tuple[int | None, list[Step]]]:
    """``steps`` (in firing order) cut into runs of at least :data:`MIN_RUN` consecutive
    steps with a source state of one machine (its slot), and single steps (slot None)."""
    out: list[tuple[int | None, list[Step]]] = []
    i = 0
    while i < len(steps):
        best, best_len = None, 1
        for slot, _ in steps[i].sources:
            j = i
            while j < len(steps) and any(x == slot for x, _ in steps[j].sources):
                j += 1
            if j - i > best_len:
                best, best_len = slot, j - i
        if best is not None and best_len >= MIN_RUN:
            out.append((best, list(steps[i : i + best_len])))
            i += best_len
        else:
            out.append((None, [steps[i]]))
            i += 1
    return out


def _input_bits(net: Network) -> dict[str, int]:
    """Each input key a step takes (client label, fact key) → its bit in ``takes_bits``."""
    keys = sorted({s.input.key for s in net.steps if s.input is not None})
    return {key: i for i, key in enumerate(keys)}


def _taking(net: Network) -> list[int]:
    """The machine slots whose states decide which inputs the steps could take."""
    return sorted({slot for s in net.steps if s.input is not None for slot, _ in s.sources})


def _state_locals(net: Network) -> frozenset[int]:
    """The machine slots the steps' tests read (as locals ``s<slot>``)."""
    return frozenset(slot for s in net.steps for slot, _ in s.sources)


def _read_states(net: Network, pad: str) -> list[str]:
    used = sorted(_state_locals(net))
    return [pad + "".join(f"s{i} = m[{i}]; " for i in used).rstrip("; ")] if used else []


def tick_source(net: Network, names: _Names | None = None) -> str:
    """The generated source of ``net``'s ``tick_round``, ``advance`` and ``count``."""
    k = names or _Names()
    lines = ["def tick_round(mem, cnt, ev, val, fk, collect, watch, report, sn, seen):"]
    slots = [f"s{i}" for i in range(len(net.initial_memory))]
    local = 0 < len(slots) <= MAX_LOCAL_SLOTS  # every slot a local (else the list m)
    if local:
        lines.append(f"    {', '.join(slots)}, = mem")
        k.mem, k.mem_list = f"({', '.join(slots)},)", f"[{', '.join(slots)}]"
    else:
        lines.append("    m = list(mem)")
    if any(s.timers or s.reset_timers for s in net.steps):
        lines.append("    c = list(cnt)")
    lines.append("    fired = []; outs = []; errors = []")
    if net.steps:
        lines.append("    " + " = ".join(f"f{s.id}" for s in net.steps) + " = False")
    lines += ["    gm = rs = 0"]
    taking = _taking(net)
    args = ", ".join(f"s{i}" for i in taking)
    if not local:
        lines += _read_states(net, "    ")  # kept equal to m[slot] as the steps fire
    takers = [s for s in net.steps if s.input is not None]
    if taking and len(takers) <= MAX_INLINE_TAKES:  # takes_bits inline
        bits = _input_bits(net)
        lines += ["    tk = 0", "    if collect:"]
        for t in takers:
            assert t.input is not None
            tests = " and ".join(f"s{slot} == {k.lit(st)}" for slot, st in t.sources)
            lines.append(f"        if {tests or 'True'}:")
            lines.append(f"            tk |= {1 << bits[t.input.key]}")
    elif taking:
        lines.append(f"    tk = takes_bits({args}) if collect else 0")
    else:
        lines.append("    tk = 0")
    lines.append("    while True:")
    reads = [_reads(s) for s in net.steps]
    held = frozenset(range(len(slots))) if local else _state_locals(net)
    for slot, run in _runs(net.steps):
        if slot is None:  # one step
            s = run[0]
            tests = " and ".join(_enabled_test(s, k, with_input=True, held=held)) or "True"
            lines.append(f"        if not f{s.id} and {tests}:")
            lines += _fire(s, net, k, " " * 12, _rescan(s, net, reads), held)
            continue
        # a run of steps that all leave a state of machine ``slot``: only those leaving its
        # present state can fire, in the firing order; one that changes it looks again
        by_state: dict[str, list[Step]] = {}
        for s in run:
            by_state.setdefault(dict(s.sources)[slot], []).append(s)
        for j, (state, group) in enumerate(by_state.items()):
            lines.append(f"        {'if' if j == 0 else 'elif'} s{slot} == {k.lit(state)}:")
            for s in group:
                rest = _enabled_test(s, k, with_input=True, held=held)
                rest.remove(f"s{slot} == {k.lit(state)}")
                lines.append(f"            if not f{s.id}{''.join(' and ' + t for t in rest)}:")
                again = _rescan(s, net, reads) or slot in _writes(s)
                lines += _fire(s, net, k, " " * 16, again, held)
    watch = (*net.invariants, *net.possibly)
    ends = " or ".join(_call(p.fn, k, held) for p in watch)
    hit = f"watch and bool({ends})" if watch else "False"
    lines += [
        "        break",
        "    return (",
        f"        ({k.mem if local else 'tuple(m)'}, tuple(fired), tuple(outs) if outs else (),",
        "         _RS[rs] if rs else (), gm, _TK[tk] if collect else None, {}),",
        f"        {hit},",
        "        errors,",
        "    )",
        "",
    ]

    k.mem = k.mem_list = "m"  # the other functions read the memory m
    states = _state_locals(net)  # ... and the machine states as locals
    holds = []  # per timer: its source state and guard hold (the count's condition)
    for idx, (_, slot, sources, guard, _n) in enumerate(net.timed):
        test = f"m[{slot}] in {k.obj(sources)}"
        if guard is not None:
            test += f" and {_call(guard, k)}"
        holds.append(f"    h{idx} = {test}")
    count = ", ".join(
        f"(c{i} + 1 if c{i} < {n} else c{i}) if h{i} else 0" for i, (*_, n) in enumerate(net.timed)
    )
    unpack = "".join(f"c{i}, " for i in range(len(net.timed)))
    trail = "," if len(net.timed) == 1 else ""

    lines.append("def advance(m, c):")
    lines += _read_states(net, "    ")
    lines.append("    busy = False")
    lines.append("    while True:  # Engine.idle_ticks with nothing in the inbox or the facts")
    for s in net.steps:
        tests = " and ".join(_enabled_test(s, k, with_input=False, held=states)) or "True"
        if s.input is None:
            lines += [f"        if {tests}:", "            busy = True", "            break"]
        elif s.guards:  # waits for an input: its tests run as in the engine, never enabled
            lines.append(f"        {tests}")
    lines.append("        break")
    lines += holds
    lines.append("    idle = 0 if busy else None")
    if net.timed:
        lines.append("    if not busy:")
        for i, (*_, n) in enumerate(net.timed):
            lines += [
                f"        if h{i} and c[{i}] < {n}:",
                f"            w = {n} - c[{i}] - 1",
                "            if idle is None or w < idle:",
                "                idle = w",
            ]
        lines.append(f"    {unpack}= c")
        lines.append("    if idle:  # Engine.skip")
        for i, (*_, n) in enumerate(net.timed):
            lines.append(
                f"        c{i} = (c{i} + idle if c{i} + idle < {n} else {n}) if h{i} else 0"
            )
    lines.append(f"    return (idle or 0), ({count}{trail})")
    lines.append("")

    lines.append("def count(m, c):")
    lines += holds
    if net.timed:
        lines.append(f"    {unpack}= c")
    lines.append(f"    return ({count}{trail})")
    lines.append("")

    taking = _taking(net)
    bits = _input_bits(net)
    lines.append(f"def takes_bits({', '.join(f's{i}' for i in taking)}):")
    lines.append("    tk = 0  # the inputs steps leaving these states take, as bits")
    for s in net.steps:
        if s.input is not None:
            tests = " and ".join(f"s{slot} == {k.lit(state)}" for slot, state in s.sources)
            lines.append(f"    if {tests or 'True'}:")
            lines.append(f"        tk |= {1 << bits[s.input.key]}")
    lines.append("    return tk")
    lines.append("")

    checks = sorted({pair for s in net.steps for pair in s.timers})  # as the search's
    lines.append("def ready(c):  # which timers the steps test have run out, as bits")
    ready = " | ".join(f"((c[{i}] >= {n}) << {k})" for k, (i, n) in enumerate(checks))
    lines.append(f"    return {ready or '0'}")
    lines.append("")

    watch = (*net.invariants, *net.possibly)
    lines.append("def watched(m):  # some never: or possibly: condition holds")
    lines.append(f"    return {' or '.join(_call(p.fn, k) for p in watch) or 'False'}")
    return "\n".join(lines) + "\n"


_COMPILED: weakref.WeakKeyDictionary[Network, CompiledTick | None]
_COMPILED = weakref.WeakKeyDictionary()


def is_compiled(net: Network) -> bool:
    """Whether :func:`compiled_tick` has been asked for ``net`` already (it then costs a
    look-up)."""
    return net in _COMPILED


def compiled_tick(net: Network) -> CompiledTick | None:
    """``net``'s tick compiled (once per network, kept while the network lives), or None when
    it has more than :data:`MAX_COMPILED_STEPS` steps."""
    if net in _COMPILED:
        return _COMPILED[net]
    found: CompiledTick | None = None
    if len(net.steps) <= MAX_COMPILED_STEPS:
        names = _Names()
        source = tick_source(net, names)
        namespace = names.namespace
        keys = tuple(_input_bits(net))
        key_sets: _Table[frozenset[str]] = _Table(
            lambda bits: frozenset(key for i, key in enumerate(keys) if bits >> i & 1)
        )
        namespace.update(_RS=_Table(_indices), _TK=key_sets)
        exec(compile(source, f"<tick of {net.file}>", "exec"), namespace)
        found = CompiledTick(
            cast(TickRound, namespace["tick_round"]),
            cast(Advance, namespace["advance"]),
            cast(Count, namespace["count"]),
            cast(Callable[[Sequence[int]], int], namespace["ready"]),
            cast(Callable[..., int], namespace["takes_bits"]),
            cast(Callable[[Sequence[Value]], bool], namespace["watched"]),
            keys,
            source,
            tuple(_taking(net)),
            key_sets,
        )
    _COMPILED[net] = found
    return found
