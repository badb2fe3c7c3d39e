"""Symmetry reduction for identical machines (fingers, legs) in the untimed search.

Machines are *interchangeable* when they are written the same — the same states, initial and
final states, variables (names, types, initial values) and the same transitions, text for
text (a shared label then synchronises them all, a motion name is the same motion) — use no
channel (channels are one-to-one, so copies that talk to others are renamed and differ), and
no property (``never:``, ``always_can_reach:``, ``possibly:``, ``whenever:``) names any of them.
Then swapping two of them maps every reachable state to a reachable state, every step to a
step and every property's value to itself, so the search may keep one state per orbit: the
*canonical* one, where the group's members hold their local states (state, variables) in
sorted order.  Breadth-first over the orbits finds every verdict of the full search with the
same shortest counterexample lengths; traces are turned back into real ones
(:meth:`.explore.AnyExplorer.real_successor`).

Only the ``any`` mode is reduced: the engine mode fires every enabled step of a tick in a fixed
order and delivers one input per tick, so its state spaces stay small (eight free fingers:
one state), while interleavings multiply (4⁸ = 65 536 states, 165 orbits).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

from .model import Network
from .types import Value, describe_type

__all__ = ["Group", "Symmetry", "find_groups"]

_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


@dataclass(frozen=True)
class Group:
    """Interchangeable machines.

    Attributes:
        members: their machine indices, in declaration order.
        slots: per member, its memory slots: its state, then its variables in order.
        transitions: per member, its transition ids in declaration order (the j-th of one
            member corresponds to the j-th of every other).
    """

    members: tuple[int, ...]
    slots: tuple[tuple[int, ...], ...]
    transitions: tuple[tuple[int, ...], ...]


def _named(net: Network) -> set[str]:
    """Every word the properties use (machine names among them)."""
    texts = [p.text for p in (*net.invariants, *net.reach, *net.possibly)]
    texts += [r.text for r in net.responses]
    return {w for t in texts for w in _WORD.findall(t)}


def find_groups(net: Network) -> tuple[Group, ...]:
    """The groups of two or more interchangeable machines (see the module docstring)."""
    named = _named(net)
    by_machine: dict[int, list[int]] = {m.index: [] for m in net.machines}
    talks: set[int] = set()
    for t in net.transitions:
        by_machine[t.machine].append(t.id)
        if t.sends or t.receives:
            talks.add(t.machine)
    classes: dict[object, list[int]] = {}
    for m in net.machines:
        if m.name in named or m.index in talks:
            continue
        signature = (
            m.states,
            m.initial,
            m.final,
            tuple((v.name, describe_type(v.type), repr(v.initial)) for v in m.variables),
            tuple(net.transitions[i].text for i in by_machine[m.index]),
        )
        classes.setdefault(signature, []).append(m.index)
    groups = []
    for members in classes.values():
        if len(members) < 2:
            continue
        machines = [net.machines[i] for i in members]
        groups.append(
            Group(
                tuple(members),
                tuple((m.index, *(v.slot for v in m.variables)) for m in machines),
                tuple(tuple(by_machine[i]) for i in members),
            )
        )
    return tuple(groups)


def _sort_key(local: tuple[Value, ...]) -> tuple[str, ...]:
    return tuple(f"{type(v).__name__}:{v!r}" for v in local)


class Symmetry:
    """Canonical states and the step maps of a network's groups."""

    def __init__(self, net: Network, groups: tuple[Group, ...]) -> None:
        self.net = net
        self.groups = groups
        self.group_of: dict[int, tuple[int, int]] = {}  # machine → (group, position)
        for gi, g in enumerate(groups):
            for pos, m in enumerate(g.members):
                self.group_of[m] = (gi, pos)
        self._steps = {frozenset(t.id for t in s.members): s.id for s in net.steps}
        self._twin: dict[tuple[int, int], int] = {}  # (transition, member position) → twin
        for g in groups:
            for row in g.transitions:
                for j, tid in enumerate(row):
                    for pos, other in enumerate(g.transitions):
                        self._twin[(tid, pos)] = other[j]

    def canon(self, mem: tuple[Value, ...]) -> tuple[Value, ...]:
        """The orbit's representative: each group's local states in sorted order."""
        out: list[Value] | None = None
        for g in self.groups:
            locals_ = [tuple(mem[s] for s in slots) for slots in g.slots]
            try:
                ordered = sorted(locals_)
            except TypeError:  # mixed types in one position cannot happen, but stay total
                ordered = sorted(locals_, key=_sort_key)
            if ordered == locals_:
                continue
            if out is None:
                out = list(mem)
            for slots, local in zip(g.slots, ordered, strict=True):
                for s, v in zip(slots, local, strict=True):
                    out[s] = v
        return mem if out is None else tuple(out)

    def swap_memory(self, mem: Sequence[Value], gi: int, a: int, b: int) -> tuple[Value, ...]:
        """``mem`` with members ``a`` and ``b`` (positions) of group ``gi`` exchanged."""
        g = self.groups[gi]
        out = list(mem)
        for sa, sb in zip(g.slots[a], g.slots[b], strict=True):
            out[sa], out[sb] = mem[sb], mem[sa]
        return tuple(out)

    def swap_step(self, step: int, gi: int, a: int, b: int) -> int:
        """The step that ``step`` becomes when members ``a`` and ``b`` of group ``gi`` swap
        (the same step if neither takes part)."""
        g = self.groups[gi]
        ta, tb = set(g.transitions[a]), set(g.transitions[b])
        ids = []
        changed = False
        for t in self.net.steps[step].members:
            if t.id in ta:
                ids.append(self._twin[(t.id, b)])
                changed = True
            elif t.id in tb:
                ids.append(self._twin[(t.id, a)])
                changed = True
            else:
                ids.append(t.id)
        return self._steps.get(frozenset(ids), step) if changed else step

    def map_step(self, step: int, canonical: Sequence[Value], real: Sequence[Value]) -> int:
        """The step of the real state ``real`` that is ``step`` of its canonical form: each
        group member taking part is replaced by the real member holding its local state (a
        step takes one member of a group, or all of them)."""
        for t in self.net.steps[step].members:
            where = self.group_of.get(t.machine)
            if where is None:
                continue
            gi, pos = where
            slots = self.groups[gi].slots
            local = tuple(canonical[s] for s in slots[pos])
            holder = next(p for p, sl in enumerate(slots) if tuple(real[s] for s in sl) == local)
            if holder != pos:
                return self.swap_step(step, gi, pos, holder)
        return step

    def twins(self, tid: int) -> tuple[int, ...]:
        """A transition and its counterparts in every other member of its group."""
        t = self.net.transitions[tid]
        where = self.group_of.get(t.machine)
        if where is None:
            return (tid,)
        g = self.groups[where[0]]
        return tuple(self._twin[(tid, pos)] for pos in range(len(g.members)))
