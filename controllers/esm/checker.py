"""Load-time verification of a network (ESM.md "Checks when a config loads").

The checker explores the composed state space breadth-first from the initial state, with the
same step function the engine runs (:func:`~.semantics.apply_step`, and in ``engine`` mode the
engine's own tick), so every counterexample is a shortest one.  It reports:

- declared invariants (``never:``) violated after some step;
- deadlocks (no step possible, no timer counting, no input that could be accepted, no machine
  in a final state) and machines that can never move again (``stuck``);
- states no machine ever reaches, and transitions that never fire;
- choices resolved only by firing order (two conflicting steps enabled together);
- ``always_can_reach:`` goals that some reachable state can no longer reach.

Modes: ``any`` — untimed, every interleaving, any input at any time (sound for every scheduler);
``engine`` — the exact tick semantics with timers, priorities and rounds, where the environment
delivers at most one input per tick (motion events only for motions that are running, and a
fault only when the same fault is not already queued); ``both`` runs the two and reports a
property that fails in ``any`` but holds in ``engine`` as "holds only because of
priorities/timing".  A budget of states, time (with an injected clock) and estimated memory
bounds the search and every pass after it; when it is hit the report says "not exhaustively
verified within …" and how to raise it.  Int sensors and client values that are only compared
with constants are explored as one value per interval (``Network.abstract_values``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from typing import cast

from .engine import (
    Input,
)
from .explore import (
    MAX_ORDER_CHOICES,
    AnyExplorer,
    Edge,
    EngineExplorer,
    Explorer,
    Graph,
    SearchBudget,
    explore,
)
from .model import Machine, Network, Step
from .report import CheckReport, Finding, TraceLine
from .semantics import StepError, apply_step
from .symmetry import Symmetry, find_groups
from .types import Value

__all__ = ["DEFAULT_BUDGET", "DEFAULT_MEMORY", "DEFAULT_SECONDS", "check"]

DEFAULT_BUDGET = 200_000
"""States explored (per mode) before a check gives up with "not exhaustively verified"."""

DEFAULT_SECONDS = 20.0
"""The time budget of a whole check [s] when a clock is given and no budget is configured."""

DEFAULT_MEMORY = 500e6
"""The memory budget of a check's graphs [bytes] (estimated) when none is configured."""

_PASS_STRIDE = 1024
"""Items a pass after the search handles between two looks at the clock."""


class _OutOfBudget(Exception):
    """A pass after the search ran out of time."""


def _tick(budget: SearchBudget, n: int) -> None:
    if n % _PASS_STRIDE == 0 and budget.out_of_time():
        raise _OutOfBudget


Swap = tuple[int, int, int]  # (group, member a, member b): exchange two members in a trace


