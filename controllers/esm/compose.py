"""Parallel composition ``M1 ‖ M2 ‖ …`` (thesis ch. 9, ESM.md "Steps").

From the machines' basic actions this builds the network's actions:

- a basic action with no communication and a local label fires alone;
- actions of different machines with the same label fire together (shared events; a client
  event or a fact such as ``finished(hop)`` is a label shared with the environment);
- a send ``c!m`` and a matching receive ``c?r`` fire as one step (rendezvous): ``r`` a variable
  (distributed assignment ``r := m``) or a constant (the step is enabled only when ``m == r``;
  ``c!lift`` with ``c?lift`` is the thesis' "command the other machine to do lift");
- matched component actions never fire on their own (an unmatched send is only an offer).

Channels are one-way and one-to-one; a channel left open must be bound to the environment
(``inputs.client`` or ``outputs``) or it is a load error.  Steps come out in the engine's fixed
firing order: higher priority, then steps that consume an input, then declaration order of the
members' transitions, compared from the last-declared member backwards.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from ..config_source import ConfigDocument, KeyPath
from .expr import Compiled, described, did_you_mean
from .model import CommandOp, InputSpec, Machine, Step, Transition, Write
from .types import BoolType, EnumType, FloatType, IntType, Type, Value, describe_type

__all__ = ["ComposeResult", "ParsedTransition", "compose"]


@dataclass(frozen=True)
class ParsedTransition:
    """A transition as loaded, with where it came from (for errors)."""

    transition: Transition
    path: KeyPath
    fact: str | None
    motion_refs: tuple[str, ...]
    where: str


@dataclass(frozen=True)
class ComposeResult:
    """What :func:`compose` builds."""

    transitions: tuple[Transition, ...]
    steps: tuple[Step, ...]
    motions: frozenset[str]
    fact_keys: frozenset[str]
    timed: tuple[tuple[int, int, frozenset[str], Compiled | None, int], ...]
    warnings: tuple[str, ...]


def _accepts(var_type: Type, sent: Type) -> bool:
    if isinstance(var_type, EnumType):
        return isinstance(sent, EnumType) and set(sent.values) <= set(var_type.values)
    if isinstance(var_type, IntType):
        return isinstance(sent, IntType)
    if isinstance(var_type, FloatType):
        return isinstance(sent, (IntType, FloatType))
    return isinstance(sent, BoolType)


def _may_equal(sent: Type, sconst: Value | None, rconst: Value) -> bool:
    if sconst is not None:
        return type(sconst) is type(rconst) and sconst == rconst
    if isinstance(sent, EnumType):
        return isinstance(rconst, str) and rconst in sent.values
    if isinstance(sent, BoolType):
        return isinstance(rconst, bool)
    if isinstance(sent, IntType):
        return isinstance(rconst, int) and not isinstance(rconst, bool)
    return isinstance(rconst, (int, float)) and not isinstance(rconst, bool)


def _const_guard(fn: Compiled, const: Value) -> Compiled:
    value = described(lambda mem: const, ("const", const))
    return described(lambda mem: fn(mem) == const, ("op", "==", fn, value))


def _env_send(channel: str, fn: Compiled) -> CommandOp:
    return CommandOp("send", ((lambda mem: channel), fn))


MAX_COMPOSE_SEARCH = 10_000
"""The most partial combinations tried while composing synchronised steps."""

MAX_STEPS = 10_000
"""The most composed steps in one network."""


class _TooManyCombinations(Exception):
    """The composition search ran past :data:`MAX_COMPOSE_SEARCH`."""


def compose(
    doc: ConfigDocument,
    parsed: Sequence[ParsedTransition],
    machines: Sequence[Machine],
    client: Mapping[str, Type | None],
    outputs: Sequence[str],
    motions_played: set[str],
) -> ComposeResult:
    """Check channels and events, and build the network's steps in firing order.

    Raises:
        ConfigError: a channel with two senders or receivers, sender = receiver, a dangling
            open channel, a constant never sent, a type mismatch across a channel, or a
            ``finished(m)`` for a motion nothing plays.
    """
    by_path = {p.transition.id: p for p in parsed}

    def err(p: ParsedTransition, msg: str) -> Exception:
        return doc.error(p.path, f"{p.where}: {msg}")

    var_types: dict[int, tuple[Type, str]] = {
        v.slot: (v.type, v.qualified) for m in machines for v in m.variables
    }
    # -------------------------------------------------------------- motions and facts
    fact_keys: set[str] = set()
    for p in parsed:
        for m in p.motion_refs:
            if m not in motions_played:
                hint = did_you_mean(m, sorted(motions_played))
                raise err(
                    p, f"no transition plays motion {m!r} (motion.play({m}) appears nowhere){hint}"
                )
        if p.fact:
            fact_keys.add(p.fact)
    # -------------------------------------------------------------- channels
    senders: dict[str, list[ParsedTransition]] = {}
    receivers: dict[str, list[ParsedTransition]] = {}
    for p in parsed:
        for c, *_ in p.transition.sends:
            senders.setdefault(c, []).append(p)
        for c, *_ in p.transition.receives:
            receivers.setdefault(c, []).append(p)
    all_channels = sorted(set(senders) | set(receivers) | set(outputs) | set(client))
    internal: dict[str, tuple[int, int]] = {}
    for c in sorted(set(senders) | set(receivers)):
        s_machines = sorted({p.transition.machine for p in senders.get(c, [])})
        r_machines = sorted({p.transition.machine for p in receivers.get(c, [])})
        others = [x for x in all_channels if x != c]
        if len(s_machines) > 1:
            a, b = (
                next(p for p in senders[c] if p.transition.machine == m) for m in s_machines[:2]
            )
            raise err(
                b,
                f"channel {c!r} has two senders, {a.transition.machine_name} (line "
                f"{a.transition.span.line}) and {b.transition.machine_name}; a channel "
                "connects one sender to one receiver",
            )
        if len(r_machines) > 1:
            a, b = (
                next(p for p in receivers[c] if p.transition.machine == m) for m in r_machines[:2]
            )
            raise err(
                b,
                f"channel {c!r} has two receivers, {a.transition.machine_name} (line "
                f"{a.transition.span.line}) and {b.transition.machine_name}; a channel "
                "connects one sender to one receiver",
            )
        if s_machines and r_machines and s_machines == r_machines:
            raise err(
                receivers[c][0],
                f"channel {c!r} is sent and received by the same machine"
                f" {receivers[c][0].transition.machine_name}; there is no communication "
                "inside one machine (use a variable)",
            )
        if c in client:
            if s_machines:
                raise err(
                    senders[c][0], f"{c!r} is a client input: only the environment sends on it"
                )
            if client[c] is None:
                raise err(
                    receivers[c][0],
                    f"client event {c!r} carries no value: write 'on {c}' instead of '{c}?…'",
                )
            continue
        if c in outputs:
            if r_machines:
                raise err(
                    receivers[c][0],
                    f"{c!r} is an output to the environment: no machine receives on it",
                )
            continue
        if not r_machines:
            p = senders[c][0]
            raise err(
                p,
                f"dangling open channel {c!r}: {p.transition.machine_name} sends on it"
                f" but no machine receives it and it is not listed under outputs:"
                f"{did_you_mean(c, others)}",
            )
        if not s_machines:
            p = receivers[c][0]
            raise err(
                p,
                f"dangling open channel {c!r}: {p.transition.machine_name} receives on"
                f" it but no machine sends on it and it is not a client input (inputs: "
                f"client:){did_you_mean(c, others)}",
            )
        internal[c] = (s_machines[0], r_machines[0])
    _check_constants(internal, senders, receivers, var_types, err)
    # -------------------------------------------------------------- timers and env ops
    transitions: list[Transition] = []
    timed: list[tuple[int, int, frozenset[str], Compiled | None, int]] = []
    groups: dict[int, int] = {}  # timer group (copies leaving one composite state) → index
    for p in parsed:
        t = p.transition
        extra = tuple(_env_send(c, fn) for c, fn, *_ in t.sends if c in outputs)
        index = -1
        if t.timer_ticks:
            index = groups.get(t.timer_group, -1) if t.timer_group >= 0 else -1
            if index < 0:
                index = len(timed)
                sources = t.timer_states or frozenset({t.source})
                timed.append((t.id, t.machine, sources, t.guard, t.timer_ticks))
                if t.timer_group >= 0:
                    groups[t.timer_group] = index
        t = replace(
            t,
            sends=tuple(s for s in t.sends if s[0] not in outputs),
            commands=t.commands + extra,
            outputs_sent=tuple((c, ty, k) for c, _, ty, k in t.sends if c in outputs),
            timer_index=index,
        )
        transitions.append(t)
    # -------------------------------------------------------------- events
    alphabet: dict[str, set[int]] = {}
    for t in transitions:
        if t.event is not None:
            alphabet.setdefault(t.event, set()).add(t.machine)
    shared = {k for k, ms in alphabet.items() if len(ms) > 1}
    warnings: list[str] = []
    for k, ms in alphabet.items():
        if len(ms) > 1 or k in client or k in fact_keys:
            continue
        user = next(p for p in parsed if p.transition.event == k)
        hint = did_you_mean(k, sorted(client))
        if hint:
            raise err(
                user,
                f"'on {k}': {k!r} is no client event{hint} (a label that only one "
                "machine uses is a local event, which fires by itself: rename it if that "
                "is what you mean)",
            )
        warnings.append(
            f"{user.transition.span}: 'on {k}' is a local event of "
            f"{user.transition.machine_name} (it fires by itself; declare it under "
            "inputs.client if a client sends it)"
        )
    by_machine: list[list[Transition]] = [[] for _ in machines]
    for t in transitions:
        by_machine[t.machine].append(t)

    def needs(t: Transition) -> list[tuple[int, str, str]]:
        out: list[tuple[int, str, str]] = []
        for c, *_ in t.sends:
            if c in internal:
                out.append((internal[c][1], "recv", c))
        for c, *_ in t.receives:
            if c in internal:
                out.append((internal[c][0], "send", c))
        if t.event in shared:
            out += [(m, "event", t.event) for m in sorted(alphabet[t.event]) if m != t.machine]
        return out

    def sat(u: Transition, kind: str, key: str) -> bool:
        if kind == "recv":
            return any(r[0] == key for r in u.receives)
        if kind == "send":
            return any(s[0] == key for s in u.sends)
        return u.event == key

    combos: dict[frozenset[int], dict[int, Transition]] = {}
    calls = [0]

    def search(chosen: dict[int, Transition]) -> None:
        calls[0] += 1
        if calls[0] > MAX_COMPOSE_SEARCH:
            raise _TooManyCombinations
        for t in list(chosen.values()):
            for m, kind, key in needs(t):
                if m in chosen:
                    if not sat(chosen[m], kind, key):
                        return
                    continue
                for u in by_machine[m]:
                    if sat(u, kind, key):
                        search({**chosen, m: u})
                return
        combos.setdefault(frozenset(u.id for u in chosen.values()), chosen)
        if len(combos) > MAX_STEPS:
            raise _TooManyCombinations

    for p, t in zip(parsed, transitions, strict=True):
        try:
            search({t.machine: t})
        except _TooManyCombinations:
            raise err(
                p,
                f"composing the steps that synchronise with this transition takes more than "
                f"{MAX_COMPOSE_SEARCH} combinations or {MAX_STEPS} steps (shared events and "
                "channels multiply the transitions of every machine that takes part): give "
                "the machines fewer alternatives on one event, or use channels between two "
                "machines",
            ) from None
    built: list[tuple[tuple[int, int, tuple[int, ...]], dict[str, Any]]] = []
    for chosen in combos.values():
        members = tuple(sorted(chosen.values(), key=lambda u: u.machine))
        step = _build(
            members, internal, client, var_types, fact_keys, by_machine, warnings, by_path, err
        )
        if step is not None:
            order = (
                -step["priority"],
                0 if step["input"] is not None else 1,
                # declaration order compared from the last-declared member backwards: a
                # controller declared after the parts it coordinates chooses in the order
                # its own transitions are written
                tuple(sorted((u.id for u in members), reverse=True)),
            )
            built.append((order, step))
    built.sort(key=lambda x: x[0])
    steps = tuple(Step(id=i, **kw) for i, (_, kw) in enumerate(built))
    motions = frozenset(motions_played)
    return ComposeResult(
        tuple(transitions), steps, motions, frozenset(fact_keys), tuple(timed), tuple(warnings)
    )


def _check_constants(
    internal: Mapping[str, tuple[int, int]],
    senders: Mapping[str, list[ParsedTransition]],
    receivers: Mapping[str, list[ParsedTransition]],
    var_types: Mapping[int, tuple[Type, str]],
    err: Any,
) -> None:
    for c in internal:
        sends = [(p, s) for p in senders[c] for s in p.transition.sends if s[0] == c]
        recvs = [(p, r) for p in receivers[c] for r in p.transition.receives if r[0] == c]
        sent_consts = sorted({str(s[3]) for _, s in sends if s[3] is not None})
        for p, (_, slot, rconst) in recvs:
            if slot is not None:
                vt, vname = var_types[slot]
                for sp, (_, _, stype, _) in sends:
                    if not _accepts(vt, stype):
                        raise err(
                            p,
                            f"channel {c!r}: {sp.transition.machine_name} sends "
                            f"{describe_type(stype)} (line {sp.transition.span.line}) but "
                            f"{vname} is {describe_type(vt)}",
                        )
            elif rconst is not None and not any(_may_equal(s[2], s[3], rconst) for _, s in sends):
                hint = did_you_mean(str(rconst), sent_consts)
                raise err(
                    p,
                    f"{c}?{rconst}: {sends[0][0].transition.machine_name} never sends "
                    f"{rconst!r} on {c!r}{hint}"
                    + (f" (it sends: {', '.join(sent_consts)})" if sent_consts else ""),
                )
        has_var = any(r[1] is not None for _, r in recvs)
        recv_consts = sorted({str(r[2]) for _, r in recvs if r[2] is not None})
        if not has_var:
            for p, (_, _, stype, sconst) in sends:
                if sconst is not None and not any(
                    _may_equal(stype, sconst, r[2]) for _, r in recvs if r[2] is not None
                ):
                    hint = did_you_mean(str(sconst), recv_consts)
                    raise err(
                        p,
                        f"{c}!{sconst}: {recvs[0][0].transition.machine_name} never "
                        f"receives {sconst!r} on {c!r}{hint} (it receives: "
                        f"{', '.join(recv_consts)})",
                    )


def _build(
    members: tuple[Transition, ...],
    internal: Mapping[str, tuple[int, int]],
    client: Mapping[str, Type | None],
    var_types: Mapping[int, tuple[Type, str]],
    fact_keys: set[str],
    by_machine: Sequence[Sequence[Transition]],
    warnings: list[str],
    by_path: Mapping[int, ParsedTransition],
    err: Any,
) -> dict[str, Any] | None:
    guards: list[Compiled] = [t.guard for t in members if t.guard is not None]
    writes: list[Write] = [w for t in members for w in t.writes]
    inputs: list[InputSpec] = []
    for t in members:
        if t.event is not None and t.event in fact_keys:
            spec = InputSpec("fact", t.event)
        elif t.event is not None and t.event in client:
            spec = InputSpec("client", t.event)
        else:
            spec = None
        if spec is not None and spec not in inputs:
            inputs.append(spec)
        for c, slot, rconst in t.receives:
            if c in client:
                ctype = client[c]
                if slot is not None:
                    vt, vname = var_types[slot]
                    assert ctype is not None
                    narrower = (
                        isinstance(vt, IntType)
                        and isinstance(ctype, IntType)
                        and vt.lo is not None
                        and (
                            ctype.lo is None
                            or ctype.hi is None
                            or vt.hi is None
                            or ctype.lo < vt.lo
                            or ctype.hi > vt.hi
                        )
                    )
                    if not _accepts(vt, ctype) or narrower:
                        raise err(
                            by_path[t.id],
                            f"client input {c!r} carries "
                            f"{describe_type(ctype)} but {vname} is {describe_type(vt)}",
                        )
                inputs.append(InputSpec("client_value", c, slot, rconst, ctype))
    if len(inputs) > 1:
        warnings.append(
            f"{members[0].span}: these transitions would fire together but each needs its own "
            "input ("
            + ", ".join(i.key for i in inputs)
            + "), and one step consumes at most one: "
            + " + ".join(t.describe() for t in members)
        )
        return None
    for c, (s_m, r_m) in internal.items():
        send_t = next(
            (t for t in members if t.machine == s_m and any(s[0] == c for s in t.sends)), None
        )
        recv_t = next(
            (t for t in members if t.machine == r_m and any(r[0] == c for r in t.receives)), None
        )
        if send_t is None and recv_t is None:
            continue
        if send_t is None or recv_t is None:
            return None
        _, fn, stype, sconst = next(s for s in send_t.sends if s[0] == c)
        _, slot, rconst = next(r for r in recv_t.receives if r[0] == c)
        if slot is not None:
            vt, vname = var_types[slot]
            if any(w.slot == slot for w in writes):
                raise err(by_path[recv_t.id], f"{vname} is both assigned and received in one step")
            writes.append(Write(slot, fn, vt, vname))
        else:
            assert rconst is not None
            if not _may_equal(stype, sconst, rconst):
                return None
            if sconst is None:
                guards.append(_const_guard(fn, rconst))
    timers = tuple((t.timer_index, t.timer_ticks) for t in members if t.timer_index >= 0)
    reset: list[int] = [t.timer_index for t in members if t.timer_index >= 0]
    for t in members:  # a timer restarts when its machine leaves the states it counts in
        for u in by_machine[t.machine]:
            counted_in = u.timer_states or (u.source,)
            if u.timer_index >= 0 and u.timer_index not in reset and t.target not in counted_in:
                reset.append(u.timer_index)
    return {
        "members": members,
        "sources": tuple((t.machine, t.source) for t in members),
        "targets": tuple((t.machine, t.target) for t in members),
        "guards": tuple(guards),
        "timers": timers,
        "writes": tuple(writes),
        "commands": tuple((t.machine_name, c) for t in members for c in t.commands),
        "input": inputs[0] if inputs else None,
        "priority": max(t.priority for t in members),
        "label": " + ".join(f"{t.machine_name} {t.source}->{t.target}" for t in members),
        "reset_timers": tuple(sorted(reset)),
    }
