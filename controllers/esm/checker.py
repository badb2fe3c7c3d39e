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

from .engine import (
    Input,
)
from .explore import (
    AnyExplorer,
    Edge,
    EngineExplorer,
    Explorer,
    Graph,
    SearchBudget,
    explore,
)
from .model import Network
from .report import CheckReport, Finding, TraceLine
from .timed import check_responses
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


class _Render:
    def __init__(self, net: Network, g: Graph, timed: bool, by_text: dict[str, Input]) -> None:
        self.net, self.g, self.timed, self.by_text = net, g, timed, by_text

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

    def path(
        self, state: int, last: Edge | None = None, last_mem: Sequence[Value] | None = None
    ) -> tuple[TraceLine, ...]:
        chain: list[int] = []
        j = state
        while j > 0:
            chain.append(j)
            j = self.g.parent[j]
        chain.reverse()
        out: list[TraceLine] = []
        tick = 0
        if not chain and last is None:
            return (
                TraceLine(
                    0 if self.timed else None,
                    "",
                    (),
                    "(the initial state) " + self.states(self.g.mems[0]),
                ),
            )
        for j in chain:
            edge = self.g.via[j]
            assert edge is not None
            tick += edge[0]
            out.append(self.line(edge, self.g.mems[j], tick))
        if last is not None:
            tick += last[0]
            out.append(
                self.line(last, last_mem if last_mem is not None else self.g.mems[state], tick)
            )
        return tuple(out)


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


def _run(net: Network, mode: str, budget: SearchBudget) -> tuple[list[Finding], Graph, Explorer]:
    ex: Explorer = AnyExplorer(net) if mode == "any" else EngineExplorer(net)
    g = explore(ex, budget)
    r = _Render(net, g, mode == "engine", ex.by_text)
    findings: list[Finding] = [
        Finding("warning", "load", w.split(": ", 1)[1], w.split(": ", 1)[0], subject=w)
        for w in net.warnings
    ]
    for t in ex.troubles.values():
        findings.append(
            Finding("error", t.kind, t.message, t.where, r.path(t.state, t.edge, t.mem), t.name)
        )
    if ex.deadlocks:
        d = min(ex.deadlocks)
        findings.append(
            Finding(
                "error",
                "deadlock",
                f"deadlock: no step can fire, no timer is counting and no input would be accepted "
                f"in {r.states(g.mems[d])} (declare final: states if the rig may stop there)",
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
        if mode == "engine":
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
    movers = [frozenset(t.machine for t in step.members) for step in net.steps]
    deadlocks = set(ex.deadlocks)
    # machines that can never move again
    for m in net.machines:
        moves = []
        for n, lst in enumerate(g.succ):
            _tick(budget, n)
            moves.append(any(any(m.index in movers[s] for s in e[2]) for _, e in lst))
        ok = _can_reach(reverse, moves, budget)
        bad = next(
            (
                i
                for i, v in enumerate(ok)
                if not v and g.mems[i][m.index] not in m.final and i not in deadlocks
            ),
            None,
        )
        if bad is not None:
            findings.append(
                Finding(
                    "error",
                    "deadlock",
                    f"deadlock of {m.name}: it can never move again once in "
                    f"{r.states(g.mems[bad])} (waiting forever in {g.mems[bad][m.index]}; declare "
                    "that state final if it may stop there)",
                    str(m.span),
                    r.path(bad),
                    m.name,
                )
            )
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
                    f"always_can_reach {p.text!r} fails: from {r.states(g.mems[bad])} it can never "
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
    for state, a, b in ex.choices.values():
        first, second = (a, b) if a.id < b.id else (b, a)
        findings.append(
            Finding(
                "warning",
                "order_choice",
                f"choice resolved only by firing order: [{first.label}] and [{second.label}] are "
                f"both enabled in {r.states(g.mems[state])}; the engine always takes "
                f"[{first.label}] (add guards or a priority to say which you mean)",
                str(first.members[0].span),
                r.path(state),
                f"{first.label} | {second.label}",
            )
        )
    return findings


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
        findings, g, _ = _run(network, mode, spend)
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
    any_f, g_any, _ = _run(network, "any", spend)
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
        elif f.kind == "order_choice":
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