class _Render:
    """Counterexamples as text.  On a graph reduced by symmetry (``ex.symmetry``) a path of
    canonical states is replayed into a real one (:meth:`AnyExplorer.real_successor`), and may
    be mirrored (``swap``) so that a chosen member of a group is the one it is about."""

    def __init__(
        self,
        net: Network,
        g: Graph,
        timed: bool,
        by_text: dict[str, Input],
        ex: Explorer | None = None,
    ) -> None:
        self.net, self.g, self.timed, self.by_text = net, g, timed, by_text
        self.ex = ex if isinstance(ex, AnyExplorer) and ex.symmetry is not None else None
        self.sym = self.ex.symmetry if self.ex is not None else None
        # reduced graphs: per state, the real step into it and the real state (each state is
        # replayed once, however many findings pass through it)
        self._replayed: dict[int, tuple[Edge, tuple[tuple[Value, ...], frozenset[str]]]] = {}

    def states(self, mem: Sequence[Value]) -> str:
        parts = [f"{m.name}={mem[m.index]}" for m in self.net.machines]
        return " ".join(parts)

    def line(self, edge: Edge, mem: Sequence[Value], tick: int) -> TraceLine:
        _, event, fired = edge
        steps = tuple(
            tuple((t.machine_name, t.text, str(t.span)) for t in self.net.steps[s].members)
            for s in fired
        )
        inputs = (self.by_text[event],) if self.timed and event in self.by_text else ()
        return TraceLine(
            tick if self.timed else None, event, steps, self.states(mem), inputs, fired
        )

    def _chain(self, state: int) -> list[int]:
        chain: list[int] = []
        j = state
        while j > 0:
            chain.append(j)
            j = self.g.parent[j]
        chain.reverse()
        return chain

    def _real(
        self, state: int, last: Edge | None, last_mem: Sequence[Value] | None
    ) -> tuple[tuple[Value, ...], list[tuple[Edge, tuple[Value, ...]]]]:
        """The real initial memory and the real (edge, memory) steps to ``state`` (and
        ``last``)."""
        ex = self.ex
        if ex is None:
            steps: list[tuple[Edge, tuple[Value, ...]]] = []
            for j in self._chain(state):
                edge = self.g.via[j]
                assert edge is not None
                steps.append((edge, self.g.mems[j]))
            if last is not None:
                steps.append(
                    (last, tuple(last_mem if last_mem is not None else self.g.mems[state]))
                )
            return self.g.mems[0], steps
        assert ex.symmetry is not None
        chain = self._chain(state)
        cached = self._replayed
        start = 0  # replay from the deepest state on the chain replayed before
        for k in range(len(chain) - 1, -1, -1):
            if chain[k] in cached:
                start = k + 1
                break
        real: tuple[tuple[Value, ...], frozenset[str]] = (
            cached[chain[start - 1]][1] if start else (self.net.initial_memory, frozenset())
        )
        for j in chain[start:]:
            edge = self.g.via[j]
            assert edge is not None
            mem, running = cast(tuple[tuple[Value, ...], frozenset[str]], self.g.keys[j])
            e2, real = ex.real_successor(real, edge, mem, running)
            cached[j] = (e2, real)
        steps = [(cached[j][0], cached[j][1][0]) for j in chain]
        if last is not None and last_mem is None:  # a step that could not fire: no successor
            canonical = self.g.mems[state]
            fired = tuple(ex.symmetry.map_step(s, canonical, real[0]) for s in last[2])
            steps.append(((last[0], last[1], fired), real[0]))
        elif last is not None:
            target = ex.symmetry.canon(tuple(last_mem or ()))
            e2, after = ex.real_successor(real, last, target, None)
            steps.append((e2, after[0]))
        return self.net.initial_memory, steps

    def mem(self, state: int) -> tuple[Value, ...]:
        """The real memory at the end of the path to ``state``."""
        first, steps = self._real(state, None, None)
        return steps[-1][1] if steps else first

    def path(
        self,
        state: int,
        last: Edge | None = None,
        last_mem: Sequence[Value] | None = None,
        swap: Swap | None = None,
    ) -> tuple[TraceLine, ...]:
        first, steps = self._real(state, last, last_mem)
        if swap is not None and self.sym is not None:
            gi, a, b = swap
            sym = self.sym
            first = sym.swap_memory(first, gi, a, b)
            steps = [
                (
                    (e[0], e[1], tuple(sym.swap_step(s, gi, a, b) for s in e[2])),
                    sym.swap_memory(m, gi, a, b),
                )
                for e, m in steps
            ]
        if not steps:
            return (
                TraceLine(
                    0 if self.timed else None, "", (), "(the initial state) " + self.states(first)
                ),
            )
        out: list[TraceLine] = []
        tick = 0
        for edge, mem in steps:
            tick += edge[0]
            out.append(self.line(edge, mem, tick))
        return tuple(out)


