"""Deciding ``whenever:`` (bounded response, leads-to) on the engine-mode graph (:mod:`.checker`).

The graph's states are the network between two ticks; an edge carries the ticks it spans (one,
or more when the engine skips idle ticks).  A state *stays* when the environment may deliver
nothing and nothing changes (no step, no timer counting): time may pass there forever.

For a property ``whenever A then B …`` the triggers are the states entered by an edge from a
state where A did not hold (A *became* true; A holding at the start is no trigger).  For every
state,

- ``late[v]`` is the longest time [ticks] from ``v`` until B first holds, over every future
  (∞ when some future never reaches B: a cycle of ¬B states, or a ¬B state that stays or has
  no successor) — a longest path over the ¬B states, by Kahn's algorithm on the reverse graph;
- ``soon[v]`` is the shortest such time (Dijkstra from the B states backwards).

``within D`` holds iff ``late[t] <= D`` at every trigger t, ``exactly D`` iff ``soon[t] == late[t]
== D``, a leads-to iff ``late[t] < ∞``.  The counterexample is the shortest path to the first
failing trigger in breadth-first order, then the fewest steps that show the failure: a search
over (state, ticks since the trigger) for "D ticks passed and no B" or "B before D", or for a
leads-to a path to a state that stays, or around a cycle of ¬B states.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Callable, Sequence
from typing import Protocol

from .explore import Edge, Graph
from .model import Network
from .properties import Response
from .report import Finding, TraceLine
from .types import Value

__all__ = ["check_responses", "earliest", "latest"]

INF = math.inf

Tick = Callable[[int], None]
"""Called with a running count; raises when the check's time budget is spent."""


class Render(Protocol):
    """What the checker's counterexample printer offers (``checker._Render``)."""

    def path(
        self, state: int, last: Edge | None = None, last_mem: Sequence[Value] | None = None
    ) -> tuple[TraceLine, ...]: ...

    def line(self, edge: Edge, mem: Sequence[Value], tick: int) -> TraceLine: ...


Weighted = list[list[tuple[int, int]]]  # per state: (predecessor, ticks) per edge into it


def weighted_reverse(g: Graph, tick: Tick) -> Weighted:
    """Per state, every edge into it as ``(source, ticks)``."""
    rev: Weighted = [[] for _ in g.mems]
    for i, lst in enumerate(g.succ):
        tick(i)
        for j, edge in lst:
            rev[j].append((i, edge[0]))
    return rev


def latest(g: Graph, b: Sequence[bool], stays: set[int], rev: Weighted, tick: Tick) -> list[float]:
    """Per state, the longest time [ticks] until B first holds (0 where it holds, ∞ when it
    may never hold)."""
    n = len(g.mems)
    late = [0.0] * n
    pending = [0] * n
    queue: deque[int] = deque()
    done = [False] * n
    for v in range(n):
        tick(v)
        if b[v]:
            done[v] = True
            continue
        if v in stays or not g.succ[v]:
            late[v] = INF
            done[v] = True
            queue.append(v)
            continue
        pending[v] = sum(1 for j, _ in g.succ[v] if not b[j])
        if pending[v] == 0:
            late[v] = float(max(e[0] for _, e in g.succ[v]))
            done[v] = True
            queue.append(v)
    count = 0
    while queue:
        count += 1
        tick(count)
        v = queue.popleft()
        for p, _ in rev[v]:
            if done[p]:
                continue
            pending[p] -= 1
            if pending[p] == 0:
                late[p] = max(e[0] + (0.0 if b[j] else late[j]) for j, e in g.succ[p])
                done[p] = True
                queue.append(p)
    for v in range(n):
        if not done[v]:  # on, or leading only to, a cycle of ¬B states
            late[v] = INF
    return late


def earliest(g: Graph, b: Sequence[bool], rev: Weighted, tick: Tick) -> list[float]:
    """Per state, the shortest time [ticks] until B first holds (∞ if it never can)."""
    soon = [0.0 if x else INF for x in b]
    heap = [(0.0, v) for v, x in enumerate(b) if x]
    count = 0
    while heap:
        count += 1
        tick(count)
        d, v = heapq.heappop(heap)
        if d > soon[v]:
            continue
        for p, t in rev[v]:
            if b[p]:
                continue
            nd = d + t
            if nd < soon[p]:
                soon[p] = nd
                heapq.heappush(heap, (nd, p))
    return soon


Walk = list[tuple[Edge, int]]  # the edges taken from a trigger and the states they reach


def _forever(g: Graph, stays: set[int], v: int) -> bool:
    """Whether time may pass in ``v`` forever: it stays, has no successor, or a tick may lead
    back to it (a machine polling every tick)."""
    return v in stays or not g.succ[v] or any(j == v for j, _ in g.succ[v])


def _bounded_witness(
    g: Graph, b: Sequence[bool], stays: set[int], s: int, bound: int, early: bool, tick: Tick
) -> tuple[Walk, str, int]:
    """The fewest steps from trigger ``s`` that show a failure: ``late`` (``bound`` ticks pass
    with no B), ``stays`` (a ¬B state where time may pass forever) or, when ``early``, B
    holding before ``bound`` ticks.  Returns the walk, what it shows, and the ticks elapsed."""
    start = (s, 0)
    parent: dict[tuple[int, int], tuple[tuple[int, int], Edge] | None] = {start: None}
    queue: deque[tuple[int, int]] = deque([start])

    def walk(key: tuple[int, int]) -> Walk:
        out: Walk = []
        cur = parent[key]
        node = key
        while cur is not None:
            out.append((cur[1], node[0]))
            node = cur[0]
            cur = parent[node]
        out.reverse()
        return out

    count = 0
    while queue:
        count += 1
        tick(count)
        v, e = queue.popleft()
        if not early and _forever(g, stays, v):
            return walk((v, e)), "stays", e
        for j, edge in g.succ[v]:
            t = e + edge[0]
            if (t > bound and not early) or (early and b[j] and t < bound):
                key = (j, t)
                if key not in parent:
                    parent[key] = ((v, e), edge)
                return walk(key), "early" if early else "late", t
            if b[j] or t > bound:
                continue
            key = (j, t)
            if key not in parent:
                parent[key] = ((v, e), edge)
                queue.append(key)
    return [], "", 0  # pragma: no cover - only called where late/soon say a failure exists


