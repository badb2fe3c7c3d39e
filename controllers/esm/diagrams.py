"""Diagrams of a network: Graphviz DOT and Mermaid for the machines and their composition, and a
Mermaid sequence diagram for a trace (engine ticks or a checker counterexample).

Every function returns text; nothing here writes files.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from .engine import TickResult
from .model import Machine, Network, Step, Transition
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
        lines += _dot_machine(network, m)
    first = {m.name: f"{m.name}__{m.initial}" for m in network.machines}
    for c, s, r in channels(network):
        if s in first and r in first:
            lines.append(
                f"  {first[s]} -> {first[r]} [ltail=cluster_{s}, lhead=cluster_{r}, "
                f"style=dashed, color=gray40, label={_q(c)}];"
            )
    lines.append("}")
    return "\n".join(lines) + "\n"


def _node(machine: Machine, state: str) -> str:
    """The diagram id of a state (``lamp__Lit__Dim``; composite states nest with ``__``)."""
    return f"{machine.name}__{state.replace('.', '__')}"


def _parent(state: str) -> str:
    """The composite state ``state`` is written in (``""``: the machine itself)."""
    return state.rpartition(".")[0]


def _common(a: str, b: str) -> str:
    """The innermost composite state (or ``""``) that contains both ``a`` and ``b``."""
    pa, pb = (
        _parent(a).split(".") if _parent(a) else [],
        _parent(b).split(".") if _parent(b) else [],
    )
    out: list[str] = []
    for x, y in zip(pa, pb, strict=False):
        if x != y:
            break
        out.append(x)
    return ".".join(out)


def _structure(machine: Machine) -> dict[str, list[str]]:
    """Composite state (``""`` for the machine) → the states written directly in it."""
    inside: dict[str, list[str]] = {"": []}
    for c in machine.composites:
        inside[c.name] = list(c.children)
    nested = {x for c in machine.composites for x in c.children}
    for s in [*machine.states, *(c.name for c in machine.composites)]:
        if s not in nested and s not in inside[""]:
            inside[""].append(s)
    order = {s: i for i, s in enumerate(machine.states)}

    def first_leaf(s: str) -> int:
        return min(order[x] for x in machine.states if x == s or x.startswith(s + "."))

    for k in inside:
        inside[k].sort(key=first_leaf)
    return inside


def _drawn(network: Network, machine: Machine) -> list[tuple[str, str, Transition]]:
    """The machine's transitions as written (a transition leaving a composite state once, not
    once per state inside it): ``(source, target, transition)``."""
    out: list[tuple[str, str, Transition]] = []
    seen: set[tuple[object, ...]] = set()
    for t in network.transitions:
        if t.machine != machine.index:
            continue
        src, dst = t.written or (t.source, t.target)
        key = (t.span, t.text, src, dst)
        if key not in seen:
            seen.add(key)
            out.append((src, dst, t))
    return out


def _dot_machine(network: Network, m: Machine) -> list[str]:
    """One machine as a cluster; a composite state as a cluster inside it."""
    inside = _structure(m)
    composites = {c.name: c for c in m.composites}
    lines: list[str] = []

    def cluster(name: str) -> str:
        return f"cluster_{m.name}" + (f"__{name.replace('.', '__')}" if name else "")

    def anchor(state: str) -> str:  # a node standing for a composite state: its entry leaf
        while state in composites:
            state = composites[state].initial
        return _node(m, state)

    def block(scope: str, indent: str) -> None:
        lines.append(f"{indent}subgraph {cluster(scope)} {{")
        lines.append(f"{indent}  label={_q(scope.rpartition('.')[2] if scope else m.name)};")
        start = f"{m.name}__start" + (f"__{scope.replace('.', '__')}" if scope else "")
        lines.append(f'{indent}  {start} [shape=point, label=""];')
        for s in inside[scope]:
            if s in composites:
                block(s, indent + "  ")
            else:
                shape = "doublecircle" if s in m.final else "circle"
                lines.append(
                    f"{indent}  {_node(m, s)} [label={_q(s.rpartition('.')[2])}, shape={shape}];"
                )
        initial = composites[scope].initial if scope else _top(m, m.initial)
        head = f" [lhead={cluster(initial)}]" if initial in composites else ""
        lines.append(f"{indent}  {start} -> {anchor(initial)}{head};")
        for src, dst, t in _drawn(network, m):
            if _common(src, dst) == scope:
                attrs = [f"label={_q(_label(t))}"]
                if src in composites:  # drawn from the composite's box (compound=true)
                    attrs.append(f"ltail={cluster(src)}")
                if dst in composites:
                    attrs.append(f"lhead={cluster(dst)}")
                lines.append(f"{indent}  {anchor(src)} -> {anchor(dst)} [{', '.join(attrs)}];")
        lines.append(f"{indent}}}")

    block("", "  ")
    return lines


def _top(machine: Machine, leaf: str) -> str:
    """The state written in the machine itself that contains ``leaf`` (or ``leaf``)."""
    names = {c.name for c in machine.composites}
    parts = leaf.split(".")
    for i in range(1, len(parts)):
        if ".".join(parts[:i]) in names:
            return ".".join(parts[:i])
    return leaf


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
        lines += _mermaid_machine(network, m)
    return "\n".join(lines) + "\n"


def _mermaid_machine(network: Network, m: Machine) -> list[str]:
    """One machine as a composite state; its composite states nested inside it."""
    inside = _structure(m)
    composites = {c.name: c for c in m.composites}
    drawn = _drawn(network, m)
    lines: list[str] = []

    def mid(state: str) -> str:
        return f"{m.name}_{state.replace('.', '__')}"

    def block(scope: str, indent: str) -> None:
        if scope:
            lines.append(f'{indent}state "{scope.rpartition(".")[2]}" as {mid(scope)}')
        lines.append(f"{indent}state {mid(scope) if scope else m.name} {{")
        for s in inside[scope]:
            if s in composites:
                block(s, indent + "  ")
            else:
                lines.append(f'{indent}  state "{s.rpartition(".")[2]}" as {mid(s)}')
        initial = composites[scope].initial if scope else _top(m, m.initial)
        lines.append(f"{indent}  [*] --> {mid(initial)}")
        for s in inside[scope]:
            if s in m.final:
                lines.append(f"{indent}  {mid(s)} --> [*]")
        for src, dst, t in drawn:
            if _common(src, dst) == scope:
                label = _mermaid_text(_label(t))
                lines.append(
                    f"{indent}  {mid(src)} --> {mid(dst)}" + (f" : {label}" if label else "")
                )
        lines.append(f"{indent}}}")

    block("", "  ")
    return lines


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