def _sccs(
    succ: list[list[tuple[int, Edge]]], budget: SearchBudget
) -> tuple[list[int], list[list[int]]]:
    """Tarjan's strongly connected components, iteratively: the component of every state, and
    the components in the order they complete (every component after those it reaches)."""
    n = len(succ)
    index = [-1] * n
    low = [0] * n
    on = [False] * n
    comp = [-1] * n
    comps: list[list[int]] = []
    stack: list[int] = []
    counter = 0
    for root in range(n):
        if index[root] != -1:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on[root] = True
        work = [(root, 0)]
        while work:
            v, k = work[-1]
            lst = succ[v]
            if k < len(lst):
                work[-1] = (v, k + 1)
                w = lst[k][0]
                if index[w] == -1:
                    _tick(budget, counter)
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on[w] = True
                    work.append((w, 0))
                elif on[w] and index[w] < low[v]:
                    low[v] = index[w]
                continue
            work.pop()
            if work:
                u = work[-1][0]
                if low[v] < low[u]:
                    low[u] = low[v]
            if low[v] == index[v]:
                c = len(comps)
                members = []
                while True:
                    w = stack.pop()
                    on[w] = False
                    comp[w] = c
                    members.append(w)
                    if w == v:
                        break
                comps.append(members)
    return comp, comps


def _reverse(g: Graph, budget: SearchBudget) -> list[list[int]]:
    reverse: list[list[int]] = [[] for _ in g.keys]
    for i, lst in enumerate(g.succ):
        _tick(budget, i)
        for j, _ in lst:
            reverse[j].append(i)
    return reverse


def _can_reach(reverse: list[list[int]], goal: Sequence[bool], budget: SearchBudget) -> list[bool]:
    ok = list(goal)
    queue = deque(i for i, v in enumerate(ok) if v)
    n = 0
    while queue:
        n += 1
        _tick(budget, n)
        j = queue.popleft()
        for i in reverse[j]:
            if not ok[i]:
                ok[i] = True
                queue.append(i)
    return ok


def _run(
    net: Network, mode: str, budget: SearchBudget, symmetry: bool = True
) -> tuple[list[Finding], Graph, Explorer]:
    ex: Explorer
    if mode == "any":
        groups = find_groups(net) if symmetry else ()
        ex = AnyExplorer(net, Symmetry(net, groups) if groups else None)
    else:
        ex = EngineExplorer(net)
    g = explore(ex, budget)
    r = _Render(net, g, mode == "engine", ex.by_text, ex)
    findings: list[Finding] = [
        Finding("warning", "load", w.split(": ", 1)[1], w.split(": ", 1)[0], subject=w)
        for w in net.warnings
    ]
    if r.sym is not None:
        for group in r.sym.groups:
            names = ", ".join(net.machines[i].name for i in group.members)
            findings.append(
                Finding(
                    "note",
                    "symmetry",
                    f"interchangeable machines, explored one state per orbit: {names} "
                    "(symmetry reduction; --no-symmetry for the full search)",
                    str(net.machines[group.members[0]].span),
                    subject=names,
                )
            )
    for t in ex.troubles.values():
        if r.sym is not None and t.kind == "step_error":
            continue  # below: one per member of a group
        findings.append(
            Finding("error", t.kind, t.message, t.where, r.path(t.state, t.edge, t.mem), t.name)
        )
    if r.sym is not None:
        findings += _step_errors(ex, r)
    if ex.deadlocks:
        d = min(ex.deadlocks)
        findings.append(
            Finding(
                "error",
                "deadlock",
                f"deadlock: no step can fire, no timer is counting and no input would be accepted "
                f"in {r.states(r.mem(d))} (declare final: states if the rig may stop there)",
                net.file,
                r.path(d),
                "(network)",
            )
        )
    for p in net.possibly:
        w = ex.witnesses.get(p.text)
        if w is not None:
            findings.append(
                Finding(
                    "note",
                    "possibly",
                    f"possibly {p.text!r}: reached",
                    str(p.span),
                    r.path(w.state, w.edge, w.mem),
                    p.text,
                )
            )
    if net.responses and mode == "any":
        findings.append(
            Finding(
                "note",
                "response",
                "whenever: properties are checked in engine mode only (--mode engine or both)",
                str(net.responses[0].span),
            )
        )
    if not g.exhaustive:
        return findings, g, ex
    try:
        findings += _passes(net, g, ex, r, budget)
        for p in net.possibly:
            if p.text not in ex.witnesses:
                findings.append(
                    Finding(
                        "error",
                        "possibly",
                        f"possibly {p.text!r} fails: no reachable state satisfies it",
                        str(p.span),
                        subject=p.text,
                    )
                )
        if mode == "engine" and net.responses:
            from .timed import check_responses  # only a network with whenever: needs it

            findings += check_responses(net, g, ex.stays, r, lambda n: _tick(budget, n))
    except _OutOfBudget:
        g.exhaustive = False
    return findings, g, ex