def _forever_witness(
    g: Graph, b: Sequence[bool], stays: set[int], late: Sequence[float], s: int, tick: Tick
) -> tuple[Walk, str, int]:
    """A path from ``s`` on which B never holds: to the nearest ¬B state that stays (``stays``),
    else around a cycle of ¬B states (``cycle``; the last state is one seen before)."""
    parent: dict[int, tuple[int, Edge] | None] = {s: None}
    queue: deque[int] = deque([s])
    count = 0
    while queue:
        count += 1
        tick(count)
        v = queue.popleft()
        if _forever(g, stays, v):
            out: Walk = []
            node = v
            while (p := parent[node]) is not None:
                out.append((p[1], node))
                node = p[0]
            out.reverse()
            return out, "stays", 0
        for j, edge in g.succ[v]:
            if not b[j] and late[j] == INF and j not in parent:
                parent[j] = (v, edge)
                queue.append(j)
    walked: Walk = []
    seen = {s}
    v = s
    while True:
        count += 1
        tick(count)
        j, edge = min(
            ((j, e) for j, e in g.succ[v] if not b[j] and late[j] == INF), key=lambda x: x[0]
        )
        walked.append((edge, j))
        if j in seen:
            return walked, "cycle", 0
        seen.add(j)
        v = j


def _waiting(key: object) -> str:
    """What the environment may withhold in an engine-mode state: its running motions."""
    running = key[3] if isinstance(key, tuple) and len(key) >= 4 else ()
    names = sorted(str(m) for m in running if ":" not in str(m))
    if not names:
        return " (no step, no timer, and no input it must receive)"
    return (
        f" ({', '.join(names)} running: the checker does not assume a motion ever ends — "
        "its finished/failed may never come; bound it with ends_within:)"
    )


def check_responses(
    net: Network,
    g: Graph,
    stays: set[int],
    render: Render,
    tick: Tick,
) -> list[Finding]:
    """The findings of every ``whenever:`` property on an exhaustive engine-mode graph."""
    if not net.responses:
        return []
    rev = weighted_reverse(g, tick)
    out: list[Finding] = []
    for r in net.responses:
        finding = _check_one(r, g, stays, rev, render, tick)
        if finding is not None:
            out.append(finding)
    return out


def _check_one(
    r: Response, g: Graph, stays: set[int], rev: Weighted, render: Render, tick: Tick
) -> Finding | None:
    n = len(g.mems)
    a = [False] * n
    b = [False] * n
    for i, mem in enumerate(g.mems):
        tick(i)
        a[i] = bool(r.trigger(mem))
        b[i] = bool(r.response(mem))
    late = latest(g, b, stays, rev, tick)
    soon = earliest(g, b, rev, tick) if r.bound == "exactly" else late
    d = r.ticks

    def fails(v: int) -> bool:
        if r.bound == "within":
            assert d is not None
            return late[v] > d
        if r.bound == "exactly":
            return not (soon[v] == late[v] == d)
        return late[v] == INF

    trigger: tuple[int, Edge, int] | None = None
    for p in range(n):
        tick(p)
        if a[p]:
            continue
        hit = next(((e, j) for j, e in g.succ[p] if a[j] and fails(j)), None)
        if hit is not None:
            trigger = (p, hit[0], hit[1])
            break
    if trigger is None:
        return None
    p, edge, s = trigger
    prefix = render.path(p, edge, g.mems[s])
    start = prefix[-1].tick or 0
    if r.bound and d is not None:
        early = r.bound == "exactly" and soon[s] < d
        walk, why, elapsed = _bounded_witness(g, b, stays, s, d, early, tick)
    else:
        walk, why, elapsed = _forever_witness(g, b, stays, late, s, tick)
    lines = list(prefix)
    t = start
    for e, j in walk:
        t += e[0]
        lines.append(render.line(e, g.mems[j], t))
    head = f"whenever {r.trigger_text!r} then {r.response_text!r} {r.describe()} fails: "
    became = f"{r.trigger_text} became true at tick {start}"
    if why == "early":
        detail = f"{became} and {r.response_text} holds already at tick {start + elapsed}"
    elif why == "late":
        detail = (
            f"{became} and {r.response_text} does not hold by tick {start + (d or 0)} "
            f"(step {len(lines)} reaches tick {start + elapsed})"
        )
    elif why == "stays":
        last = walk[-1][1] if walk else s
        detail = (
            f"{became} and the behaviour can then wait forever without {r.response_text}: "
            "nothing that must happen leads out of the last state" + _waiting(g.keys[last])
        )
    else:
        detail = (
            f"{became} and {r.response_text} may never hold: the last steps lead back to a "
            "state seen before and repeat forever"
        )
    return Finding("error", "response", head + detail, str(r.span), tuple(lines), r.text)
