"""Diagrams of a network: Graphviz DOT and Mermaid for the machines and their composition, and a
Mermaid sequence diagram for a trace (engine ticks or a checker counterexample).

Every function returns text; nothing here writes files.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from .engine import TickResult
from .model import Network, Step, Transition
from .report import TraceLine

__all__ = ["channels", "to_dot", "to_mermaid", "trace_to_mermaid"]


def _label(t: Transition) -> str:
    """The transition's text without ``SOURCE -> TARGET`` (``when y == S / c!lift``)."""
    rest = re.sub(r"^\s*\S+\s*->\s*\S+\s*", "", t.text, count=1)
    rest = re.sub(r"^:\s*", "", rest)
    return rest.replace(": ", " / ").strip()


def channels(network: Network) -> list[tuple[str, str, str]]:
    """``(channel, sender machine, receiver machine)`` for every channel between machines;
    ``"environment"`` stands for the client (inputs) and the outputs."""
    senders: dict[str, str] = {}
    receivers: dict[str, str] = {}
    for t in network.transitions:
        for c, *_ in t.sends:
            senders[c] = t.machine_name
        for c, *_ in t.receives:
            receivers[c] = t.machine_name
        for cmd in t.commands:
            if cmd.name == "send":
                chan = str(cmd.args[0](network.initial_memory))
                senders[chan] = t.machine_name
                receivers[chan] = "environment"
    for c in receivers:
        senders.setdefault(c, "environment")
    return sorted((c, senders[c], receivers[c]) for c in set(senders) | set(receivers))


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_dot(network: Network) -> str:
    """Graphviz DOT: one cluster per machine, dashed edges for channels between machines."""
    lines = [
        "digraph behaviour {",
        "  compound=true;",
        "  rankdir=LR;",
        '  node [shape=circle, fontname="Helvetica"];',
        '  edge [fontname="Helvetica"];',
    ]
    for m in network.machines:
        lines.append(f"  subgraph cluster_{m.name} {{")
        lines.append(f"    label={_q(m.name)};")
        lines.append(f'    {m.name}__start [shape=point, label=""];')
        for s in m.states:
            shape = "doublecircle" if s in m.final else "circle"
            lines.append(f"    {m.name}__{s} [label={_q(s)}, shape={shape}];")
        lines.append(f"    {m.name}__start -> {m.name}__{m.initial};")
        for t in network.transitions:
            if t.machine == m.index:
                lines.append(
                    f"    {m.name}__{t.source} -> {m.name}__{t.target} [label={_q(_label(t))}];"
                )
        lines.append("  }")
    first = {m.name: f"{m.name}__{m.initial}" for m in network.machines}
    for c, s, r in channels(network):
        if s in first and r in first:
            lines.append(
                f"  {first[s]} -> {first[r]} [ltail=cluster_{s}, lhead=cluster_{r}, "
                f"style=dashed, color=gray40, label={_q(c)}];"
            )
    lines.append("}")
    return "\n".join(lines) + "\n"


def _mermaid_text(text: str) -> str:
    return text.replace(":", "꞉").replace(";", ",").replace("#", "♯")


def to_mermaid(network: Network, composition: bool = False) -> str:
    """Mermaid: a ``stateDiagram-v2`` with one composite state per machine, or (with
    ``composition``) a flowchart of the machines and the channels between them."""
    if composition:
        lines = ["flowchart LR"]
        names = [m.name for m in network.machines]
        lines += [f"  {n}([{n}])" for n in names]
        if any("environment" in (s, r) for _, s, r in channels(network)) or (network.client_events):
            lines.append("  environment{{environment}}")
        for c, s, r in channels(network):
            lines.append(f"  {s} -- {_mermaid_text(c)} --> {r}")
        for label in network.client_events:
            if not any(c == label for c, _, _ in channels(network)):
                users = sorted({t.machine_name for t in network.transitions if t.event == label})
                lines += [f"  environment -. {label} .-> {u}" for u in users]
        return "\n".join(lines) + "\n"
    lines = ["stateDiagram-v2"]
    for m in network.machines:
        lines.append(f"  state {m.name} {{")
        for s in m.states:
            lines.append(f'    state "{s}" as {m.name}_{s}')
        lines.append(f"    [*] --> {m.name}_{m.initial}")
        for s in sorted(m.final):
            lines.append(f"    {m.name}_{s} --> [*]")
        for t in network.transitions:
            if t.machine == m.index:
                label = _mermaid_text(_label(t))
                lines.append(
                    f"    {m.name}_{t.source} --> {m.name}_{t.target}"
                    + (f" : {label}" if label else "")
                )
        lines.append("  }")
    return "\n".join(lines) + "\n"


def _step_messages(network: Network, step: Step, outputs: Sequence[str] | None) -> list[str]:
    out: list[str] = []
    for t in step.members:
        for c, *_ in t.sends:
            partner = next(
                (u for u in step.members if u is not t and any(r[0] == c for r in u.receives)),
                None,
            )
            if partner is not None:
                match = re.search(rf"(?<![A-Za-z0-9_]){re.escape(c)}!([^,]+)", t.text)
                sent = f"{c}!{match.group(1).strip()}" if match else f"{c}!"
                out.append(f"  {t.machine_name}->>{partner.machine_name}: {_mermaid_text(sent)}")
    if step.input is not None:
        for t in step.members:
            out.append(f"  environment->>{t.machine_name}: {_mermaid_text(step.input.key)}")
    for t in step.members:
        out.append(f"  Note over {t.machine_name}: {t.source} → {t.target}")
    if outputs is None:
        outputs = [f"{cmd.name}(…)" for _, cmd in step.commands]
    machines = [m for m, _ in step.commands]
    for machine, text in zip(machines, outputs, strict=False):
        out.append(f"  {machine}->>environment: {_mermaid_text(text)}")
    return out


def trace_to_mermaid(network: Network, trace: Sequence[TickResult] | Sequence[TraceLine]) -> str:
    """A Mermaid ``sequenceDiagram`` of engine ticks (``TickResult``) or of a checker
    counterexample (``TraceLine``): messages for rendezvous, notes for state changes."""
    lines = ["sequenceDiagram", "  participant environment"]
    lines += [f"  participant {m.name}" for m in network.machines]
    for item in trace:
        if isinstance(item, TickResult):
            if item.quiet:
                continue
            lines.append(f"  Note over environment: tick {item.tick}")
            for rej in item.rejected:
                lines.append(f"  Note over environment: rejected {_mermaid_text(str(rej.input))}")
            fired: Sequence[int] = item.fired
            by_step: dict[int, list[str]] = {}
            for cmd in item.outputs:
                by_step.setdefault(cmd.step, []).append(str(cmd))
            for sid in fired:
                lines += _step_messages(network, network.steps[sid], by_step.get(sid, []))
        else:
            head = f"tick {item.tick}" if item.tick is not None else "step"
            lines.append(
                f"  Note over environment: {head}"
                + (f" — {_mermaid_text(item.event)}" if item.event else "")
            )
            for sid in item.fired:
                lines += _step_messages(network, network.steps[sid], None)
    return "\n".join(lines) + "\n"