def _passes(
    net: Network, g: Graph, ex: Explorer, r: _Render, budget: SearchBudget
) -> list[Finding]:
    """What needs the whole graph: stuck machines, goals, unreachable states, dead
    transitions, order choices (each looks at the clock every :data:`_PASS_STRIDE` items)."""
    findings: list[Finding] = []
    reverse = _reverse(g, budget)
    deadlocks = set(ex.deadlocks)
    findings += _stuck(net, g, r, budget, deadlocks)
    for k, p in enumerate(net.reach):
        goal = []
        for i, mem in enumerate(g.mems):
            _tick(budget, i)
            goal.append(bool(p.fn(mem)) or i in ex.mid_goal[k])
        ok = _can_reach(reverse, goal, budget)
        bad = next((i for i, v in enumerate(ok) if not v), None)
        if bad is not None:
            findings.append(
                Finding(
                    "error",
                    "always_can_reach",
                    f"always_can_reach {p.text!r} fails: from {r.states(r.mem(bad))} it can never "
                    "be reached again",
                    str(p.span),
                    r.path(bad),
                    p.text,
                )
            )
    seen_states: list[set[Value]] = [set() for _ in net.machines]
    for slot, st in ex.seen:
        seen_states[slot].add(st)
    for i, mem in enumerate(g.mems):
        _tick(budget, i)
        for m in net.machines:
            seen_states[m.index].add(mem[m.index])
    if r.sym is not None:  # interchangeable machines reach the same states
        for group in r.sym.groups:
            union = set().union(*(seen_states[i] for i in group.members))
            for i in group.members:
                seen_states[i] = union
    for m in net.machines:
        for s in m.states:
            if s not in seen_states[m.index]:
                findings.append(
                    Finding(
                        "warning",
                        "unreachable_state",
                        f"state {m.name}.{s} is never reached",
                        str(m.span),
                    )
                )
    fired_t: set[int] = set()
    for i, lst in enumerate(g.succ):
        _tick(budget, i)
        for _, e in lst:
            for sid in e[2]:
                fired_t.update(tr.id for tr in net.steps[sid].members)
    if r.sym is not None:  # a member's transition fires iff its twins in the others do
        fired_t = {twin for tid in fired_t for twin in r.sym.twins(tid)}
    for tr in net.transitions:
        if tr.id not in fired_t:
            findings.append(
                Finding(
                    "warning",
                    "never_fires",
                    f"transition never fires: {tr.machine_name}: {tr.text}",
                    str(tr.span),
                    subject=tr.text,
                )
            )
    for state, a, b, swap in _choices(ex, r):
        first, second = (a, b) if a.id < b.id else (b, a)
        mem = r.mem(state)
        if swap is not None and r.sym is not None:
            mem = r.sym.swap_memory(mem, *swap)
        findings.append(
            Finding(
                "warning",
                "order_choice",
                f"choice resolved only by firing order: [{first.label}] and [{second.label}] are "
                f"both enabled in {r.states(mem)}; the engine always takes "
                f"[{first.label}] (add guards or a priority to say which you mean)",
                str(first.members[0].span),
                r.path(state, swap=swap),
                f"{first.label} | {second.label}",
            )
        )
    return findings


