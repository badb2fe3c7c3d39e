"""Several rigs' behaviours, their links and their peers, as ONE ordinary network.

The network file (``motiond.daemon.network_file``) names the rigs and binds a sender's output
channel to a receiver's client event (a *link*).  To check the whole, every rig's behaviour is
renamed into one namespace (:mod:`.rig_rename`: ``arm`` → ``arm__arm``) and merged into one
behaviour document — whose positions keep each rig's own file and line, so that every report
points at the rig's YAML — together with generated machines (docs/networks.md "Semantics"):

- per link ``sender.channel → receiver.event`` of capacity k, a **buffer** ``link__<s>__<c>``
  with states ``Holds0 … Holds<k>`` (and the messages in variables ``v0 … v<k-1>``): it takes
  every send (a full buffer drops it; the network may lose it too), and hands its head over
  only as one joint step with a receiver transition that takes it and while the receiver sees
  the sender up; its head may also be lost (network loss, a message the receiver did not take
  in its tick);
- per (watcher, peer) pair, a **peer machine** ``<w>__sees__<p>``: ``Unknown → Up`` (joined),
  ``Up → Lost`` (lost), ``Lost → Up`` (joined), each either raising the watcher's
  ``joined(p)``/``lost(p)`` jointly with a transition that waits for it, or alone (no
  transition took the fact).

The composition is checked in ``any`` mode — every interleaving, any delay, any loss — which
is sound whatever the network does; timed properties stay per rig (the rigs' clocks are not
synchronised).  A peer going silent is a *failure*: whether a machine can ever move again is
judged while no peer is lost (``Network.failures``), so two rigs that wait for each other are
a deadlock even though a lost peer would end the wait.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from ..config_source import ConfigDocument, ConfigError, KeyPath, SourceSpan
from .checker import check
from .loader import load_network
from .model import Network
from .report import CheckReport, Finding, TraceLine
from .rig_rename import PeerLabels, RigNames, rename_behaviour
from .syntax import Name, parse_expression
from .types import BoolType, EnumType, IntType, Type, Value, default_value
from .unparse import unparse_expression

__all__ = ["ComposedNetwork", "RigLink", "RigPart", "check_composed", "compose_parts"]


@dataclass(frozen=True)
class RigPart:
    """One rig as the composition needs it.

    Attributes:
        rig: its name.
        behaviour: its behaviour as the rig loads it (the ``behaviour:`` section, or the file
            it names); positions name the rig's own file.
        overrides: its parameter overrides (``behaviour: {file:, params:}``), or None.
        network: the behaviour loaded alone (its names by role).
        span: where the network file declares the rig.
    """

    rig: str
    behaviour: ConfigDocument
    overrides: ConfigDocument | None
    network: Network
    span: SourceSpan


@dataclass(frozen=True)
class RigLink:
    """``sender.channel → receiver.event`` of ``capacity`` messages, declared at ``span``."""

    sender: str
    channel: str
    receiver: str
    event: str
    capacity: int
    span: SourceSpan

    def describe(self) -> str:
        """``arm.reaching→luxo.arm_reaching``."""
        return f"{self.sender}.{self.channel}→{self.receiver}.{self.event}"


@dataclass(frozen=True)
class ComposedNetwork:
    """The one network and how to show its generated and renamed parts.

    Attributes:
        network: the composed network (``failures``: the peer machines' ``Up → Lost``).
        shown: machine name → how reports show it (``luxo.lamp``, ``luxo sees arm``).
        steps: ``(machine, transition text)`` → ``(shown machine, shown text)``: a rig's
            transition as its file writes it; a generated one in words (``lost``).
        generated: the machines the composition added (buffers, peers, absent peers).
    """

    network: Network
    shown: Mapping[str, str]
    steps: Mapping[tuple[str, str], tuple[str, str]]
    generated: frozenset[str] = frozenset()


def _prefix(rig: str) -> str:
    return rig.replace("-", "_")


def _value_text(v: Value) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if not isinstance(v, str) else v


def _type_data(t: Type) -> Any:
    if isinstance(t, EnumType):
        return list(t.values)
    if isinstance(t, IntType):
        return f"int {t.lo}..{t.hi}"
    return "bool" if isinstance(t, BoolType) else "float"


_MAX_LISTED = 256
"""The most values a full buffer lists one drop transition for (else it keeps the last
dropped value in a variable)."""


def _sent_values(network: Network, channel: str) -> list[Value] | None:
    """Every value the rig may send on ``channel`` (None: more than :data:`_MAX_LISTED`, or
    not enumerable)."""
    out: list[Value] = []
    for t in network.transitions:
        for c, mtype, const in t.outputs_sent:
            if c != channel:
                continue
            if const is not None:
                values: list[Value] = [const]
            elif isinstance(mtype, EnumType):
                values = list(mtype.values)
            elif isinstance(mtype, BoolType):
                values = [False, True]
            elif isinstance(mtype, IntType) and mtype.lo is not None and mtype.hi is not None:
                if mtype.hi - mtype.lo >= _MAX_LISTED:
                    return None
                values = list(range(mtype.lo, mtype.hi + 1))
            else:
                return None
            out += [v for v in values if v not in out and not (isinstance(v, int) and v < 0)]
            if any(isinstance(v, int) and not isinstance(v, bool) and v < 0 for v in values):
                return None
    return out if len(out) <= _MAX_LISTED else None


class _Builder:
    def __init__(self, file: str, parts: Sequence[RigPart], links: Sequence[RigLink]) -> None:
        self.file = file
        self.parts = {p.rig: p for p in parts}
        self.links = list(links)
        self.data: dict[str, Any] = {
            "inputs": {"client": [], "sensors": {}},
            "outputs": [],
            "params": {},
            "machines": {},
        }
        self.positions: dict[KeyPath, SourceSpan] = {}
        self.overrides: dict[str, Any] = {}
        self.peers: dict[str, PeerLabels] = {}
        self.names: dict[str, RigNames] = {}
        self.shown: dict[str, str] = {}
        self.steps: dict[tuple[str, str], tuple[str, str]] = {}
        self.failure_lines: set[tuple[str, str]] = set()  # (peer machine, transition text)
        self.never: list[str] = []
        self.reach: list[str] = []
        self.possibly: list[str] = []
        self.delivery: dict[tuple[str, str], list[str]] = {
            (x.receiver, x.sender): [] for x in links
        }
        self.raw_steps: dict[str, list[tuple[str, str]]] = {}
        self.pending: list[tuple[RigPart, RigNames]] = []

    # ------------------------------------------------------------------ rigs
    def add_rig(self, part: RigPart) -> None:
        names = RigNames.of(part.rig, part.network)
        self._refuse_clashes(part, names)
        self.names[part.rig] = names
        bound_events = frozenset(x.event for x in self.links if x.receiver == part.rig)
        bound_outputs = frozenset(x.channel for x in self.links if x.sender == part.rig)
        data = part.behaviour.data
        renamed, peers, path_of = rename_behaviour(
            data, names, bound_events=bound_events, bound_outputs=bound_outputs
        )
        self.peers[part.rig] = peers
        for key in ("params", "machines"):
            self.data[key].update(renamed.get(key, {}))
        inputs = renamed.get("inputs", {})
        client = inputs.get("client", [])
        if isinstance(client, dict):
            client = [{k: v} for k, v in client.items()]
        self.data["inputs"]["client"] += client
        self.data["inputs"]["sensors"].update(inputs.get("sensors", {}))
        self.data["outputs"] += renamed.get("outputs", [])
        for key, into in (
            ("never", self.never),
            ("always_can_reach", self.reach),
            ("possibly", self.possibly),
        ):
            value = renamed.get(key)
            if value is not None:
                into.extend([value] if isinstance(value, str) else value)
        root = part.behaviour.root
        for path, span in part.behaviour.positions.items():
            if path[: len(root)] != root:
                continue
            rel = path[len(root) :]
            if rel and rel[0] in ("never", "always_can_reach", "possibly", "inputs", "outputs"):
                continue  # re-indexed when merged: placed below
            new = path_of(rel)
            if new is not None:
                self.positions[new] = span
        if part.overrides is not None and isinstance(part.overrides.data, dict):
            for k, v in part.overrides.data.items():
                self.overrides[names.of_name(str(k))] = v
        for m in part.network.machines:
            self.shown[names.of_name(m.name)] = f"{part.rig}.{m.name}"
        for word in names.labels | names.motions | names.channels | names.sensors:
            self.shown.setdefault(names.of_name(word), f"{part.rig}.{word}")
        self.pending.append((part, names))

    def _refuse_clashes(self, part: RigPart, names: RigNames) -> None:
        clash = sorted(names.machines & {"motion", "ik", "pose", "plan", "torque", "client"})
        if clash:
            raise ConfigError(
                part.span.file,
                part.span.line,
                f"network.rigs.{part.rig}",
                f"{part.rig}'s machine {clash[0]!r} has the name of a command namespace "
                f"({clash[0]}.…): rename the machine to compose the rig into a network",
            )

    def finish_steps(self, net: Network) -> None:
        by_machine: dict[str, list[str]] = {}
        for t in net.transitions:
            by_machine.setdefault(t.machine_name, []).append(t.text)
        for part, names in self.pending:
            own: dict[str, list[str]] = {}
            for t in part.network.transitions:
                own.setdefault(t.machine_name, []).append(t.text)
            for m, texts in own.items():
                composed = by_machine.get(names.of_name(m), [])
                for written, text in zip(texts, composed, strict=False):
                    self.steps[(names.of_name(m), text)] = (f"{part.rig}.{m}", written)

    # ------------------------------------------------------------------ generated machines
    def _place(
        self, machine: str, span: SourceSpan, transitions: int, vars_: Sequence[str]
    ) -> None:
        base: KeyPath = ("machines", machine)
        paths: list[KeyPath] = [base]
        paths += [(*base, key) for key in ("states", "initial", "final", "vars", "transitions")]
        paths += [(*base, "transitions", i) for i in range(transitions)]
        paths += [(*base, "vars", v) for v in vars_]
        for path in paths:
            self.positions[path] = span

    def add_link(self, link: RigLink) -> None:
        s, r = self.names[link.sender], self.names[link.receiver]
        receiver = self.parts[link.receiver].network
        wanted = receiver.client_events[link.event]
        takers = {
            t.machine_name
            for t in receiver.transitions
            if t.event == link.event or any(c == link.event for c, *_ in t.receives)
        }
        if wanted is not None and len(takers) > 1:
            raise ConfigError(
                link.span.file,
                link.span.line,
                "network.links",
                f"{link.receiver}.{link.event} is taken by {len(takers)} machines "
                f"({', '.join(sorted(takers))}): a link's value is received by one machine; "
                "let one machine take it and tell the others over a channel",
            )
        name = f"link__{s.prefix}__{link.channel}"
        shown = f"link {link.describe()}"
        self.shown[name] = shown
        sc = s.of_name(link.channel)  # the sender's send, now a channel to the buffer
        rc = r.of_name(link.event)  # the receiver's event: a channel from it, or a label
        deliver = f"{r.prefix}__from__{s.prefix}__{link.channel}"
        k = link.capacity
        states = [f"Holds{i}" for i in range(k + 1)]
        lines: list[tuple[str, str]] = []
        vars_: dict[str, Any] = {}
        if wanted is None:  # a label: the sender sends the event's own name
            for i in range(k):
                lines.append((f"Holds{i} -> Holds{i + 1}: {sc}?{link.event}", "sent"))
            lines.append((f"Holds{k} -> Holds{k}: {sc}?{link.event}", "sent, dropped (full)"))
            for i in range(1, k + 1):
                lines.append((f"Holds{i} -> Holds{i - 1} on {rc}", f"delivers {link.event}"))
                lines.append((f"Holds{i} -> Holds{i - 1}", "lost (or not taken)"))
        else:
            default = _value_text(default_value(wanted))
            vtype = _type_data(wanted)
            for i in range(k):
                vars_[f"v{i}"] = vtype
            shift = ", ".join(
                f"v{j} := {'v' + str(j + 1) if j + 1 < k else default}" for j in range(k)
            )
            for i in range(k):
                lines.append((f"Holds{i} -> Holds{i + 1}: {sc}?v{i}", "sent"))
            values = _sent_values(self.parts[link.sender].network, link.channel)
            if values is None:  # too many to list: the dropped message is kept in junk
                vars_["junk"] = vtype
                lines.append((f"Holds{k} -> Holds{k}: {sc}?junk", "sent, dropped (full)"))
            for v in values or ():
                lines.append(
                    (f"Holds{k} -> Holds{k}: {sc}?{_value_text(v)}", "sent, dropped (full)")
                )
            for i in range(1, k + 1):
                lines.append(
                    (f"Holds{i} -> Holds{i - 1} on {deliver}: {rc}!v0, {shift}", "delivers")
                )
                lines.append((f"Holds{i} -> Holds{i - 1}: {shift}", "lost (or not taken)"))
        body: dict[str, Any] = {
            "states": states,
            "final": states,
            "transitions": [text for text, _ in lines],
        }
        if vars_:
            body["vars"] = vars_
        self.data["machines"][name] = body
        self._place(name, link.span, len(lines), list(vars_))
        self.delivery[(link.receiver, link.sender)].append(rc if wanted is None else deliver)
        self.raw_steps[name] = lines

    def add_absent_peers(self, heard: set[tuple[str, str]]) -> None:
        """A peer a rig waits for that this network does not connect (the rig config takes
        part in another network too): its facts never come, so each transition on them gets
        a partner that never fires."""
        for watcher, labels in self.peers.items():
            for (kind, peer), names in labels.labels.items():
                if (watcher, peer) in heard:
                    continue
                name = f"{self.names[watcher].prefix}__without__{_prefix(peer)}__{kind}"
                self.shown[name] = f"{watcher} without {peer}"
                lines = [(f"Absent -> Absent on {label} when false", "never") for label in names]
                self.data["machines"][name] = {
                    "states": ["Absent"],
                    "final": ["Absent"],
                    "transitions": [text for text, _ in lines],
                }
                self._place(name, self.parts[watcher].span, len(lines), [])
                self.raw_steps[name] = lines

    def add_peer(self, watcher: str, peer: str, span: SourceSpan) -> None:
        w = self.names[watcher]
        name = f"{w.prefix}__sees__{_prefix(peer)}"
        self.shown[name] = f"{watcher} sees {peer}"
        labels = self.peers[watcher].labels
        lines: list[tuple[str, str]] = [
            ("Unknown -> Up", f"{peer} joined (no transition takes it)"),
            ("Up -> Lost", f"{peer} lost (no transition takes it)"),
            ("Lost -> Up", f"{peer} joined again (no transition takes it)"),
        ]
        for label in labels.get(("joined", peer), []):
            lines.append((f"Unknown -> Up on {label}", f"{peer} joined"))
            lines.append((f"Lost -> Up on {label}", f"{peer} joined again"))
        for label in labels.get(("lost", peer), []):
            lines.append((f"Up -> Lost on {label}", f"{peer} lost"))
        for label in self.delivery.get((watcher, peer), []):
            lines.append((f"Up -> Up on {label}", f"{peer} is up: its message is delivered"))
        self.data["machines"][name] = {
            "states": ["Unknown", "Up", "Lost"],
            "final": ["Unknown", "Up", "Lost"],
            "transitions": [text for text, _ in lines],
        }
        self._place(name, span, len(lines), [])
        self.raw_steps[name] = lines
        self.failure_lines.update((name, t) for t, _ in lines if t.startswith("Up -> Lost"))

    # ------------------------------------------------------------------ network properties
    def network_condition(self, text: str) -> str:
        """``luxo.lamp == Following`` → ``luxo__lamp == Following``."""
        tree = parse_expression(text)

        def walk(e: Any) -> Any:
            if isinstance(e, Name):
                rig = e.parts[0]
                names = self.names.get(rig)
                if names is not None and len(e.parts) >= 2 and e.parts[1] in names.machines:
                    return replace(e, parts=(names.of_name(e.parts[1]), *e.parts[2:]))
                return e
            for field_name in ("operand", "left", "right"):
                if hasattr(e, field_name):
                    e = replace(e, **{field_name: walk(getattr(e, field_name))})
            if hasattr(e, "items"):
                e = replace(e, items=tuple(walk(i) for i in e.items))
            return e

        return unparse_expression(walk(tree))


def compose_parts(
    file: str,
    parts: Sequence[RigPart],
    links: Sequence[RigLink],
    peer_pairs: Sequence[tuple[str, str, SourceSpan]],
    *,
    never: Sequence[tuple[str, SourceSpan]] = (),
    always_can_reach: Sequence[tuple[str, SourceSpan]] = (),
    budget: Mapping[str, Any] | None = None,
    rate_hz: float = 1000.0,
) -> ComposedNetwork:
    """Compose ``parts`` with a buffer per link and a peer machine per ``(watcher, peer)``.

    Args:
        file: the network file (the composed network's name in reports).
        parts: the rigs.
        links: the cross-rig channels.
        peer_pairs: ``(watcher, peer, where)`` for every watcher that hears a peer (it
            receives the peer's messages or waits for ``lost(peer)``/``joined(peer)``).
        never, always_can_reach: the network file's properties across rigs, with their
            lines (``rig.machine`` names a rig's machine).
        budget: the network file's ``check:`` (max_states, max_seconds, max_memory).
        rate_hz: the rate timers are converted with (the check is untimed: any rate).

    Raises:
        ConfigError: a binding the composition cannot model (a valued link received by two
            machines), a property over unknown names — at the network file's line.
    """
    b = _Builder(file, parts, links)
    for part in parts:
        b.add_rig(part)
    for link in links:
        b.add_link(link)
    for watcher, peer, span in peer_pairs:
        b.add_peer(watcher, peer, span)
    b.add_absent_peers({(w, p) for w, p, _ in peer_pairs})
    for key, rig_items, extra in (
        ("never", b.never, never),
        ("always_can_reach", b.reach, always_can_reach),
    ):
        items = list(rig_items)
        spans_at = len(items)
        items += [b.network_condition(text) for text, _ in extra]
        if items:
            b.data[key] = items
            for i, (_, span) in enumerate(extra):
                b.positions[(key, spans_at + i)] = span
    if b.possibly:
        b.data["possibly"] = b.possibly
    if budget:
        b.data["check"] = dict(budget)
    for i, _ in enumerate(b.data["inputs"]["client"]):
        b.positions.setdefault(("inputs", "client", i), parts[0].span)
    doc = ConfigDocument(file, b.data, b.positions)
    overrides = ConfigDocument("<params>", b.overrides, {}) if b.overrides else None
    network = load_network(doc, rate_hz=rate_hz, params=overrides)
    b.finish_steps(network)
    for machine, lines in b.raw_steps.items():
        shown = b.shown[machine]
        composed = [t for t in network.transitions if t.machine_name == machine]
        for t, (_, words) in zip(composed, lines, strict=True):
            b.steps[(machine, t.text)] = (shown, words)
    failures = frozenset(
        t.id for t in network.transitions if (t.machine_name, t.text) in b.failure_lines
    )
    network = replace(network, failures=failures, failure_text="no peer is lost")
    return ComposedNetwork(network, dict(b.shown), dict(b.steps), frozenset(b.raw_steps))


def check_composed(composed: ComposedNetwork, **options: Any) -> CheckReport:
    """Check the composed network in ``any`` mode and show it in the rigs' own names.

    ``options`` go to :func:`~.checker.check` (``budget``, ``clock``, ``max_seconds``,
    ``max_memory``).  Warnings about the generated machines themselves (their choices, a
    transition that never fires) are left out: they model the network, not a behaviour.
    """
    report = check(composed.network, "any", **options)
    kept: list[Finding] = []
    for f in report.findings:
        if f.severity != "error" and any(g in f.message for g in composed.generated):
            continue
        if f.kind == "symmetry":
            kept.append(f)
            continue
        kept.append(_shown_finding(f, composed))
    return replace(report, findings=tuple(kept))


def _shown_finding(f: Finding, composed: ComposedNetwork) -> Finding:
    message = f.message
    for (machine, text), (_, written) in composed.steps.items():
        if machine not in composed.generated and text in message:
            message = message.replace(text, written)
    if composed.generated:  # "link__arm__offer=Holds1" in a message: as the traces show it
        states = re.compile(
            r"(?<!\S)(" + "|".join(map(re.escape, sorted(composed.generated))) + r")=(\S+)"
        )
        message = states.sub(
            lambda m: _shown_states(m.group(0), composed.shown),
            message,
        )
    return replace(
        f,
        message=_shown_text(message, composed.shown),
        subject=_shown_text(f.subject, composed.shown),
        counterexample=tuple(_shown_line(x, composed) for x in f.counterexample),
    )


def _shown_text(text: str, shown: Mapping[str, str]) -> str:
    if not shown or not text:
        return text
    pattern = re.compile(
        r"(?<![A-Za-z0-9_])("
        + "|".join(map(re.escape, sorted(shown, key=len, reverse=True)))
        + r")(?![A-Za-z0-9_])"
    )
    return pattern.sub(lambda m: shown[m.group(1)], text)


def _shown_states(states: str, shown: Mapping[str, str]) -> str:
    out = []
    for token in states.split(" "):
        machine, sep, state = token.partition("=")
        name = shown.get(machine)
        if not sep or name is None:
            out.append(token)
        elif machine.startswith("link__"):
            out.append(f"[{name.removeprefix('link ')}: {state.removeprefix('Holds')} held]")
        elif "__sees__" in machine:
            out.append(f"[{name}: {state}]")
        else:
            out.append(f"{name}={state}")
    return " ".join(out)


def _shown_line(line: TraceLine, composed: ComposedNetwork) -> TraceLine:
    steps = tuple(
        tuple(
            (*composed.steps.get((m, text), (composed.shown.get(m, m), text)), where)
            for m, text, where in step
        )
        for step in line.steps
    )
    return replace(
        line,
        steps=steps,
        states=_shown_states(line.states, composed.shown),
        event=_shown_text(line.event, composed.shown),
    )
