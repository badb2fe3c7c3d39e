"""The one step function shared by the engine and the checker: fire a composed step.

``apply_step`` reads every assigned value in the pre-state (simultaneous assignment and
distributed assignment ``r := m``), checks each bounded int against its range, then writes the
values and the members' target states, and evaluates the step's commands (which therefore see
the values the step assigned).  Nothing is written when a value is out of range or an
expression fails (division by zero): the step does not happen and :class:`StepError` says why.
"""

from __future__ import annotations

from collections.abc import MutableSequence, Sequence

from .commands import Command
from .model import Step, Write
from .types import FloatType, Value

__all__ = ["StepError", "apply_step"]


class StepError(ValueError):
    """A step could not fire: an assigned value left its range, or an expression failed."""

    def __init__(self, step: Step, message: str, write: Write | None = None) -> None:
        super().__init__(f"{message} in {step.describe()}")
        self.step = step
        self.message = message
        self.write = write  # the assignment that failed (None: not an assignment)


def apply_step(
    step: Step, mem: MutableSequence[Value], value: Value | None = None
) -> list[Command]:
    """Fire ``step`` on ``mem`` in place and return its commands.

    Args:
        step: an enabled step (the caller checked guards, timers and inputs).
        mem: the network's memory, updated in place.
        value: the consumed client value, for a ``client_value`` input.

    Raises:
        StepError: nothing was written.
    """
    writes = step.writes
    inp = step.input
    receives = inp is not None and inp.kind == "client_value" and inp.slot is not None
    if len(writes) == 1:  # the common case of a step with writes, without the lists
        w = writes[0]
        v = _value(step, w, mem)
        if receives:
            _receive(step, mem, value)
        mem[w.slot] = float(v) if w.to_float else v
    elif writes:
        new = [_value(step, w, mem) for w in writes]  # all read in the pre-state
        if receives:
            _receive(step, mem, value)
        for w, v in zip(writes, new, strict=True):
            mem[w.slot] = float(v) if w.to_float else v
    elif receives:
        _receive(step, mem, value)
    for slot, target in step.targets:
        mem[slot] = target
    if not step.commands:
        return []
    return [
        Command(op.name, tuple([f(mem) for f in op.args]), machine, step.id)
        for machine, op in step.commands
    ]


def _value(step: Step, w: Write, mem: Sequence[Value]) -> Value:
    """The value ``w`` assigns, read in the pre-state and checked against its range."""
    try:
        v = w.fn(mem)
    except ZeroDivisionError:
        raise StepError(step, "division by zero", w) from None
    lo = w.lo
    if lo is not None and not (lo <= v <= w.hi):  # type: ignore[operator]
        raise StepError(step, f"{w.target} := {v} leaves its range {lo}..{w.hi}", w)
    return v


def _receive(step: Step, mem: MutableSequence[Value], value: Value | None) -> None:
    """Write the consumed client value into its variable (a float variable takes a float)."""
    inp = step.input
    assert inp is not None
    assert inp.slot is not None
    assert value is not None
    mem[inp.slot] = float(value) if isinstance(inp.type, FloatType) else value