def _step_errors(ex: Explorer, r: _Render) -> list[Finding]:
    """Steps that cannot fire, on a reduced graph: a step of one member of a group is a step
    of every member (first met in the same state), each reported with its own trace and its
    own message (the step tried on that member's mirrored memory)."""
    sym = r.sym
    assert sym is not None
    steps = r.net.steps
    out: list[Finding] = []
    seen: set[frozenset[frozenset[int]]] = set()
    troubles = sorted(
        (t for t in ex.troubles.values() if t.kind == "step_error"), key=lambda t: t.state
    )
    for t in troubles:
        assert t.edge is not None
        (sid,) = t.edge[2]
        real = r.mem(t.state)
        real_sid = sym.map_step(sid, r.g.mems[t.state], real)
        where = [
            sym.group_of[m.machine] for m in steps[real_sid].members if m.machine in sym.group_of
        ]
        groups = {gi for gi, _ in where}
        if len(where) != 1 or len(groups) != 1:  # no member, or several: not mirrored
            out.append(
                Finding("error", t.kind, t.message, t.where, r.path(t.state, t.edge), t.name)
            )
            continue
        key = frozenset(frozenset(sym.twins(m.id)) for m in steps[sid].members)
        if key in seen:
            continue
        seen.add(key)
        gi, holder = where[0]
        for q in range(len(sym.groups[gi].members)):
            swap = None if q == holder else (gi, holder, q)
            q_sid = real_sid if swap is None else sym.swap_step(real_sid, *swap)
            mem = list(real if swap is None else sym.swap_memory(real, *swap))
            message = t.message
            try:
                apply_step(steps[q_sid], mem, None)
            except StepError as exc:
                message = f"a step cannot fire: {exc.message}"
            except (AssertionError, TypeError, ValueError):  # a client value: keep the text
                pass
            out.append(
                Finding(
                    "error",
                    "step_error",
                    message,
                    str(steps[q_sid].members[0].span),
                    r.path(t.state, t.edge, None, swap),
                    steps[q_sid].label,
                )
            )
    return out


def _choices(ex: Explorer, r: _Render) -> list[tuple[int, Step, Step, Swap | None]]:
    """The recorded order choices; on a reduced graph, each one a member of a group has is
    had by every member (in the mirrored trace), first found in the same state."""
    sym = r.sym
    if sym is None:
        return [(state, a, b, None) for state, a, b in ex.choices.values()]
    steps = r.net.steps
    out: dict[tuple[int, int], tuple[int, Step, Step, Swap | None]] = {}
    firsts: dict[tuple[int, int], tuple[int, Step, Step, int, int]] = {}
    for (ta, tb), (state, a, b) in sorted(ex.choices.items(), key=lambda kv: kv[1][0]):
        machine = r.net.transitions[ta].machine
        where = sym.group_of.get(machine)
        if where is None:
            out.setdefault((ta, tb), (state, a, b, None))
            continue
        key = (sym.twins(ta)[0], sym.twins(tb)[0])
        if key in firsts:
            continue
        gi, pos = where
        canonical = r.g.mems[state]
        real = r.mem(state)
        local = tuple(canonical[s] for s in sym.groups[gi].slots[pos])
        holder = next(
            p for p, sl in enumerate(sym.groups[gi].slots) if tuple(real[s] for s in sl) == local
        )
        a2 = steps[sym.swap_step(a.id, gi, pos, holder)]
        b2 = steps[sym.swap_step(b.id, gi, pos, holder)]
        firsts[key] = (state, a2, b2, gi, holder)
    for state, a2, b2, gi, holder in firsts.values():
        for q in range(len(sym.groups[gi].members)):
            swap = None if q == holder else (gi, holder, q)
            aq = a2 if swap is None else steps[sym.swap_step(a2.id, *swap)]
            bq = b2 if swap is None else steps[sym.swap_step(b2.id, *swap)]
            ta = next(t.id for t in aq.members if t.machine == sym.groups[gi].members[q])
            tb = next(t.id for t in bq.members if t.machine == sym.groups[gi].members[q])
            if len(out) < MAX_ORDER_CHOICES:
                out.setdefault((min(ta, tb), max(ta, tb)), (state, aq, bq, swap))
    return sorted(out.values(), key=lambda c: c[0])


