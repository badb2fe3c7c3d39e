"""The behaviour while it runs: what fired and why, and what each machine is waiting for.

- :class:`TransitionRecord` — one machine's move in one tick: machine, from, to, the
  transition as written (``label``), *why* it fired (``reason``: the client event, the fact,
  the timer, the rendezvous partner, the guard), tick and time, file:line.  A step that moves
  several machines (a rendezvous, a shared event) gives one record per machine, in the step's
  order; the steps of a tick in firing order.
- :class:`Waiting` — a transition leaving a machine's present state, with what it needs: its
  trigger, its guard and whether the guard holds now, its timer's progress, the channel partner
  it needs.

Pure functions of the network and its (immutable) memory and timer counters: the daemon calls
them on copies, never on a running engine.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from .model import Network, Step, Transition
from .types import Value

__all__ = ["TransitionRecord", "Waiting", "step_records", "tick_records", "waiting_for"]


class TransitionRecord(NamedTuple):
    """One machine's move in one tick (a named tuple: a tick that moves many machines builds
    them at the cost of tuples).

    Attributes:
        tick: the engine tick it fired in.
        time: that tick's time [s] (the engine's ``tick / rate``, or the daemon's loop clock),
            None when unknown.
        machine: the machine; ``source`` → ``target`` its states.
        label: the transition as written (``L1 -> L2 after(yellow): n1!yr, n2!rg``).
        reason: why it fired (``timer after(yellow) = 1 s ran out``, ``client event walk``,
            ``rendezvous m1 with light1``, ``guard y_left == S``; joined with ``; ``).
        where: its file:line.
        step: the id of the network step it fired in.
    """

    tick: int
    time: float | None
    machine: str
    source: str
    target: str
    label: str
    reason: str
    where: str
    step: int


@dataclass(frozen=True)
class Waiting:
    """A transition leaving a machine's present state, and what it waits for.

    Attributes:
        machine: the machine; ``state`` its present state.
        label: the transition as written; ``where`` its file:line; ``target`` where it goes.
        trigger: the event it needs (a client event, ``finished(hop)``, a shared label), or
            None.
        guard: its guard as written ("" when none); ``guard_holds`` whether it holds now
            (None: no guard, or it could not be evaluated).
        timer: ``(ticks counted, ticks needed)`` of its ``after``, or None.
        after: the timer's duration [s], or None.
        channels: the channel operations that need a partner (``m1?G``, ``n2!rg``) with the
            partner machine (``from light1``, ``to light2``).
    """

    machine: str
    state: str
    label: str
    where: str
    target: str
    trigger: str | None
    guard: str
    guard_holds: bool | None
    timer: tuple[int, int] | None
    after: float | None
    channels: tuple[str, ...]

    def describe(self) -> str:
        """``on walk; when y == S (false); after 1 s (12/20 ticks); m1?G from light1``."""
        parts: list[str] = []
        if self.trigger:
            parts.append(f"on {self.trigger}")
        if self.guard:
            holds = "" if self.guard_holds is None else f" ({str(self.guard_holds).lower()})"
            parts.append(f"when {self.guard}{holds}")
        if self.timer is not None:
            after = f"after {self.after:g} s " if self.after is not None else "after "
            parts.append(f"{after}({self.timer[0]}/{self.timer[1]} ticks)")
        parts += self.channels
        return "; ".join(parts) or "nothing (enabled)"


def _partners(t: Transition, step: Step) -> list[str]:
    """``rendezvous m1 with light1`` per channel of ``t`` matched within ``step``."""
    out: list[str] = []
    for u in step.members:
        if u is t:
            continue
        for c, *_ in t.sends:
            if any(r[0] == c for r in u.receives):
                out.append(f"rendezvous on {c} with {u.machine_name}")
        for c, *_ in t.receives:
            if any(s[0] == c for s in u.sends):
                out.append(f"rendezvous on {c} with {u.machine_name}")
    return out


def _reason(t: Transition, step: Step) -> str:
    parts: list[str] = []
    inp = step.input
    if inp is not None and (t.event == inp.key or any(r[0] == inp.key for r in t.receives)):
        parts.append(f"fact {inp.key}" if inp.kind == "fact" else f"client event {inp.key}")
    elif t.event is not None:
        others = [u.machine_name for u in step.members if u is not t and u.event == t.event]
        parts.append(f"shared event {t.event}" + (f" with {', '.join(others)}" if others else ""))
    if t.timer_ticks:
        after = f"{t.after:g} s" if t.after is not None else ""
        parts.append(f"timer {after} ran out ({t.timer_ticks} ticks)".replace("  ", " "))
    parts += _partners(t, step)
    if t.guard_text:
        parts.append(f"guard {t.guard_text}")
    return "; ".join(parts) or "enabled (no trigger, guard or timer)"


Template = tuple[str, str, str, str, str, str]
"""``(machine, source, target, label, reason, where)`` of one member of a step."""


def step_records(network: Network) -> tuple[tuple[Template, ...], ...]:
    """Per step (by id), the records of its members without tick and time (computed once)."""
    return tuple(
        tuple(
            (t.machine_name, t.source, t.target, t.text, _reason(t, s), str(t.span))
            for t in s.members
        )
        for s in network.steps
    )


def tick_records(
    templates: Sequence[Sequence[Template]],
    tick: int,
    fired: Sequence[int],
    time: float | None = None,
) -> tuple[TransitionRecord, ...]:
    """The records of the steps ``fired`` in ``tick`` (in firing order)."""
    return tuple(
        TransitionRecord(tick, time, m, src, dst, label, reason, where, sid)
        for sid in fired
        for m, src, dst, label, reason, where in templates[sid]
    )


def _ends(network: Network) -> tuple[dict[str, str], dict[str, str]]:
    """Channel → its sending machine, channel → its receiving machine."""
    senders: dict[str, str] = {}
    receivers: dict[str, str] = {}
    for u in network.transitions:
        for c, *_ in u.sends:
            senders[c] = u.machine_name
        for c, *_ in u.receives:
            receivers[c] = u.machine_name
    return senders, receivers


def _channels(t: Transition, senders: dict[str, str], receivers: dict[str, str]) -> tuple[str, ...]:
    out = [f"{c}! to {receivers.get(c, 'the environment')}" for c, *_ in t.sends]
    out += [f"{c}? from {senders.get(c, 'the environment')}" for c, *_ in t.receives]
    return tuple(out)


def waiting_for(
    network: Network, memory: Sequence[Value], counters: Sequence[int]
) -> tuple[Waiting, ...]:
    """Every transition leaving each machine's present state (machines in declaration
    order, transitions in firing order), with what it needs now.

    Args:
        network: the network.
        memory: a copy of its memory (a snapshot's ``memory``).
        counters: a copy of its timer counters (``Engine.timer_counts``).
    """
    out: list[Waiting] = []
    senders, receivers = _ends(network)
    for m in network.machines:
        state = memory[m.index]
        for t in network.transitions:
            if t.machine != m.index or t.source != state:
                continue
            holds: bool | None = None
            if t.guard is not None:
                try:
                    holds = bool(t.guard(memory))
                except (ArithmeticError, TypeError, IndexError):
                    holds = None
            timer = None
            if t.timer_index >= 0:
                timer = (counters[t.timer_index], t.timer_ticks)
            out.append(
                Waiting(
                    m.name,
                    str(state),
                    t.text,
                    str(t.span),
                    t.target,
                    t.event,
                    t.guard_text,
                    holds,
                    timer,
                    t.after,
                    _channels(t, senders, receivers),
                )
            )
    return tuple(out)
