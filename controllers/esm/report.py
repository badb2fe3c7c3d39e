"""The checker's report: findings with file:line and shortest counterexamples, and its text."""

from __future__ import annotations

from dataclasses import dataclass, field

from .engine import Input

__all__ = ["CheckReport", "Finding", "TraceLine"]


@dataclass(frozen=True)
class TraceLine:
    """One step of a counterexample.

    Attributes:
        tick: the engine tick (engine mode), or None (any mode: one interleaving step).
        event: what the environment did (``client walk``, ``finished(step_left)``) or "".
        steps: per fired step, its members as ``(machine, transition text, file:line)``.
        states: the machines' states after it, as ``machine=state`` text.
        inputs: in engine mode, the input delivered at that tick (to replay the trace).
        fired: the ids of the fired steps (``network.steps[i]``).
    """

    tick: int | None
    event: str
    steps: tuple[tuple[tuple[str, str, str], ...], ...]
    states: str
    inputs: tuple[Input, ...] = ()
    fired: tuple[int, ...] = ()


@dataclass(frozen=True)
class Finding:
    """One result of a check.

    Attributes:
        severity: ``"error"`` (the check fails), ``"warning"`` or ``"note"``.
        kind: ``invariant``, ``deadlock``, ``stuck``, ``always_can_reach``, ``step_error``,
            ``response`` (a ``whenever:`` property), ``possibly`` (an error when no state
            satisfies it, else a note with the shortest example), ``unreachable_state``,
            ``never_fires``, ``order_choice``, ``timing_only``.
        message: what is wrong, in words.
        where: ``file:line`` of the declaration concerned.
        counterexample: the shortest path from the start that shows it (may be empty).
        subject: what the finding is about (a property's text, a machine, a transition).
    """

    severity: str
    kind: str
    message: str
    where: str
    counterexample: tuple[TraceLine, ...] = ()
    subject: str = ""


@dataclass(frozen=True)
class CheckReport:
    """What :func:`~.checker.check` found.

    Attributes:
        file: the behaviour's file.
        mode: ``any``, ``engine`` or ``both``.
        states: how many composed states were explored (per mode for ``both``).
        edges: how many steps between them were explored.
        exhaustive: False when the budget stopped the search ("not exhaustively verified").
        findings: errors first, then warnings and notes.
        budget: the state budget that applied.
        detail: states per mode.
        stopped: for a search that was not exhaustive, the budget that stopped it
            (``its time budget of 20 s``) or the input it could not enumerate.
    """

    file: str
    mode: str
    states: int
    edges: int
    exhaustive: bool
    findings: tuple[Finding, ...]
    budget: int
    detail: dict[str, int] = field(default_factory=dict)
    stopped: str = ""

    def not_verified(self) -> str:
        """The "not exhaustively verified within …" sentence and how to raise the budget."""
        why = self.stopped or f"its budget of {self.budget} states"
        return (
            f"not exhaustively verified within {why}: nothing is proved for the unexplored "
            "part; raise check: {max_states, max_seconds, max_memory} in the behaviour "
            "(or --max-states/--max-seconds/--max-memory of motiond check), or simplify "
            "the network"
        )

    @property
    def errors(self) -> tuple[Finding, ...]:
        """The findings that fail the check."""
        return tuple(f for f in self.findings if f.severity == "error")

    @property
    def ok(self) -> bool:
        """Exhaustively explored and no error: the behaviour passed."""
        return self.exhaustive and not self.errors

    def render(self) -> str:
        """The report as text a person can read."""
        lines: list[str] = []
        if not self.exhaustive:
            verdict = "NOT EXHAUSTIVELY VERIFIED"
        elif self.errors:
            verdict = "FAILED"
        else:
            verdict = "OK"
        counts = ", ".join(f"{k}: {v} states" for k, v in self.detail.items()) or (
            f"{self.states} states"
        )
        lines.append(f"{self.file}: {verdict} (mode {self.mode}; {counts}, {self.edges} steps)")
        if not self.exhaustive:
            lines.append("  " + self.not_verified())
        for f in self.findings:
            lines.append(f"{f.where}: {f.severity}: {f.message}")
            if f.counterexample:
                what = "example" if f.severity == "note" else "counterexample"
                lines.append(f"  shortest {what} ({len(f.counterexample)} steps):")
                lines.extend(_render_trace(f.counterexample))
        return "\n".join(lines)


def _render_trace(trace: tuple[TraceLine, ...]) -> list[str]:
    out: list[str] = []
    for i, line in enumerate(trace, 1):
        head = f"  {i:>3}. " + (f"tick {line.tick}: " if line.tick is not None else "")
        if line.event:
            out.append(head + f"environment: {line.event}")
            head = " " * len(head)
        for step in line.steps:
            for machine, text, where in step:
                out.append(head + f"{machine}: {text}   ({where})")
                head = " " * len(head)
            head = " " * len(head)
        if not line.event and not line.steps:
            out.append(head + "(idle)")
        out.append(" " * 7 + f"-> {line.states}")
    return out