def _stuck(
    net: Network, g: Graph, r: _Render, budget: SearchBudget, deadlocks: set[int]
) -> list[Finding]:
    """Machines that can never move again, all in one pass: the *mover classes* that move on
    some edge out of each state (a machine, or for interchangeable machines a member's local
    state), propagated backwards over the strongly connected components as bit masks."""
    sym = r.sym
    class_ids: dict[object, int] = {}
    plain_bit = {}
    for m in net.machines:
        if sym is None or m.index not in sym.group_of:
            plain_bit[m.index] = 1 << class_ids.setdefault(("m", m.index), len(class_ids))

    def bit(machine: int, mem: Sequence[Value]) -> int:
        b = plain_bit.get(machine)
        if b is not None:
            return b
        assert sym is not None
        gi, pos = sym.group_of[machine]
        local = tuple(mem[s] for s in sym.groups[gi].slots[pos])
        return 1 << class_ids.setdefault(("g", gi, local), len(class_ids))

    movers = [tuple(t.machine for t in step.members) for step in net.steps]
    succ = g.succ
    if net.failures:  # progress is judged while nothing fails: edges of a failure left out
        failing = {s.id for s in net.steps if any(t.id in net.failures for t in s.members)}
        succ = [[(w, e) for w, e in lst if failing.isdisjoint(e[2])] for lst in g.succ]
    moves = [0] * len(g.mems)
    for i, lst in enumerate(succ):
        _tick(budget, i)
        mem = g.mems[i]
        mask = 0
        for _, e in lst:
            for s in e[2]:
                for machine in movers[s]:
                    mask |= bit(machine, mem)
        moves[i] = mask
    comp, comps = _sccs(succ, budget)
    cmask: list[int] = []
    for c, members in enumerate(comps):
        _tick(budget, c)
        mask = 0
        for v in members:
            mask |= moves[v]
            for w, _ in succ[v]:
                if comp[w] != c:
                    mask |= cmask[comp[w]]
        cmask.append(mask)
    findings: list[Finding] = []
    group_bad: dict[int, tuple[int, tuple[Value, ...]] | None] = {}
    for m in net.machines:
        where = sym.group_of.get(m.index) if sym is not None else None
        if where is None:
            b = plain_bit[m.index]
            bad = next(
                (
                    i
                    for i in range(len(g.mems))
                    if not cmask[comp[i]] & b
                    and g.mems[i][m.index] not in m.final
                    and i not in deadlocks
                ),
                None,
            )
            if bad is not None:
                findings.append(_stuck_finding(m, r, bad, r.mem(bad), None))
            continue
        assert sym is not None
        gi, pos = where
        if gi not in group_bad:
            group_bad[gi] = _group_stuck(sym, gi, g, comp, cmask, bit, deadlocks, m.final)
        found = group_bad[gi]
        if found is None:
            continue
        bad, local = found
        real = r.mem(bad)
        slots = sym.groups[gi].slots
        holders = [p for p, sl in enumerate(slots) if tuple(real[s] for s in sl) == local]
        swap = None if pos in holders else (gi, holders[0], pos)
        mem = real if swap is None else sym.swap_memory(real, gi, holders[0], pos)
        findings.append(_stuck_finding(m, r, bad, mem, swap))
    return findings


def _group_stuck(
    sym: Symmetry,
    gi: int,
    g: Graph,
    comp: list[int],
    cmask: list[int],
    bit: Callable[[int, Sequence[Value]], int],
    deadlocks: set[int],
    final: frozenset[str],
) -> tuple[int, tuple[Value, ...]] | None:
    """The first state where a member of group ``gi`` can never move again, and its local."""
    group = sym.groups[gi]
    for i, mem in enumerate(g.mems):
        if i in deadlocks:
            continue
        for slots, machine in zip(group.slots, group.members, strict=True):
            if mem[slots[0]] in final:
                continue
            if not cmask[comp[i]] & bit(machine, mem):
                return i, tuple(mem[s] for s in slots)
    return None


def _stuck_finding(
    m: Machine, r: _Render, bad: int, mem: Sequence[Value], swap: Swap | None
) -> Finding:
    unless = f" while {r.net.failure_text}" if r.net.failures else ""
    return Finding(
        "error",
        "deadlock",
        f"deadlock of {m.name}: it can never move again{unless} once in "
        f"{r.states(mem)} (waiting forever in {mem[m.index]}; declare "
        "that state final if it may stop there)",
        str(m.span),
        r.path(bad, swap=swap),
        m.name,
    )


def _order(findings: list[Finding]) -> tuple[Finding, ...]:
    rank = {"error": 0, "warning": 1, "note": 2}
    return tuple(sorted(findings, key=lambda f: rank[f.severity]))


def check(
    network: Network,
    mode: str = "any",
    budget: int | None = None,
    *,
    clock: Callable[[], float] | None = None,
    max_seconds: float | None = None,
    max_memory: float | None = None,
    symmetry: bool = True,
) -> CheckReport:
    """Verify ``network`` within a budget of states, time and memory.

    Args:
        network: a loaded network.
        mode: ``"any"`` (every interleaving, untimed), ``"engine"`` (exact ticks and timers)
            or ``"both"``.
        budget: the most states per mode (default: the config's ``check.max_states`` or
            :data:`DEFAULT_BUDGET`).
        clock: a monotonic clock [s] for the time budget (the controllers have no clock);
            without one there is no time budget.
        max_seconds: the time budget of the whole check [s] (default: the config's
            ``check.max_seconds`` or :data:`DEFAULT_SECONDS`); looked at before every
            expansion and throughout every pass after the search.
        max_memory: the memory budget [MB] for the search's graphs, estimated from the
            states and edges held (default: the config's ``check.max_memory`` or
            :data:`DEFAULT_MEMORY`).
        symmetry: reduce the ``any`` search by symmetry — one state per orbit of
            interchangeable machines (:mod:`.symmetry`); False explores every state.

    Returns:
        The report; ``report.ok`` is True only for an exhaustive search with no error, and
        ``report.stopped`` says which budget stopped a search that was not exhaustive.
    """
    if mode not in ("any", "engine", "both"):
        raise ValueError(f"mode must be 'any', 'engine' or 'both' (got {mode!r})")
    limit = budget or network.budget_states or DEFAULT_BUDGET
    seconds = max_seconds or network.budget_seconds or DEFAULT_SECONDS
    memory = max_memory * 1e6 if max_memory else (network.budget_memory or DEFAULT_MEMORY)
    spend = SearchBudget(limit, seconds if clock is not None else None, memory, clock)
    if mode != "both":
        findings, g, _ = _run(network, mode, spend, symmetry)
        return CheckReport(
            network.file,
            mode,
            len(g.keys),
            g.edges,
            g.exhaustive,
            _order(findings),
            limit,
            {mode: len(g.keys)},
            _stopped(spend, g.exhaustive),
        )
    any_f, g_any, _ = _run(network, "any", spend, symmetry)
    spend.held_bytes = g_any.bytes
    if spend.stopped:  # the engine mode would only spend more of what is already gone
        eng_f: list[Finding] = []
        g_eng = Graph(exhaustive=False)
        g_eng.keys.append(None)
    else:
        eng_f, g_eng, _ = _run(network, "engine", spend)
    engine_keys = {(f.kind, f.subject) for f in eng_f if f.severity == "error"}
    merged: list[Finding] = list(eng_f)
    for f in any_f:
        if f.severity == "error" and (f.kind, f.subject) not in engine_keys:
            merged.append(
                Finding(
                    "warning",
                    "timing_only",
                    f"holds only because of priorities/timing: in the engine it holds, but under "
                    f"another scheduler — {f.message}",
                    f.where,
                    f.counterexample,
                    f.subject,
                )
            )
        elif f.kind in ("order_choice", "symmetry"):
            merged.append(f)
    exhaustive = g_any.exhaustive and g_eng.exhaustive
    return CheckReport(
        network.file,
        "both",
        len(g_any.keys) + len(g_eng.keys),
        g_any.edges + g_eng.edges,
        exhaustive,
        _order(merged),
        limit,
        {"any": len(g_any.keys), "engine": len(g_eng.keys)},
        _stopped(spend, exhaustive),
    )


def _stopped(spend: SearchBudget, exhaustive: bool) -> str:
    if exhaustive:
        return ""
    return spend.stopped or f"its budget of {spend.states} states"
